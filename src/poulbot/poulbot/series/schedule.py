"""A test series file: the animals with their records, and the trials to run one after another.

    series:
      name: week_51
      date: 2026-12-21            # the day of the trials (default: today), for the chicks' ages
      pause_s: 60                 # between two trials (default 0); a trial may set its own
      backend: simulator          # simulator (the kinematic arena with the behaviour core) | launch (the graph)
      seed: 1                     # simulator: each trial's seed derives from it and the trial's number
      launch:                     # backend launch: the launch YAML per trial type (the lab's, or the MuJoCo sim's)
        individual: experiments/individual.launch.yaml
        leadership: experiments/leadership.launch.yaml
    chicks:
      - {id: C01, hatch_date: 2026-12-18, stimulus: red_ball, group: A}
      - {id: C02, hatch_date: 2026-12-18, stimulus: red_ball, group: A, sim_class: avoiding}
    trials:
      - {type: individual, chicks: [C01], duration_s: 300}
      - {type: individual, chicks: [C02], duration_s: 300, repeat: 2, parameters: {speed_mps: 0.06}}
      - {pause_s: 600}                                   # a longer pause here
      - {type: leadership, chicks: [C01, C02], duration_s: 900, parameters: {trials: 4}}

`type` is individual (the individual test: one chick) or leadership (the group test); `parameters` override
the experiment's (poulbot_behavior/config/experiments/). `sim_class` (imprinted, non_imprinted, avoiding) is
what a simulated chick is; a real chick's class is what the analysis finds. Errors name the file and the key.
"""
from __future__ import annotations

import datetime
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from poulbot.chicks import CLASS_CODES_BY_NAME

TRIAL_TYPES = {"individual": "individual_test", "leadership": "leadership_test"}  # type -> experiment file
BACKENDS = ("simulator", "launch")
CHICK_KEYS = {"id", "hatch_date", "stimulus", "group", "sim_class", "notes"}
TRIAL_KEYS = {"type", "chicks", "duration_s", "repeat", "parameters", "pause_s", "seed", "notes"}
SERIES_KEYS = {"name", "date", "pause_s", "backend", "seed", "launch", "dt_s", "track_breaks_per_min"}


class SeriesError(ValueError):
    """A series file that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class Chick:
    chick_id: str
    hatch_date: datetime.date | None = None
    stimulus: str = ""
    group: str = ""
    sim_class: str = ""
    notes: str = ""

    def age_days(self, on: datetime.date) -> int | None:
        return (on - self.hatch_date).days if self.hatch_date is not None else None

    def record(self, on: datetime.date) -> dict[str, Any]:
        """The chick's metadata columns on the day `on`."""
        age = self.age_days(on)
        return {"chick_id": self.chick_id, "hatch_date": self.hatch_date.isoformat() if self.hatch_date else "",
                "age_days": "" if age is None else age, "stimulus": self.stimulus, "group": self.group}


@dataclass(frozen=True)
class PlannedTrial:
    """One trial to run: the `entry`-th entry of the file, its `repetition`-th time."""

    number: int  # 1, 2, ... in the order they run
    entry: int
    repetition: int
    trial_type: str
    chicks: tuple[str, ...]
    duration_s: float
    parameters: dict[str, Any]
    pause_before_s: float
    seed: int

    @property
    def key(self) -> str:
        """The trial's folder name: its number, type and chicks."""
        return f"{self.number:03d}_{self.trial_type}_{'-'.join(self.chicks)}"

    def fingerprint(self) -> str:
        """What the trial is, so that a resumed series can tell an edited trial from the one it ran."""
        text = json.dumps([self.trial_type, self.chicks, self.duration_s, self.parameters, self.seed], sort_keys=True,
                          default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass
class Series:
    path: str
    name: str
    date: datetime.date
    backend: str
    seed: int
    chicks: dict[str, Chick]
    trials: list[PlannedTrial]
    launch: dict[str, str] = field(default_factory=dict)
    dt_s: float = 0.2
    track_breaks_per_min: float = 1.0

    @classmethod
    def load(cls, path: str | Path) -> "Series":
        from poulbot.yaml_files import read_yaml

        return parse_series(read_yaml(path, SeriesError, "series"), str(path))


def _fail(where: str, what: str) -> SeriesError:
    return SeriesError(f"{where}: {what}")


def _number(value: Any, where: str, minimum: float = 0.0) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= minimum:
        raise _fail(where, f"expected a number >= {minimum:g}, got {value!r}")
    return float(value)


def _date(value: Any, where: str) -> datetime.date:
    if isinstance(value, datetime.date):
        return value
    try:
        return datetime.date.fromisoformat(str(value))
    except ValueError:
        raise _fail(where, f"expected a date YYYY-MM-DD, got {value!r}") from None


def _mapping(value: Any, where: str, known: set[str]) -> dict:
    if not isinstance(value, dict):
        raise _fail(where, f"expected a mapping with keys {sorted(known)}")
    unknown = set(value) - known
    if unknown:
        raise _fail(where, f"unknown keys {sorted(map(str, unknown))}; known: {', '.join(sorted(known))}")
    return value


def parse_chicks(raw: Any, path: str) -> dict[str, Chick]:
    if not isinstance(raw, list) or not raw:
        raise _fail(f"{path}: chicks", "expected a list of chicks, e.g. - {id: C01, hatch_date: 2026-12-18}")
    chicks: dict[str, Chick] = {}
    first: dict[str, int] = {}
    for index, entry in enumerate(raw):
        where = f"{path}: chicks[{index}]"
        entry = _mapping(entry, where, CHICK_KEYS)
        if entry.get("id") in (None, ""):
            raise _fail(where, "missing 'id'")
        chick_id = str(entry["id"])
        if chick_id in chicks:
            raise _fail(f"{where}.id", f"chick {chick_id!r} is listed twice (also chicks[{first[chick_id]}]): "
                                       f"one record per animal")
        sim_class = str(entry.get("sim_class", ""))
        if sim_class and sim_class not in CLASS_CODES_BY_NAME:
            raise _fail(f"{where}.sim_class", f"{sim_class!r}: one of {', '.join(CLASS_CODES_BY_NAME)}")
        hatch = _date(entry["hatch_date"], f"{where}.hatch_date") if entry.get("hatch_date") is not None else None
        chicks[chick_id] = Chick(chick_id, hatch, str(entry.get("stimulus", "")), str(entry.get("group", "")),
                                 sim_class, str(entry.get("notes", "")))
        first[chick_id] = index
    return chicks


def _trial_chicks(entry: dict, where: str, chicks: dict[str, Chick], trial_type: str) -> tuple[str, ...]:
    listed = entry.get("chicks")
    if not isinstance(listed, list) or not listed:
        raise _fail(f"{where}.chicks", "expected a list of chick ids from `chicks`")
    names = tuple(str(c) for c in listed)
    for name in names:
        if name not in chicks:
            raise _fail(f"{where}.chicks", f"unknown chick {name!r}; the chicks are {', '.join(chicks)}")
    if len(set(names)) != len(names):
        raise _fail(f"{where}.chicks", f"a chick is listed twice in one trial: {list(names)}")
    if trial_type == "individual" and len(names) != 1:
        raise _fail(f"{where}.chicks", f"an individual test is one chick, got {len(names)}")
    return names


def parse_trials(raw: Any, path: str, chicks: dict[str, Chick], pause_s: float, seed: int) -> list[PlannedTrial]:
    if not isinstance(raw, list) or not raw:
        raise _fail(f"{path}: trials", "expected a list of trials, e.g. - {type: individual, chicks: [C01]}")
    planned: list[PlannedTrial] = []
    pending_pause = 0.0
    for index, entry in enumerate(raw):
        where = f"{path}: trials[{index}]"
        entry = _mapping(entry, where, TRIAL_KEYS)
        if set(entry) <= {"pause_s", "notes"} and "pause_s" in entry:  # a pause entry
            pending_pause += _number(entry["pause_s"], f"{where}.pause_s")
            continue
        if "type" not in entry:
            raise _fail(f"{where}.type", f"missing trial type: one of {', '.join(TRIAL_TYPES)} "
                                         f"(or an entry with only pause_s)")
        trial_type = str(entry["type"])
        if trial_type not in TRIAL_TYPES:
            raise _fail(f"{where}.type", f"unknown trial type {trial_type!r}: one of {', '.join(TRIAL_TYPES)}")
        names = _trial_chicks(entry, where, chicks, trial_type)
        if "duration_s" not in entry:
            raise _fail(f"{where}.duration_s", "missing: how long the trial lasts, in seconds")
        duration = _number(entry["duration_s"], f"{where}.duration_s", 1.0)
        repeat = int(_number(entry.get("repeat", 1), f"{where}.repeat", 1.0))
        parameters = entry.get("parameters", {}) or {}
        if not isinstance(parameters, dict):
            raise _fail(f"{where}.parameters", "expected a mapping of experiment parameters")
        own_pause = _number(entry.get("pause_s", pause_s), f"{where}.pause_s")
        for repetition in range(1, repeat + 1):
            number = len(planned) + 1
            trial_seed = int(entry.get("seed", seed * 1000 + number))
            pause = 0.0 if not planned else (pending_pause if pending_pause else own_pause)
            planned.append(PlannedTrial(number, index, repetition, trial_type, names, duration, dict(parameters),
                                        pause, trial_seed))
            pending_pause = 0.0
    if not planned:
        raise _fail(f"{path}: trials", "only pauses: no trial to run")
    return planned


def parse_series(document: Any, path: str) -> Series:
    document = _mapping(document, path, {"series", "chicks", "trials"})
    for key in ("chicks", "trials"):
        if key not in document:
            raise _fail(f"{path}: {key}", "missing")
    head = _mapping(document.get("series") or {}, f"{path}: series", SERIES_KEYS)
    backend = str(head.get("backend", "simulator"))
    if backend not in BACKENDS:
        raise _fail(f"{path}: series.backend", f"{backend!r}: one of {', '.join(BACKENDS)}")
    launch = head.get("launch") or {}
    if not isinstance(launch, dict) or set(launch) - set(TRIAL_TYPES):
        raise _fail(f"{path}: series.launch", f"expected a mapping of trial type ({', '.join(TRIAL_TYPES)}) to a "
                                              f"launch YAML")
    seed = int(_number(head.get("seed", 1), f"{path}: series.seed"))
    chicks = parse_chicks(document["chicks"], path)
    pause_s = _number(head.get("pause_s", 0.0), f"{path}: series.pause_s")
    trials = parse_trials(document["trials"], path, chicks, pause_s, seed)
    if backend == "launch":
        for trial in trials:
            if trial.trial_type not in launch:
                raise _fail(f"{path}: series.launch.{trial.trial_type}",
                            f"backend launch needs a launch YAML for the {trial.trial_type} trials")
    date = _date(head["date"], f"{path}: series.date") if "date" in head else datetime.date.today()
    return Series(path, str(head.get("name", Path(path).stem)), date, backend, seed, chicks, trials,
                  {k: str(v) for k, v in launch.items()}, _number(head.get("dt_s", 0.2), f"{path}: series.dt_s", 0.01),
                  _number(head.get("track_breaks_per_min", 1.0), f"{path}: series.track_breaks_per_min"))
