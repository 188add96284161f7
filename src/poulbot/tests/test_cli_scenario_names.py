"""The command line takes a scenario by name as the nodes' `scenario` parameter does (`poulbot sim render
group_test`), and a name that is not one says which are."""
from __future__ import annotations

from pathlib import Path

import pytest

from poulbot.sim.scenario import ScenarioError
from poulbot.tooling.cli import main, scenario_file

SOURCE_SCENARIOS = Path(__file__).resolve().parents[3] / "poulbot_sim" / "config" / "scenarios"


def test_a_name_is_poulbot_sims_scenario_and_a_path_stays_a_path(tmp_path):
    resolved = scenario_file("group_test")
    assert resolved.name == "group_test.yaml"
    assert resolved.read_bytes() == (SOURCE_SCENARIOS / "group_test.yaml").read_bytes()
    mine = tmp_path / "mine.yaml"
    assert scenario_file(str(mine)) == mine  # a YAML path is the user's, even before it exists


def test_an_unknown_name_lists_the_scenarios():
    with pytest.raises(ScenarioError, match=r"no scenario file or name 'group_tst'.*group_test.*individual_test"):
        scenario_file("group_tst")


def test_sim_render_takes_a_name(tmp_path, capsys):
    output = tmp_path / "frame.png"
    with pytest.raises(SystemExit) as exit_status:
        main(["sim", "render", "group_test", "-o", str(output)])
    assert exit_status.value.code == 0, capsys.readouterr().err
    assert output.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
