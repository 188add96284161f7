"""A cache of built sequences (observations and truth) in .npz files, so that trackers can be run again on the
same detector output without rendering the simulator or decoding a video again.

The key is the builder's name and arguments and a hash of the source files that produce the sequence (the
detector and simulator modules, the builders themselves, and any data files given): change any of them and the
old entry is simply not found. The folder is $POULBOT_CACHE, or ~/.cache/poulbot, then `sequences/`.
"""
from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from poulbot.evaluation.sequences import Observation, Sequence, TruthFrame

POULBOT_ROOT = Path(__file__).resolve().parents[1]
# The modules whose code decides what a sequence holds: the simulator, the detectors and the builders.
SOURCE_FILES = (*sorted((POULBOT_ROOT / "sim").glob("*.py")), *sorted((POULBOT_ROOT / "vision").glob("*.py")),
                POULBOT_ROOT / "arena.py", POULBOT_ROOT / "evaluation" / "sequences.py",
                POULBOT_ROOT / "evaluation" / "real_clips.py")
_OBSERVATION_FIELDS = ("points", "weights", "blobs", "robots")
_TRUTH_FIELDS = ("ids", "positions", "visible", "ignore_centres", "ignore_radii")


def cache_folder() -> Path:
    root = os.environ.get("POULBOT_CACHE") or Path.home() / ".cache" / "poulbot"
    return Path(root) / "sequences"


def sources_digest(paths: Iterable[str | Path]) -> str:
    """SHA-256 over the files' names and bytes (a missing file counts as such, so adding it changes the key)."""
    digest = hashlib.sha256()
    for path in sorted(Path(p) for p in paths):
        digest.update(str(path).encode())
        digest.update(path.read_bytes() if path.is_file() else b"<missing>")
    return digest.hexdigest()


def cache_key(builder: str, arguments: dict, sources: Iterable[str | Path] = SOURCE_FILES) -> str:
    """A file name for `builder(**arguments)` built from `sources`: readable prefix, then a hash of it all."""
    text = json.dumps({"builder": builder, "arguments": arguments}, sort_keys=True, default=str)
    digest = hashlib.sha256((text + sources_digest(sources)).encode()).hexdigest()[:24]
    return f"{builder}-{digest}"


def save_sequence(sequence: Sequence, path: str | Path) -> None:
    """Every frame's arrays, concatenated per field with the per-frame lengths beside them (no pickles)."""
    arrays: dict[str, Any] = {"name": np.array(sequence.name), "gate_m": np.array(sequence.gate_m),
                                     "time_s": np.array([o.time_s for o in sequence.observations], dtype=float)}
    for prefix, frames, fields in (("observation", sequence.observations, _OBSERVATION_FIELDS),
                                   ("truth", sequence.truth, _TRUTH_FIELDS)):
        for name in fields:
            parts = [np.asarray(getattr(frame, name)) for frame in frames]
            arrays[f"{prefix}.{name}.lengths"] = np.array([len(p) for p in parts], dtype=np.int64)
            arrays[f"{prefix}.{name}"] = np.concatenate(parts) if parts else np.zeros(0)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial.npz")  # written whole, then renamed: no torn entry
    np.savez_compressed(partial, **arrays)
    partial.replace(path)


def _split(data, key: str) -> list[np.ndarray]:
    lengths = data[f"{key}.lengths"]
    return np.split(data[key], np.cumsum(lengths)[:-1]) if len(lengths) else []


def load_sequence(path: str | Path) -> Sequence:
    with np.load(Path(path), allow_pickle=False) as data:
        observations = [Observation(float(t), *parts) for t, *parts in
                        zip(data["time_s"], *(_split(data, f"observation.{n}") for n in _OBSERVATION_FIELDS))]
        truth = [TruthFrame(*parts) for parts in zip(*(_split(data, f"truth.{n}") for n in _TRUTH_FIELDS))]
        if len(truth) != len(observations):
            raise ValueError(f"{path}: {len(observations)} frames of observations but {len(truth)} of truth")
        return Sequence(str(data["name"]), observations, truth, float(data["gate_m"]))


def cached(builder: Callable[..., Sequence], data_files: Iterable[str | Path] = (), folder: Path | None = None,
           **arguments) -> Sequence:
    """`builder(**arguments)`, from the cache when the same builder, arguments, sources and data files built it
    before; else built and saved. A damaged entry is built again."""
    key = cache_key(f"{builder.__module__}.{builder.__name__}", arguments, [*SOURCE_FILES, *data_files])
    path = (folder or cache_folder()) / f"{key}.npz"
    if path.is_file():
        try:
            return load_sequence(path)
        except (OSError, ValueError, KeyError):
            path.unlink(missing_ok=True)
    sequence = builder(**arguments)
    save_sequence(sequence, path)
    return sequence
