"""The tracker node's parameter table, its YAML file and the core's TrackerConfig agree: every parameter the
node hands to the tracker is a config field with the same default, and the YAML file sets exactly the table's
parameters to their defaults (so a newcomer's params file starts from what the tracker was measured with)."""
import dataclasses
from pathlib import Path

import yaml

from poulbot.tracking.tracker import TrackerConfig
from poulbot_tracking.tracker_node import CONFIG_PARAMETERS, PARAMETERS

CONFIG_FILE = Path(__file__).resolve().parents[1] / "config" / "tracker.yaml"


def test_node_parameters_map_onto_tracker_config_fields_with_the_same_defaults():
    specs = {spec.name: spec for spec in PARAMETERS}
    fields = {f.name: f.default for f in dataclasses.fields(TrackerConfig)}
    for name in CONFIG_PARAMETERS:
        assert name in specs, f"{name} is handed to the tracker but not declared"
        assert name in fields, f"{name} is not a TrackerConfig field"
        assert specs[name].default == fields[name], (name, specs[name].default, fields[name])


def test_every_tracker_config_field_is_a_node_parameter():
    """So that a settings file written with TrackerConfig's field names (poulbot track) loads into the node; the
    camera's position comes from calibration_file."""
    names = {spec.name for spec in PARAMETERS}
    missing = {f.name for f in dataclasses.fields(TrackerConfig)} - names - {"camera_position_m"}
    assert not missing, f"TrackerConfig fields without a node parameter: {sorted(missing)}"


def test_the_yaml_file_sets_every_parameter_to_its_default():
    values = yaml.safe_load(CONFIG_FILE.read_text())["/**"]["ros__parameters"]
    assert set(values) == {spec.name for spec in PARAMETERS}
    for spec in PARAMETERS:
        assert values[spec.name] == spec.default, (spec.name, values[spec.name], spec.default)
