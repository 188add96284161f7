"""Evaluation of the trackers, kept out of the science library: sequences to score on (simulator renders and
real clips, with their truth), the peers our tracker is compared with, and the scoring (motmetrics). Only the
benches and tests use it; nothing in tracking, vision, analysis, robot or audio imports it."""
