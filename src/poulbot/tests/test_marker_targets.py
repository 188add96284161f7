"""Calibration from a photo of printed markers: ChArUco corners found on an OpenCV-printed board that is
rotated, blurred and partly covered (the covered corner and the one pulled off by the cover's edge left out);
an ArUco marker's centre found under a perspective warp; the whole calibration on a MuJoCo render of markers
through the arena's camera with k1 = -0.25 (held-out mean <= 1 mm), through `poulbot calibrate --image
--targets`; and clear errors naming the file and key for a bad targets file."""
import os

import numpy as np
import pytest
import yaml

os.environ.setdefault("MUJOCO_GL", "egl")

cv2 = pytest.importorskip("cv2")

from poulbot.tooling.cli import _attach_negative_values, build_parser  # noqa: E402
from poulbot.vision.calibration import CalibrationError  # noqa: E402
from poulbot.vision.camera_info_yaml import read_calibration  # noqa: E402
from poulbot.vision.marker_targets import (  # noqa: E402
    FloorBoard,
    TargetsFile,
    detect_charuco,
    detect_markers,
    marker_centres,
    marker_edges,
)

SQUARE_PX, MARGIN_PX = 80, 40
COVER = (500, 300, 620, 420)  # x0, y0, x1, y1 of the hand over the board


def printed_board_photo(angle_deg=23.0, blur_px=1.5):
    """An OpenCV-printed 7 x 5 ChArUco board on a white page, rotated, blurred and partly covered, and where
    its corners truly are in that image."""
    board = FloorBoard((7, 5), 0.04, 0.03, "DICT_5X5_100", (0.0, 0.0))
    page = board.charuco().generateImage((7 * SQUARE_PX + 2 * MARGIN_PX, 5 * SQUARE_PX + 2 * MARGIN_PX),
                                         marginSize=MARGIN_PX)
    canvas = np.full((900, 1000), 255, np.uint8)
    canvas[100:100 + page.shape[0], 150:150 + page.shape[1]] = page
    # Corner k of square edges at pixel boundaries: pixel centres are integers, so the boundary is at -0.5.
    corners = np.asarray(board.charuco().getChessboardCorners())[:, :2] / 0.04 * SQUARE_PX + MARGIN_PX - 0.5
    corners += [150, 100]
    turn = cv2.getRotationMatrix2D((500, 450), angle_deg, 1.0)
    photo = cv2.warpAffine(canvas, turn, (1000, 900), flags=cv2.INTER_LINEAR, borderValue=255)
    photo = cv2.GaussianBlur(photo, (0, 0), blur_px)
    cv2.rectangle(photo, COVER[:2], COVER[2:], 128, -1)
    return board, photo, corners @ turn[:, :2].T + turn[:, 2]


def test_charuco_corners_on_a_rotated_blurred_partly_covered_printed_board():
    board, photo, truth = printed_board_photo()
    found = detect_charuco(photo, board)
    x0, y0, x1, y1 = COVER
    covered = [i for i, (x, y) in enumerate(truth) if x0 <= x <= x1 and y0 <= y <= y1]
    assert covered and not set(covered) & set(found)
    assert len(found) >= len(truth) - len(covered) - 2
    ids = np.array(sorted(found))
    errors = np.linalg.norm(np.array([found[i] for i in ids]) - truth[ids], axis=1)
    assert errors.max() < 0.6  # a corner the cover's edge pulled off by pixels is left out, not kept
    clear = np.array([not (x0 - SQUARE_PX <= truth[i, 0] <= x1 + SQUARE_PX and
                           y0 - SQUARE_PX <= truth[i, 1] <= y1 + SQUARE_PX) for i in ids])
    assert clear.sum() >= 12 and errors[clear].max() < 0.1


def test_the_board_corners_become_surveyed_floor_points_where_the_board_lies():
    board = FloorBoard((7, 5), 0.1, 0.07, "DICT_5X5_100", (0.5, 0.4), angle_deg=90.0)
    corners = board.corners_arena_m()
    assert corners.shape == (24, 3)
    np.testing.assert_allclose(corners[0], [0.5, 0.4, 0.0], atol=1e-12)
    np.testing.assert_allclose(corners[1] - corners[0], [0.0, 0.1, 0.0], atol=1e-12)  # x axis turned to +y


def test_an_aruco_marker_centre_under_perspective_is_its_diagonals_crossing():
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_100)
    marker = cv2.aruco.generateImageMarker(dictionary, 17, 120)
    page = cv2.copyMakeBorder(marker, 40, 40, 40, 40, cv2.BORDER_CONSTANT, value=255)
    square = np.array([[40, 40], [160, 40], [160, 160], [40, 160]], np.float32) - 0.5
    seen = np.array([[210, 130], [330, 150], [320, 290], [190, 260]], np.float32)
    warp = cv2.getPerspectiveTransform(square, seen)
    photo = cv2.GaussianBlur(cv2.warpPerspective(page, warp, (500, 400), borderValue=255), (0, 0), 1.0)
    quads = detect_markers(photo, "DICT_4X4_100")
    assert list(quads) == [17]
    centre = marker_centres(marker_edges(photo, quads[17][None]))[0]
    truth = cv2.perspectiveTransform(np.array([[[99.5, 99.5]]], np.float32), warp).ravel()
    assert np.linalg.norm(centre - truth) < 0.15
    covered = photo.copy()
    cv2.rectangle(covered, (240, 170), (300, 240), 128, -1)
    assert detect_markers(covered, "DICT_4X4_100") == {}


@pytest.fixture(scope="module")
def simulated_photo(tmp_path_factory):
    from poulbot.sim.calibration_targets import load_simulation, render_marker_photo

    scenario, config = load_simulation(os.path.join(os.path.dirname(__file__), "..", "..", "..", "poulbot_sim",
                                                    "config", "scenarios", "group_test.yaml"),
                                       distortion=[-0.25, 0.0, 0.0, 0.0, 0.0])
    image, targets = render_marker_photo(scenario, config)
    folder = tmp_path_factory.mktemp("photo")
    cv2.imwrite(str(folder / "photo.png"), image)
    targets.write(folder / "targets.yaml")
    return folder, scenario.camera.geometry()


def test_poulbot_calibrate_from_a_rendered_photo_of_markers_with_barrel_distortion(simulated_photo, capsys):
    folder, truth = simulated_photo
    output = folder / "calibration.yaml"
    args = build_parser().parse_args(["calibrate", "--image", str(folder / "photo.png"), "--targets",
                                      str(folder / "targets.yaml"), "-o", str(output), "--max-error-mm", "1.0"])
    assert args.handler(args) == 0
    printed = capsys.readouterr().out
    assert "targets found" in printed and "not found" not in printed
    geometry, document = read_calibration(output)
    assert document["calibration_error_mm"]["mean"] <= 1.0
    assert geometry.distortion[0] == pytest.approx(-0.25, abs=0.01)
    assert np.linalg.norm(geometry.centre_m - truth.centre_m) < 0.02
    rows = (folder / "calibration_residuals.csv").read_text().splitlines()
    assert rows[0].startswith("name,x_m,y_m,z_m,u_px,v_px,held_out,error_mm")
    errors = np.array([float(r.split(",")[7]) for r in rows[1:]])
    held = np.array([r.split(",")[6] == "1" for r in rows[1:]])
    assert len(errors) == len(yaml.safe_load((folder / "targets.yaml").read_text())["markers"])
    assert held.sum() >= 3 and errors[held].mean() <= 1.0
    check = cv2.imread(str(folder / "calibration_check.png"))
    assert check is not None and check.shape[:2] == (truth.height_px, truth.width_px)
    # The grid is drawn in green on the undistorted photo: a wall (x = 0) projects to a straight column.
    green = (check[:, :, 1] > 150) & (check[:, :, 0] < 100) & (check[:, :, 2] < 100)
    assert green.sum() > 5000


def test_the_sim_distortion_flag_takes_a_negative_first_value():
    assert _attach_negative_values(["calibrate", "--sim-distortion", "-0.25,0,0,0,0"]) == [
        "calibrate", "--sim-distortion=-0.25,0,0,0,0"]
    args = build_parser().parse_args(_attach_negative_values(
        ["calibrate", "--simulate", "s.yaml", "--sim-distortion", "-0.25,0,0,0,0"]))
    assert args.sim_distortion == "-0.25,0,0,0,0"


@pytest.mark.parametrize("document, words", [
    ({"markers": [{"id": 1, "x_m": 0, "y_m": 0}, {"id": 1, "x_m": 1, "y_m": 1}]}, ["markers[1]", "id 1"]),
    ({"dictionary": "DICT_9X9_1", "markers": [{"id": 1, "x_m": 0, "y_m": 0}]}, ["dictionary", "DICT_9X9_1"]),
    ({"markers": [{"id": 1, "y_m": 0}]}, ["markers[0]", "x_m"]),
    ({"markers": [{"id": 1, "x_m": "a", "y_m": 0}]}, ["markers[0]", "x_m"]),
    ({"boards": [{"squares": "7x5", "square_mm": 100, "marker_mm": 120, "origin_m": [0, 0]}]}, ["boards[0]"]),
    ({"markrs": []}, ["markrs"]),
    ({}, ["no targets"]),
])
def test_a_bad_targets_file_names_the_file_and_the_key(tmp_path, document, words):
    path = tmp_path / "targets.yaml"
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(CalibrationError) as caught:
        TargetsFile.load(path)
    assert str(path) in str(caught.value)
    for word in words:
        assert word in str(caught.value)


def test_bad_photo_input_exits_2(tmp_path, capsys):
    targets = tmp_path / "targets.yaml"
    targets.write_text(yaml.safe_dump({"markers": [{"id": 1, "x_m": 0, "y_m": 0}]}))
    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((100, 100), 255, np.uint8))
    for argv, words in ((["--image", str(blank)], "--targets"),
                        (["--image", str(tmp_path / "none.png"), "--targets", str(targets)], "none.png"),
                        (["--image", str(blank), "--targets", str(targets)], "none of the targets")):
        args = build_parser().parse_args(["calibrate", *argv, "-o", str(tmp_path / "c.yaml")])
        assert args.handler(args) == 2
        assert words in capsys.readouterr().err


def test_a_short_video_is_calibrated_from_the_median_of_its_frames(simulated_photo, tmp_path):
    from poulbot.vision.marker_targets import calibrate_photo, read_frames

    folder, _ = simulated_photo
    photo = cv2.imread(str(folder / "photo.png"))
    rng = np.random.default_rng(3)
    clip = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 10, (photo.shape[1], photo.shape[0]))
    for _ in range(6):  # the camera's own noise differs from frame to frame
        writer.write(np.clip(photo + rng.normal(0, 3, photo.shape), 0, 255).astype(np.uint8))
    writer.release()
    frames = read_frames(clip)
    assert len(frames) == 6
    calibration = calibrate_photo(frames, TargetsFile.load(folder / "targets.yaml"))
    assert calibration.detections.frames == 6 and not calibration.missed
    assert calibration.result.held_out.mean_mm <= 1.0
