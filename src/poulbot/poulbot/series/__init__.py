"""Test series: a schedule of individual and leadership tests with the animals' records (schedule), run one
after another and resumable (runner; in the simulator: simulated), analysed per animal (analysis)."""
