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
    NUMERICAL_ERROR = "numerical_error"  # NaN/inf input, solver exception or breakdown


@dataclass
class QPResult:
    """One solve. ``x`` is a solution only when ``status`` is SOLVED.

    For INACCURATE and MAX_ITER ``x`` is the solver's last iterate (for diagnostics or a
    fallback that checks it); for INFEASIBLE, UNBOUNDED and NUMERICAL_ERROR ``x`` is None.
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
        self._Cx = np.empty(self.n_rows)
        self._stat = np.empty(self.n)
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

    def residuals(self, H, g, C, l, u, A, b, x, z, y) -> tuple[float, float, float]:
        """(primal, dual, objective) residuals of (x, z, y), all absolute."""
        Cx = np.matmul(C, x, out=self._Cx)
        with np.errstate(invalid="ignore"):
            viol_u = np.max(Cx - u, initial=0.0)
            viol_l = np.max(l - Cx, initial=0.0)
        primal = max(viol_u, viol_l)
        if self.n_eq:
            primal = max(primal, float(np.max(np.abs(A @ x - b))))
        Hx = H @ x
        stat = np.add(Hx, g, out=self._stat)
        if z is not None and self.n_rows:
            # A multiplier on an infinite bound cannot be part of a KKT point: drop it, so that
            # the stationarity residual shows it rather than hiding it.
            zp = np.where(np.isfinite(u), np.maximum(z, 0.0), 0.0)
            zm = np.where(np.isfinite(l), np.minimum(z, 0.0), 0.0)
            zc = zp + zm
            stat += C.T @ zc
            with np.errstate(invalid="ignore"):
                comp_u = np.max(np.where(zp > 0.0, zp * np.abs(u - Cx), 0.0), initial=0.0)
                comp_l = np.max(np.where(zm < 0.0, -zm * np.abs(Cx - l), 0.0), initial=0.0)
            comp = max(comp_u, comp_l)
        else:
            comp = 0.0
        if y is not None and self.n_eq:
            stat += A.T @ y
        dual = max(float(np.max(np.abs(stat))), comp)
        objective = float(0.5 * x @ Hx + g @ x)
        return float(primal), dual, objective

    def passes(self, H, g, C, l, u, x, primal: float, dual: float) -> bool:
        """Absolute + relative test, like OSQP/proxsuite, on the unscaled problem."""
        if not (np.isfinite(primal) and np.isfinite(dual) and np.isfinite(x).all()):
            return False
        Cx = self._Cx
        bound_scale = 0.0
        if self.n_rows:
            fin_u = np.abs(u[np.isfinite(u)])
            fin_l = np.abs(l[np.isfinite(l)])
            bound_scale = max(
                float(np.max(np.abs(Cx))),
                float(np.max(fin_u, initial=0.0)),
                float(np.max(fin_l, initial=0.0)),
            )
        dual_scale = max(float(np.max(np.abs(self._stat - g))), float(np.max(np.abs(g))))
        ok_p = primal <= self.check_abs + self.check_rel * bound_scale
        ok_d = dual <= self.check_abs + self.check_rel * dual_scale
        return ok_p and ok_d

    @staticmethod
    def contradictory_rows(l, u) -> bool:
        return bool(np.any(l > u))


def _fail(status: QPStatus, t0: float, iterations: int = 0) -> QPResult:
    inf = float("inf")
    return QPResult(None, status, iterations, time.perf_counter() - t0, inf, inf, inf)


class ProxsuiteBackend:
    """proxsuite ``proxqp.dense.QP``, built once with fixed sizes, updated and warm-started.

    Settings measured on planner-shaped QPs (n = 16: degree-7 polynomial x 2 axes, 210
    inequality rows = 30 samples x (3 hyperplanes + 2 two-sided velocity/acceleration rows),
    12 equality rows; 2-core x86 machine, proxsuite 0.8.0), against daqp as the reference:

    - ``DenseBackend.PrimalDualLDLT``: ``Automatic`` picks PrimalLDLT for rows >> variables,
      which needed 1,500+ warm iterations (DESIGN.md).
    - ``eps_abs = 1e-7, eps_rel = 0``: at 1e-5 / 1e-6 proxsuite stopped with rows violated by up
      to ~1e-5 and objectives off by ~1e-5 relative; 1e-7 brought |x - x_daqp| to ~1e-7 for a
      few more iterations (see the module docstring of the test file for the numbers).
    - ``eps_primal_inf = eps_dual_inf = 1e-9``: the default 1e-4 reported some feasible
      planner QPs infeasible (DESIGN.md); 1e-9 still certifies a genuinely infeasible QP.
    - ``max_iter = 2000``; equalities as a dedicated ``A x = b`` block (``n_eq``) or as C rows
      with l == u both work; the A block was faster for proxsuite (measured, see report).
    - The residual check (``check_abs = 1e-6``, ``check_rel = 1e-7``) is what decides SOLVED.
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
        eps_primal_inf: float = 1e-9,
        eps_dual_inf: float = 1e-9,
        max_iter: int = 2000,
        check_abs: float = 1e-6,
        check_rel: float = 1e-7,
        update_preconditioner: bool = False,
        reset_after_failure: bool = True,
    ) -> None:
        from proxsuite import proxqp  # imported here: the daqp backend must not need it

        self._proxqp = proxqp
        self._check = _Checker(n, n_rows, n_eq, check_abs, check_rel)
        self.n, self.n_rows, self.n_eq = self._check.n, self._check.n_rows, self._check.n_eq
        self.update_preconditioner = bool(update_preconditioner)
        self.reset_after_failure = bool(reset_after_failure)
        dense = proxqp.dense
        self._qp = dense.QP(
            self.n,
            self.n_eq,
            self.n_rows,
            False,
            dense.HessianType.Dense,
            dense.DenseBackend.PrimalDualLDLT,
        )
        s = self._qp.settings
        s.eps_abs = float(eps_abs)
        s.eps_rel = float(eps_rel)
        s.eps_primal_inf = float(eps_primal_inf)
        s.eps_dual_inf = float(eps_dual_inf)
        s.max_iter = int(max_iter)
        s.verbose = False
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialised = False
        self._cold_next = False
        out = proxqp.QPSolverOutput
        self._status_map = {
            out.PROXQP_SOLVED: QPStatus.SOLVED,
            out.PROXQP_MAX_ITER_REACHED: QPStatus.MAX_ITER,
            out.PROXQP_PRIMAL_INFEASIBLE: QPStatus.INFEASIBLE,
            out.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: QPStatus.INFEASIBLE,
            out.PROXQP_DUAL_INFEASIBLE: QPStatus.UNBOUNDED,
        }

    @property
    def settings(self):
        """The underlying proxsuite settings object (for tuning experiments)."""
        return self._qp.settings

    def reset(self) -> None:
        """Drop the warm start: the next solve starts cold (proxsuite NO_INITIAL_GUESS)."""
        self._cold_next = True

    def solve(self, H, g, C=None, l=None, u=None, A=None, b=None) -> QPResult:
        """Solve ``min 1/2 x'Hx + g'x  s.t.  l <= Cx <= u, Ax = b`` warm from the last result."""
        t0 = time.perf_counter()
        H, g, C, l, u, A, b = self._check.prepare(H, g, C, l, u, A, b)
        if self._check.bad_numbers(H, g, C, l, u, A, b):
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        if self._check.contradictory_rows(l, u):
            return _fail(QPStatus.INFEASIBLE, t0)
        qp = self._qp
        pq = self._proxqp
        Ae, be = (A, b) if self.n_eq else (None, None)
        Ci, li, ui = (C, l, u) if self.n_rows else (None, None, None)
        try:
            if not self._initialised:
                qp.init(H, g, Ae, be, Ci, li, ui)
                self._initialised = True
            else:
                qp.update(H, g, Ae, be, Ci, li, ui, update_preconditioner=self.update_preconditioner)
            if self._cold_next:
                qp.settings.initial_guess = pq.InitialGuess.NO_INITIAL_GUESS
            try:
                qp.solve()
            finally:
                if self._cold_next:
                    qp.settings.initial_guess = pq.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                    self._cold_next = False
            res = qp.results
            info = res.info
            iters = int(info.iter)
            solver_status = self._status_map.get(info.status, QPStatus.NUMERICAL_ERROR)
            x = np.array(res.x, dtype=np.float64)
            z = np.array(res.z, dtype=np.float64) if self.n_rows else None
            y = np.array(res.y, dtype=np.float64) if self.n_eq else None
        except Exception:  # noqa: BLE001 - a solver failure is a status, never an exception
            self._initialised = False
            self._cold_next = True
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        return self._finish(t0, solver_status, iters, H, g, C, l, u, A, b, x, z, y)

    def _finish(self, t0, solver_status, iters, H, g, C, l, u, A, b, x, z, y) -> QPResult:
        if solver_status in (QPStatus.INFEASIBLE, QPStatus.UNBOUNDED, QPStatus.NUMERICAL_ERROR):
            if self.reset_after_failure:
                self._cold_next = True
            return _fail(solver_status, t0, iters)
        if not np.isfinite(x).all():
            self._cold_next = True
            return _fail(QPStatus.NUMERICAL_ERROR, t0, iters)
        primal, dual, obj = self._check.residuals(H, g, C, l, u, A, b, x, z, y)
        if self._check.passes(H, g, C, l, u, x, primal, dual):
            status = QPStatus.SOLVED
        else:
            status = QPStatus.INACCURATE if solver_status is QPStatus.SOLVED else solver_status
            if self.reset_after_failure:
                self._cold_next = True
        return QPResult(x, status, iters, time.perf_counter() - t0, primal, dual, obj, z, y)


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
        -7: QPStatus.MAX_ITER,  # time limit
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
        reset_after_failure: bool = True,
    ) -> None:
        import daqp

        self._daqp = daqp
        self._check = _Checker(n, n_rows, n_eq, check_abs, check_rel)
        self.n, self.n_rows, self.n_eq = self._check.n, self._check.n_rows, self._check.n_eq
        self.reset_after_failure = bool(reset_after_failure)
        self._settings = {"primal_tol": float(primal_tol), "iter_limit": int(iter_limit)}
        m = self.n_rows + self.n_eq
        self._M = np.zeros((m, self.n))
        self._bu = np.zeros(m)
        self._bl = np.zeros(m)
        self._sense = np.zeros(m, dtype=np.int32)
        self._sense[self.n_rows :] = 5
        self._last_sense = None
        self._model = None

    @property
    def settings(self) -> dict:
        return dict(self._settings)

    def reset(self) -> None:
        """Drop the warm start: the next solve sets the model up from scratch."""
        self._model = None

    def solve(self, H, g, C=None, l=None, u=None, A=None, b=None) -> QPResult:
        """Solve ``min 1/2 x'Hx + g'x  s.t.  l <= Cx <= u, Ax = b`` warm from the last result."""
        t0 = time.perf_counter()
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
                model.settings = self._settings
                flag, _ = model.setup(H, g, M, bu, bl, sense)
                if flag < 0:
                    return _fail(QPStatus.NUMERICAL_ERROR, t0)
                self._model = model
            elif sense_changed:
                flag = self._model.update(H=H, f=g, A=M, bupper=bu, blower=bl, sense=sense)
            else:
                flag = self._model.update(H=H, f=g, A=M, bupper=bu, blower=bl)
            if flag < 0:
                self._model = None
                return _fail(QPStatus.NUMERICAL_ERROR, t0)
            self._last_sense = sense.copy()
            x, _fval, exitflag, info = self._model.solve()
            iters = int(info["iterations"])
            lam = np.asarray(info["lam"], dtype=np.float64)
            x = np.array(x, dtype=np.float64)
        except Exception:  # noqa: BLE001 - a solver failure is a status, never an exception
            self._model = None
            return _fail(QPStatus.NUMERICAL_ERROR, t0)
        solver_status = self._EXIT.get(int(exitflag), QPStatus.NUMERICAL_ERROR)
        if solver_status in (QPStatus.INFEASIBLE, QPStatus.UNBOUNDED, QPStatus.NUMERICAL_ERROR):
            if self.reset_after_failure:
                self._model = None
            return _fail(solver_status, t0, iters)
        if not np.isfinite(x).all():
            self._model = None
            return _fail(QPStatus.NUMERICAL_ERROR, t0, iters)
        z = lam[:m].copy() if m else None
        y = lam[m:].copy() if self.n_eq else None
        primal, dual, obj = self._check.residuals(H, g, C, l, u, A, b, x, z, y)
        if self._check.passes(H, g, C, l, u, x, primal, dual):
            status = QPStatus.SOLVED
        else:
            status = QPStatus.INACCURATE if solver_status is QPStatus.SOLVED else solver_status
            if self.reset_after_failure:
                self._model = None
        return QPResult(x, status, iters, time.perf_counter() - t0, primal, dual, obj, z, y)


BACKENDS: dict[str, type] = {"proxsuite": ProxsuiteBackend, "daqp": DaqpBackend}


def make_backend(name: str, n: int, n_rows: int, n_eq: int = 0, **settings):
    """Build the backend ``name`` ('proxsuite' | 'daqp') for fixed sizes."""
    try:
        cls = BACKENDS[name]
    except KeyError:
        allowed = ", ".join(repr(k) for k in BACKENDS)
        raise ValueError(f"unknown QP backend {name!r}; allowed: {allowed}") from None
    return cls(n, n_rows, n_eq, **settings)
