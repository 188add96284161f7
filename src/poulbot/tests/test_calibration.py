"""The calibration tool on simulated renders of the arena (MuJoCo, the arena's own camera): intrinsics close to
the truth, at most 1 mm mean error on held-out surveyed points with and without lens distortion, an honest
error report (held-out points never fitted; a worse calibration scores worse), the YAML round trip, the
`poulbot calibrate` command, and clear errors on bad input."""
import os

import numpy as np
import pytest
import yaml

os.environ.setdefault("MUJOCO_GL", "egl")

from poulbot.sim.calibration_targets import (  # noqa: E402
    SimulationConfig, board_poses, detect_targets, simulate_calibration_data, target_layout)
from poulbot.sim.camera_model import CameraConfig  # noqa: E402
from poulbot.sim.scenario import Scenario  # noqa: E402
from poulbot.tooling.cli import build_parser  # noqa: E402
from poulbot.vision.calibration import (  # noqa: E402
    BoardSpec, CalibrationError, FloorPoints, calibrate, calibrate_intrinsics, detect_boards, evaluate)
from poulbot.vision.camera_geometry import CameraGeometry  # noqa: E402
from poulbot.vision.camera_info_yaml import read_calibration, write_calibration  # noqa: E402

BARREL = (-0.2, 0.0, 0.0, 0.0, 0.0)
CONFIG = SimulationConfig(views=5, seed=1)


def simulate(distortion=(0.0,) * 5, **camera):
    scenario = Scenario(name="calibration", seed=2, camera=CameraConfig(distortion=distortion, **camera),
                        robots=[], chick_count=0)
    data = simulate_calibration_data(scenario, CONFIG)
    detections = detect_boards(data.board_images, CONFIG.board_spec)
    return data, detections


@pytest.fixture(scope="module", params=["pinhole", "barrel"])
def session(request):
    data, detections = simulate(BARREL if request.param == "barrel" else (0.0,) * 5)
    result = calibrate(data.points, detections=detections, seed=CONFIG.seed)
    return data, detections, result


@pytest.fixture(scope="module")
def pinhole():
    data, detections = simulate()
    return data, detections, calibrate(data.points, detections=detections, seed=CONFIG.seed)


def test_every_board_view_and_target_is_found_with_sub_pixel_accuracy(session):
    data, detections, _ = session
    assert detections.views == CONFIG.views and not detections.rejected
    assert not data.missed and len(data.points) >= 100
    truth = data.truth.project(data.points.arena_m)
    error = np.linalg.norm(truth - data.points.pixels, axis=1)
    assert error.mean() < 0.15 and error.max() < 0.5  # px; 1 px is about 4.2 mm on the floor
    # Board corners, against where the true camera projects the posed board (up to the pattern's symmetry).
    board = CONFIG.board_spec
    for (rotation, origin), corners in zip(data.board_poses, detections.corners_px):
        expected = data.truth.project(board.object_points() @ rotation.T + origin).reshape(board.rows, board.columns, 2)
        best = min(np.linalg.norm(expected[::sy, ::sx].reshape(-1, 2) - corners, axis=1).mean()
                   for sy in (1, -1) for sx in (1, -1))
        assert best < 0.3


def test_board_views_spread_over_the_image_with_tilts(session):
    data, detections, _ = session
    corners = np.vstack(detections.corners_px)
    w, h = detections.image_size
    assert corners[:, 0].min() < 0.25 * w and corners[:, 0].max() > 0.75 * w
    assert corners[:, 1].min() < 0.25 * h and corners[:, 1].max() > 0.75 * h
    tilts = [np.degrees(np.arccos(rotation[2, 2])) for rotation, _ in data.board_poses]
    assert min(tilts) >= 14.9 and max(tilts) <= 45.1


def test_intrinsics_recovered_close_to_the_truth(session):
    data, detections, result = session
    true_k, true_d = data.truth.camera_matrix, data.truth.distortion
    # From five board views alone: focal length within 1.5 %, principal point within 10 px; after the fit over
    # the surveyed points (the chosen method re-estimates them): within 0.5 % and 2 px.
    for k, d, focal, centre in ((result.intrinsics.camera_matrix, result.intrinsics.distortion, 0.015, 10.0),
                                (result.geometry.camera_matrix, result.geometry.distortion, 0.005, 2.0)):
        assert k[0, 0] == pytest.approx(true_k[0, 0], rel=focal)
        assert k[1, 1] == pytest.approx(true_k[1, 1], rel=focal)
        assert abs(k[0, 2] - true_k[0, 2]) < centre and abs(k[1, 2] - true_k[1, 2]) < centre
        assert d[0] == pytest.approx(true_d[0], abs=0.01)
    assert result.intrinsics.rms_px < 0.35
    assert np.linalg.norm(result.geometry.centre_m - data.truth.centre_m) < 0.01
    assert np.degrees(np.arccos(np.clip((np.trace(result.geometry.rotation @ data.truth.rotation.T) - 1) / 2,
                                        -1, 1))) < 0.1


def test_held_out_error_is_at_most_a_millimetre_on_the_floor_and_at_marker_heights(session):
    data, _, result = session
    held = result.held_out
    assert held.count >= 25 and held.count == int(data.points.held_out.sum())
    assert held.mean_mm <= 1.0, result.summary()
    assert held.max_mm <= 2.5, result.summary()
    assert held.reprojection_rms_px < 0.3
    heights = held.by_height()
    assert len(heights) >= 4  # the floor and targets on posts (e.g. 0.165 m: the robot's markers)
    assert all(mean <= 1.5 for _, mean, _ in heights.values())
    # The calibrated mapping against the true one over the whole floor, noise-free: also sub-millimetre.
    axis = np.linspace(0.05, 2.95, 25)
    grid = np.column_stack([np.repeat(axis, 25), np.tile(axis, 25), np.zeros(625)])
    mapped = result.geometry.back_project(data.truth.project(grid), 0.0)
    assert np.linalg.norm(mapped - grid[:, :2], axis=1).mean() * 1000 < 1.0


def test_auto_method_is_chosen_on_the_fit_points_only(pinhole):
    data, detections, result = pinhole
    assert set(result.cross_validation_mm) == {"pnp", "joint", "floor"}
    assert result.method == min(result.cross_validation_mm, key=result.cross_validation_mm.get)
    # Corrupting the held-out pixels changes neither the choice nor the fitted geometry, only the report.
    points = data.points
    corrupted = FloorPoints(points.arena_m, points.pixels + np.where(points.held_out[:, None], 25.0, 0.0),
                            points.held_out, points.names)
    again = calibrate(corrupted, detections=detections, seed=CONFIG.seed)
    assert again.method == result.method
    np.testing.assert_allclose(again.geometry.camera_matrix, result.geometry.camera_matrix)
    np.testing.assert_allclose(again.geometry.translation, result.geometry.translation)
    assert again.held_out.mean_mm > 50.0 and again.fit.mean_mm == pytest.approx(result.fit.mean_mm)
    for method in ("pnp", "joint", "floor"):
        forced = calibrate(points, detections=detections, method=method)
        assert forced.method == method and forced.held_out.mean_mm < 1.5


def test_the_error_report_is_honest_a_worse_calibration_scores_worse(pinhole):
    data, _, result = pinhole
    held = data.points.held
    good = evaluate(result.geometry, held.arena_m, held.pixels)
    assert good.mean_mm == pytest.approx(result.held_out.mean_mm)
    g = result.geometry
    a = 3e-3
    tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    worse_focal = np.diag([1.005, 1.005, 1.0]) @ g.camera_matrix
    perturbed = {
        "focal +0.5 %": CameraGeometry(worse_focal, g.distortion, g.rotation, g.translation, g.width_px, g.height_px),
        "camera 5 mm aside": CameraGeometry(g.camera_matrix, g.distortion, g.rotation, g.translation + [0.005, 0, 0],
                                            g.width_px, g.height_px),
        "tilt 3 mrad": CameraGeometry(g.camera_matrix, g.distortion, tilt @ g.rotation, g.translation,
                                      g.width_px, g.height_px),
        "k1 -0.01": CameraGeometry(g.camera_matrix, g.distortion + [-0.01, 0, 0, 0, 0], g.rotation, g.translation,
                                   g.width_px, g.height_px),
    }
    for name, geometry in perturbed.items():
        report = evaluate(geometry, held.arena_m, held.pixels)
        assert report.mean_mm > good.mean_mm + 1.0, name
    # Ignoring the surveyed heights (everything on the floor plane) is caught too: the posts' errors explode.
    flat = evaluate(result.geometry, np.column_stack([held.arena_m[:, :2], np.zeros(len(held))]), held.pixels)
    assert flat.max_mm > 10.0
    # The truth on the same pixels: the report's floor is the detection's, and the calibration is close to it.
    truth = evaluate(data.truth, held.arena_m, held.pixels)
    assert abs(good.mean_mm - truth.mean_mm) < 0.3


def test_calibration_yaml_round_trip(pinhole, tmp_path):
    data, _, result = pinhole
    path = write_calibration(tmp_path / "calibration.yaml", result.geometry, error_mm=result.error_mm())
    geometry, document = read_calibration(path)
    np.testing.assert_allclose(geometry.camera_matrix, result.geometry.camera_matrix)
    np.testing.assert_allclose(geometry.distortion, result.geometry.distortion)
    np.testing.assert_allclose(geometry.rotation, result.geometry.rotation)
    np.testing.assert_allclose(geometry.translation, result.geometry.translation)
    assert (geometry.width_px, geometry.height_px) == (1032, 778)
    errors = document["calibration_error_mm"]
    assert errors["mean"] == pytest.approx(result.held_out.mean_mm, abs=1e-4)
    assert errors["held_out_points"] == result.held_out.count and errors["method"] == result.method
    held = data.points.held
    assert evaluate(geometry, held.arena_m, held.pixels).mean_mm == pytest.approx(errors["mean"], abs=1e-3)


def test_floor_points_csv_round_trip_and_holdout_split(pinhole, tmp_path):
    points = pinhole[0].points
    path = points.to_csv(tmp_path / "points.csv")
    again, has_held = FloorPoints.from_csv(path)
    assert has_held and again.names == points.names
    np.testing.assert_array_equal(again.held_out, points.held_out)
    np.testing.assert_allclose(again.arena_m, points.arena_m, atol=1e-6)
    np.testing.assert_allclose(again.pixels, points.pixels, atol=1e-4)
    split = points.with_holdout(0.25, seed=9)
    assert abs(split.held_out.mean() - 0.25) < 0.05
    heights = np.round(points.arena_m[:, 2], 4)
    for height in np.unique(heights):  # every height in both sets
        assert split.held_out[heights == height].any() and (~split.held_out[heights == height]).any()


def test_poulbot_calibrate_simulate_and_then_the_same_from_the_saved_files(tmp_path, capsys):
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text(yaml.safe_dump({
        "scenario": {"name": "cal", "seed": 3, "robots": [], "chicks": {"count": 0},
                     "camera": {"distortion": list(BARREL)}},
        "calibration": {"views": 4, "grid": 7, "posts_per_height": 4}}))
    output, saved = tmp_path / "sim.yaml", tmp_path / "session"
    args = build_parser().parse_args(["calibrate", "--simulate", str(scenario), "-o", str(output),
                                      "--save-data", str(saved), "--max-error-mm", "1.0"])
    assert args.handler(args) == 0
    printed = capsys.readouterr().out
    assert "HELD OUT" in printed and "held-out error: mean" in printed and "truth:" in printed
    geometry, document = read_calibration(output)
    assert document["calibration_error_mm"]["mean"] <= 1.0
    assert geometry.distortion[0] == pytest.approx(-0.2, abs=0.01)
    # The saved renders and points.csv through the file path: same points, same held-out set, same answer.
    output_files = tmp_path / "files.yaml"
    args = build_parser().parse_args(["calibrate", "--images", str(saved / "boards"), "--board", "9x6",
                                      "--square-mm", "100", "--floor-points", str(saved / "points.csv"),
                                      "-o", str(output_files)])
    assert args.handler(args) == 0
    assert "wrote" in capsys.readouterr().out
    _, files_document = read_calibration(output_files)
    assert files_document["calibration_error_mm"]["mean"] == pytest.approx(
        document["calibration_error_mm"]["mean"], abs=0.02)


def test_floor_only_calibration_without_boards_needs_heights(pinhole):
    points = pinhole[0].points
    result = calibrate(points, image_size=(1032, 778))
    assert result.method == "floor" and result.held_out.mean_mm <= 1.0
    with pytest.raises(CalibrationError, match="needs intrinsics"):
        calibrate(points, image_size=(1032, 778), method="pnp")
    with pytest.raises(CalibrationError, match="image size"):
        calibrate(points)
    on_the_floor = points.subset(points.arena_m[:, 2] < 0.01)
    with pytest.raises(CalibrationError, match="two or more heights"):
        calibrate(on_the_floor, image_size=(1032, 778))


def test_no_boards_found_is_a_clear_error(pinhole):
    data = pinhole[0]
    blank = np.zeros((778, 1032, 3), np.uint8)
    detections = detect_boards([data.target_image, blank], CONFIG.board_spec, names=["targets.png", "blank.png"])
    assert detections.views == 0 and detections.rejected == ["targets.png", "blank.png"]
    with pytest.raises(CalibrationError, match=r"found in 0 of 2 images, need at least 3.*inner corners.*targets.png"):
        calibrate_intrinsics(detections)
    # A wrong board size finds nothing either, and says how to count.
    wrong = detect_boards(data.board_images[:2], BoardSpec(8, 6, 0.1))
    with pytest.raises(CalibrationError, match="8x6"):
        calibrate_intrinsics(wrong)
    with pytest.raises(CalibrationError, match="one camera, one size"):
        detect_boards([blank, blank[:100]], CONFIG.board_spec)
    with pytest.raises(CalibrationError, match="COLUMNSxROWS"):
        BoardSpec.parse("nine by six", 30)


def test_too_few_floor_points_and_bad_files_are_clear_errors(pinhole, tmp_path):
    data, detections, result = pinhole
    points = data.points
    few = points.subset(np.arange(len(points)) < 8).with_holdout(0.5)
    with pytest.raises(CalibrationError, match="need at least 6"):
        calibrate(few, intrinsics=result.intrinsics)
    none_held = FloorPoints(points.arena_m, points.pixels, np.zeros(len(points), bool))
    with pytest.raises(CalibrationError, match="held-out"):
        calibrate(none_held, intrinsics=result.intrinsics)
    with pytest.raises(CalibrationError, match="method"):
        calibrate(points, detections=detections, method="magic")
    with pytest.raises(CalibrationError, match="one of each"):
        FloorPoints(np.zeros((5, 3)), np.zeros((4, 2)), np.zeros(5, bool))
    bad = tmp_path / "bad.csv"
    bad.write_text("x,y,u,v\n1,2,3,4\n")
    with pytest.raises(CalibrationError, match=r"missing columns \['u_px', 'v_px', 'x_m', 'y_m'\]"):
        FloorPoints.from_csv(bad)
    bad.write_text("x_m,y_m,u_px,v_px\n1,2,three,4\n")
    with pytest.raises(CalibrationError, match="bad.csv:2"):
        FloorPoints.from_csv(bad)
    with pytest.raises(CalibrationError, match="no such floor-points file"):
        FloorPoints.from_csv(tmp_path / "missing.csv")


def test_cli_reports_bad_input_with_status_2(tmp_path, capsys):
    csv = tmp_path / "points.csv"
    csv.write_text("x_m,y_m,z_m,u_px,v_px\n" + "".join(f"{i},{i},0,{i},{i}\n" for i in range(4)))
    images = tmp_path / "images"
    images.mkdir()
    args = build_parser().parse_args(["calibrate", "--images", str(images), "--floor-points", str(csv)])
    assert args.handler(args) == 2
    assert "no images" in capsys.readouterr().err
    args = build_parser().parse_args(["calibrate", "--floor-points", str(csv), "--image-size", "1032x778"])
    assert args.handler(args) == 2
    assert "need at least 6" in capsys.readouterr().err


def test_layout_and_poses_follow_the_arena_camera():
    scenario = Scenario(name="c", robots=[], chick_count=0)
    targets, names = target_layout(scenario, SimulationConfig())
    assert len(targets) == len(names) == 81 + 24
    geometry = scenario.camera.geometry()
    pixels = geometry.project(targets)
    gaps = np.linalg.norm(pixels[:, None] - pixels[None], axis=2) + np.eye(len(pixels)) * 1e9
    assert gaps.min() > 20  # no two targets' images touch
    poses = board_poses(scenario, SimulationConfig(views=9))
    assert len(poses) == 9
    # Detection labels the blobs only where expected: a target far from any blob is reported missing.
    image = np.zeros((778, 1032, 3), np.uint8)
    found_px, found = detect_targets(image, pixels[:3])
    assert not found.any() and np.isnan(found_px).all()


def test_a_calibration_without_the_arena_pose_is_refused_where_the_pose_is_needed(tmp_path):
    from poulbot.vision.camera_info_yaml import CalibrationFileError, read_arena_geometry, write_calibration

    path = write_calibration(tmp_path / "calibration.yaml", CameraConfig().geometry())
    assert np.allclose(read_arena_geometry(path).centre_m, [1.5, 1.5, 2.6], atol=1e-6)
    document = yaml.safe_load(path.read_text())
    del document["arena_to_camera"]
    path.write_text(yaml.safe_dump(document))
    with pytest.raises(CalibrationFileError, match="no arena_to_camera pose: calibrate the camera"):
        read_arena_geometry(path)
