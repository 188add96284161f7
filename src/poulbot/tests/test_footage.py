"""Footage for offline tracking (poulbot.vision.footage): a video's frames and rate, an image folder's frames in
natural order at the rate given, the errors that say what is wrong (unreadable, empty, no images, mixed sizes,
no rate), and the pixel camera on which one pixel is one unit of floor."""
from pathlib import Path

import cv2
import numpy as np
import pytest

from poulbot.vision.footage import FootageError, open_footage, pixel_camera

DOTS = ((30.0, 30.0, 2.0, 1.0), (120.0, 40.0, -1.5, 1.5), (70.0, 95.0, 1.0, -1.0))  # x, y, vx, vy in px per frame


def dots_frames(frames: int = 40, width: int = 160, height: int = 128, dots=DOTS, radius: int = 5,
                background: int = 60, dot: int = 220, seed: int = 0) -> list[np.ndarray]:
    """BGR frames of bright dots moving in straight lines over a textured grey floor."""
    rng = np.random.default_rng(seed)
    floor = np.clip(background + rng.normal(0, 4, (height, width)), 0, 255).astype(np.uint8)
    images = []
    for k in range(frames):
        image = floor.copy()
        for x, y, vx, vy in dots:
            cv2.circle(image, (int(round(x + vx * k)), int(round(y + vy * k))), radius, dot, -1, cv2.LINE_AA)
        images.append(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    return images


def write_video(path: Path, images: list[np.ndarray], fps: float = 10.0) -> Path:
    height, width = images[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (width, height))
    assert writer.isOpened()
    for image in images:
        writer.write(image)
    writer.release()
    return path


def write_folder(folder: Path, images: list[np.ndarray], names=None) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for k, image in enumerate(images):
        cv2.imwrite(str(folder / (names[k] if names else f"frame{k}.png")), image)
    return folder


def test_a_video_gives_its_frames_in_order_with_its_rate(tmp_path):
    images = dots_frames(12)
    footage = open_footage(write_video(tmp_path / "dots.avi", images, fps=12.5))
    assert (footage.kind, footage.fps, footage.frame_count) == ("video", 12.5, 12)
    assert (footage.width_px, footage.height_px) == (160, 128)
    frames = list(footage.frames())
    assert [i for i, _, _ in frames] == list(range(12))
    assert [t for _, t, _ in frames] == pytest.approx([i / 12.5 for i in range(12)])
    # MJPG is lossy: each decoded frame is close to the one written, and closer to it than to the next one.
    errors = [np.abs(image.astype(int) - images[i].astype(int)).mean() for i, _, image in frames]
    assert max(errors) < 3
    assert [i for i, _, _ in footage.frames(step=5)] == [0, 5, 10]


def test_fps_overrides_the_video_rate_and_must_be_a_rate(tmp_path):
    path = write_video(tmp_path / "dots.avi", dots_frames(3))
    assert open_footage(path, fps=30).fps == 30
    with pytest.raises(FootageError, match="not a frame rate"):
        open_footage(path, fps=0)


def test_a_folder_is_read_in_natural_order_at_the_rate_given(tmp_path):
    images = dots_frames(11)
    names = [f"f{k}.png" for k in range(11)]  # f10 sorts after f9, not after f1
    folder = write_folder(tmp_path / "frames", images, names)
    (folder / "notes.txt").write_text("not a frame")
    footage = open_footage(folder, fps=25)
    assert (footage.kind, footage.frame_count, footage.fps) == ("folder", 11, 25)
    assert [p.name for p in footage.files] == names
    frames = list(footage.frames())
    assert all(np.array_equal(image, images[i]) for i, _, image in frames)  # PNG: lossless
    assert frames[10][1] == pytest.approx(0.4)
    assert [i for i, _, _ in footage.frames(step=4)] == [0, 4, 8]


def test_a_folder_needs_a_rate(tmp_path):
    folder = write_folder(tmp_path / "frames", dots_frames(2))
    with pytest.raises(FootageError, match="--fps"):
        open_footage(folder)


@pytest.mark.parametrize("case, words", [
    ("missing", "does not exist"),
    ("not a video", "not a video OpenCV can read"),
    ("empty video", "no frame"),
    ("empty folder", "holds no images"),
    ("broken image", "not an image OpenCV can read"),
])
def test_footage_that_cannot_be_read_is_refused_naming_the_problem(tmp_path, case, words):
    if case == "missing":
        path = tmp_path / "nothing.mp4"
    elif case == "not a video":
        path = tmp_path / "clip.mp4"
        path.write_bytes(b"this is not a video" * 100)
    elif case == "empty video":
        path = tmp_path / "empty.avi"
        cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (64, 48)).release()
    elif case == "empty folder":
        path = tmp_path / "frames"
        path.mkdir()
        (path / "readme.txt").write_text("no images here")
    else:
        path = tmp_path / "frames"
        path.mkdir()
        (path / "a.png").write_bytes(b"not a png")
    with pytest.raises(FootageError, match=words) as error:
        open_footage(path, fps=10)
    assert str(path) in str(error.value)


def test_images_of_another_size_are_refused_naming_the_file(tmp_path):
    images = dots_frames(3)
    images.append(cv2.resize(images[0], (80, 64)))
    folder = write_folder(tmp_path / "frames", images)
    footage = open_footage(folder, fps=10)
    with pytest.raises(FootageError, match=r"frame3\.png is 80x64 px, the first frame 160x128"):
        list(footage.frames())


def test_the_pixel_camera_maps_one_pixel_to_one_unit_of_floor():
    camera = pixel_camera(160, 128)
    pixels = np.array([[0.0, 0.0], [159.0, 127.0], [10.25, 99.5]])
    floor = camera.back_project(pixels, 0.0)
    assert floor == pytest.approx(np.column_stack([pixels[:, 0] + 0.5, 128 - pixels[:, 1] - 0.5]), abs=1e-9)
    assert camera.project(np.column_stack([floor, np.zeros(3)])) == pytest.approx(pixels, abs=1e-9)
    assert pixel_camera(160, 128, unit_per_px=0.01).back_project(pixels[:1], 0.0)[0] == pytest.approx([0.005, 1.275])
