"""Moved to `poulbot.sim.recordings` (simulation is the simulator's job, the analysis reads recordings); this name
stays until tooling/cli_analyze.py and tests/test_analyze_cli.py import the new one, then goes."""
from poulbot.sim.recordings import group_test, individual_series, individual_test, write_bag  # noqa: F401
