"""Time sanity for stamped inputs: how old is what a node knows, whatever the stamps say.

One `StampedInput` per input stream (a topic the node's safety depends on). Each received message's stamp is
judged against the node's clock at reception (`accept(stamp_s, now_s)`):

- refused, and the reason returned (the node counts it, e.g. with `health_of(node).refuse`):
  a stamp that is not a number or negative ("stamp not a time"), a stamp more than `future_tolerance_s` ahead of
  the node's clock ("stamp in the future": DDS latency and clock skew between two machines stay well below the
  tolerance; anything beyond is a wrong clock), and a stamp more than `future_tolerance_s` before the last
  accepted one ("stamp jumps backwards": the sender's clock went back);
- accepted otherwise; a zero stamp is a message nobody stamped: accepted, and its age is its reception age.

The age (`age_s(now_s)`) is that of the last ACCEPTED message:

    age = max(now - received, now - stamp)       (+inf before the first accepted message)

`now - received` is measured on the node's clock alone, so no stamp can make data look fresher than the time
since it arrived (and it is never below 0); `now - stamp` adds the latency the stamp reveals (a lagging
tracker's old frames are old), and it can only add, since a refused stamp is never kept. A refused message
leaves the age as it was: it keeps growing from the last good one, so a stale stop holds under any stamps.

The node's own clock may run on sim time (/clock) and jump back (a simulator restarted, a bag looping): when
`now` goes back past the last reception, what was known belongs to another timeline and is forgotten (age
+inf until the next accepted message). Before the clock runs (sim time not yet received: now = 0) no stamp can
be judged: such messages are refused ("no clock yet")."""
from __future__ import annotations

import math
from dataclasses import dataclass

from poulbot.tooling.stamps import NS_PER_S, stamp_to_s

FUTURE_TOLERANCE_S = 0.2
# Refusal kinds (also the keys of the counts in /diagnostics).
NOT_A_TIME = "stamp not a time"
IN_THE_FUTURE = "stamp in the future"
BACKWARDS = "stamp jumps backwards"
NO_CLOCK = "no clock yet"
MALFORMED = "malformed stamp"


@dataclass(frozen=True)
class Refusal:
    kind: str
    detail: str


def stamp_seconds(stamp) -> float | Refusal:
    """Seconds of a builtin_interfaces/Time (or anything with sec and nanosec), or a Refusal when its nanoseconds
    are not within a second (a malformed stamp)."""
    nanosec = int(stamp.nanosec)
    if not 0 <= nanosec < NS_PER_S:
        return Refusal(MALFORMED, f"nanosec {nanosec} is not within 0..999999999")
    return stamp_to_s(stamp)


class StampedInput:
    """The freshness of one input stream, judged on the receiving node's clock (seconds, any epoch)."""

    def __init__(self, name: str, future_tolerance_s: float = FUTURE_TOLERANCE_S):
        if not (math.isfinite(future_tolerance_s) and future_tolerance_s >= 0):
            raise ValueError(f"{name}: future_tolerance_s must be a finite number of seconds >= 0, got "
                             f"{future_tolerance_s!r}")
        self.name = name
        self.future_tolerance_s = float(future_tolerance_s)
        self.received_s: float | None = None   # node clock at the last accepted message
        self.stamp_s: float | None = None      # its stamp (None: unstamped)
        self._latest_stamp_s: float | None = None  # the newest stamp accepted (for backward jumps)

    def forget(self) -> None:
        self.received_s = self.stamp_s = self._latest_stamp_s = None

    def _clock_went_back(self, now_s: float) -> bool:
        if self.received_s is not None and now_s < self.received_s:
            self.forget()
            return True
        return False

    def accept(self, stamp_s: float, now_s: float) -> Refusal | None:
        """Judge a message received at `now_s` (node clock) stamped `stamp_s`; None if accepted (then it is the
        last accepted message), else why it is refused."""
        now_s = float(now_s)
        if not math.isfinite(now_s) or now_s <= 0.0:
            return Refusal(NO_CLOCK, f"{self.name}: the node's clock does not run yet (now = {now_s!r} s): "
                                     f"waiting for /clock under use_sim_time?")
        self._clock_went_back(now_s)
        try:
            stamp_s = float(stamp_s)
        except (TypeError, ValueError, OverflowError):
            return Refusal(NOT_A_TIME, f"{self.name}: stamp {stamp_s!r} is not a number of seconds")
        if not math.isfinite(stamp_s) or stamp_s < 0.0:
            return Refusal(NOT_A_TIME, f"{self.name}: stamp {stamp_s!r} s is not a time")
        if stamp_s == 0.0:  # nobody stamped it: only its reception tells its age
            self.received_s, self.stamp_s = now_s, None
            return None
        if stamp_s > now_s + self.future_tolerance_s:
            return Refusal(IN_THE_FUTURE, f"{self.name}: stamped {stamp_s - now_s:.3f} s ahead of this node's clock "
                                          f"(tolerance {self.future_tolerance_s:g} s, future_stamp_tolerance_s): "
                                          f"check the sender's clock (NTP) or use_sim_time on both")
        if self._latest_stamp_s is not None and stamp_s < self._latest_stamp_s - self.future_tolerance_s:
            return Refusal(BACKWARDS, f"{self.name}: stamped {self._latest_stamp_s - stamp_s:.3f} s before the "
                                      f"last accepted message (tolerance {self.future_tolerance_s:g} s): the "
                                      f"sender's clock went back")
        self.received_s, self.stamp_s = now_s, stamp_s
        self._latest_stamp_s = stamp_s if self._latest_stamp_s is None else max(self._latest_stamp_s, stamp_s)
        return None

    def age_s(self, now_s: float) -> float:
        """Age of the last accepted message at `now_s` (node clock): +inf if none (or forgotten), never below 0,
        never below the time since it was received."""
        now_s = float(now_s)
        if not math.isfinite(now_s):
            return math.inf
        if self._clock_went_back(now_s) or self.received_s is None:
            return math.inf
        age = now_s - self.received_s
        if self.stamp_s is not None:
            age = max(age, now_s - self.stamp_s)
        return max(age, 0.0)
