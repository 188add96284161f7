import numpy as np
import pytest

from poulbot.vision.image_compression import CompressionError, ImageCompression, decode


def camera_like_frame(seed: int = 0) -> np.ndarray:
    """A smooth floor with a few bright blobs and sensor noise, as an overhead arena frame looks."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:240, 0:320]
    image = np.dstack([60 + 0.1 * x, 70 + 0.1 * y, 80 + 0.05 * (x + y)])
    for cx, cy in rng.uniform([20, 20], [300, 220], size=(6, 2)):
        image[(x - cx) ** 2 + (y - cy) ** 2 < 64] = (40, 200, 230)
    return np.clip(image + rng.normal(0, 2, image.shape), 0, 255).astype(np.uint8)


def test_png_is_lossless_and_jpeg_keeps_the_picture_at_a_fraction_of_the_bytes():
    frame = camera_like_frame()
    assert np.array_equal(decode(ImageCompression("png").encode(frame)), frame)
    jpeg = ImageCompression("jpeg", jpeg_quality=90).encode(frame)
    restored = decode(jpeg).astype(float)
    psnr_db = 10 * np.log10(255 ** 2 / np.mean((restored - frame) ** 2))
    assert psnr_db > 30, psnr_db
    assert len(jpeg) < frame.nbytes / 5, (len(jpeg), frame.nbytes)


def test_the_format_string_is_image_transports():
    assert ImageCompression("jpeg").format_string == "bgr8; jpeg compressed bgr8"
    assert ImageCompression("png").format_string == "bgr8; png compressed bgr8"


@pytest.mark.parametrize("settings, problem", [({"format": "webp"}, "not one of jpeg, png"),
                                               ({"jpeg_quality": 0}, "outside 1..100"),
                                               ({"png_level": 10}, "outside 0..9")])
def test_bad_settings_are_refused_with_the_range(settings, problem):
    with pytest.raises(CompressionError, match=problem):
        ImageCompression(**settings)


def test_bytes_that_are_no_image_are_refused():
    with pytest.raises(CompressionError, match="not a JPEG or PNG"):
        decode(b"\x00" * 100)
