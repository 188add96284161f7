"""The overhead camera of the simulated arena: pinhole intrinsics that match what MuJoCo renders, optional
lens distortion (OpenCV's plumb_bob model), blur and noise (and the room's light, poulbot.sim.imaging), and
the pose that looks straight down.

Conventions: OpenCV's, as in sensor_msgs/CameraInfo: pixel (u, v) = (column, row) with integer values at pixel
centres, so the principal point of a centred lens is ((W - 1) / 2, (H - 1) / 2). MuJoCo renders with square
pixels and a vertical field of view `fovy`, so fx = fy = (H / 2) / tan(fovy / 2).

The camera hangs at `height_m` above the arena's centre and looks down: image right is arena +x and image up
is arena +y, so corner A (the origin) is at the bottom left of the image.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from poulbot.sim.imaging import ImagingConfig, Lighting, add_noise, jpeg_round_trip


@dataclass(frozen=True)
class CameraConfig:
    width_px: int = 1032
    height_px: int = 778
    rate_hz: float = 10.0
    height_m: float = 2.6  # above the floor; the arena (3 m) fits the 778 px side with a small margin
    fovy_deg: float = 64.0
    centre_m: tuple[float, float] = (1.5, 1.5)  # the point of the floor under the camera
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)  # k1 k2 p1 p2 k3
    noise_sigma: float = 0.0  # standard deviation of additive Gaussian noise, in 8-bit grey levels
    blur_sigma_px: float = 0.0  # Gaussian blur, standard deviation in pixels

    def __post_init__(self) -> None:
        if not (16 <= self.width_px <= 8192 and 16 <= self.height_px <= 8192):
            raise ValueError(f"camera size {self.width_px}x{self.height_px} px outside 16..8192")
        if not 1.0 <= self.fovy_deg <= 170.0:
            raise ValueError(f"camera fovy_deg {self.fovy_deg} outside 1..170")
        if not 0.5 <= self.height_m <= 20.0:
            raise ValueError(f"camera height_m {self.height_m} outside 0.5..20")
        if not 0.1 <= self.rate_hz <= 120.0:
            raise ValueError(f"camera rate_hz {self.rate_hz} outside 0.1..120")

    @property
    def focal_px(self) -> float:
        return (self.height_px / 2.0) / np.tan(np.radians(self.fovy_deg) / 2.0)

    @property
    def camera_matrix(self) -> np.ndarray:
        f = self.focal_px
        return np.array([[f, 0.0, (self.width_px - 1) / 2.0], [0.0, f, (self.height_px - 1) / 2.0], [0.0, 0.0, 1.0]])

    @property
    def position_m(self) -> np.ndarray:
        return np.array([self.centre_m[0], self.centre_m[1], self.height_m])

    @property
    def world_to_optical(self) -> np.ndarray:
        """Rotation taking arena-frame vectors to camera_optical_frame (x right, y down, z into the scene)."""
        return np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])

    @property
    def distorted(self) -> bool:
        return any(abs(c) > 0 for c in self.distortion)

    def geometry(self):
        """The true CameraGeometry (what a perfect calibration finds)."""
        from poulbot.vision.camera_geometry import CameraGeometry

        return CameraGeometry(self.camera_matrix, np.asarray(self.distortion, float), self.world_to_optical,
                              -self.world_to_optical @ self.position_m, self.width_px, self.height_px)

    def project(self, points_m: np.ndarray) -> np.ndarray:
        """Pixel coordinates (N, 2) of arena points (N, 3), with the lens distortion if any."""
        return self.geometry().project(points_m)


@dataclass
class ImageEffects:
    """Turns MuJoCo's ideal render into the camera's image: the room's light (poulbot.sim.imaging: uneven, flickering,
    shadowed), lens distortion (a remap computed once), blur, read and shot noise, JPEG compression. Randomness
    comes from generators of its own per effect, so runs stay reproducible for a seed and turning one effect on
    leaves the others' draws as they were."""

    config: CameraConfig
    seed: int = 0
    imaging: ImagingConfig = field(default_factory=ImagingConfig)
    arena_size_m: float = 3.0
    _maps: tuple[np.ndarray, np.ndarray] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.rng = np.random.default_rng(self.seed)
        if self.config.distorted:
            self._maps = self._distortion_maps()
        self._lighting = Lighting(self.imaging, self.config, self.arena_size_m, self.seed) \
            if self.imaging.changes_light else None
        self._shot_rng = np.random.default_rng([self.seed, 3533])

    def _distortion_maps(self) -> tuple[np.ndarray, np.ndarray]:
        import cv2

        # For every pixel of the distorted image, where it comes from in the ideal (pinhole) render.
        w, h = self.config.width_px, self.config.height_px
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
        distorted = np.stack([u.ravel(), v.ravel()], axis=1).reshape(-1, 1, 2)
        k = self.config.camera_matrix
        ideal = cv2.undistortPoints(distorted, k, np.asarray(self.config.distortion, float), R=None, P=k,
                                    criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-6))
        ideal = ideal.reshape(h, w, 2).astype(np.float32)
        return ideal[..., 0], ideal[..., 1]

    def apply(self, rgb: np.ndarray, time_s: float = 0.0) -> np.ndarray:
        """RGB (H, W, 3) render (uint8, or float in 0..255 when averaged over the exposure) exposed at `time_s`
        -> BGR uint8 camera image."""
        import cv2

        if self._lighting is not None:
            rgb = np.multiply(rgb, self._lighting.gain(time_s)[..., None], dtype=np.float32)
        if rgb.dtype != np.uint8:
            rgb = np.clip(np.rint(rgb), 0, 255, out=np.empty(rgb.shape, np.float32)).astype(np.uint8)
        image = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
        if self._maps is not None:
            image = cv2.remap(image, self._maps[0], self._maps[1], interpolation=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_CONSTANT)
        if self.config.blur_sigma_px > 0:
            image = cv2.GaussianBlur(image, (0, 0), self.config.blur_sigma_px)
        if self.imaging.shot_noise_sigma_at_white > 0:
            image = add_noise(image, self.config.noise_sigma, self.imaging.shot_noise_sigma_at_white, self._shot_rng)
        elif self.config.noise_sigma > 0:
            noise = self.rng.normal(0.0, self.config.noise_sigma, image.shape)
            image = np.clip(image + noise, 0, 255).astype(np.uint8)
        if self.imaging.jpeg_quality:
            image = jpeg_round_trip(image, self.imaging.jpeg_quality)
        return image
