"""The review page in a real headless Chromium, driven by real mouse clicks and key presses (CDP Input events):
`poulbot review` on a `poulbot track` run of a short synthetic video where two dots cross; the page lists the
crossing, space plays and pauses, a click on the crossing jumps there; two tracks are selected on the frame by clicking them, swapped with `s`,
undone with `z` and made again with `y`; `a` applies: the corrections file (read back by the re-tracker's reader)
and the corrected tracks CSV (and the page's export) are checked against the original tracks. Then a move (`m`
and a click) and a delete (`d`, undone). No ROS node."""
from __future__ import annotations

import csv
import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import numpy as np
import pytest

from headless_chromium import HeadlessChromium, chromium_available

pytestmark = pytest.mark.skipif(not chromium_available(), reason="needs /usr/bin/chromium")

FPS = 10.0
FRAMES = 50
# x, y, vx, vy in px per frame: the first two cross at frame 25 (80, 67.5); the third runs alone.
DOTS = ((30.0, 30.0, 2.0, 1.5), (130.0, 30.0, -2.0, 1.5), (40.0, 110.0, 1.5, 0.0))
SHIFT = 8  # CDP's modifier bit


def write_dots_video(path: Path) -> Path:
    rng = np.random.default_rng(0)
    floor = np.clip(60 + rng.normal(0, 4, (128, 160)), 0, 255).astype(np.uint8)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), FPS, (160, 128))
    for k in range(FRAMES):
        image = floor.copy()
        for x, y, vx, vy in DOTS:
            cv2.circle(image, (int(round(x + vx * k)), int(round(y + vy * k))), 5, 220, -1, cv2.LINE_AA)
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path


def poulbot(*arguments, **options) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "from poulbot.tooling.cli import main; main()", *map(str, arguments)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **options)


def rows_of(path: Path) -> list[dict]:
    with path.open() as table:
        return list(csv.DictReader(table))


@pytest.fixture(scope="module")
def tracked_run(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("review")
    video = write_dots_video(folder / "crossing.avi")
    track = poulbot("track", video, "--animals", 3, "--contrast", "bright", "-o", folder / "run")
    out, err = track.communicate(timeout=300)
    assert track.returncode == 0, err
    return folder / "run"


@pytest.fixture
def review_url(tracked_run):
    """`poulbot review RUN --no-browser` started; its URL, read from its output (waited for, with a timeout)."""
    server = poulbot("review", tracked_run, "--no-browser", start_new_session=True)
    lines: queue.Queue = queue.Queue()
    threading.Thread(target=lambda: [lines.put(line) for line in server.stdout], daemon=True).start()
    deadline, url = time.monotonic() + 120, None
    try:
        while url is None:
            if server.poll() is not None:
                pytest.fail(f"poulbot review exited {server.returncode}: {server.stderr.read()}")
            try:
                line = lines.get(timeout=max(0.1, deadline - time.monotonic()))
            except queue.Empty:
                pytest.fail("poulbot review printed no URL within 120 s")
            url = line.split()[1] if line.startswith("open http") else None
        yield url
    finally:
        server.terminate()
        server.wait(timeout=20)


@pytest.fixture
def browser(tmp_path):
    chromium = HeadlessChromium(tmp_path / "profile", tmp_path / "chromium.log")
    yield chromium
    chromium.close()


def click(browser, x: float, y: float, modifiers: int = 0) -> None:
    for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
        extra = {"button": "left", "clickCount": 1} if kind != "mouseMoved" else {}
        browser.call("Input.dispatchMouseEvent", type=kind, x=x, y=y, modifiers=modifiers, **extra)


def click_element(browser, selector: str) -> None:
    box = browser.evaluate(f"(() => {{ const r = document.querySelector({selector!r}).getBoundingClientRect(); "
                           f"return [r.left + r.width / 2, r.top + r.height / 2]; }})()")
    click(browser, *box)


def click_track(browser, track_id: int, modifiers: int = 0) -> None:
    """A click on the frame where the page draws `track_id` at its current frame."""
    x, y = browser.evaluate(f"""(() => {{
        const t = window.review.tracks.frames[String(window.review.frame)].find((t) => t[0] === {track_id});
        const canvas = document.getElementById('frame'), r = canvas.getBoundingClientRect();
        return [r.left + t[1] * r.width / canvas.width, r.top + t[2] * r.height / canvas.height]; }})()""")
    click(browser, x, y, modifiers)


KEY_CODES = {"ArrowRight": 39, "ArrowLeft": 37, " ": 32}


def press(browser, key: str) -> None:
    code = KEY_CODES[key] if key in KEY_CODES else ord(key.upper())
    text = {"text": key} if len(key) == 1 else {}
    browser.call("Input.dispatchKeyEvent", type="keyDown", key=key, windowsVirtualKeyCode=code, **text)
    browser.call("Input.dispatchKeyEvent", type="keyUp", key=key, windowsVirtualKeyCode=code)


def test_jump_to_the_crossing_swap_two_ids_undo_redo_apply_and_export(tracked_run, review_url, browser, tmp_path):
    from poulbot.tracking.retrack import read_corrections

    browser.navigate(review_url)
    browser.wait_for("window.review && window.review.ready && window.review.shownFrame === 0", 60, "the page")
    first = browser.wait_for("document.querySelector('#moments li') && document.querySelector('#moments li')"
                             ".textContent", 10, "the moments list")
    moments = browser.evaluate("window.review.moments")
    crossing = [k for k, m in enumerate(moments) if m["reason"] == "close" and m["frame"] in range(22, 29)]
    assert crossing, (first, moments)  # the dots meet at frame 25
    moment = moments[crossing[0]]
    a, b = moment["ids"]

    press(browser, " ")  # play
    browser.wait_for("window.review.playing && window.review.shownFrame >= 3", 30, "playing")
    press(browser, " ")  # pause
    browser.wait_for("!window.review.playing", 10, "the pause")
    click_element(browser, f"#moments li:nth-child({crossing[0] + 1})")
    browser.wait_for(f"window.review.shownFrame === {moment['frame']}", 20, "the jump to the crossing")
    assert browser.evaluate("window.review.selected") == [a, b]  # the moment's two tracks
    press(browser, "ArrowRight")
    browser.wait_for(f"window.review.shownFrame === {moment['frame'] + 1}", 20, "the next frame")
    press(browser, "ArrowLeft")
    browser.wait_for(f"window.review.shownFrame === {moment['frame']}", 20, "the frame before")

    click_element(browser, "#why")
    browser.call("Input.insertText", text="ids exchanged at the crossing")
    click_track(browser, a)  # selects a alone (and gives the keys back to the frame)
    assert browser.wait_for("window.review.selected.length === 1 && window.review.selected", 10, "a") == [a]
    click_track(browser, b, SHIFT)
    assert browser.wait_for("window.review.selected.length === 2 && window.review.selected", 10, "a, b") == [a, b]
    press(browser, "s")
    browser.wait_for("window.review.corrections.length === 1 && !window.review.busy", 20, "the swap saved")
    shown_swapped = browser.evaluate(f"window.review.tracks.frames['{moment['frame']}'].map((t) => t[0])")
    corrections = tracked_run / "corrections.yaml"
    assert len(read_corrections(corrections)) == 1  # saved at once

    press(browser, "z")
    browser.wait_for("window.review.corrections.length === 0 && !window.review.busy", 20, "the undo")
    assert read_corrections(corrections) == []
    press(browser, "y")
    browser.wait_for("window.review.corrections.length === 1 && !window.review.busy", 20, "the redo")
    press(browser, "a")
    applied = browser.wait_for("document.getElementById('applied').textContent", 20, "the apply")
    assert "tracks_corrected.csv" in applied

    (swap,) = read_corrections(corrections)  # the re-tracker's own reader
    from_s = moment["frame"] / FPS
    assert (swap.action, swap.track_id, swap.other_track_id, swap.from_s) == ("swap", a, b, pytest.approx(from_s))
    import yaml

    entry = yaml.safe_load(corrections.read_text())["corrections"][0]
    assert entry["why"] == "ids exchanged at the crossing" and entry["when"].endswith("+00:00")

    original, corrected = rows_of(tracked_run / "tracks.csv"), rows_of(tracked_run / "tracks_corrected.csv")
    key = lambda r: (int(r["frame"]), int(r["id"]))  # noqa: E731
    exchange = {str(a): str(b), str(b): str(a)}
    expected = sorted(({**r, "id": exchange.get(r["id"], r["id"])} if float(r["time_s"]) >= from_s - 1e-6 else r
                       for r in original), key=key)
    assert sorted(corrected, key=key) == expected
    assert sorted(int(r["id"]) for r in corrected if int(r["frame"]) == moment["frame"]) == sorted(shown_swapped)
    assert any(r["id"] in exchange and float(r["time_s"]) >= from_s for r in original)  # something did change

    exported = browser.evaluate("fetch(document.getElementById('export').href).then((r) => r.text())")
    assert exported == (tracked_run / "tracks_corrected.csv").read_bytes().decode()
    # A move (m, then a click where the animal is) and a delete (d), shown at once; the delete undone.
    (c,) = set(browser.evaluate("window.review.tracks.ids")) - {a, b}
    frame = browser.evaluate("window.review.frame")
    x, y = browser.evaluate(f"window.review.tracks.frames['{frame}'].find((t) => t[0] === {c}).slice(1, 3)")
    click_track(browser, c)
    press(browser, "m")
    browser.wait_for("window.review.moving", 10, "the move to start")
    canvas = browser.evaluate("(() => { const r = document.getElementById('frame').getBoundingClientRect(); "
                              "return [r.left, r.top, r.width / 160]; })()")
    click(browser, canvas[0] + (x + 6.0) * canvas[2], canvas[1] + y * canvas[2])
    browser.wait_for("window.review.corrections.length === 2 && !window.review.busy", 20, "the move saved")
    shown = browser.evaluate(f"window.review.tracks.frames['{frame}'].find((t) => t[0] === {c})")
    assert shown[1] == pytest.approx(x + 6.0, abs=0.5) and shown[2] == pytest.approx(y, abs=0.5)
    click_track(browser, c)
    press(browser, "d")
    browser.wait_for("window.review.corrections.length === 3 && !window.review.busy", 20, "the delete saved")
    assert c not in browser.evaluate(f"window.review.tracks.frames['{frame}'].map((t) => t[0])")
    press(browser, "z")
    browser.wait_for("window.review.corrections.length === 2 && !window.review.busy", 20, "the delete undone")
    assert [e.action for e in read_corrections(corrections)] == ["swap", "move"]

    assert browser.console_errors() == [], browser.console_errors()
    browser.screenshot(tmp_path / "review.png")


@pytest.fixture(scope="module")
def calibrated_run(tmp_path_factory) -> Path:
    """The same clip tracked in metres (a pixel camera of 1 cm per pixel): what the analysis report needs."""
    from poulbot.vision.camera_info_yaml import write_calibration
    from poulbot.vision.footage import pixel_camera

    folder = tmp_path_factory.mktemp("review_metres")
    video = write_dots_video(folder / "crossing.avi")
    calibration = write_calibration(folder / "camera.yaml", pixel_camera(160, 128, unit_per_px=0.01))
    track = poulbot("track", video, "--animals", 3, "--contrast", "bright", "--calibration", calibration,
                    "-o", folder / "run")
    _, err = track.communicate(timeout=300)
    assert track.returncode == 0, err
    return folder / "run"


def test_the_report_button_runs_the_analysis_of_the_corrected_tracks_and_links_it(calibrated_run, browser):
    server = poulbot("review", calibrated_run, "--no-browser", start_new_session=True)
    try:
        url = None
        deadline = time.monotonic() + 120
        while url is None and time.monotonic() < deadline:
            line = server.stdout.readline()
            if not line and server.poll() is not None:
                pytest.fail(f"poulbot review exited {server.returncode}: {server.stderr.read()}")
            url = line.split()[1] if line.startswith("open http") else None
        assert url, "poulbot review printed no URL within 120 s"
        browser.navigate(url)
        browser.wait_for("window.review && window.review.ready", 60, "the page")
        a, b = browser.evaluate("window.review.tracks.ids").__getitem__(slice(0, 2))
        browser.evaluate(f"window.review.selected = [{a}, {b}]")
        press(browser, "s")
        browser.wait_for("window.review.corrections.length === 1 && !window.review.busy", 20, "the swap saved")
        click_element(browser, "#report")
        href = browser.wait_for("!document.getElementById('report-link').hidden && "
                                "document.getElementById('report-link').href", 240, "the report's link")
        assert "/report/" in href and "index.html" in href
        page = browser.evaluate(f"fetch({href!r}).then((r) => r.text())")
        assert "<html" in page.lower() and "tracks_corrected_analysis" in page
        analysed = rows_of(calibrated_run / "tracks_corrected_analysis.csv")
        swapped_at = browser.evaluate("window.review.corrections[0].from_s")
        late = [r for r in analysed if float(r["time_s"]) >= swapped_at + 1e-6]
        original = rows_of(calibrated_run / "tracks.csv")
        exchange = {str(a): str(b), str(b): str(a)}
        expected = sorted((r["frame"], exchange.get(r["id"], r["id"])) for r in original
                          if float(r["time_s"]) >= swapped_at + 1e-6)
        assert sorted((r["frame"], r["track_id"]) for r in late) == expected
        assert (calibrated_run / "report" / "index.html").is_file()
        assert browser.console_errors() == [], browser.console_errors()
    finally:
        server.terminate()
        server.wait(timeout=20)
