import io

from poulbot.tooling.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def test_a_total_learnt_later_is_shown_and_the_final_line_names_the_unit():
    terminal = Terminal()
    progress = Progress(0, "re-tracking", stream=terminal, unit="frame", done="re-tracked")
    progress.set_total(5)
    for _ in range(5):
        progress.update()
    line = progress.close()
    assert "5/5" in terminal.getvalue()
    assert line.startswith("re-tracked 5 frames in") and line.endswith("frames/s)")


def test_in_a_log_only_the_final_line_is_written():
    log = io.StringIO()
    progress = Progress(3, "simulating", stream=log, unit="test", done="simulated")
    for _ in range(3):
        progress.update()
    progress.close()
    assert log.getvalue().count("\n") == 1 and log.getvalue().startswith("simulated 3 tests in")
