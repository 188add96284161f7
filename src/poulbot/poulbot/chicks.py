"""The chicks' behavioural classes (Gribovskiy et al., IROS 2010, section VI), shared by the simulator, the
analysis and the ground truth: codes, names, and each from the other."""
from __future__ import annotations

IMPRINTED, NON_IMPRINTED, AVOIDING = 1, 2, 3  # = poulbot_msgs/GroundTruthAgent CLASS_IMPRINTED, ..., CLASS_AVOIDING
CLASS_CODES = (IMPRINTED, NON_IMPRINTED, AVOIDING)
CLASS_NAMES = {IMPRINTED: "imprinted", NON_IMPRINTED: "non_imprinted", AVOIDING: "avoiding"}
CLASS_CODES_BY_NAME = {name: code for code, name in CLASS_NAMES.items()}
