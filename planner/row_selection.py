"""Row selection for the planner's QP: solve on the rows that can be active, check the rest.

The QP of eq. 22 has a fixed layout of R rows (every peer slot, obstacle slot and box face at
every sample time, and the derivative limits at every sample): about 1,170 rows for 6 free
variables at 15 peer slots. Most rows are disabled (an empty slot) or metres away from being
active, yet a dense solver pays for each of them in every iteration. `RowSelectingSolver`
solves on a working set W of rows (the caller's guess: rows whose slack at the previous plan is
small), then checks every row at the solution and adds the violated ones to W and re-solves
(constraint generation). It is exact:

- a solution of the QP on W that satisfies every row is optimal for the full QP (the full
  feasible set lies inside W's, and the point is feasible for it);
- W infeasible means the full QP is infeasible (a subset of its rows already has no solution);
  since solvers also report failure on feasible problems, a failed working set is re-solved
  with every row before the failure is reported.

Working sets are padded with disabled rows to a multiple of `bucket`, one backend object per
padded size (built once, then updated and warm started like the full-size one).
"""

from __future__ import annotations

import math
import time

import numpy as np

from planner.qp import QPResult, QPStatus, make_backend


class RowSelectingSolver:
    """A QP backend front end that solves on a working set of rows (see module docstring).

    `solve(H, g, C, l, u, keep)`: `keep` (R,) bool is the initial working set; rows with both
    bounds infinite are never passed on. Returns a `QPResult` for the full problem: `x` checked
    against every row (`primal_residual` over all rows), `z` zero on the rows left out, and
    `iterations` / `solve_time_s` summed over the rounds.
    """

    def __init__(self, backend: str, n: int, n_rows: int, bucket: int = 48,
                 max_rounds: int = 4, tol_abs: float = 1e-6, tol_rel: float = 1e-7) -> None:
        if bucket < 1:
            raise ValueError(f"bucket = {bucket}; allowed: an int >= 1")
        self.backend_name = backend
        self.n, self.n_rows, self.bucket = int(n), int(n_rows), int(bucket)
        self.max_rounds = int(max_rounds)
        self.tol_abs, self.tol_rel = float(tol_abs), float(tol_rel)
        self._backends: dict[int, object] = {}
        self.last_rounds = 0  # rounds of the last solve
        self.last_rows = 0  # working-set rows of the last solve's final round

    def reset(self) -> None:
        for backend in self._backends.values():
            backend.reset()

    def backend_for(self, size: int):
        """The backend for working sets padded to `size` rows (built on first use)."""
        backend = self._backends.get(size)
        if backend is None:
            backend = self._backends[size] = make_backend(self.backend_name, self.n, size)
        return backend

    def solve(self, H: np.ndarray, g: np.ndarray, C: np.ndarray, l: np.ndarray, u: np.ndarray,
              keep: np.ndarray, time_limit: float = math.inf) -> QPResult:
        """`time_limit` (s) bounds all rounds together: each round gets what is left, and a
        round that would start with nothing left ends the solve as TIME_LIMIT."""
        t0 = time.perf_counter()
        enabled = (l > -np.inf) | (u < np.inf)
        work = keep & enabled
        iterations = 0
        for round_ in range(1, self.max_rounds + 2):
            full = round_ > self.max_rounds  # the last resort: every enabled row
            idx = np.flatnonzero(enabled if full else work)
            k = len(idx)
            size = min(self.bucket * max(1, -(-k // self.bucket)), max(self.n_rows, 1))
            Cw = np.zeros((size, self.n))
            lw = np.full(size, -np.inf)
            uw = np.full(size, np.inf)
            Cw[:k], lw[:k], uw[:k] = C[idx], l[idx], u[idx]
            left = time_limit - (time.perf_counter() - t0)
            if left <= 0:
                return QPResult(None, QPStatus.TIME_LIMIT, iterations, time.perf_counter() - t0,
                                math.inf, math.inf, math.inf)
            res = self.backend_for(size).solve(H, g, Cw, lw, uw, time_limit=left)
            iterations += res.iterations
            self.last_rounds, self.last_rows = round_, k
            if res.status is not QPStatus.SOLVED or res.x is None:
                if full or k == int(enabled.sum()) or res.status is QPStatus.TIME_LIMIT:
                    res.iterations, res.solve_time_s = iterations, time.perf_counter() - t0
                    return res
                # A subset that is infeasible proves the whole infeasible, but solvers also
                # fail on feasible subsets (measured: proxsuite called 26 of 1,600 feasible
                # working sets infeasible, daqp broke down on 2): the full QP decides.
                work = enabled.copy()
                continue
            Cx = C @ res.x
            tol = self.tol_abs + self.tol_rel * float(np.abs(Cx[enabled]).max(initial=0.0))
            violated = enabled & ((Cx > u + tol) | (Cx < l - tol))
            if full or not violated.any():  # the backend checked the full round itself
                z = np.zeros(self.n_rows)
                if res.z is not None:
                    z[idx] = res.z[:k]
                over = np.maximum(Cx - u, l - Cx)
                primal = max(0.0, float(over[enabled].max(initial=0.0)))
                return QPResult(res.x, QPStatus.SOLVED, iterations, time.perf_counter() - t0,
                                primal, res.dual_residual, res.objective, z, res.y)
            work |= violated
        raise AssertionError("unreachable: the full round returns")
