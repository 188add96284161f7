"""The foreground detector's background mode on footage of any kind: dark, bright or automatic contrast, a
threshold chosen from the data, the region of interest, the minimum blob from the animal's size, the settings
dict that rebuilds a run, and the errors; then on real frames of dark fish and of bright flies (skipped when
../shared/data is absent)."""
from pathlib import Path

import numpy as np
import pytest

from poulbot.arena import Arena
from poulbot.vision.camera_geometry import CameraGeometry
from poulbot.vision.foreground import (FOREGROUND_SETTING_NAMES, ForegroundDetector, foreground_from_settings,
                                       settings_of)

HEIGHT, WIDTH = 90, 120
DATA = Path(__file__).resolve().parents[3].parent / "shared" / "data"


def camera(width=WIDTH, height=HEIGHT):
    """Straight down, one pixel one unit on the floor (as an uncalibrated video is tracked)."""
    k = np.array([[2.0, 0.0, width / 2 - 0.5], [0.0, 2.0, height / 2 - 0.5], [0, 0, 1]])
    return CameraGeometry.looking_down(k, np.zeros(5), (width / 2, height / 2, 2.0), width, height)


def background_detector(**settings) -> ForegroundDetector:
    arguments = dict(arena=Arena(size_m=WIDTH), feature_height_m=0.0, downsample=1, bin_size_m=1.0,
                     robot_mask_radius_m=0.0, mode="background", background_source="median")
    return ForegroundDetector(camera(), **{**arguments, **settings})


def floor(seed=0):
    rng = np.random.default_rng(seed)
    return rng.integers(80, 180, (HEIGHT // 6, WIDTH // 6)).repeat(6, axis=0).repeat(6, axis=1).astype(np.uint8)


def scene(animals, value, frames=12, seed=0, size=8):
    """BGR frames of a textured floor with square animals (grey `value`) moving right, a little noise."""
    rng, ground = np.random.default_rng(seed), floor(seed)
    out = []
    for k in range(frames):
        grey = ground.astype(float)
        for x, y in animals:
            x = (x + 7 * k) % (WIDTH - size)
            grey[y:y + size, x:x + size] = value
        grey = np.clip(grey + rng.normal(0, 2, grey.shape), 0, 255).astype(np.uint8)
        out.append(np.repeat(grey[:, :, None], 3, axis=2))
    return out


ANIMALS = [(5, 10), (40, 40), (80, 70)]


@pytest.mark.parametrize("value, expected", [(10, "dark"), (250, "bright")])
def test_auto_contrast_and_threshold_find_dark_and_bright_animals(value, expected):
    frames = scene(ANIMALS, value)
    detector = background_detector(contrast="auto", min_difference=None).fit(frames)
    assert detector.contrast_ == expected
    assert 8 <= detector.threshold_ < 60  # above 4 sigmas of the noise (2 levels), below the animals (70+)
    result = detector.detect(frames[5])
    # (the automatic threshold lets a few floor pixels beside an animal through)
    assert len(result.blobs) == 3 and result.pixel_count == pytest.approx(3 * 64, rel=0.2)
    # The other contrast finds nothing where the animals are: what is animal depends on it.
    other = "bright" if expected == "dark" else "dark"
    wrong = background_detector(contrast=other, min_difference=detector.threshold_).fit(frames)
    assert wrong.detect(frames[5]).blobs == []


def test_one_contrast_keeps_only_animals_of_its_sign():
    dark, bright = scene([(5, 10)], 10), scene([(60, 60)], 250)  # the same floor and noise
    mixed = [np.where(d < 20, d, b) for d, b in zip(dark, bright)]
    for contrast, row in [("dark", 14), ("bright", 64)]:
        blobs = background_detector(contrast=contrast, min_difference=40).fit(mixed).detect(mixed[3]).blobs
        assert len(blobs) == 1 and abs(blobs[0].v_px - row) <= 1
    both = background_detector(contrast="either", min_difference=40).fit(mixed)
    assert len(both.detect(mixed[3]).blobs) == 2


def test_the_region_of_interest_leaves_out_the_blobs_outside_it():
    frames = scene(ANIMALS, 10)
    whole = background_detector(contrast="dark", min_difference=40).fit(frames)
    frame = frames[0]  # animals at x 5, 40, 80
    assert len(whole.detect(frame).blobs) == 3
    left = background_detector(contrast="dark", min_difference=40, roi_px=(0, 0, 60, HEIGHT)).fit(frames)
    assert [round(b.u_px) for b in left.detect(frame).blobs] == [round(b.u_px) for b in whole.detect(frame).blobs
                                                                  if b.u_px < 60]
    around_third = np.array([[70, 60], [119, 60], [119, 89], [70, 89]])  # the animal at x 80..88, y 70..78
    corner = background_detector(contrast="dark", min_difference=40, roi_polygon_px=around_third).fit(frames)
    assert [abs(b.u_px - 83.5) <= 1 for b in corner.detect(frame).blobs] == [True]
    downsampled = background_detector(contrast="dark", min_difference=40, roi_px=(30, 30, 120, 90),
                                      downsample=2, min_blob_pixels=16).fit(frames)
    assert len(downsampled.detect(frame).blobs) == 2


def test_the_minimum_blob_follows_the_animal_size_once_known():
    frames = scene([(5, 10), (60, 50)], 10, size=12)  # animals of 144 px
    # (No opening here: this is the size rule alone.)
    detector = background_detector(contrast="dark", min_difference=40, open_thickness_fraction=0.0).fit(frames)
    # Before the tracker says anything, one animal is the fit frames' typical blob.
    assert detector.blob_pixels_ == pytest.approx(144, rel=0.1)
    assert detector.effective_min_blob_pixels == pytest.approx(0.25 * detector.blob_pixels_)
    detector.set_animal_pixels(80.0)  # the tracker says: one animal is about 80 px
    frame = frames[3].copy()
    frame[70:76, 20:26] = 0  # a 6 x 6 speck of dirt, in this frame only
    before = detector.detect(frame)
    speck_pixels = int(np.count_nonzero(before.mask[65:80, 15:30]))
    assert len(before.blobs) == 3 and 30 < speck_pixels <= 36  # above a quarter of 80 px: kept
    detector.set_animal_pixels(300.0)  # the tracker says: one animal is about 300 px
    assert detector.effective_min_blob_pixels == 75.0  # 0.25 of it
    after = detector.detect(frame)
    # Gone from the blobs and from the points (dirt is not animal weight for the tracker).
    assert len(after.blobs) == 2 and after.pixel_count == before.pixel_count - speck_pixels
    detector.set_animal_pixels(None)
    assert len(detector.detect(frame).blobs) == 2  # a quarter of the fit frames' 144 px
    # Small footage: once one animal is known to be 40 px, blobs of 10 px are kept, below the 16 px floor.
    detector.set_animal_pixels(40.0)
    assert detector.effective_min_blob_pixels == 10.0
    with pytest.raises(ValueError, match="must be a number > 0"):
        detector.set_animal_pixels(-5)


def test_the_running_background_does_not_absorb_a_resting_animal():
    frames = scene(ANIMALS, 10, frames=10)
    detector = background_detector(contrast="dark", min_difference=40, background_source="running",
                                   background_time_s=5.0, background_frames=10).fit(frames)
    resting = frames[4]
    first = detector.detect(resting, time_s=0.0)
    for step in range(1, 51):  # 10 s at 5 Hz: two time constants
        last = detector.detect(resting, time_s=0.2 * step)
    assert len(last.blobs) == 3 and last.pixel_count == first.pixel_count
    with pytest.raises(ValueError, match="needs each frame's time"):
        detector.detect(resting)


def test_settings_rebuild_the_same_detector_with_the_automatic_choices_resolved(tmp_path):
    frames = scene(ANIMALS, 250)
    settings = {"foreground_mode": "background", "chick_height_m": 0.0, "downsample": 1, "bin_size_m": 1.0,
                "robot_mask_radius_m": 0.0, "roi_px": [0, 0, 100, 90], "background_frames": 12}
    detector = foreground_from_settings(settings, camera(), Arena(size_m=WIDTH))
    assert not detector.fitted and detector.frames_to_fit == 12
    detector.fit(frames)
    written = settings_of(detector)
    assert set(written) == set(FOREGROUND_SETTING_NAMES)
    assert written["contrast"] == "bright" and written["threshold"] == detector.threshold_ > 0
    again = foreground_from_settings(written, camera(), Arena(size_m=WIDTH)).fit(frames)
    assert again.contrast == "bright" and again.min_difference == detector.threshold_
    np.testing.assert_array_equal(again.detect(frames[2]).mask, detector.detect(frames[2]).mask)
    # A background image file, read and used as is.
    import cv2

    path = tmp_path / "empty.png"
    cv2.imwrite(str(path), detector.background_image())
    from_file = foreground_from_settings({**written, "background_source": "file", "background_file": str(path),
                                          "roi_px": [0, 0, 0, 0]}, camera(), Arena(size_m=WIDTH))
    assert from_file.fitted and len(from_file.detect(frames[2]).blobs) == 3


def test_live_partial_fit_collects_the_frames_then_detects():
    frames = scene(ANIMALS, 10, frames=15)
    detector = background_detector(contrast="auto", min_difference=None, background_frames=10)
    with pytest.raises(ValueError, match="not fitted yet"):
        detector.detect(frames[0])
    fitted = [detector.partial_fit(frame) for frame in frames[:10]]
    assert fitted == [False] * 9 + [True] and detector.contrast_ == "dark"
    assert len(detector.detect(frames[12]).blobs) == 3


@pytest.mark.parametrize("settings, message", [
    ({"contrast": "darker"}, "not one of dark, bright, either, auto"),
    ({"threshold": 300}, r"outside 0\.\.255"),
    ({"treshold": 30}, "did you mean 'threshold'"),
    ({"roi_px": [0, 0, 500, 50]}, "not a rectangle inside the 120x90 image"),
    ({"roi_px": [10, 10, 5, 50]}, "not a rectangle inside"),
    ({"roi_polygon_px": [0.0, 0.0, 10.0, 0.0]}, "at least 3 corners"),
    ({"background_source": "file"}, "needs background_file"),
    ({"background_source": "file", "background_file": "/nonexistent.png"}, "does not exist"),
    ({"min_blob_fraction": 1.5}, r"outside 0\.0\.\.1\.0"),
])
def test_bad_settings_are_refused_with_what_is_wrong(settings, message):
    with pytest.raises(ValueError, match=message):
        foreground_from_settings({"foreground_mode": "background", **settings}, camera(), Arena(size_m=WIDTH))


def test_bad_detector_values_are_refused_with_what_is_wrong(tmp_path):
    with pytest.raises(ValueError, match="contrast must be one of"):
        background_detector(contrast="grey")
    with pytest.raises(ValueError, match="0..255 grey levels"):
        background_detector(min_difference=-1)
    with pytest.raises(ValueError, match="not a rectangle inside the 120x90 image"):
        background_detector(roi_px=(100, 0, 130, 40))
    with pytest.raises(ValueError, match="background image is 60x40 px, the camera's frames are 120x90"):
        background_detector(background_source="file", background=np.zeros((40, 60), np.uint8))
    import cv2

    path = tmp_path / "small.png"
    cv2.imwrite(str(path), np.zeros((40, 60), np.uint8))
    with pytest.raises(ValueError, match="is 60x40 px, the camera's frames are 120x90"):
        foreground_from_settings({"foreground_mode": "background", "background_source": "file",
                                  "background_file": str(path)}, camera(), Arena(size_m=WIDTH))


# --- real footage -------------------------------------------------------------------------------------------

def real_detector(width, height, **settings):
    from poulbot.vision.camera_geometry import CameraGeometry

    k = np.array([[2.0, 0.0, width / 2 - 0.5], [0.0, 2.0, height / 2 - 0.5], [0, 0, 1]])
    geometry = CameraGeometry.looking_down(k, np.zeros(5), (width / 2, height / 2, 2.0), width, height)
    return foreground_from_settings({"foreground_mode": "background", "chick_height_m": 0.0, "downsample": 1,
                                     "bin_size_m": 1.0, "robot_mask_radius_m": 0.0, **settings}, geometry,
                                    Arena(size_m=max(width, height)))


def test_real_zebrafish_are_dark_and_mostly_fourteen_blobs():
    import cv2

    paths = sorted((DATA / "fasttrack-14-zebrafish" / "frames").glob("*.pgm"))
    if not paths:
        pytest.skip(f"no zebrafish frames in {DATA / 'fasttrack-14-zebrafish/frames'} (../shared/data absent)")
    frames = [cv2.cvtColor(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE), cv2.COLOR_GRAY2BGR) for p in paths[::4]]
    detector = real_detector(frames[0].shape[1], frames[0].shape[0]).fit(frames)
    assert detector.contrast_ == "dark"
    # FastTrack's own setting on this clip is 60; the fish differ from the floor by 80-150 levels.
    assert 30 <= detector.threshold_ <= 90
    results = [detector.detect(frame) for frame in frames]
    counts = np.array([len(result.blobs) for result in results])
    assert counts.max() == 14 and np.mean(counts >= 12) > 0.9  # 14 fish, a few touching at times
    # The same frames at half and one and a half times the size: nothing in the detector is a size in pixels
    # (its minimum blob and its opening follow the fish measured on the fit frames), so each fish keeps its share
    # of the pixels and the blobs are as many, before the tracker has said anything.
    pixels = np.mean([result.pixel_count for result in results])
    for factor in (0.5, 1.5):
        resized = [cv2.resize(frame, None, fx=factor, fy=factor,
                              interpolation=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR) for frame in frames]
        scaled = real_detector(resized[0].shape[1], resized[0].shape[0]).fit(resized)
        assert scaled.thickness_px_ / factor == pytest.approx(detector.thickness_px_, rel=0.15)
        scaled_results = [scaled.detect(frame) for frame in resized]
        assert np.mean([r.pixel_count for r in scaled_results]) / factor ** 2 == pytest.approx(pixels, rel=0.1)
        scaled_counts = np.array([len(r.blobs) for r in scaled_results])
        assert np.mean(np.abs(scaled_counts - counts) <= 1) > 0.9


def test_real_flies_are_bright():
    import cv2

    path = DATA / "sleap-centered-pair-flies" / "video.mp4"
    if not path.exists():
        pytest.skip(f"no {path} (../shared/data absent)")
    capture, frames = cv2.VideoCapture(str(path)), []
    while len(frames) < 300:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    assert len(frames) == 300, f"{path}: only {len(frames)} frames decode"
    detector = real_detector(frames[0].shape[1], frames[0].shape[0]).fit(frames[::6])
    assert detector.contrast_ == "bright" and detector.contrast_tails_[1] > 5 * detector.contrast_tails_[0]
    detector.set_animal_pixels(1800.0)  # one fly, as the tracker's animal model would hand it
    counts = np.array([len(detector.detect(frame).blobs) for frame in frames[::3]])
    assert np.mean(counts == 2) > 0.8


def test_the_typical_blob_is_an_animal_however_many_specks_there_are():
    from poulbot.vision.foreground import typical_blob_pixels

    mask = np.zeros((60, 200), np.uint8)
    for x in range(0, 200, 4):  # 50 specks of 1 pixel
        mask[2, x] = 255
    for x in (10, 60, 110):  # three animals of 100 px, and two touching (200 px)
        mask[20:30, x:x + 10] = 255
    mask[40:50, 150:170] = 255
    assert typical_blob_pixels([mask]) == 100
    assert typical_blob_pixels([np.zeros_like(mask)]) is None


def test_the_opening_cuts_what_is_thinner_than_its_width_at_any_width():
    from poulbot.vision.foreground import foreground_thickness, open_by_width

    mask = np.zeros((40, 80), np.uint8)
    mask[10:30, 5:25] = 255  # two animals 20 px across
    mask[10:30, 55:75] = 255
    mask[19:21, 25:55] = 255  # joined by a thread 2 px thick
    opened = open_by_width(mask, 4.0)
    assert not opened[19:21, 30:50].any()  # the thread is cut
    assert np.count_nonzero(opened[10:30, 5:25]) > 0.95 * 400  # the animals stay
    assert np.array_equal(open_by_width(mask, 0.9), mask)  # narrower than a pixel: nothing to cut
    strip = np.zeros((40, 200), np.uint8)
    strip[10:16, 10:190] = 255
    assert foreground_thickness([strip]) == pytest.approx(6, rel=0.1)  # a strip: its width
