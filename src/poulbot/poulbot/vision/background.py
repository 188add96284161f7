"""Background models and the choices made from the data in background mode: which way the animals differ from
the scene (contrast), and by how much a pixel must differ to be animal (threshold).

All work on grey uint8 images of one size (the detector hands them its downsampled region of interest):
- `MedianBackground`: the per-pixel median of frames (the first N of a live camera, or N sampled over a video),
  in which moving animals vanish;
- `ImageBackground`: a given image of the empty scene;
- `RunningBackground`: a median to start with, then a slow exponential update (time constant in seconds or in
  frames) only where no animal is, so that lighting drift is followed but a resting animal is not absorbed.

Contrast: "dark" (animals darker than the floor), "bright" (lighter), "either" (both, the absolute
difference), or "auto": decided from the signed difference frame - background over the fitting frames. Sensor
noise is symmetric around 0, animals put their weight in one tail: the tail beyond a noise cutoff (4 robust
sigmas, from the median absolute deviation) holding the larger summed excess decides (`choose_contrast`).
Threshold: Otsu's on the animal-signed difference (`otsu_threshold`): the grey level that best separates
floor-like from animal-like differences.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

CONTRASTS = ("dark", "bright", "either", "auto")
# Differences within this many robust sigmas of 0 are sensor noise, not animal, when contrast is decided.
NOISE_SIGMAS = 4.0
# A floor (grey levels) on that cutoff: a clean synthetic or compressed image can have a MAD of 0.
MIN_NOISE_CUTOFF = 3.0


def as_grey(image: np.ndarray) -> np.ndarray:
    import cv2

    image = np.asarray(image)
    if image.dtype != np.uint8:
        raise ValueError(f"images must be 8-bit (uint8), got {image.dtype}")
    if image.ndim == 3 and image.shape[2] == 3:
        return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if image.ndim == 2:
        return image
    raise ValueError(f"an image is (H, W) grey or (H, W, 3) BGR, got shape {image.shape}")


def signed_difference(frame: np.ndarray, background: np.ndarray, contrast: str) -> np.ndarray:
    """How much animal-like each pixel is, 0..255: background - frame for "dark", frame - background for
    "bright" (both saturated at 0), |frame - background| for "either"."""
    import cv2

    if contrast == "dark":
        return cv2.subtract(background, frame)
    if contrast == "bright":
        return cv2.subtract(frame, background)
    if contrast == "either":
        return cv2.absdiff(frame, background)
    raise ValueError(f"contrast must be one of dark, bright, either (auto is resolved by fit), got {contrast!r}")


def _masked_values(images: Sequence[np.ndarray], mask: np.ndarray | None) -> np.ndarray:
    stack = np.stack(images)
    return stack.reshape(len(images), -1)[:, mask.ravel() > 0].ravel() if mask is not None else stack.ravel()


def choose_contrast(frames: Sequence[np.ndarray], background: np.ndarray,
                    mask: np.ndarray | None = None) -> tuple[str, float, float]:
    """("dark" or "bright", dark tail, bright tail): the tails are the summed grey levels beyond the noise
    cutoff on each side of frame - background, over `frames` (grey, the background's size) inside `mask`."""
    if not len(frames):
        raise ValueError("choosing the contrast needs at least one frame")
    signed = _masked_values([f.astype(np.int16) - background for f in frames], mask)
    if signed.size == 0:
        raise ValueError("choosing the contrast: the region of interest holds no pixel")
    sigma = 1.4826 * np.median(np.abs(signed - np.median(signed)))
    cutoff = max(NOISE_SIGMAS * sigma, MIN_NOISE_CUTOFF)
    dark = float(np.clip(-signed - cutoff, 0, None).sum())
    bright = float(np.clip(signed - cutoff, 0, None).sum())
    return ("dark" if dark >= bright else "bright"), dark, bright


def otsu_threshold(differences: Sequence[np.ndarray], mask: np.ndarray | None = None) -> int:
    """Otsu's threshold (grey levels, 1..254) on animal-signed differences (uint8, see `signed_difference`):
    the level that maximises the between-class variance of what lies below and above it."""
    import cv2

    values = _masked_values(differences, mask)
    if values.size == 0:
        raise ValueError("the automatic threshold: the region of interest holds no pixel")
    level, _ = cv2.threshold(values.reshape(1, -1), 0, 255, cv2.THRESH_BINARY | cv2.THRESH_OTSU)
    # A pixel is foreground above the level: keep at least 1 (0 would take every pixel of a flat image).
    return int(np.clip(level, 1, 254))


def evenly_spaced(items: Sequence, count: int) -> list:
    """`count` items spread evenly over `items` (all of them if there are fewer)."""
    if len(items) <= count:
        return list(items)
    return [items[i] for i in np.linspace(0, len(items) - 1, count).round().astype(int)]


@dataclass
class MedianBackground:
    """The per-pixel median of `frame_count` frames: `fit(frames)` at once (sampled evenly if more are given),
    or `update(frame)` one at a time until `ready`. Fixed once fitted."""

    frame_count: int = 50
    background_: np.ndarray | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        if int(self.frame_count) != self.frame_count or self.frame_count < 1:
            raise ValueError(f"a median background needs frame_count >= 1 frames, got {self.frame_count}")
        self._collected: list[np.ndarray] = []

    @property
    def ready(self) -> bool:
        return self.background_ is not None

    def fit(self, frames: Sequence[np.ndarray]) -> "MedianBackground":
        if not len(frames):
            raise ValueError("a median background needs at least one frame")
        chosen = [as_grey(f) for f in evenly_spaced(frames, self.frame_count)]
        if len({f.shape for f in chosen}) > 1:
            raise ValueError(f"frames of different sizes: {sorted({f.shape for f in chosen})}")
        self.background_ = np.median(np.stack(chosen), axis=0).round().astype(np.uint8)
        self._collected = []
        return self

    def update(self, frame: np.ndarray, exclude: np.ndarray | None = None, dt_s: float | None = None) -> None:
        """Collect `frame` until `frame_count` are in, then fit; nothing once fitted (`exclude`, `dt_s`: unused,
        for the running model's signature)."""
        if self.ready:
            return
        self._collected.append(as_grey(frame).copy())
        if len(self._collected) >= self.frame_count:
            self.fit(self._collected)

    @property
    def collected(self) -> int:
        return self.frame_count if self.ready else len(self._collected)


@dataclass
class ImageBackground:
    """A given image of the empty scene (grey or BGR)."""

    image: np.ndarray
    background_: np.ndarray | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        self.background_ = as_grey(self.image)

    @property
    def ready(self) -> bool:
        return True

    collected = 0

    def fit(self, frames: Sequence[np.ndarray] = ()) -> "ImageBackground":
        return self

    def update(self, frame: np.ndarray, exclude: np.ndarray | None = None, dt_s: float | None = None) -> None:
        return None


@dataclass
class RunningBackground:
    """Starts as the median of `frame_count` frames (as `MedianBackground`), then follows the scene slowly:
    background += a (frame - background) where `exclude` is 0, with a = 1 - exp(-dt / time constant). Give the
    time constant in seconds (`update` then needs `dt_s`) or in frames; pixels under `exclude` (the animals,
    the robots) keep their value, so a resting animal stays foreground however long it rests."""

    time_constant_s: float | None = None
    time_constant_frames: float | None = None
    frame_count: int = 50
    background_: np.ndarray | None = field(default=None, init=False)

    def __post_init__(self) -> None:
        given = [v for v in (self.time_constant_s, self.time_constant_frames) if v is not None]
        if len(given) != 1:
            raise ValueError("a running background needs one time constant: time_constant_s or "
                             "time_constant_frames")
        if not (np.isfinite(given[0]) and given[0] > 0):
            raise ValueError(f"the running background's time constant must be > 0, got {given[0]}")
        self._start = MedianBackground(self.frame_count)
        self._accumulator: np.ndarray | None = None

    @property
    def ready(self) -> bool:
        return self.background_ is not None

    @property
    def collected(self) -> int:
        return self._start.collected

    def fit(self, frames: Sequence[np.ndarray]) -> "RunningBackground":
        self._start = MedianBackground(self.frame_count).fit(frames)
        self._begin()
        return self

    def _begin(self) -> None:
        if self._start.background_ is None:
            raise ValueError(f"the running background starts from {self.frame_count} frames: fit or update with more")
        self.background_ = self._start.background_.copy()
        self._accumulator = self.background_.astype(np.float32)

    def rate(self, dt_s: float | None) -> float:
        """The weight a of one frame `dt_s` after the previous one."""
        if self.time_constant_frames is not None:
            return float(1.0 - np.exp(-1.0 / self.time_constant_frames))
        if dt_s is None or not np.isfinite(dt_s) or dt_s < 0:
            raise ValueError(f"a running background with a time constant in seconds needs each frame's interval "
                             f"dt_s >= 0 (the frames' times), got {dt_s}")
        assert self.time_constant_s is not None  # one of the two is given (__post_init__)
        return float(1.0 - np.exp(-dt_s / self.time_constant_s))

    def update(self, frame: np.ndarray, exclude: np.ndarray | None = None, dt_s: float | None = None) -> None:
        import cv2

        grey = as_grey(frame)
        if not self.ready:
            self._start.update(grey)
            if self._start.ready:
                self._begin()
            return
        assert self.background_ is not None and self._accumulator is not None  # ready: _begin set both
        if grey.shape != self.background_.shape:
            raise ValueError(f"frame of shape {grey.shape}, the background is {self.background_.shape}")
        keep = None if exclude is None else cv2.bitwise_not((exclude > 0).astype(np.uint8) * 255)
        cv2.accumulateWeighted(grey, self._accumulator, self.rate(dt_s), keep)
        self.background_ = np.round(self._accumulator).astype(np.uint8)
