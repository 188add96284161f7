"""The web monitor's model, without ROS: what the page shows of the arena in one frame (walls, robots with pose,
heading, LED colours and status, chicks with id and a short trail, the group's centre and dispersion, the
experiment's phase and trial count, the latest events), encoded as one JSON message per camera frame.

The node feeds it plain values converted from the messages; the page draws whatever the latest frame says, so
a page that missed frames is never behind."""
from __future__ import annotations

import collections
import json
import math
from dataclasses import asdict, dataclass, field
from typing import Iterable, Sequence

from poulbot.arena import Arena

FRAME_TYPE = "frame"


def _finite(value: float, digits: int = 4) -> float | None:
    """JSON has no NaN: unknown values travel as null. Rounded to what the page can show (0.1 mm)."""
    value = float(value)
    return round(value, digits) if math.isfinite(value) else None


@dataclass
class ChickView:
    id: int
    x_m: float
    y_m: float
    status: str = "confirmed"  # tentative | confirmed | coasting | lost


@dataclass
class RobotView:
    robot_id: str
    x_m: float = math.nan
    y_m: float = math.nan
    heading_rad: float = math.nan
    pose_ok: bool = False  # its markers gave a pose in the latest frame
    led_colors: list[str] = field(default_factory=list)  # "#rrggbb", ring after ring, LED 0 forward
    led_intensity: float = 0.0
    led_blink_period_s: float = 0.0
    led_pattern: str = ""
    link: str = "unknown"  # unknown | connected | lost | simulated
    battery_voltage_v: float = math.nan
    battery_fraction: float = math.nan  # 0..1
    behavior: str = ""
    motors_enabled: bool = True

    def as_json(self) -> dict:
        view = asdict(self)
        for name in ("x_m", "y_m", "heading_rad", "led_intensity", "led_blink_period_s", "battery_voltage_v",
                     "battery_fraction"):
            view[name] = _finite(view[name])
        return view


@dataclass
class GroupView:
    count: int = 0
    centre_x_m: float = math.nan
    centre_y_m: float = math.nan
    dispersion_m: float = math.nan
    max_distance_to_centre_m: float = math.nan

    def as_json(self) -> dict:
        known = self.count > 0 and math.isfinite(self.centre_x_m) and math.isfinite(self.centre_y_m)
        return {"count": int(self.count),
                "centre_m": [_finite(self.centre_x_m), _finite(self.centre_y_m)] if known else None,
                "dispersion_m": _finite(self.dispersion_m), "max_distance_to_centre_m":
                    _finite(self.max_distance_to_centre_m)}


@dataclass
class BehaviorView:
    robot_id: str = ""
    experiment: str = ""
    phase: str = ""
    active_primitive: str = ""
    trial: int = 0
    trials_total: int = 0  # 0 = unbounded
    running: bool = False
    safety_stop: bool = False
    safety_reason: str = ""
    robot_group_distance_m: float = math.nan

    def as_json(self) -> dict:
        view = asdict(self)
        view["robot_group_distance_m"] = _finite(self.robot_group_distance_m)
        return view


@dataclass
class EventView:
    time_s: float
    kind: str  # e.g. "session_start", "behavior_change", "pause"
    description: str
    robot_id: str = ""
    trial: int = 0

    def as_json(self) -> dict:
        view = asdict(self)
        view["time_s"] = _finite(self.time_s, 3)
        return view


def rgb_hex(r: float, g: float, b: float) -> str:
    """"#rrggbb" of a colour in 0..1 (clipped; NaN is black)."""
    def byte(value: float) -> int:
        return 0 if not math.isfinite(value) else int(round(min(max(value, 0.0), 1.0) * 255))
    return f"#{byte(r):02x}{byte(g):02x}{byte(b):02x}"


def arena_walls(arena: Arena) -> list[list[list[float]]]:
    """The four walls as segments [[x0, y0], [x1, y1]], counter-clockwise from corner A."""
    s = float(arena.size_m)
    corners = [[0.0, 0.0], [s, 0.0], [s, s], [0.0, s]]
    return [[corners[i], corners[(i + 1) % 4]] for i in range(4)]


class ArenaMonitor:
    """The latest known state of the arena, and each chick's short trail.

    `trail_length` positions are kept per chick (one per tracked frame); a chick absent from the tracks for
    `forget_after_frames` frames loses its trail, so that the page does not draw tracks that ended long ago."""

    def __init__(self, arena: Arena | None = None, trail_length: int = 20, event_count: int = 20,
                 forget_after_frames: int = 50):
        if trail_length < 1 or event_count < 1 or forget_after_frames < 1:
            raise ValueError("trail_length, event_count and forget_after_frames must be at least 1")
        self.arena = arena or Arena()
        self.trail_length = trail_length
        self.forget_after_frames = forget_after_frames
        self.frame_number = 0
        self.stamp_s = math.nan
        self.chicks: list[ChickView] = []
        self.trails: dict[int, collections.deque] = {}
        self._last_seen: dict[int, int] = {}
        self._frames_seen = 0
        self.robots: dict[str, RobotView] = {}
        self.group = GroupView()
        self.behavior = BehaviorView()  # the latest status of any behaviour node (the panel's, with one robot)
        self.behaviors: dict[str, BehaviorView] = {}  # robot id -> its behaviour node's latest status
        self.events: collections.deque[EventView] = collections.deque(maxlen=event_count)
        self.events_total = 0
        self.sequence = 0

    # --- updates -----------------------------------------------------------------------------------------------
    def update_chicks(self, frame_number: int, stamp_s: float, chicks: Iterable[ChickView]) -> None:
        self._frames_seen += 1
        self.frame_number, self.stamp_s = int(frame_number), float(stamp_s)
        self.chicks = [c for c in chicks if math.isfinite(c.x_m) and math.isfinite(c.y_m)]
        for chick in self.chicks:
            trail = self.trails.setdefault(chick.id, collections.deque(maxlen=self.trail_length))
            trail.append((chick.x_m, chick.y_m))
            self._last_seen[chick.id] = self._frames_seen
        for chick_id in [i for i, seen in self._last_seen.items()
                         if self._frames_seen - seen >= self.forget_after_frames]:
            del self._last_seen[chick_id], self.trails[chick_id]

    def robot(self, robot_id: str) -> RobotView:
        return self.robots.setdefault(robot_id, RobotView(robot_id))

    def update_robot_pose(self, robot_id: str, pose: Sequence[float] | None) -> None:
        """(x, y, heading) from the latest detection; None when its markers gave no pose (the last one stays
        shown, marked as not current)."""
        robot = self.robot(robot_id)
        if pose is None:
            robot.pose_ok = False
        else:
            robot.x_m, robot.y_m, robot.heading_rad = (float(v) for v in pose)
            robot.pose_ok = True

    def update_robot(self, robot_id: str, **fields) -> None:
        """Status fields of one robot (link, battery, behaviour, LEDs: RobotView's field names)."""
        robot = self.robot(robot_id)
        for name, value in fields.items():
            if name not in RobotView.__dataclass_fields__ or name == "robot_id":
                raise AttributeError(f"RobotView has no field '{name}'")
            setattr(robot, name, value)

    def update_group(self, group: GroupView) -> None:
        self.group = group

    def update_behavior(self, behavior: BehaviorView) -> None:
        """A behaviour node's status: several robots (one node each, in its namespace) are kept apart."""
        self.behavior = behavior
        self.behaviors[behavior.robot_id] = behavior

    def add_event(self, event: EventView) -> None:
        self.events.append(event)
        self.events_total += 1

    # --- the frame ---------------------------------------------------------------------------------------------
    def snapshot(self) -> dict:
        self.sequence += 1
        return {
            "type": FRAME_TYPE,
            "sequence": self.sequence,
            "frame_number": self.frame_number,
            "stamp_s": _finite(self.stamp_s, 3),
            "arena": {"size_m": self.arena.size_m, "wall_height_m": self.arena.wall_height_m,
                      "walls": arena_walls(self.arena)},
            "robots": [robot.as_json() for robot in self.robots.values()],
            "chicks": [{"id": int(c.id), "x_m": _finite(c.x_m), "y_m": _finite(c.y_m), "status": c.status,
                        "trail": [[_finite(x), _finite(y)] for x, y in self.trails.get(c.id, ())]}
                       for c in self.chicks],
            "group": self.group.as_json(),
            "behavior": self.behavior.as_json(),
            "behaviors": [view.as_json() for _, view in sorted(self.behaviors.items())],
            "events": [event.as_json() for event in reversed(self.events)],  # newest first
            "events_total": self.events_total,
        }

    def encode_frame(self) -> str:
        return json.dumps(self.snapshot(), separators=(",", ":"), allow_nan=False)
