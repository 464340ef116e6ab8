"""Stage 6: solve eq. 22 and, when that fails, walk the fallback ladder.

Both solvers take the same arguments (the QP and the previous plan) and return a `SolveRecord`;
they solve in the null space of the equality rows (`NullSpace`) and hand back coefficients D.
`FullRowsSolver` passes every row to the backend; `SelectedRowsSolver` starts from the rows that
can be active at the previous plan and adds violated ones (exact, `planner.row_selection`).

The ladder (`FallbackLadder`): the QP's solution; else, when the regions have sliding planes,
the QP on the static ones (a robot its followers' planes would push into a wall or a leader
gives way instead of braking); else the previous plan for at most
`hold_time` (with `check_previous` only while it still lies in this cycle's regions); else the QP
with relaxed derivative limits (the paper's two steps); else none — the tracker brakes (ours).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Literal, Protocol

import numpy as np

from planner.config import FallbackConfig, SolverConfig
from planner.deadline import RELAXED_SKIPPED, SOLVER_LIMIT, Deadline
from planner.observation import EgoObservation
from planner.problem import QP, NullSpace, QPBuilder
from planner.qp import QPResult, QPStatus, make_backend
from planner.regions import Regions
from planner.row_selection import RowSelectingSolver

Fallback = Literal["none", "static", "previous", "relaxed", "brake"]


@dataclass(frozen=True)
class SolveRecord:
    """One backend call: its result (x as coefficients D) and the rows passed to the backend
    (all enabled rows, or the final working set with row selection)."""

    result: QPResult
    rows: int

    @property
    def coeffs(self) -> np.ndarray | None:
        """The solution if it is one: SOLVED (residuals checked by the backend) and finite."""
        res = self.result
        if res.status is QPStatus.SOLVED and res.x is not None and np.isfinite(res.x).all():
            return res.x
        return None


class TrajectorySolver(Protocol):
    def solve(self, qp: QP, prev: np.ndarray | None,
              time_limit: float = math.inf) -> SolveRecord: ...

    def reset(self) -> None: ...


class _NullSpaceSolver:
    def __init__(self, nullspace: NullSpace) -> None:
        self.nullspace = nullspace

    def _lifted(self, res: QPResult, d_p: np.ndarray) -> QPResult:
        if res.x is None:
            return res
        return replace(res, x=self.nullspace.lift(res.x, d_p))


class FullRowsSolver(_NullSpaceSolver):
    """Every row to the backend (proxsuite or daqp, built once, warm started)."""

    def __init__(self, backend: str, nullspace: NullSpace, num_rows: int) -> None:
        super().__init__(nullspace)
        self.backend = make_backend(backend, nullspace.nz, num_rows)

    def reset(self) -> None:
        self.backend.reset()

    def solve(self, qp: QP, prev: np.ndarray | None,
              time_limit: float = math.inf) -> SolveRecord:
        red, d_p = self.nullspace.reduce(qp)
        res = self.backend.solve(red.H, red.g, red.C, red.l, red.u, time_limit=time_limit)
        return SolveRecord(self._lifted(res, d_p), qp.enabled_rows)


class SelectedRowsSolver(_NullSpaceSolver):
    """Row selection: the initial working set is every row without a previous plan; else the
    one-sided rows with slack below `row_keep_distance` at the previous plan, two-sided rows
    beyond half their range, and equalities."""

    def __init__(self, backend: str, nullspace: NullSpace, num_rows: int,
                 keep_distance: float) -> None:
        super().__init__(nullspace)
        self.backend = RowSelectingSolver(backend, nullspace.nz, num_rows)
        self.keep_distance = keep_distance

    def reset(self) -> None:
        self.backend.reset()

    def working_set(self, qp: QP, prev: np.ndarray | None) -> np.ndarray:
        if prev is None:
            return np.ones(len(qp.l), dtype=bool)
        with np.errstate(invalid="ignore"):
            Cx = qp.C @ prev
            slack = np.minimum(qp.u - Cx, Cx - qp.l)
            two_sided = np.isfinite(qp.l) & np.isfinite(qp.u)
            margin = np.where(two_sided, 0.25 * (qp.u - qp.l), self.keep_distance)
            return (slack < margin) | (two_sided & (qp.u <= qp.l))

    def solve(self, qp: QP, prev: np.ndarray | None,
              time_limit: float = math.inf) -> SolveRecord:
        red, d_p = self.nullspace.reduce(qp)
        res = self.backend.solve(red.H, red.g, red.C, red.l, red.u, self.working_set(qp, prev),
                                 time_limit=time_limit)
        return SolveRecord(self._lifted(res, d_p), self.backend.last_rows)


def make_solver(config: SolverConfig, nullspace: NullSpace, num_rows: int) -> TrajectorySolver:
    if config.row_selection:
        return SelectedRowsSolver(config.backend, nullspace, num_rows, config.row_keep_distance)
    return FullRowsSolver(config.backend, nullspace, num_rows)


@dataclass(frozen=True)
class Solution:
    """The ladder's outcome: coefficients (None: brake), the rung, every backend call and the
    regions of the last rung tried (the static ones from the 'static' rung on)."""

    coeffs: np.ndarray | None
    fallback: Fallback
    attempts: tuple[SolveRecord, ...]
    regions: Regions


class FallbackLadder:
    """QP, previous plan, relaxed limits, brake (see the module docstring)."""

    def __init__(self, config: FallbackConfig, solver: TrajectorySolver, builder: QPBuilder,
                 ts: np.ndarray) -> None:
        self.cfg, self.solver, self.builder, self.ts = config, solver, builder, ts
        self.check_previous = config.check_previous

    def inside(self, coeffs: np.ndarray, regions: Regions) -> bool:
        """Whether a trajectory keeps every sample inside its polytope."""
        pts = self.builder.basis.evaluate(coeffs, self.ts)
        return bool(np.all(np.einsum("sfa,sa->sf", regions.A, pts) <= regions.b + 1e-6))

    def _timed(self, qp: QP, prev: np.ndarray | None,
               deadline: Deadline) -> tuple[SolveRecord, float]:
        """One backend call with what is left of the budget, its wall time, and the deadline
        told when the solver stopped at its limit."""
        t0 = time.perf_counter()
        record = self.solver.solve(qp, prev, deadline.for_solve())
        cost = time.perf_counter() - t0
        if record.result.status is QPStatus.TIME_LIMIT:
            deadline.note(SOLVER_LIMIT)
        return record, cost

    def solve(self, qp: QP, ego: EgoObservation, regions: Regions, prev: np.ndarray | None,
              prev_time: float | None, deadline: Deadline) -> Solution:
        """`prev` is the last accepted plan shifted to now, accepted at `prev_time`. Each solve
        gets `deadline.for_solve()` as its time limit; a re-solve (static, relaxed) is skipped
        when less is left than the solve before it took."""
        first, cost = self._timed(qp, prev, deadline)
        if first.coeffs is not None:
            return Solution(first.coeffs, "none", (first,), regions)
        attempts: tuple[SolveRecord, ...] = (first,)
        if regions.static is not None and deadline.for_solve() >= cost:
            regions = regions.static
            qp = self.builder.with_rows(qp, ego, regions)
            static, cost = self._timed(qp, prev, deadline)
            attempts = (first, static)
            if static.coeffs is not None:
                return Solution(static.coeffs, "static", attempts, regions)
        # observation times are float32, hence the 1e-4 s slack on hold_time
        if prev is not None and prev_time is not None and \
                ego.time - prev_time <= self.cfg.hold_time + 1e-4 and \
                (not self.check_previous or self.inside(prev, regions)):
            return Solution(prev, "previous", attempts, regions)
        if deadline.for_solve() < cost:
            deadline.note(RELAXED_SKIPPED)
            return Solution(None, "brake", attempts, regions)
        relaxed, _ = self._timed(
            self.builder.with_rows(qp, ego, regions, self.cfg.relax_factor), prev, deadline)
        attempts = attempts + (relaxed,)
        if relaxed.coeffs is not None:
            return Solution(relaxed.coeffs, "relaxed", attempts, regions)
        return Solution(None, "brake", attempts, regions)
