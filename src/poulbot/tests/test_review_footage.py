"""A footage run reviewed from anywhere and corrected without the page: `poulbot track VIDEO` writes run.yaml with
the video's absolute path (so `poulbot review OUT/` opens it from another folder), `poulbot review VIDEO` opens
the run of that video or says the exact command to run first, and `poulbot track VIDEO --corrections FILE`
writes the table with a review's corrections applied (a bad file: exit 2 naming the entry, nothing written). The
page's analysis report: `poulbot analyze` on the corrected tracks, served with the token in its address."""
import csv
import json
import urllib.error
import urllib.request

import pytest
import yaml

from poulbot.review.server import ReviewServer
from poulbot.review.session import ReviewSession
from poulbot.review.source import open_run_folder
from poulbot.tooling.cli import main
from poulbot.vision.camera_info_yaml import write_calibration
from poulbot.vision.footage import pixel_camera
from test_footage import dots_frames, write_video

DOTS = ((30.0, 30.0, 2.0, 1.5), (130.0, 30.0, -2.0, 1.5), (40.0, 110.0, 1.5, 0.0))  # the first two cross


def run(*arguments) -> int:
    with pytest.raises(SystemExit) as exit_:
        main([*map(str, arguments)])
    return exit_.value.code


def rows_of(path):
    with open(path) as handle:
        return list(csv.DictReader(handle))


@pytest.fixture(scope="module")
def tracked(tmp_path_factory):
    folder = tmp_path_factory.mktemp("footage_review")
    (folder / "clip").mkdir()
    video = write_video(folder / "clip" / "crossing.avi", dots_frames(30, dots=DOTS), fps=10.0)
    calibration = write_calibration(folder / "camera.yaml", pixel_camera(160, 128, unit_per_px=0.01))
    out = folder / "run"
    assert run("track", video, "--animals", 3, "--contrast", "bright", "--calibration", calibration, "-o", out) == 0
    return video, out


def test_the_run_names_its_video_by_absolute_path_and_is_reviewed_from_anywhere(tracked, tmp_path, monkeypatch):
    video, out = tracked
    assert yaml.safe_load((out / "run.yaml").read_text())["source"] == str(video.resolve())
    monkeypatch.chdir(tmp_path)  # elsewhere: the settings' header names the video as typed, relative to nothing
    assert open_run_folder(out).footage.path.resolve() == video.resolve()


def test_review_video_opens_its_run_or_says_which_command_to_run(tracked, tmp_path, monkeypatch, capsys):
    video, out = tracked
    monkeypatch.chdir(tmp_path)
    assert run("review", video, "--apply") == 2
    err = capsys.readouterr().err
    default = video.with_name("crossing_tracks")
    assert f"is not tracked yet: run `poulbot track {video.resolve()} -o {default}`" in err
    assert f"then `poulbot review {default}`" in err
    monkeypatch.chdir(video.parent)  # the default output folder of `poulbot track crossing.avi`
    assert run("track", "crossing.avi", "--animals", 3, "--contrast", "bright") == 0
    capsys.readouterr()
    assert run("review", video, "--apply") == 0
    assert f"{default}/tracks_corrected.csv" in capsys.readouterr().out


def test_track_video_applies_a_reviews_corrections_to_its_table(tracked, tmp_path):
    video, out = tracked
    table = open_run_folder(out).table
    a, b = table.ids()[:2]
    fix = tmp_path / "corrections.yaml"
    fix.write_text(yaml.safe_dump({"corrections": [{"action": "swap", "from_s": 1.0, "track_id": a,
                                                    "other_track_id": b, "who": "me", "why": "crossing"}]}))
    again = tmp_path / "again"
    assert run("track", video, "--animals", 3, "--contrast", "bright", "--calibration",
               out.parent / "camera.yaml", "--corrections", fix, "-o", again) == 0
    plain, corrected = rows_of(again / "tracks.csv"), rows_of(again / "tracks_corrected.csv")
    assert len(plain) == len(corrected)
    exchange = {str(a): str(b), str(b): str(a)}
    expected = sorted((r["frame"], exchange.get(r["id"], r["id"]) if float(r["time_s"]) >= 1.0 else r["id"])
                      for r in plain)
    assert sorted((r["frame"], r["id"]) for r in corrected) == expected


@pytest.mark.parametrize("entry, words", [
    ({"action": "swap", "from_s": 1.0, "track_id": 0, "other_track_id": 77}, "77"),
    ({"action": "delete", "from_s": 99.0, "track_id": 0}, "99.000 s is outside the recording"),
    ({"action": "teleport", "from_s": 1.0, "track_id": 0}, "teleport"),
], ids=["unknown id", "time outside", "bad action"])
def test_a_corrections_file_the_run_cannot_take_exits_2_without_a_corrected_table(tracked, tmp_path, entry, words,
                                                                                   capsys):
    video, _ = tracked
    fix = tmp_path / "corrections.yaml"
    fix.write_text(yaml.safe_dump({"corrections": [entry]}))
    assert run("track", video, "--animals", 3, "--contrast", "bright", "--corrections", fix,
               "-o", tmp_path / "out") == 2
    assert words in capsys.readouterr().err
    assert not (tmp_path / "out" / "tracks_corrected.csv").exists()


def test_the_page_runs_the_analysis_of_the_corrected_tracks_and_serves_its_report(tracked):
    _, out = tracked
    (out / "corrections.yaml").unlink(missing_ok=True)
    session = ReviewSession(open_run_folder(out))
    a, b = session.source.table.ids()[:2]
    session.add({"action": "swap", "from_s": 1.0, "track_id": a, "other_track_id": b, "why": "crossing"})
    server = ReviewServer(session)
    server.start()
    try:
        host, port = server.server_address[:2]

        def get(path, data=None, token=True):
            headers = {"X-Review-Token": server.token if token else "", "Content-Type": "application/json"}
            try:
                with urllib.request.urlopen(urllib.request.Request(f"http://{host}:{port}{path}", data, headers),
                                            timeout=120) as answer:
                    return answer.status, answer.read()
            except urllib.error.HTTPError as error:
                return error.code, error.read()

        status, body = get("/api/report", b"{}")
        assert status == 200, body
        answer = json.loads(body)
        assert answer["recordings"] == 1 and answer["corrections"] == 1
        analysed = rows_of(answer["tracks_csv"])  # the corrected table, in the analysis' columns
        assert list(analysed[0]) == ["time_s", "frame", "track_id", "x_m", "y_m", "status"]
        corrected = {(r["frame"], r["id"]) for r in rows_of(out / "tracks.csv")}
        assert {(r["frame"], r["track_id"]) for r in analysed} == {
            (f, str({a: b, b: a}.get(int(i), int(i))) if session.source.table.frame_times()[int(f)] >= 1.0 else i)
            for f, i in corrected}
        status, page = get(answer["url"], token=False)  # the token is in the address
        assert status == 200 and b"<html" in page.lower()
        wrong = answer["url"].replace(server.token, "wrong")
        assert get(wrong, token=False)[0] == 403
        escape = answer["url"].replace("index.html", "../tracks.csv")
        assert get(escape, token=False)[0] == 404
    finally:
        server.shutdown()
        server.server_close()
        (out / "corrections.yaml").unlink(missing_ok=True)
