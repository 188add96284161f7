"""Real clips to score trackers on, each run through our foreground detector with nothing set for the clip but
its contrast (and, for the trackers, the number of animals):

- `zebrafish_sequence`: FastTrack's 14 zebrafish (200 frames, dark fish on a light background); truth is
  FastTrack's reference tracking (body centroids), gate 15 px; the touching fish it leaves out are ignore
  regions (`TruthFrame.ignore_*`), which a plain score leaves aside.
- `flies_sequence`: SLEAP's two courting flies (1,100 frames of an mp4, bright flies on a dark textured
  background); truth is SLEAP's cleaned predictions (skeleton centroids), gate 40 px, about one body length.

Both take `resize`: the frames are scaled by it before anything else (and the reference and gate with them), so
that a bench can check that nothing depends on the size of an animal in pixels. The background is the median of
the clip's frames and the threshold is chosen from the clip, the detector set as `poulbot track` sets it for
footage (see `clip_detector`). The clips carry no calibration: positions are in pixels (a pixel camera, unit 1
px: the "_m" of the tracker's names reads px), as `poulbot track` tracks them. The data is in ../shared/data
(see its README).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from poulbot.evaluation.sequences import Sequence, TruthFrame, observation

SHARED_DATA = Path(__file__).resolve().parents[4].parent / "shared" / "data"
ZEBRAFISH_FOLDER = SHARED_DATA / "fasttrack-14-zebrafish"
FLIES_FOLDER = SHARED_DATA / "sleap-centered-pair-flies"
REAL_CLIP_UNIT_PER_PX = 1.0  # a pixel camera: positions in pixels of the (resized) frames, as `poulbot track`


def pixels_to_floor(pixels: np.ndarray, height_px: int, unit_per_px: float) -> np.ndarray:
    """(K, 2) pixel coordinates (pixel centres at integers) to floor metres on `pixel_camera`."""
    pixels = np.asarray(pixels, dtype=float).reshape(-1, 2)
    return np.column_stack([(pixels[:, 0] + 0.5) * unit_per_px, (height_px - pixels[:, 1] - 0.5) * unit_per_px])


def resize_frames(frames: list[np.ndarray], factor: float) -> list[np.ndarray]:
    """Grey frames scaled by `factor` (area averaging when shrinking, bilinear when enlarging)."""
    import cv2

    if not factor > 0:
        raise ValueError(f"resize must be a positive factor, got {factor!r}")
    if factor == 1.0:
        return frames
    height, width = frames[0].shape[:2]
    size = (int(round(width * factor)), int(round(height * factor)))
    interpolation = cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR
    return [cv2.resize(frame, size, interpolation=interpolation) for frame in frames]


def resize_pixels(pixels: np.ndarray, factor: float) -> np.ndarray:
    """Pixel coordinates (centres at integers) in a frame resized by `factor`."""
    return (np.asarray(pixels, dtype=float) + 0.5) * factor - 0.5


def clip_detector(frames: list[np.ndarray], contrast: str, unit_per_px: float):
    """Our ForegroundDetector as `poulbot track` sets it for footage: background mode, the background the
    median of frames spread over the clip, the threshold chosen by the detector (Otsu), the given `contrast`,
    full resolution and bins of one pixel on a pixel camera, nothing masked; fitted on `frames`."""
    from poulbot.arena import Arena
    from poulbot.vision.footage import pixel_camera
    from poulbot.vision.foreground import ForegroundDetector

    height_px, width_px = frames[0].shape[:2]
    detector = ForegroundDetector(pixel_camera(width_px, height_px, unit_per_px),
                                  arena=Arena(size_m=max(width_px, height_px) * unit_per_px), feature_height_m=0.0,
                                  downsample=1, mode="background", background_source="median", contrast=contrast,
                                  min_difference=None, bin_size_m=unit_per_px, robot_mask_radius_m=0.0)
    return detector.fit(frames)


def one_animal_pixels(detector, frames: list[np.ndarray]) -> float | None:
    """One animal's pixels as `poulbot track` learns it before tracking (the tracker's own estimate, from the
    frames the background came from), or None when that estimate is not available."""
    import cv2

    try:
        from poulbot.tracking.footage_tracking import estimate_animal, observation_arrays
    except ImportError:
        return None
    chosen = np.unique(np.linspace(0, len(frames) - 1, min(len(frames), detector.background_frames)).round()
                       .astype(int))
    estimate = estimate_animal([(float(k), *observation_arrays(detector.detect(cv2.cvtColor(frames[k],
                                                                                            cv2.COLOR_GRAY2BGR))))
                                for k in chosen])
    return None if estimate is None else float(estimate.weight_px)


def detect_clip(frames: list[np.ndarray], scored: int | None, rate_hz: float, contrast: str,
                unit_per_px: float) -> tuple[list, float | None]:
    """The first `scored` frames (all when None) through `clip_detector`'s detector, fitted on every frame of
    the clip (a short run sees the background of a whole one), told one animal's pixels as `poulbot track` does
    (its small-blob rule): Observations at `rate_hz`, no robots; and the animal's pixels it was told."""
    import cv2

    detector = clip_detector(frames, contrast, unit_per_px)
    animal_pixels = one_animal_pixels(detector, frames)
    detector.set_animal_pixels(animal_pixels)
    observations = [observation(k / rate_hz, detector.detect(cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)),
                                np.zeros((0, 2))) for k, frame in enumerate(frames[:scored])]
    return observations, animal_pixels


def _name(clip: str, factor: float, animal_pixels: float | None) -> str:
    told = f"detector told one animal = {animal_pixels:.0f} px" if animal_pixels else "no animal size told"
    return clip + ("" if factor == 1.0 else f", resized x{factor:g}") + f" ({told})"


# ---------------------------------------------------------------------------------------------- zebrafish
FASTTRACK_THRESHOLD = 60  # FastTrack's own settings (parameter.param), used here only to score as its reference
FASTTRACK_MAX_AREA_PX = 170  # leaves out: blobs above this area are touching fish it does not track


def read_fasttrack_reference(path: str | Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """FastTrack's tracking.txt: {image number: (ids, body centroids in px)} (README of the data folder)."""
    path = Path(path)
    with path.open() as table:
        header = table.readline().split()
        rows = np.loadtxt(table, ndmin=2)
    column = {name: i for i, name in enumerate(header)}
    missing = {"xBody", "yBody", "imageNumber", "id"} - set(column)
    if missing:
        raise ValueError(f"{path}: no column {sorted(missing)} in the header {header}")
    frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    numbers = rows[:, column["imageNumber"]].astype(int)
    for number in np.unique(numbers):
        chosen = rows[numbers == number]
        frames[int(number)] = (chosen[:, column["id"]].astype(int),
                               chosen[:, [column["xBody"], column["yBody"]]].astype(float))
    return frames


def segment_blobs(grey: np.ndarray, background: np.ndarray, threshold: int) -> np.ndarray:
    """(B, 4) blobs of pixels darker or lighter than `background` by more than `threshold`, after a 3x3 cross
    opening: centroid u, v (px), area (px) and the major axis's sigma (px), from per-label sums (no loop)."""
    import cv2

    mask = cv2.morphologyEx((cv2.absdiff(grey, background) > threshold).astype(np.uint8), cv2.MORPH_OPEN,
                            cv2.getStructuringElement(cv2.MORPH_CROSS, (3, 3)))
    count, labels = cv2.connectedComponents(mask)
    rows, cols = np.nonzero(labels)
    label = labels[rows, cols]
    sums = [np.bincount(label, weights, minlength=count)[1:] for weights in
            (None, cols, rows, cols * cols, rows * rows, cols * rows)]
    area = np.maximum(sums[0], 1)
    u, v = sums[1] / area, sums[2] / area
    uu, vv, uv = sums[3] / area - u * u, sums[4] / area - v * v, sums[5] / area - u * v
    major = np.sqrt(np.maximum(0.5 * (uu + vv) + np.sqrt(0.25 * (uu - vv) ** 2 + uv * uv), 0.0))
    return np.column_stack([u, v, sums[0], major])


def fasttrack_ignore_regions(grey: np.ndarray, background: np.ndarray, reference_px: np.ndarray):
    """Where FastTrack saw fish it left out of its reference: its own segmentation's blobs (its background and
    threshold) above its maximum area, or holding no reference fish; each region three major-axis sigmas wide.
    Returns (centres px, radii px). It depends only on FastTrack's settings, not on the detector scored."""
    blobs = segment_blobs(grey, background, FASTTRACK_THRESHOLD)
    blobs = blobs[blobs[:, 2] >= 10]  # FastTrack's smallest blob is 50 px: below 10 px is noise
    extent = 3.0 * blobs[:, 3]
    if len(reference_px):
        empty = (np.linalg.norm(blobs[:, None, :2] - reference_px[None], axis=2) > extent[:, None]).all(axis=1)
    else:
        empty = np.ones(len(blobs), dtype=bool)
    ignored = empty | (blobs[:, 2] > FASTTRACK_MAX_AREA_PX)
    return blobs[ignored, :2], extent[ignored]


def read_pgm_frames(folder: Path) -> list[np.ndarray]:
    import cv2

    paths = sorted((folder / "frames").glob("*.pgm"))
    if not paths:
        raise FileNotFoundError(f"no frames/*.pgm in {folder}")
    images: list[np.ndarray] = []
    for path in paths:
        image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if image is None or (images and image.shape != images[0].shape):
            raise ValueError(f"{path}: unreadable or not the size of the first frame")
        images.append(image)
    return images


def zebrafish_sequence(folder: str | Path = ZEBRAFISH_FOLDER, frames: int | None = None, resize: float = 1.0,
                       contrast: str = "dark", rate_hz: float = 25.0,
                       unit_per_px: float = REAL_CLIP_UNIT_PER_PX) -> Sequence:
    """FastTrack's 14 zebrafish (the first `frames` scored, all by default; the background is always the whole
    clip's) through `clip_detector`; the truth is its
    reference with the fish it left out as ignore regions (computed on the full-size frames, then resized)."""
    import cv2

    folder = Path(folder)
    originals = read_pgm_frames(folder)
    fasttrack_background = cv2.imread(str(folder / "reference" / "Tracking_Result" / "background.pgm"),
                                      cv2.IMREAD_GRAYSCALE)
    if fasttrack_background is None or fasttrack_background.shape != originals[0].shape:
        raise FileNotFoundError(f"cannot read {folder / 'reference/Tracking_Result/background.pgm'} at the "
                                "frames' size")
    reference = read_fasttrack_reference(folder / "reference" / "Tracking_Result" / "tracking.txt")
    images = resize_frames(originals, resize)
    height_px = images[0].shape[0]
    observations, animal_pixels = detect_clip(images, frames, rate_hz, contrast, unit_per_px)
    truth = []
    for number, grey in enumerate(originals[:frames]):
        ids, pixels = reference.get(number, (np.zeros(0, int), np.zeros((0, 2))))
        centres, radii = fasttrack_ignore_regions(grey, fasttrack_background, pixels)
        truth.append(TruthFrame(ids, pixels_to_floor(resize_pixels(pixels, resize), height_px, unit_per_px),
                                np.ones(len(ids), dtype=bool),
                                pixels_to_floor(resize_pixels(centres, resize), height_px, unit_per_px),
                                radii * resize * unit_per_px))
    return Sequence(_name("FastTrack 14 zebrafish", resize, animal_pixels), observations, truth,
                    gate_m=15 * resize * unit_per_px)


# ---------------------------------------------------------------------------------------------- flies
FLIES_GATE_PX = 40.0  # about one fly's body length in the original video


def read_fly_reference(path: str | Path) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """SLEAP's reference_tracks.csv: {frame: (track ids, centroid px)}; rows with no centroid are left out."""
    path = Path(path)
    table = np.genfromtxt(path, delimiter=",", names=True)
    missing = {"frame", "track", "centroid_x_px", "centroid_y_px"} - set(table.dtype.names or ())
    if missing:
        raise ValueError(f"{path}: no column {sorted(missing)} (columns: {table.dtype.names})")
    xy = np.column_stack([table["centroid_x_px"], table["centroid_y_px"]])
    known = np.isfinite(xy).all(axis=1)
    numbers, tracks, xy = table["frame"][known].astype(int), table["track"][known].astype(int), xy[known]
    return {int(k): (tracks[numbers == k], xy[numbers == k]) for k in np.unique(numbers)}


def read_video_frames(path: str | Path, frames: int | None = None) -> tuple[list[np.ndarray], float]:
    """Grey frames of a video file (OpenCV) and its frame rate."""
    import cv2

    capture = cv2.VideoCapture(str(path))
    if not capture.isOpened():
        raise FileNotFoundError(f"cannot open the video {path}")
    rate_hz = float(capture.get(cv2.CAP_PROP_FPS)) or 0.0
    images: list[np.ndarray] = []
    while frames is None or len(images) < frames:
        ok, image = capture.read()
        if not ok:
            break
        images.append(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    capture.release()
    if not images:
        raise ValueError(f"{path}: no frame could be read")
    if not rate_hz > 0:
        raise ValueError(f"{path}: the video states no frame rate")
    return images, rate_hz


def flies_sequence(folder: str | Path = FLIES_FOLDER, frames: int | None = None, resize: float = 1.0,
                   contrast: str = "bright", unit_per_px: float = REAL_CLIP_UNIT_PER_PX) -> Sequence:
    """SLEAP's two flies (the first `frames` scored, all by default; the background is always the whole clip's)
    through `clip_detector`, scored against the
    reference's centroids with a gate of one body length; no ignore regions."""
    folder = Path(folder)
    originals, rate_hz = read_video_frames(folder / "video.mp4")
    reference = read_fly_reference(folder / "reference_tracks.csv")
    images = resize_frames(originals, resize)
    height_px = images[0].shape[0]
    observations, animal_pixels = detect_clip(images, frames, rate_hz, contrast, unit_per_px)
    truth = []
    for number in range(len(observations)):
        ids, pixels = reference.get(number, (np.zeros(0, int), np.zeros((0, 2))))
        truth.append(TruthFrame(ids, pixels_to_floor(resize_pixels(pixels, resize), height_px, unit_per_px),
                                np.ones(len(ids), dtype=bool)))
    return Sequence(_name("SLEAP two flies", resize, animal_pixels), observations, truth,
                    gate_m=FLIES_GATE_PX * resize * unit_per_px)
