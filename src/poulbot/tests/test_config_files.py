"""A node's configuration files: a parameter naming a file is taken as given, a bare name is looked up in the
package's config folder, installed or (never built) in the source tree beside the node."""
from __future__ import annotations

from pathlib import Path

from poulbot.tooling.config_files import named_config_file, package_config_file


def _install(prefix: Path, package: str) -> Path:
    (prefix / "share" / "ament_index" / "resource_index" / "packages").mkdir(parents=True)
    (prefix / "share" / "ament_index" / "resource_index" / "packages" / package).touch()
    return prefix / "share" / package


def test_a_bare_name_is_found_in_the_installed_share_folder(tmp_path, monkeypatch):
    share = _install(tmp_path / "install", "poulbot_demo")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "install"))
    node_file = tmp_path / "src" / "poulbot_demo" / "poulbot_demo" / "demo_node.py"
    assert named_config_file("group_test", "poulbot_demo", "scenarios", node_file) == \
        share / "config" / "scenarios" / "group_test.yaml"
    assert package_config_file("poulbot_demo", "table.yaml", node_file) == share / "config" / "table.yaml"


def test_without_an_install_the_source_tree_beside_the_node_is_used(tmp_path, monkeypatch):
    monkeypatch.setenv("AMENT_PREFIX_PATH", "")
    node_file = tmp_path / "poulbot_demo" / "poulbot_demo" / "demo_node.py"
    assert named_config_file("group_test", "poulbot_demo", "scenarios", node_file) == \
        tmp_path / "poulbot_demo" / "config" / "scenarios" / "group_test.yaml"


def test_a_path_is_taken_as_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine").write_text("a: 1\n")
    for value in ("mine", "other.yaml", "/nowhere/else.yml"):
        assert named_config_file(value, "poulbot_demo", "scenarios", tmp_path / "x.py") == Path(value)
