"""The review's HTTP server and `poulbot review`, on a `poulbot track` run of a short synthetic video: the token
is required, frames come as JPEG of the footage's size, corrections are checked (unknown id, time outside the
recording, bad JSON: 400 with the reason, nothing saved), saved at once and loaded again by a new session; the
CLI refuses a folder it cannot review (exit code 2, the problem named)."""
import csv
import json
import urllib.error
import urllib.request

import cv2
import numpy as np
import pytest

from poulbot.review.server import ReviewServer
from poulbot.review.session import ReviewSession
from poulbot.review.source import open_run_folder
from poulbot.tooling.cli import main
from test_footage import dots_frames, write_video

DOTS = ((30.0, 30.0, 2.0, 1.5), (130.0, 30.0, -2.0, 1.5), (40.0, 110.0, 1.5, 0.0))  # the first two cross


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory):
    folder = tmp_path_factory.mktemp("review")
    video = write_video(folder / "crossing.avi", dots_frames(30, dots=DOTS), fps=10.0)
    with pytest.raises(SystemExit) as exit_:
        main(["track", str(video), "--animals", "3", "--contrast", "bright", "-o", str(folder / "run")])
    assert exit_.value.code == 0
    return folder / "run"


@pytest.fixture
def server(run_folder):
    (run_folder / "corrections.yaml").unlink(missing_ok=True)
    server = ReviewServer(ReviewSession(open_run_folder(run_folder)))
    server.start()
    yield server
    server.shutdown()
    server.server_close()


def request(server, path, body=None, token=None):
    """(status, parsed JSON or bytes) of a request to the server."""
    host, port = server.server_address[:2]
    headers = {"X-Review-Token": server.token if token is None else token, "Content-Type": "application/json"}
    data = None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    try:
        with urllib.request.urlopen(urllib.request.Request(f"http://{host}:{port}{path}", data, headers),
                                    timeout=30) as answer:
            status, content, kind = answer.status, answer.read(), answer.headers["Content-Type"]
    except urllib.error.HTTPError as error:
        status, content, kind = error.code, error.read(), error.headers["Content-Type"]
    return status, (json.loads(content) if kind == "application/json" else content)


def test_the_api_needs_the_token_but_the_page_does_not(server):
    assert server.server_address[0] == "127.0.0.1"
    status, answer = request(server, "/api/info", token="wrong")
    assert status == 403 and "token" in answer["error"]
    status, page = request(server, "/", token="")
    assert status == 200 and b"review.js" in page


def test_frames_are_the_footages_images(server):
    status, info = request(server, "/api/info")
    assert status == 200 and (info["width_px"], info["height_px"], info["frames"], info["fps"]) == (160, 128, 30, 10.0)
    status, jpeg = request(server, "/api/frame/12.jpg")
    image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE)
    drawn = [cv2.cvtColor(f, cv2.COLOR_BGR2GRAY).astype(int) for f in dots_frames(30, dots=DOTS)]
    assert image.shape == (128, 160)
    assert int(np.argmin([np.abs(image - f).mean() for f in drawn])) == 12  # that frame, not its neighbours
    for index in (20, 3, 4):  # forwards, backwards (the video reopened), the next one
        jpeg = request(server, f"/api/frame/{index}.jpg")[1]
        image = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_GRAYSCALE).astype(int)
        assert int(np.argmin([np.abs(image - f).mean() for f in drawn])) == index
    status, answer = request(server, "/api/frame/30.jpg")
    assert status == 404 and "outside the footage (0 to 29)" in answer["error"]


def test_a_bad_correction_is_refused_with_its_reason_and_nothing_is_saved(server, run_folder):
    status, tracks = request(server, "/api/tracks")
    ids = tracks["ids"]
    cases = [({"action": "swap", "frame": 5, "track_id": ids[0], "other_track_id": 99}, "no track 99"),
             ({"action": "delete", "from_s": 12.0, "track_id": ids[0]}, "outside the recording (0.000 s to 2.900 s)"),
             ({"action": "swap", "frame": 5, "track_id": ids[0]}, "a swap needs other_track_id"),
             ({"action": "fly", "frame": 5, "track_id": ids[0]}, "action 'fly' is not one of"),
             (b"{not json", "the body is not JSON"), ([1, 2], "must be a JSON object")]
    for body, message in cases:
        status, answer = request(server, "/api/corrections", body)
        assert status == 400 and message in answer["error"], (body, answer)
    assert not (run_folder / "corrections.yaml").exists()
    status, answer = request(server, "/api/undo", {})
    assert status == 400 and "nothing to undo" in answer["error"]


def test_corrections_are_saved_at_once_and_a_new_session_loads_them(server, run_folder):
    status, tracks = request(server, "/api/tracks")
    a, b = tracks["ids"][:2]
    status, answer = request(server, "/api/corrections", {"action": "swap", "frame": 10, "track_id": a,
                                                          "other_track_id": b, "who": "ana", "why": "test"})
    assert status == 200 and answer["added"] == f"swap {a} and {b} from 1.000 s"
    x, y = tracks["frames"]["20"][0][1:3]
    moved = tracks["frames"]["20"][0][0]
    status, answer = request(server, "/api/corrections", {"action": "move", "frame": 20, "track_id": moved,
                                                          "x_px": x + 3.0, "y_px": y})
    assert status == 200
    move = answer["corrections"][1]
    # the floor position is the pixel camera's: x = u + 0.5, y = height - v - 0.5 (tracker units)
    assert move["x_m"] == pytest.approx(x + 3.5, abs=1e-6) and move["y_m"] == pytest.approx(128 - y - 0.5, abs=1e-6)
    again = ReviewSession(open_run_folder(run_folder))
    assert [e.describe() for e in again.log.edits] == [c["description"] for c in answer["corrections"]]
    assert again.tracks() == request(server, "/api/tracks")[1]
    (run_folder / "tracks_corrected.csv").unlink(missing_ok=True)
    status, exported = request(server, "/api/export.csv")
    assert status == 200 and not (run_folder / "tracks_corrected.csv").exists()  # a download writes nothing
    status, applied = request(server, "/api/apply", {})
    assert status == 200 and applied["corrections"] == 2
    assert (run_folder / "tracks_corrected.csv").read_bytes() == exported
    import io
    import pyarrow.parquet as pq

    parquet = pq.read_table(io.BytesIO(request(server, "/api/export.parquet")[1])).to_pylist()
    rows = list(csv.DictReader(io.StringIO(exported.decode())))
    assert len(parquet) == len(rows) and [r["id"] for r in parquet] == [int(r["id"]) for r in rows]
    assert [r["x_px"] for r in parquet] == pytest.approx([float(r["x_px"]) for r in rows], abs=0.006)


def review(*arguments) -> int:
    with pytest.raises(SystemExit) as exit_:
        main(["review", *map(str, arguments)])
    return exit_.value.code


def test_the_cli_applies_a_corrections_file_without_the_page(run_folder, capsys):
    import yaml

    table = open_run_folder(run_folder).table
    a, b = table.ids()[:2]
    (run_folder / "tracks_corrected.csv").unlink(missing_ok=True)
    (run_folder / "corrections.yaml").write_text(yaml.safe_dump({"corrections": [
        {"action": "swap", "from_s": 1.0, "track_id": a, "other_track_id": b}]}))  # an older file: no audit fields
    try:
        assert review(run_folder, "--apply") == 0
        assert "applied 1 corrections" in capsys.readouterr().out
        with (run_folder / "tracks_corrected.csv").open() as handle:
            rows = list(csv.DictReader(handle))
        late = [(r["frame"], r["id"]) for r in rows if float(r["time_s"]) >= 1.0 and int(r["id"]) in (a, b)]
        exchange = {a: b, b: a}
        expected = [(str(f), str(exchange[int(i)])) for f, i, t in zip(table.frame, table.track_id, table.time_s)
                    if t >= 1.0 and int(i) in (a, b)]
        assert sorted(late) == sorted(expected) and late
    finally:
        (run_folder / "corrections.yaml").unlink()


def test_the_cli_refuses_what_it_cannot_review(run_folder, tmp_path, capsys):
    assert review(run_folder / "tracks.csv", "--no-browser") == 2
    assert "is not tracked yet: run `poulbot track" in capsys.readouterr().err
    assert review(tmp_path / "nowhere", "--no-browser") == 2
    assert "is not a folder" in capsys.readouterr().err
    assert review(tmp_path, "--no-browser") == 2
    assert "tracks.csv does not exist" in capsys.readouterr().err
    assert review(run_folder, "--no-browser", "--source", tmp_path / "gone.avi") == 2
    assert "gone.avi does not exist" in capsys.readouterr().err
    (run_folder / "corrections.yaml").write_text("corrections:\n  - {action: delete, from_s: 99, track_id: 0}\n")
    try:
        assert review(run_folder, "--no-browser") == 2
        assert "99.000 s is outside the recording" in capsys.readouterr().err
    finally:
        (run_folder / "corrections.yaml").unlink()
