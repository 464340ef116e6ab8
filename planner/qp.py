"""QP solver backends for the planner's trajectory QP (paper eq. 22).

Convention (qpsolvers / pink math names)::

    minimise    1/2 x^T H x + g^T x
    subject to  l <= C x <= u          (inequality rows; l == u is an equality row,
                                        a disabled row has l = -inf, u = +inf)
                A x = b                (optional dedicated equality rows, n_eq of them)

Each backend is built ONCE per robot with fixed sizes (``n`` variables, ``n_rows`` rows of ``C``,
``n_eq`` rows of ``A``), then updated and warm-started from the previous result at every planning
step (25 Hz). A solve never raises on numerical trouble: infeasibility, iteration limits, NaN
input or a solver exception come back as a :class:`QPStatus`. ``SOLVED`` means more than "the
solver said so": the backend recomputes the primal residual ``max(0, Cx - u, l - Cx, |Ax - b|)``
and the KKT residual (stationarity ``||Hx + g + C^T z + A^T y||_inf`` and complementarity of the
multipliers with the row slacks) itself, and reports ``SOLVED`` only when both pass the check
tolerance. Wrong shapes are misuse and raise ``ValueError``.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BACKENDS",
    "DaqpBackend",
    "ProxsuiteBackend",
    "QPResult",
    "QPStatus",
    "make_backend",
]


class QPStatus(enum.Enum):
    """Outcome of one QP solve."""

    SOLVED = "solved"  # x passed the backend's own primal and KKT residual check
    INACCURATE = "inaccurate"  # the solver stopped, but x failed the residual check
    INFEASIBLE = "infeasible"  # primal infeasible (certified by the solver, or l > u on a row)
    UNBOUNDED = "unbounded"  # dual infeasible: the objective is unbounded below on the rows
    MAX_ITER = "max_iter"  # iteration limit reached and x failed the residual check
    TIME_LIMIT = "time_limit"  # stopped at the caller's time limit (see `planner.deadline`)
    NUMERICAL_ERROR = "numerical_error"  # NaN/inf input, solver exception or breakdown


@dataclass
class QPResult:
    """One solve. ``x`` is a solution only when ``status`` is SOLVED.

    For INACCURATE, MAX_ITER and TIME_LIMIT ``x`` is the solver's last iterate or None (for
    diagnostics or a fallback that checks it); for INFEASIBLE, UNBOUNDED and NUMERICAL_ERROR
    ``x`` is None.
    Residuals are absolute, in the units of the unscaled problem (inf when not computed).
    """

    x: np.ndarray | None
    status: QPStatus
    iterations: int
    solve_time_s: float
    primal_residual: float
    dual_residual: float
    objective: float
    z: np.ndarray | None = None  # multipliers of the C rows (> 0: upper bound active)
    y: np.ndarray | None = None  # multipliers of the A rows

    @property
    def ok(self) -> bool:
        """True when ``x`` is a checked solution."""
        return self.status is QPStatus.SOLVED


class _Checker:
    """Shared input validation and residual check; buffers allocated once."""

    def __init__(self, n: int, n_rows: int, n_eq: int, check_abs: float, check_rel: float):
        if n < 1 or n_rows < 0 or n_eq < 0:
            raise ValueError(f"need n >= 1, n_rows >= 0, n_eq >= 0; got {n}, {n_rows}, {n_eq}")
        self.n, self.n_rows, self.n_eq = int(n), int(n_rows), int(n_eq)
        self.check_abs = float(check_abs)
        self.check_rel = float(check_rel)
        self._R = np.empty(self.n_rows + self.n_eq)  # [Cx; Ax]
        self._V = np.empty(self.n_rows + self.n_eq)  # row violations
        self._tu = np.empty(self.n_rows)
        self._tl = np.empty(self.n_rows)
        self._G = np.empty((4, self.n))  # Hx, g, C^T z, A^T y
        self._empty_A = np.zeros((0, self.n))
        self._empty_b = np.zeros(0)

    def prepare(self, H, g, C, l, u, A, b):
        """Return float64 arrays, or raise ValueError on wrong shapes."""
        n, m, me = self.n, self.n_rows, self.n_eq
        H = np.asarray(H, dtype=np.float64)
        g = np.asarray(g, dtype=np.float64)
        if m:
            C = np.asarray(C, dtype=np.float64)
            l = np.asarray(l, dtype=np.float64)
            u = np.asarray(u, dtype=np.float64)
        else:
            C = np.zeros((0, n)) if C is None else np.asarray(C, dtype=np.float64)
            l = np.zeros(0) if l is None else np.asarray(l, dtype=np.float64)
            u = np.zeros(0) if u is None else np.asarray(u, dtype=np.float64)
        if me:
            if A is None or b is None:
                raise ValueError(f"backend built with n_eq={me} equality rows: A and b are needed")
            A = np.asarray(A, dtype=np.float64)
            b = np.asarray(b, dtype=np.float64)
        else:
            if A is not None and np.size(A):
                raise ValueError("backend built with n_eq=0: pass equalities as rows of C, l == u")
            A, b = self._empty_A, self._empty_b
        shapes = {
            "H": (H.shape, (n, n)),
            "g": (g.shape, (n,)),
            "C": (C.shape, (m, n)),
            "l": (l.shape, (m,)),
            "u": (u.shape, (m,)),
            "A": (A.shape, (me, n)),
            "b": (b.shape, (me,)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"{name} has shape {got}, expected {want}")
        return H, g, C, l, u, A, b

    @staticmethod
    def bad_numbers(H, g, C, l, u, A, b) -> bool:
        """NaN anywhere, or inf where only finite values make sense."""
        if not (np.isfinite(H).all() and np.isfinite(g).all() and np.isfinite(C).all()):
            return True
        if not (np.isfinite(A).all() and np.isfinite(b).all()):
            return True
        return bool(np.isnan(l).any() or np.isnan(u).any())

    def residuals(self, H, g, C, l, u, A, b, x, z, y) -> tuple[float, float, float, bool]:
        """(primal, dual, objective, passes) for (x, z, y); residuals are absolute.

        primal = max(0, Cx - u, l - Cx, |Ax - b|); dual = max(stationarity, complementarity) with
        stationarity ||Hx + g + C^T z + A^T y||_inf and complementarity the min-map residual
        max_i min(z_i+, u_i - C_i x) and min(z_i-, C_i x - l_i): zero exactly when every
        multiplier sits on an active bound (a multiplier on an infinite bound counts in full).
        passes: primal <= abs + rel * max|Cx|, dual <= abs + rel * max(|Hx|, |g|, |C^T z|).
        """
        m = self.n_rows
        R, V, G = self._R, self._V, self._G
        np.matmul(C, x, out=R[:m])
        np.matmul(A, x, out=R[m:])
        Cx = R[:m]
        t_u = np.subtract(Cx, u, out=self._tu)  # > 0: upper bound violated; -inf if disabled
        t_l = np.subtract(l, Cx, out=self._tl)  # > 0: lower bound violated
        np.maximum(t_u, t_l, out=V[:m])
        np.subtract(R[m:], b, out=V[m:])
        np.abs(V[m:], out=V[m:])
        primal = max(0.0, float(V.max())) if V.size else 0.0
        row_scale = float(np.abs(R).max()) if R.size else 0.0
        # Stationarity terms stacked so that the sum and the scale are one call each.
        np.matmul(H, x, out=G[0])
        G[1] = g
        if z is not None and m:
            np.matmul(z, C, out=G[2])
        else:
            G[2] = 0.0
        if y is not None and self.n_eq:
            np.matmul(y, A, out=G[3])
        else:
            G[3] = 0.0
        stat = G.sum(axis=0)
        dual = float(np.abs(stat).max())
        dual_scale = float(np.abs(G).max())
        if z is not None and m:
            # min-map complementarity: min(|z_i|, slack of the bound its sign points at).
            slack = np.where(z >= 0.0, t_u, t_l)
            np.negative(slack, out=slack)
            np.maximum(slack, 0.0, out=slack)
            comp = float(np.minimum(np.abs(z), slack, out=slack).max())
            dual = max(dual, comp)
        Hx = G[0]
        objective = float(0.5 * (x @ Hx) + g @ x)
        ok = (
            primal <= self.check_abs + self.check_rel * row_scale
            and dual <= self.check_abs + self.check_rel * dual_scale
        )  # NaN compares False
        return primal, dual, objective, bool(ok)

    @staticmethod
    def contradictory_rows(l, u) -> bool:
        """A row no x can satisfy on its own: l > u, l = +inf or u = -inf."""
        return bool((l > u).any() or (l == np.inf).any() or (u == -np.inf).any())

    def judge(self, t0: float, solver_status: QPStatus, iters: int, data, x, z, y) -> QPResult:
        """Turn a solver's answer into a checked :class:`QPResult`."""
        if solver_status in (QPStatus.INFEASIBLE, QPStatus.UNBOUNDED, QPStatus.NUMERICAL_ERROR):
            return _fail(solver_status, t0, iters)
        if x is None or not np.isfinite(x).all():
            return _fail(QPStatus.NUMERICAL_ERROR, t0, iters)
        H, g, C, l, u, A, b = data
        primal, dual, obj, ok = self.residuals(H, g, C, l, u, A, b, x, z, y)
        if ok:
            status = QPStatus.SOLVED
        elif solver_status is QPStatus.SOLVED:
            status = QPStatus.INACCURATE
        else:
            status = solver_status
        return QPResult(x, status, iters, time.perf_counter() - t0, primal, dual, obj, z, y)


PRIOR_SEC_PER_ITER = 1e-4  # s per proxsuite inner iteration before one is measured (above the
#                          40-70 us measured on the planner's QPs, so a first cap errs short)


def _fail(status: QPStatus, t0: float, iterations: int = 0) -> QPResult:
    inf = float("inf")
    return QPResult(None, status, iterations, time.perf_counter() - t0, inf, inf, inf)


class ProxsuiteBackend:
    """proxsuite ``proxqp.dense.QP``, built once with fixed sizes, updated and warm-started.

    Defaults measured (2-core x86, proxsuite 0.8.0, daqp as the reference) on (a) synthetic
    planner-shaped sequences: n = 16 (degree 7 x 2 axes), 210 rows (30 samples x (3 planes + 4
    speed/acceleration rows)), 12 equalities, 10 x 150 receding-horizon steps; (b) 2,781 QPs
    recorded from QPPlanner in mrenv (paper and best presets, circle_swap and intersection;
    n = 12, 456 or 930 rows, 6 equalities, 942 of them infeasible):

    - ``DenseBackend.PrimalDualLDLT``: Automatic picks PrimalLDLT here (1,500+ iterations warm,
      docs/decisions.md); with the settings below PrimalLDLT was 1.1-2x slower on (b).
    - Every update resets the proximal penalties (``mu_in = 1e-3``, default ``mu_eq``, ``rho``)
      and keeps x, y, z as the warm start. Without the reset 215 of 450 feasible QPs of (a)
      came back PRIMAL_INFEASIBLE and one solve ran 2.7 million inner iterations (70 s); with
      it all of (a) solved, median 3 iterations. On (b) ``mu_in`` 1e-1 / 1e-2 / 1e-3 failed
      28 / 9 / 4 of the 1,839 feasible QPs.
    - ``eps_abs = 1e-7`` (``eps_rel = 0``): on (a) objective within 2.5e-8 (relative) of daqp,
      row values (positions, speeds) within 1e-5; 1e-6 / 1e-5 were off by 2e-4 / 1e-3 for
      10-20 % less time.
    - ``eps_primal_inf = eps_dual_inf = 1e-7``: on (a) no feasible QP was called infeasible
      (1,200 of them right after an infeasible one) and 300 infeasible ones were flagged in
      0.6 ms median. The default 1e-4 called 5 of 450 feasible QPs infeasible (35 of 1,839 on
      (b)), 1e-6 one of 150; 1e-9 never certified infeasibility before the iteration cap.
    - ``max_iter = 30`` outer and ``max_iter_in = 30`` inner iterations: proxsuite's
      ``max_iter`` caps only the outer loop; each outer step may run ``max_iter_in`` (default
      1500) inner ones. Feasible QPs of (a) needed at most 14 outer iterations.
    - A failed solve is never warm-started from: the next solve builds a fresh workspace (see
      :meth:`reset`).
    - ``update_preconditioner = False``: True doubled or tripled the time for no fewer failures.
    - Equalities as a dedicated ``A x = b`` block (``n_eq``) took 178 us median against 245 us
      as C rows with ``l == u`` on (a); both are accepted.
    - ``retry_cold = False``: retrying a failed warm solve on a fresh workspace rescued 5 of 9
      failures on (b) (at ``mu_in = 1e-2``) but doubled the cost of every infeasible QP.
    - The residual check (``check_abs = 1e-6``, ``check_rel = 1e-7``; see module docstring)
      decides SOLVED; keep ``eps_abs`` below ``check_abs``.

    On (b) daqp solved all 1,839 feasible QPs, 5-10x faster (median ~0.1 ms vs 0.3-1 ms) and
    certified the infeasible ones 30-50x faster (0.07 ms vs 2-7 ms).
    """

    name = "proxsuite"

    def __init__(
        self,
        n: int,
        n_rows: int,
        n_eq: int = 0,
        *,
        eps_abs: float = 1e-7,
        eps_rel: float = 0.0,
        eps_primal_inf: float = 1e-7,
        eps_dual_inf: float = 1e-7,
        max_iter: int = 30,
        max_iter_in: int = 30,
        mu_in: float = 1e-3,
        retry_cold: bool = False,
        check_abs: float = 1e-6,
        check_rel: float = 1e-7,
        update_preconditioner: bool = False,
        dense_backend: str = "PrimalDualLDLT",
    ) -> None:
        from proxsuite import proxqp  # imported here: the daqp backend must not need it

        self._proxqp = proxqp
        self._check = _Checker(n, n_rows, n_eq, check_abs, check_rel)
        self.n, self.n_rows, self.n_eq = self._check.n, self._check.n_rows, self._check.n_eq
        self.update_preconditioner = bool(update_preconditioner)
        self.mu_in = float(mu_in)
        self.retry_cold = bool(retry_cold)
        self.dense_backend = str(dense_backend)
        self._settings = {
            "eps_abs": float(eps_abs),
            "eps_rel": float(eps_rel),
            "eps_primal_inf": float(eps_primal_inf),
            "eps_dual_inf": float(eps_dual_inf),
            "max_iter": int(max_iter),
            "max_iter_in": int(max_iter_in),
        }
        out = proxqp.QPSolverOutput
        self._status_map = {
            out.PROXQP_SOLVED: QPStatus.SOLVED,
            out.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
            out.PROXQP_PRIMAL_INFEASIBLE: QPStatus.INFEASIBLE,
            out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: QPStatus.INFEASIBLE,
            out.PROXQP_DUAL_INFEASIBLE: QPStatus.UNBOUNDED,
        }
        # measured (see `_timed_attempt`); until then a prior: uncapped, a robot's first solve
        # once ran 680 iterations in 46 ms against a 20 ms budget (68 us each, 16 robots)
        self.sec_per_iter = PRIOR_SEC_PER_ITER
        self._last_solve_s = 0.0  # proxsuite's solve time of the last attempt
        self._caps = (self._settings["max_iter"], self._settings["max_iter_in"])
        self._qp = self._new_qp()
        self.warm = False  # the workspace holds a result to start the next solve from

    def _new_qp(self):
        dense = self._proxqp.dense
        qp = dense.QP(
            self.n,
            self.n_eq,
            self.n_rows,
            False,
            dense.HessianType.Dense,
            # Automatic picks PrimalLDLT when rows >> variables: 1,500+ warm iterations.
            getattr(dense.DenseBackend, self.dense_backend),
        )
        s = qp.settings
        for key, value in self._settings.items():
            setattr(s, key, value)
        s.verbose = False
        s.compute_timings = True  # the time per iteration behind `time_limit`
        s.initial_guess = self._proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._caps = (self._settings["max_iter"], self._settings["max_iter_in"])
        return qp

    @property
    def settings(self):
        """The live proxsuite settings object (changes last until the next reset)."""
        return self._qp.settings

    def reset(self) -> None:
        """Drop the warm start: the next solve starts from a fresh proxsuite workspace."""
        # Measured: NO_INITIAL_GUESS on a workspace that had just failed still failed on
        # feasible QPs (~30 % after an infeasible one); a fresh object (12 us to build, plus
        # ~600 us for init's preconditioner) did not. Only failures and reset() pay for it.
        self._qp = self._new_qp()
        self.warm = False

    def solve(self, H, g, C=None, l=None, u=None, A=None, b=None,
              time_limit: float = math.inf) -> QPResult:
        """Solve ``min 1/2 x'Hx + g'x  s.t.  l <= Cx <= u, Ax = b`` warm from the last result.

        A warm solve that fails the check is retried once on a fresh workspace: always when
        proxsuite claimed SOLVED (INACCURATE: seen after warm starts, dual residual ~1e-3),
        otherwise with ``retry_cold``; after any failure the next call starts fresh as well.
        ``time_limit`` (s) caps the iterations by the measured time per iteration (proxsuite
        has no clock of its own); a solve stopped there is TIME_LIMIT.
        """
        t0 = time.perf_counter()
        H, g, C, l, u, A, b = self._check.prepare(H, g, C, l, u, A, b)
        if self._check.bad_numbers(H, g, C, l, u, A, b):
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        if self._check.contradictory_rows(l, u):
            return _fail(QPStatus.INFEASIBLE, t0)
        data = (H, g, C, l, u, A, b)
        warm = self.warm
        result = self._timed_attempt(data, time_limit)
        iters = result.iterations
        if result.status is not QPStatus.SOLVED:
            self.reset()  # a failed result is no place to warm-start from
            left = time_limit - (time.perf_counter() - t0)
            if warm and (self.retry_cold or result.status is QPStatus.INACCURATE) \
                    and left > 0:
                result = self._timed_attempt(data, left)
                iters += result.iterations
                if result.status is not QPStatus.SOLVED:
                    self.reset()
        result.iterations = iters
        result.solve_time_s = time.perf_counter() - t0
        return result

    def _timed_attempt(self, data, time_limit: float) -> QPResult:
        """`attempt` with the iterations capped to fit `time_limit` (the cap is lifted again
        when the limit allows the configured iterations)."""
        t0 = time.perf_counter()
        outer, inner = self._settings["max_iter"], self._settings["max_iter_in"]
        capped = False
        if math.isfinite(time_limit):
            cap = int(time_limit / self.sec_per_iter)
            if cap < 1:
                return _fail(QPStatus.TIME_LIMIT, t0)
            if cap < outer * inner:
                # outer * inner <= cap, balanced: a short cap on either loop alone failed QPs
                # that the other solved (measured on the planner's QPs)
                outer = min(outer, max(1, math.isqrt(cap)))
                inner = min(inner, max(1, cap // outer))
                capped = True
        if (outer, inner) != self._caps:
            s = self._qp.settings
            s.max_iter, s.max_iter_in = outer, inner
            self._caps = (outer, inner)
        result = self.attempt(data)
        if result.iterations >= 3 and self._last_solve_s > 0:
            # proxsuite's own solve time (set-up excluded) per inner iteration: the slowest
            # recent one, decaying, so a cap errs towards fewer iterations
            self.sec_per_iter = max(self._last_solve_s / result.iterations,
                                    0.9 * self.sec_per_iter)
        if capped and result.status is QPStatus.MAX_ITER:
            result.status = QPStatus.TIME_LIMIT
        return result

    def attempt(self, data) -> QPResult:
        """One proxsuite solve of prepared `data`, warm when `warm`; no retry."""
        H, g, C, l, u, A, b = data
        qp = self._qp
        Ae, be = (A, b) if self.n_eq else (None, None)
        Ci, li, ui = (C, l, u) if self.n_rows else (None, None, None)
        t0 = time.perf_counter()
        try:
            if not self.warm:
                qp.init(H, g, Ae, be, Ci, li, ui)
                self.warm = True
            else:
                s = qp.settings
                # Reset the proximal penalties at every update, keep x, y, z: warm starts
                # with the penalties the last solve ended on made proxsuite claim
                # PRIMAL_INFEASIBLE on 215 of 450 feasible planner QPs; with the reset, 0.
                qp.update(
                    H,
                    g,
                    Ae,
                    be,
                    Ci,
                    li,
                    ui,
                    update_preconditioner=self.update_preconditioner,
                    rho=s.default_rho,
                    mu_eq=s.default_mu_eq,
                    mu_in=self.mu_in,
                )
            qp.solve()
            res = qp.results
            info = res.info
            iters = int(info.iter)
            self._last_solve_s = 1e-6 * float(info.solve_time)
            solver_status = self._status_map.get(info.status, QPStatus.NUMERICAL_ERROR)
            x = np.array(res.x, dtype=np.float64)
            z = np.array(res.z, dtype=np.float64) if self.n_rows else None
            y = np.array(res.y, dtype=np.float64) if self.n_eq else None
        except Exception:  # noqa: BLE001 - a solver failure is a status, never an exception
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        return self._check.judge(t0, solver_status, iters, data, x, z, y)


class DaqpBackend:
    """daqp (dual active-set) ``daqp.Model``: set up on the first solve, updated afterwards.

    All rows are passed as general rows (``len(bupper) == rows of A``: daqp would read extra
    leading bound entries as simple variable bounds). The rows are ``[C; A]``; the A block and
    C rows with ``l == u`` carry sense 5 (equality). The model keeps its working set between
    solves (warm start) unless the sense vector changes or :meth:`reset` is called.
    Defaults: ``primal_tol = 1e-6`` (daqp's default), automatic proximal regularisation
    (``eps_prox < 0``) so a PSD Hessian with equality-fixed directions is accepted.
    """

    name = "daqp"
    _EXIT = {
        1: QPStatus.SOLVED,
        2: QPStatus.SOLVED,  # soft optimal (no soft rows are used here)
        -1: QPStatus.INFEASIBLE,
        -2: QPStatus.NUMERICAL_ERROR,  # cycling
        -3: QPStatus.UNBOUNDED,
        -4: QPStatus.MAX_ITER,
        -5: QPStatus.NUMERICAL_ERROR,  # nonconvex
        -6: QPStatus.NUMERICAL_ERROR,  # overdetermined initial active set
        -7: QPStatus.TIME_LIMIT,
        -8: QPStatus.NUMERICAL_ERROR,  # unsupported
    }

    def __init__(
        self,
        n: int,
        n_rows: int,
        n_eq: int = 0,
        *,
        primal_tol: float = 1e-6,
        iter_limit: int = 2000,
        check_abs: float = 1e-6,
        check_rel: float = 1e-7,
    ) -> None:
        import daqp

        self._daqp = daqp
        self._check = _Checker(n, n_rows, n_eq, check_abs, check_rel)
        self.n, self.n_rows, self.n_eq = self._check.n, self._check.n_rows, self._check.n_eq
        self._settings = {"primal_tol": float(primal_tol), "iter_limit": int(iter_limit)}
        m = self.n_rows + self.n_eq
        self._M = np.zeros((m, self.n))
        self._bu = np.zeros(m)
        self._bl = np.zeros(m)
        self._sense = np.zeros(m, dtype=np.int32)
        self._sense[self.n_rows :] = 5
        self._last_sense = None
        self._model = None
        self._time_limit = 0.0  # the model's time limit now (0: none)
        self.last_exitflag = 0  # daqp's own exit flag of the last setup/update/solve

    @property
    def settings(self) -> dict:
        return dict(self._settings)

    def reset(self) -> None:
        """Drop the warm start: the next solve sets the model up from scratch."""
        self._model = None

    def solve(self, H, g, C=None, l=None, u=None, A=None, b=None,
              time_limit: float = math.inf) -> QPResult:
        """Solve ``min 1/2 x'Hx + g'x  s.t.  l <= Cx <= u, Ax = b`` warm from the last result;
        ``time_limit`` (s) is daqp's own limit on the solve (TIME_LIMIT when it stops there)."""
        t0 = time.perf_counter()
        if time_limit <= 0:
            return _fail(QPStatus.TIME_LIMIT, t0)
        limit = float(time_limit) if math.isfinite(time_limit) else 0.0  # daqp: 0 = none
        H, g, C, l, u, A, b = self._check.prepare(H, g, C, l, u, A, b)
        if self._check.bad_numbers(H, g, C, l, u, A, b):
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        if self._check.contradictory_rows(l, u):
            return _fail(QPStatus.INFEASIBLE, t0)
        m = self.n_rows
        M, bu, bl, sense = self._M, self._bu, self._bl, self._sense
        M[:m] = C
        M[m:] = A
        bu[:m] = u
        bl[:m] = l
        bu[m:] = b
        bl[m:] = b
        np.copyto(sense[:m], np.where(l == u, 5, 0).astype(np.int32))
        sense_changed = self._last_sense is None or not np.array_equal(sense, self._last_sense)
        try:
            if self._model is None:
                model = self._daqp.Model()
                model.settings = {**self._settings, "time_limit": limit}
                self._time_limit = limit
                flag, _ = model.setup(H, g, M, bu, bl, sense)
                self.last_exitflag = int(flag)
                if flag < 0:
                    return _fail(QPStatus.NUMERICAL_ERROR, t0)
                self._model = model
            elif sense_changed:
                flag = self._model.update(H=H, f=g, A=M, bupper=bu, blower=bl, sense=sense)
            else:
                flag = self._model.update(H=H, f=g, A=M, bupper=bu, blower=bl)
            if flag < 0:
                self.last_exitflag = int(flag)
                self._model = None
                return _fail(QPStatus.NUMERICAL_ERROR, t0)
            self._last_sense = sense.copy()
            if limit != self._time_limit:
                self._model.settings = {"time_limit": limit}
                self._time_limit = limit
            x, _fval, exitflag, info = self._model.solve()
            self.last_exitflag = int(exitflag)
            iters = int(info["iterations"])
            lam = np.asarray(info["lam"], dtype=np.float64)
            x = np.array(x, dtype=np.float64)
        except Exception:  # noqa: BLE001 - a solver failure is a status, never an exception
            self._model = None
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        solver_status = self._EXIT.get(int(exitflag), QPStatus.NUMERICAL_ERROR)
        z = lam[:m].copy() if m else None
        y = lam[m:].copy() if self.n_eq else None
        result = self._check.judge(t0, solver_status, iters, (H, g, C, l, u, A, b), x, z, y)
        if result.status is not QPStatus.SOLVED:
            self._model = None  # start the next solve from a fresh working set
        return result


BACKENDS: dict[str, type] = {"proxsuite": ProxsuiteBackend, "daqp": DaqpBackend}


def make_backend(name: str, n: int, n_rows: int, n_eq: int = 0, **settings):
    """Build the backend ``name`` ('proxsuite' | 'daqp') for fixed sizes."""
    try:
        cls = BACKENDS[name]
    except KeyError:
        allowed = ", ".join(repr(k) for k in BACKENDS)
        raise ValueError(f"unknown QP backend {name!r}; allowed: {allowed}") from None
    return cls(n, n_rows, n_eq, **settings)
