"""The settings file of `poulbot track VIDEO` (poulbot.tracking.settings_file): it reads back exactly what was
written (floats to the last bit, lists, booleans), it is a ROS params file with one section per node, and what
is not a settings file, or names a setting that does not exist, is refused saying what is wrong."""
import math

import pytest
import yaml

from poulbot.tracking.footage_tracking import DETECTOR_DEFAULTS, tracker_defaults
from poulbot.tracking.settings_file import Settings, SettingsFileError, check_keys, read_settings, write_settings


def test_settings_read_back_exactly_what_was_written(tmp_path):
    settings = Settings({"threshold": 51, "contrast": "dark", "bin_size_m": 1.0 / 3.0, "roi_px": (0, 4, 100, 90),
                         "calibration_file": "/tmp/camera.yaml"},
                        {"animals": 14, "split_margin": math.pi / 7, "resolve_crossings": True,
                         "camera_position_m": [0.1, 0.2, 2.5]})
    path = write_settings(tmp_path / "out" / "settings.yaml", settings, header="made by a test\nline two")
    text = path.read_text()
    assert text.startswith("# made by a test\n# line two\n")
    document = yaml.safe_load(text)
    assert set(document) == {"detector", "tracker"}
    assert set(document["detector"]) == {"ros__parameters"}
    back = read_settings(path)
    assert back.detector == {**settings.detector, "roi_px": [0, 4, 100, 90]}
    assert back.tracker == settings.tracker
    assert back.tracker["split_margin"] == math.pi / 7  # the same double, not a rounded one


def test_a_value_no_ros_parameter_can_hold_is_refused_when_written(tmp_path):
    with pytest.raises(ValueError, match="tracker.animal_weight = nan"):
        write_settings(tmp_path / "s.yaml", Settings({}, {"animal_weight": float("nan")}))


@pytest.mark.parametrize("text, words", [
    ("just text", "maps node names"),
    ("detector: {threshold: 3}", "is not 'ros__parameters'"),
    ("camera:\n  ros__parameters: {rate_hz: 10.0}\n", "no parameters for the detector or the tracker"),
    ("detector:\n  ros__parameters: {threshold: [1, a]}\n", "s.yaml:2"),
])
def test_a_file_that_is_not_a_settings_file_is_refused(tmp_path, text, words):
    path = tmp_path / "s.yaml"
    path.write_text(text)
    with pytest.raises(SettingsFileError, match=words):
        read_settings(path)


def test_a_missing_file_is_refused_saying_what_to_give(tmp_path):
    with pytest.raises(SettingsFileError, match="does not exist"):
        read_settings(tmp_path / "nothing.yaml")


def test_a_section_for_every_node_applies_to_both(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text("/**:\n  ros__parameters: {seed: 3}\ntracker:\n  ros__parameters: {confirm_frames: 5}\n")
    settings = read_settings(path)
    assert settings.detector == {"seed": 3}
    assert settings.tracker == {"seed": 3, "confirm_frames": 5}


def test_unknown_settings_and_wrong_types_are_refused_with_the_name():
    check_keys({"threshold": 40, "contrast": "dark"}, DETECTOR_DEFAULTS, "detector", "s.yaml")
    with pytest.raises(SettingsFileError, match="'threshhold' is not a setting of the detector .did you mean "
                                                "'threshold'"):
        check_keys({"threshhold": 40}, DETECTOR_DEFAULTS, "detector", "s.yaml")
    with pytest.raises(SettingsFileError, match="confirm_frames = 'three' is a str, expected a int"):
        check_keys({"confirm_frames": "three"}, tracker_defaults(), "tracker", "s.yaml")
    with pytest.raises(SettingsFileError, match="resolve_crossings = 1 is a int, expected a bool"):
        check_keys({"resolve_crossings": 1}, tracker_defaults(), "tracker", "s.yaml")
    check_keys({"coast_timeout_s": 2}, tracker_defaults(), "tracker", "s.yaml")  # an int where a float is due
