"""Simulated calibration data: the arena's own MuJoCo model and overhead camera, plus what a calibration
session puts in view, so that the calibration tool can be tested and shown without hardware.

- A checkerboard (a mocap body of box geoms, one per square, with a white margin), posed at several
  positions, heights and tilts in the camera's view, one render per pose.
- Surveyed targets: white discs on the black floor on a grid across the arena, and white discs on top of black
  posts of known heights (the robot's markers are 16.5 cm up, a chick's back about 4 cm), in one render.
- `detect_targets`: the targets' centres in an image, sub-pixel (threshold, connected components, then the
  grey-level-weighted centroid of each blob), matched to the surveyed targets.

The camera is the scenario's: same size, field of view, position, distortion, blur and noise, and the same
renderer settings as MujocoArena (build_mjcf's model with the calibration bodies added, no shadows), so that
the calibration can be compared with `scenario.camera.geometry()`, the truth.

A top-level `calibration:` mapping in a scenario YAML (beside `scenario:`) may override SimulationConfig's
fields, e.g.  calibration: {views: 12, board: 9x6, square_mm: 100, grid: 9, post_heights_m: [0.04, 0.25]}.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from poulbot.robot.body import MARKER_HEIGHT_M
from poulbot.sim.scenario import Scenario
from poulbot.vision.calibration import BoardSpec, CalibrationError, FloorPoints

BOARD_GROUP, TARGET_GROUP = 2, 3  # MuJoCo geom groups: shown or hidden per render
WHITE = "0.95 0.95 0.95 1"
BLACK = "0.03 0.03 0.03 1"
FLOOR_DISC_TOP_M = 0.0005  # the floor discs' top face (their surveyed height)


@dataclass(frozen=True)
class SimulationConfig:
    board: str = "9x6"  # inner corners, columns x rows
    square_mm: float = 100.0  # a large board: the camera sees 4 mm of floor per pixel
    views: int = 10
    grid: int = 9  # grid x grid floor discs, spread over the arena
    grid_margin_m: float = 0.15
    disc_radius_m: float = 0.025
    post_heights_m: tuple[float, ...] = (0.04, 0.1, MARKER_HEIGHT_M, 0.25)  # the robot's markers among them
    posts_per_height: int = 6
    holdout: float = 0.3  # fraction of the surveyed targets held out for the error report
    board_height_m: tuple[float, float] = (0.3, 1.1)  # board centre above the floor
    board_tilt_deg: tuple[float, float] = (15.0, 45.0)
    multisamples: int = 0  # the arena renders without multisampling (build_mjcf's offsamples=0)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.views < 1:
            raise CalibrationError(f"calibration views {self.views}: need at least 1")
        if self.grid < 2:
            raise CalibrationError(f"calibration grid {self.grid}: need at least 2 x 2 floor targets")

    @property
    def board_spec(self) -> BoardSpec:
        return BoardSpec.parse(self.board, self.square_mm)

    @classmethod
    def from_dict(cls, raw: dict | None, where: str = "calibration") -> "SimulationConfig":
        raw = dict(raw or {})
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = set(raw) - known
        if unknown:
            raise CalibrationError(f"{where}: unknown keys {sorted(unknown)}; known: {sorted(known)}")
        try:
            values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items()}
            return cls(**values)
        except (TypeError, ValueError) as error:
            raise CalibrationError(f"{where}: {error}") from None


def target_layout(scenario: Scenario, config: SimulationConfig) -> tuple[np.ndarray, tuple[str, ...]]:
    """(N, 3) surveyed target positions (top face centres) and their names: the floor grid, then the posts,
    which stand between grid nodes."""
    size = scenario.arena.size_m
    axis = np.linspace(config.grid_margin_m, size - config.grid_margin_m, config.grid)
    gx, gy = np.meshgrid(axis, axis)
    floor = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, FLOOR_DISC_TOP_M)])
    names = [f"floor_{i:02d}_{j:02d}" for j in range(config.grid) for i in range(config.grid)]
    cells = (axis[:-1] + axis[1:]) / 2.0  # centres of grid cells: as far as possible from the floor discs
    cx, cy = np.meshgrid(cells, cells)
    slots = np.column_stack([cx.ravel(), cy.ravel()])
    rng = np.random.default_rng(config.seed + 101)
    wanted = np.resize(np.asarray(config.post_heights_m, float), len(config.post_heights_m) * config.posts_per_height)
    # A post's top is seen displaced away from the image centre: keep every target's image clear of the others.
    geometry = scenario.camera.geometry()
    seen = list(geometry.project(floor))
    clearance = 4.0 * config.disc_radius_m * scenario.camera.focal_px / scenario.camera.height_m + 4.0
    posts: list[np.ndarray] = []
    free = list(rng.permutation(len(slots)))
    for height in wanted:
        for position, slot in enumerate(free):
            point = np.array([*slots[slot], height])
            pixel = geometry.project(point[None])[0]
            if np.min(np.linalg.norm(np.asarray(seen) - pixel, axis=1)) > clearance:
                posts.append(point)
                seen.append(pixel)
                del free[position]
                break
    post_points = np.array(posts).reshape(-1, 3)
    names += [f"post_{k:02d}_{h * 1000:.0f}mm" for k, h in enumerate(post_points[:, 2])]
    return np.vstack([floor, post_points]), tuple(names)


def _fmt(values) -> str:
    return " ".join(f"{v:.6g}" for v in np.ravel(values))


def build_calibration_mjcf(scenario: Scenario, config: SimulationConfig) -> tuple[str, np.ndarray, tuple[str, ...]]:
    """The arena's MJCF (its camera, lights, floor and walls; no robots or chicks) with a posable checkerboard
    (mocap body `calibration_board`) and the surveyed targets; and the targets' positions and names."""
    from poulbot.sim.mujoco_arena import build_mjcf

    empty = dataclasses.replace(scenario, robots=[], chick_count=0, chick_classes=None)
    xml = build_mjcf(empty)
    if config.multisamples:
        xml = xml.replace('offsamples="0"', f'offsamples="{int(config.multisamples)}"')
    board = config.board_spec
    s, half_thick = board.square_m, 0.002
    margin = 0.6 * s
    # Board frame: origin at the first inner corner, x along a row of corners, y down a column, z out of the
    # printed face (the face's plane is z = 0). Square (a, b) spans x in [(a-1)s, a s], y in [(b-1)s, b s].
    geoms = []
    for b in range(board.rows + 1):
        for a in range(board.columns + 1):
            centre = ((a - 0.5) * s, (b - 0.5) * s, -half_thick)
            geoms.append(f'      <geom type="box" size="{s / 2:.6g} {s / 2:.6g} {half_thick}" pos="{_fmt(centre)}" '
                         f'rgba="{BLACK if (a + b) % 2 == 0 else WHITE}" group="{BOARD_GROUP}"/>\n')
    x0, x1 = -s - margin, board.columns * s + margin
    y0, y1 = -s - margin, board.rows * s + margin
    for rim_centre, size in (
            (((x0 + x1) / 2, y0 + margin / 2), ((x1 - x0) / 2, margin / 2)),
            (((x0 + x1) / 2, y1 - margin / 2), ((x1 - x0) / 2, margin / 2)),
            ((x0 + margin / 2, (y0 + y1) / 2), (margin / 2, (y1 - y0) / 2 - margin)),
            ((x1 - margin / 2, (y0 + y1) / 2), (margin / 2, (y1 - y0) / 2 - margin))):
        geoms.append(f'      <geom type="box" size="{_fmt(size)} {half_thick}" pos="{_fmt(rim_centre)} {-half_thick}" '
                     f'rgba="{WHITE}" group="{BOARD_GROUP}"/>\n')
    parts = ['    <body name="calibration_board" mocap="true" pos="1.5 1.5 0.5">\n', *geoms, "    </body>\n"]
    targets, names = target_layout(scenario, config)
    r = config.disc_radius_m
    for (x, y, z), name in zip(targets, names):
        disc_half = 0.00025
        parts.append(f'    <geom name="{name}" class="deco" type="cylinder" size="{r} {disc_half}" '
                     f'pos="{x:.6g} {y:.6g} {z - disc_half:.6g}" rgba="{WHITE}" group="{TARGET_GROUP}"/>\n')
        if z > 0.01:  # a black post under the disc
            parts.append(f'    <geom name="{name}_post" class="deco" type="cylinder" size="{0.8 * r:.6g} '
                         f'{(z - 2 * disc_half) / 2:.6g}" pos="{x:.6g} {y:.6g} {(z - 2 * disc_half) / 2:.6g}" '
                         f'rgba="{BLACK}" group="{TARGET_GROUP}"/>\n')
    marker = "  </worldbody>\n"
    if marker not in xml:
        raise RuntimeError("build_mjcf's model has no '</worldbody>' line to add the calibration bodies to")
    return xml.replace(marker, "".join(parts) + marker, 1), targets, names


def _rotation(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def board_outline(board: BoardSpec) -> np.ndarray:
    """(4, 3) the printed board's outer corners (margin included) in the board frame."""
    s = board.square_m
    margin = 0.6 * s
    x0, x1, y0, y1 = -s - margin, board.columns * s + margin, -s - margin, board.rows * s + margin
    return np.array([[x0, y0, 0], [x1, y0, 0], [x1, y1, 0], [x0, y1, 0]], float)


def board_poses(scenario: Scenario, config: SimulationConfig) -> list[tuple[np.ndarray, np.ndarray]]:
    """`config.views` board poses (rotation board -> arena, position of the board's origin), each wholly in the
    camera's view with a margin, above the floor, inside the walls and facing the camera; their centres cycle
    over a 3 x 3 grid of the arena so that the board covers the image, corners included."""
    board, camera = config.board_spec, scenario.camera
    geometry = camera.geometry()
    rng = np.random.default_rng(config.seed)
    size = scenario.arena.size_m
    centre_local = np.array([(board.columns - 1) * board.square_m / 2, (board.rows - 1) * board.square_m / 2, 0])
    outline = board_outline(board)
    cells = [(i, j) for i in (0, 1, 2) for j in (0, 1, 2)]
    order = [4, 0, 8, 2, 6, 1, 7, 3, 5]  # centre, then the image's corners, then its edges
    poses = []
    for view in range(config.views):
        ci, cj = cells[order[view % 9]]
        for _ in range(500):
            xy = (np.array([ci, cj]) + rng.uniform(0.1, 0.9, 2)) * size / 3.0
            z = rng.uniform(*config.board_height_m)
            tilt = np.radians(rng.uniform(*config.board_tilt_deg))
            rotation = (_rotation("z", rng.uniform(-np.pi, np.pi)) @ _rotation("x", tilt)
                        @ _rotation("z", rng.uniform(-np.pi, np.pi)))
            centre = np.array([*xy, z])
            origin = centre - rotation @ centre_local
            corners = outline @ rotation.T + origin
            if corners[:, 2].min() < 0.03 or corners[:, :2].min() < 0.02 or corners[:, :2].max() > size - 0.02:
                continue
            to_camera = camera.position_m - centre
            if rotation[:, 2] @ to_camera < np.cos(np.radians(70)) * np.linalg.norm(to_camera):
                continue
            pixels = geometry.project(corners)
            if (pixels.min(axis=0) < 12).any() or pixels[:, 0].max() > camera.width_px - 13 or \
                    pixels[:, 1].max() > camera.height_px - 13:
                continue
            poses.append((rotation, origin))
            break
        else:
            raise CalibrationError(f"no board pose fits the view in cell {ci, cj}: the board "
                                   f"{board.columns}x{board.rows} x {board.square_m * 1000:g} mm may be too large")
    return poses


class CalibrationRig:
    """The arena with a checkerboard and surveyed targets, rendered from the scenario's overhead camera."""

    def __init__(self, scenario: Scenario, config: SimulationConfig = SimulationConfig()):
        os.environ.setdefault("MUJOCO_GL", "egl")
        import mujoco

        from poulbot.sim.camera_model import ImageEffects

        self._mj = mujoco
        self.scenario, self.config = scenario, config
        xml, self.targets_m, self.target_names = build_calibration_mjcf(scenario, config)
        self.model = mujoco.MjModel.from_xml_string(xml)
        self.data = mujoco.MjData(self.model)
        self._board_mocap = self.model.body_mocapid[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY,
                                                                      "calibration_board")]
        cam = scenario.camera
        self._renderer = mujoco.Renderer(self.model, cam.height_px, cam.width_px)
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE"):  # as MujocoArena
            self._renderer.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        self._option = mujoco.MjvOption()
        self._option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = 0
        self._effects = ImageEffects(cam, seed=scenario.seed)

    def _render(self, board: bool, targets: bool) -> np.ndarray:
        self._option.geomgroup[BOARD_GROUP] = int(board)
        self._option.geomgroup[TARGET_GROUP] = int(targets)
        self._mj.mj_forward(self.model, self.data)
        self._renderer.update_scene(self.data, camera="overhead", scene_option=self._option)
        return self._effects.apply(self._renderer.render())

    def render_board(self, rotation: np.ndarray, origin_m: np.ndarray) -> np.ndarray:
        """BGR image of the board posed with its origin (first inner corner) at `origin_m`."""
        quat = np.zeros(4)
        self._mj.mju_mat2Quat(quat, np.ascontiguousarray(rotation, float).ravel())
        self.data.mocap_pos[self._board_mocap] = origin_m
        self.data.mocap_quat[self._board_mocap] = quat
        return self._render(board=True, targets=False)

    def render_targets(self) -> np.ndarray:
        """BGR image of the surveyed targets, the board out of the way."""
        return self._render(board=False, targets=True)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def __enter__(self) -> "CalibrationRig":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def detect_blobs(image: np.ndarray, min_area_px: float = 6.0, max_area_px: float = 5000.0,
                 min_fill: float = 0.6) -> np.ndarray:
    """(M, 2) sub-pixel centres of bright, roughly round blobs on a dark background: Otsu threshold, connected
    components, then the centroid of each blob weighted by its grey level above the background."""
    import cv2

    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    grey = grey.astype(np.float64)
    level, mask = cv2.threshold(grey.astype(np.uint8), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    background = float(np.median(grey[mask == 0])) if np.any(mask == 0) else 0.0
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    centres = []
    height, width = grey.shape
    for label in range(1, count):
        x, y, w, h, area = stats[label]
        if not min_area_px <= area <= max_area_px or area < min_fill * np.pi / 4 * w * h:
            continue
        if x == 0 or y == 0 or x + w >= width or y + h >= height:
            continue  # cut by the image border: its centroid would be biased
        # A window two pixels wider than the blob catches the partly covered edge pixels; other blobs masked.
        x0, y0, x1, y1 = max(x - 2, 0), max(y - 2, 0), min(x + w + 2, width), min(y + h + 2, height)
        window = np.clip(grey[y0:y1, x0:x1] - background, 0.0, None)
        others = (labels[y0:y1, x0:x1] != label) & (labels[y0:y1, x0:x1] != 0)
        window[others] = 0.0
        total = window.sum()
        if total <= 0:
            continue
        yy, xx = np.mgrid[y0:y1, x0:x1]
        centres.append([(window * xx).sum() / total, (window * yy).sum() / total])
    return np.array(centres, float).reshape(-1, 2)


def detect_targets(image: np.ndarray, expected_px: np.ndarray, gate_px: float = 12.0,
                   **blob_options) -> tuple[np.ndarray, np.ndarray]:
    """Sub-pixel centres of the targets in `image` matched to their expected pixels (N, 2) (the operator's
    labelling: which surveyed target is which blob): (N, 2) pixels (NaN where none) and the (N,) found mask.
    A blob is taken only if it is the nearest to exactly one target, within `gate_px`."""
    blobs = detect_blobs(image, **blob_options)
    expected = np.asarray(expected_px, float).reshape(-1, 2)
    found = np.zeros(len(expected), bool)
    pixels = np.full((len(expected), 2), np.nan)
    if len(blobs) == 0:
        return pixels, found
    distance = np.linalg.norm(expected[:, None, :] - blobs[None, :, :], axis=2)
    nearest = distance.argmin(axis=1)
    for index, blob in enumerate(nearest):
        if distance[index, blob] <= gate_px and np.sum(nearest == blob) == 1:
            pixels[index], found[index] = blobs[blob], True
    return pixels, found


@dataclass
class SimulatedCalibrationData:
    scenario: Scenario
    config: SimulationConfig
    board_images: list[np.ndarray]
    board_poses: list[tuple[np.ndarray, np.ndarray]]
    target_image: np.ndarray
    points: FloorPoints  # the detected targets, with a held-out split
    missed: tuple[str, ...] = field(default_factory=tuple)  # targets not detected

    @property
    def truth(self):
        """The true CameraGeometry of the simulated camera."""
        return self.scenario.camera.geometry()

    def save(self, folder: str | Path) -> dict[str, Path]:
        """board_NN.png, targets.png and points.csv in `folder`: what a real session would give the tool."""
        import cv2

        folder = Path(folder)
        boards = folder / "boards"
        boards.mkdir(parents=True, exist_ok=True)
        for index, image in enumerate(self.board_images):
            cv2.imwrite(str(boards / f"board_{index:02d}.png"), image)
        cv2.imwrite(str(folder / "targets.png"), self.target_image)
        return {"boards": boards, "targets": folder / "targets.png",
                "points": self.points.to_csv(folder / "points.csv")}


def simulate_calibration_data(scenario: Scenario,
                              config: SimulationConfig = SimulationConfig()) -> SimulatedCalibrationData:
    """Render the board views and the targets, detect the targets, and split them into fit and held out."""
    poses = board_poses(scenario, config)
    with CalibrationRig(scenario, config) as rig:
        board_images = [rig.render_board(rotation, origin) for rotation, origin in poses]
        target_image = rig.render_targets()
        targets, names = rig.targets_m, rig.target_names
    # Which blob is which target: the operator knows it; here the camera's nominal projection labels them.
    expected = scenario.camera.geometry().project(targets)
    pixels, found = detect_targets(target_image, expected)
    missed = tuple(n for n, f in zip(names, found) if not f)
    points = FloorPoints(targets[found], pixels[found], np.zeros(int(found.sum()), bool),
                         tuple(n for n, f in zip(names, found) if f))
    points = points.with_holdout(config.holdout, seed=config.seed)
    return SimulatedCalibrationData(scenario, config, board_images, poses, target_image, points, missed)


def load_simulation(path: str | Path, **overrides) -> tuple[Scenario, SimulationConfig]:
    """A scenario YAML's camera and arena, and its optional top-level `calibration:` section, with `overrides`
    (SimulationConfig fields; None values ignored; `distortion` replaces the camera's k1 k2 p1 p2 k3)."""
    import yaml

    from poulbot.sim.scenario import ScenarioError, load_scenario

    scenario = load_scenario(path)
    document = yaml.safe_load(Path(path).read_text()) or {}
    section = document.get("calibration") if isinstance(document, dict) else None
    if section is not None and not isinstance(section, dict):
        known = [f.name for f in dataclasses.fields(SimulationConfig)]
        raise ScenarioError(f"{path}: calibration: expected a mapping of {known}")
    raw = dict(section or {})
    distortion = overrides.pop("distortion", None)
    raw.update({k: v for k, v in overrides.items() if v is not None})
    config = SimulationConfig.from_dict(raw, f"{path}: calibration")
    if distortion is not None:
        values = tuple(float(v) for v in distortion)
        if len(values) != 5:
            raise CalibrationError(f"distortion needs 5 values k1,k2,p1,p2,k3, got {len(values)}")
        scenario = dataclasses.replace(scenario, camera=dataclasses.replace(scenario.camera, distortion=values))
    return scenario, config


def calibrate_simulated(scenario: Scenario, config: SimulationConfig = SimulationConfig(), method: str = "auto",
                        distortion_model: str = "k1k2p", save_dir: str | Path | None = None):
    """Render, detect and calibrate: (CalibrationResult, SimulatedCalibrationData). With `save_dir`, the
    renders and points.csv are also written there (the same calibration runs from them with the file tool)."""
    from poulbot.vision.calibration import calibrate, detect_boards

    data = simulate_calibration_data(scenario, config)
    if save_dir is not None:
        data.save(save_dir)
    detections = detect_boards(data.board_images, config.board_spec,
                               names=[f"board_{i:02d}" for i in range(len(data.board_images))])
    result = calibrate(data.points, detections=detections, method=method, distortion_model=distortion_model,
                       seed=config.seed)
    return result, data


def compare_with_truth(result, data: SimulatedCalibrationData) -> str:
    """How far the calibration is from the simulated camera's true geometry, and the error floor that target
    detection alone sets (the true geometry evaluated on the same held-out pixels)."""
    from poulbot.vision.calibration import evaluate

    truth, found = data.truth, result.geometry
    k, k0 = found.camera_matrix, truth.camera_matrix
    floor = evaluate(truth, data.points.held.arena_m, data.points.held.pixels)
    # The calibrated and the true mapping compared over the whole floor, at a marker's height too.
    size = data.scenario.arena.size_m
    axis = np.linspace(0.05, size - 0.05, 30)
    gx, gy = np.meshgrid(axis, axis)
    centre_mm = np.linalg.norm(found.centre_m - truth.centre_m) * 1000
    lines = [f"truth: fx {k0[0, 0]:.2f} fy {k0[1, 1]:.2f} cx {k0[0, 2]:.2f} cy {k0[1, 2]:.2f} px, distortion "
             f"{np.array2string(truth.distortion, precision=5)}, camera at "
             f"{np.array2string(truth.centre_m, precision=4)} m",
             f"calibrated - truth: fx {k[0, 0] - k0[0, 0]:+.2f} fy {k[1, 1] - k0[1, 1]:+.2f} "
             f"cx {k[0, 2] - k0[0, 2]:+.2f} cy {k[1, 2] - k0[1, 2]:+.2f} px, camera centre {centre_mm:.1f} mm off"]
    for height in (0.0, MARKER_HEIGHT_M):
        grid = np.column_stack([gx.ravel(), gy.ravel(), np.full(gx.size, height)])
        mapped = found.back_project(truth.project(grid), height)
        error = np.linalg.norm(mapped - grid[:, :2], axis=1) * 1000
        lines.append(f"calibrated vs true mapping over the floor at z = {height:.3f} m (900 noise-free points): "
                     f"mean {error.mean():.3f} mm, max {error.max():.3f} mm")
    lines.append(f"detection floor (true geometry on the same held-out pixels): {floor.summary()}")
    if data.missed:
        lines.append(f"targets not detected: {', '.join(data.missed)}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------------------------------
# A photo of printed ArUco markers (calibration from one photo, `poulbot.vision.marker_targets`)
# ---------------------------------------------------------------------------------------------------------
MARKER_DICTIONARY = "DICT_4X4_100"
MARKER_SIZE_M = 0.15  # the printed marker's black square; a white quiet zone of one cell goes round it


def marker_mjcf(marker_id: int, centre_m: np.ndarray, size_m: float, dictionary: str = MARKER_DICTIONARY,
                yaw_rad: float = 0.0) -> str:
    """MJCF geoms of one printed ArUco marker lying flat, its face at centre_m[2], turned by `yaw_rad`: a white
    square (the marker and its quiet zone) and a black box per black cell, as seen from above (image rows along
    -y, columns along +x before the turn)."""
    import cv2

    from poulbot.vision.marker_targets import aruco_dictionary

    cells = aruco_dictionary(dictionary).markerSize + 2  # the data bits and the black border
    bits = cv2.aruco.generateImageMarker(aruco_dictionary(dictionary), marker_id, cells)
    cell = size_m / cells
    x, y, z = (float(v) for v in centre_m)
    half = 0.00025
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    turn = f'euler="0 0 {yaw_rad:.6g}"'
    parts = [f'    <geom class="deco" type="box" size="{(size_m / 2 + cell):.6g} {(size_m / 2 + cell):.6g} {half}" '
             f'pos="{x:.6g} {y:.6g} {z - 3 * half:.6g}" {turn} rgba="{WHITE}" group="{TARGET_GROUP}"/>\n']
    for row, column in zip(*np.nonzero(bits < 128)):
        dx, dy = (column - (cells - 1) / 2) * cell, -(row - (cells - 1) / 2) * cell
        cx, cy = x + c * dx - s * dy, y + s * dx + c * dy
        parts.append(f'    <geom class="deco" type="box" size="{cell / 2:.6g} {cell / 2:.6g} {half}" '
                     f'pos="{cx:.6g} {cy:.6g} {z - half:.6g}" {turn} rgba="{BLACK}" group="{TARGET_GROUP}"/>\n')
    if z > 0.01:  # a grey post under a raised marker
        post_half = (z - 4 * half) / 2
        parts.append(f'    <geom class="deco" type="box" size="{size_m / 2:.6g} {size_m / 2:.6g} {post_half:.6g}" '
                     f'pos="{x:.6g} {y:.6g} {post_half:.6g}" {turn} rgba="0.3 0.3 0.3 1" '
                     f'group="{TARGET_GROUP}"/>\n')
    return "".join(parts)


def marker_layout(scenario: Scenario, config: SimulationConfig, size_m: float = MARKER_SIZE_M) -> np.ndarray:
    """(N, 3) marker centres: the config's floor grid (at most 7 x 7: a 15 cm marker on a post needs about
    45 cm between grid nodes to stand clear of them in the image) and posts, clear of each other."""
    spaced = dataclasses.replace(config, disc_radius_m=0.4 * size_m, grid=min(config.grid, 7),
                                 grid_margin_m=max(config.grid_margin_m, size_m))
    targets, _ = target_layout(scenario, spaced)
    targets[:, 2] = np.where(targets[:, 2] < 0.01, FLOOR_DISC_TOP_M, targets[:, 2])
    return targets


def render_marker_photo(scenario: Scenario, config: SimulationConfig = SimulationConfig(),
                        size_m: float = MARKER_SIZE_M, dictionary: str = MARKER_DICTIONARY):
    """One photo of printed markers at surveyed points (the scenario's camera and renderer settings), and the
    targets file that goes with it: (BGR image, TargetsFile). No held-out flags: the tool draws them."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import mujoco

    from poulbot.sim.camera_model import ImageEffects
    from poulbot.sim.mujoco_arena import build_mjcf
    from poulbot.vision.marker_targets import MarkerTarget, TargetsFile, aruco_dictionary

    centres = marker_layout(scenario, config, size_m)
    if len(centres) > aruco_dictionary(dictionary).bytesList.shape[0]:
        raise CalibrationError(f"{len(centres)} markers, but {dictionary} has fewer ids: a smaller grid")
    xml = build_mjcf(dataclasses.replace(scenario, robots=[], chick_count=0, chick_classes=None))
    # Laid by hand, each at its own angle (which also keeps the render's aliased edges from all falling on
    # the same pixel phase).
    yaws = np.random.default_rng(config.seed + 202).uniform(-np.pi, np.pi, len(centres))
    body = "".join(marker_mjcf(i, c, size_m, dictionary, yaw) for i, (c, yaw) in enumerate(zip(centres, yaws)))
    xml = xml.replace("  </worldbody>\n", body + "  </worldbody>\n", 1)
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    cam = scenario.camera
    renderer = mujoco.Renderer(model, cam.height_px, cam.width_px)
    try:
        for flag in ("mjRND_SHADOW", "mjRND_REFLECTION", "mjRND_SKYBOX", "mjRND_HAZE"):  # as MujocoArena
            renderer.scene.flags[getattr(mujoco.mjtRndFlag, flag)] = 0
        option = mujoco.MjvOption()
        option.flags[mujoco.mjtVisFlag.mjVIS_RANGEFINDER] = 0
        option.geomgroup[TARGET_GROUP] = 1
        mujoco.mj_forward(model, data)
        renderer.update_scene(data, camera="overhead", scene_option=option)
        image = ImageEffects(cam, seed=scenario.seed).apply(renderer.render())
    finally:
        renderer.close()
    markers = tuple(MarkerTarget(i, (float(x), float(y), float(z))) for i, (x, y, z) in enumerate(centres))
    return image, TargetsFile("simulated", dictionary, markers)
