"""The hard time bound of one decision (ours): a `Deadline` carried through `act`'s stages.

`QPPlanner.act` starts one `Deadline` per call from `DeadlineConfig`. The stages ask it what is
left: the solve passes `left() - tracker_reserve` to the backend as its time limit (daqp stops
at it; proxsuite, which has no clock, gets an iteration cap from its measured time per
iteration); the fallback ladder skips the relaxed re-solve when it no longer fits; the MPC
tracker gives way to the offset-point law. A backend call cannot be pre-empted, so the bound
is met by those limits, not by interrupting: `benchmarks/decision_time.py` measures the tail.

Events that changed a decision are recorded by name in `PlanStats.deadline`. With
`budget=inf` no event can happen and the plans do not depend on the clock.
"""

from __future__ import annotations

import math
import time

SOLVER_LIMIT = "solver_limit"  # a backend call stopped at its time or iteration cap
RELAXED_SKIPPED = "relaxed_skipped"  # the relaxed re-solve did not fit in what was left
TRACKER = "tracker"  # the MPC tracker skipped for the offset-point law
LATE = "late"  # the budget was spent when the action was returned


class Deadline:
    """`budget` s of wall time from `start` (a `time.perf_counter()` value); `reserve` s are
    kept back from the solves for what follows them (tracking, the plan's record)."""

    __slots__ = ("end", "reserve", "events")

    def __init__(self, start: float, budget: float, reserve: float = 0.0) -> None:
        self.end = start + budget
        self.reserve = reserve
        self.events: list[str] = []

    @property
    def bounded(self) -> bool:
        return math.isfinite(self.end)

    def left(self) -> float:
        """Seconds left (inf without a bound; negative when over)."""
        return self.end - time.perf_counter() if self.bounded else math.inf

    def for_solve(self) -> float:
        """The time limit for a solve started now: what is left less the reserve."""
        return self.left() - self.reserve if self.bounded else math.inf

    def note(self, event: str) -> None:
        if event not in self.events:
            self.events.append(event)

    def summary(self) -> str:
        """The events of this decision joined by '+', or 'none'."""
        return "+".join(self.events) if self.events else "none"


