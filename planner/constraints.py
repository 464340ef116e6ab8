"""Linear constraint blocks of the planner QP (paper eq. 19-22).

Every block is ``(C, l, u)`` on the decision vector ``D`` (2m,), meaning ``l <= C D <= u``;
equalities have ``l == u``, one-sided rows use ``l = -inf`` (or ``u = +inf``).  Row counts depend
only on the basis and the shapes of the arguments, never on the data, so the QP's structure
stays fixed between planning cycles (the solver is warm started).

Row layout for per-time blocks is time-major: for sample ``j`` the rows of that sample are
contiguous (``[x(t0), y(t0), x(t1), ...]`` or ``[face 0 .. F-1 of t0, ...]``).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike

from .bezier import PiecewiseBezier
from .polynomial import FloatArray, TrajectoryBasis, as_times, block2

ConstraintBlock = tuple[FloatArray, FloatArray, FloatArray]

_C8 = float(np.sqrt(0.5))
_DIRECTIONS = {
    "box": np.array([[1.0, 0.0], [0.0, 1.0]]),
    "octagon": np.array([[1.0, 0.0], [0.0, 1.0], [_C8, _C8], [_C8, -_C8]]),
}
# Bound on each direction relative to the Euclidean limit.  'octagon': the regular octagon with
# apothem r cos(pi/8) has circumradius r, so it lies inside the ball (inner approximation).
# 'box': |v_x|, |v_y| <= r contains the ball (outer: allows ||v|| up to sqrt(2) r).
_APOTHEM = {"box": 1.0, "octagon": float(np.cos(np.pi / 8))}


def empty_block(basis: TrajectoryBasis) -> ConstraintBlock:
    """A block with no rows."""
    return np.zeros((0, 2 * basis.m)), np.zeros(0), np.zeros(0)


def stack_constraints(*blocks: ConstraintBlock) -> ConstraintBlock:
    """Stack ``(C, l, u)`` blocks vertically (in the given order)."""
    if not blocks:
        raise ValueError("stack_constraints needs at least one block")
    C = np.vstack([b[0] for b in blocks])
    l = np.concatenate([np.asarray(b[1], dtype=float).reshape(-1) for b in blocks])
    u = np.concatenate([np.asarray(b[2], dtype=float).reshape(-1) for b in blocks])
    return C, l, u


def initial_state(
    basis: TrajectoryBasis,
    p0: ArrayLike,
    v0: ArrayLike | None = None,
    a0: ArrayLike | None = None,
) -> ConstraintBlock:
    """Eq. 22 ``x(t_1) = x_0``: position, velocity, acceleration equalities at ``t = 0``.

    Rows ordered ``[x, y]`` for derivative 0, then 1, then 2 (``None`` skips that derivative).
    Pinning the k-th derivative needs ``basis.degree >= k``; derivatives the basis cannot
    represent are dropped silently (acceleration needs degree >= 2, i.e. the paper's n >= 2
    with degree 2n-1).  With p, v, a pinned, degree 2n-1 = 5 (n = 3, the usual choice) leaves
    3 free coefficients per axis for the costs, waypoints and inequalities.
    """
    values = [p0, v0, a0]
    Cs, bs = [], []
    for k, val in enumerate(values):
        if val is None or basis.degree < k:
            continue
        Cs.append(basis.rows2([0.0], k)[0])
        bs.append(np.asarray(val, dtype=float).reshape(2))
    if not Cs:
        return empty_block(basis)
    C = np.vstack(Cs)
    b = np.concatenate(bs)
    return C, b, b.copy()


def waypoints(basis: TrajectoryBasis, points: ArrayLike, times: ArrayLike) -> ConstraintBlock:
    """Eq. 19 ``A_way D = P``: pass through ``points`` (W, 2) at ``times`` (W,) in ``(0, T]``.

    Rows ordered ``[x(t_0), y(t_0), x(t_1), ...]``.  Times outside ``(0, T]`` raise
    ``ValueError`` (a waypoint beyond the horizon belongs in :func:`~planner.costs.terminal_cost`).
    """
    ts = as_times(times)
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if pts.shape[0] != ts.shape[0]:
        raise ValueError("points and times must have the same length")
    if ts.shape[0] == 0:
        return empty_block(basis)
    if np.any(ts <= 0.0) or np.any(ts > basis.horizon + 1e-12):
        raise ValueError(f"waypoint times must lie in (0, {basis.horizon}], got {ts}")
    C = basis.rows2(ts, 0).reshape(-1, 2 * basis.m)
    b = pts.reshape(-1)
    return C, b, b.copy()


def safe_regions(
    basis: TrajectoryBasis, sample_times: ArrayLike, A: ArrayLike, b: ArrayLike
) -> ConstraintBlock:
    """Eq. 20 ``H(t_k) T D <= h``: ``A_k p(t_k) <= b_k`` for each sample ``t_k``.

    ``A`` is (S, F, 2) and ``b`` (S, F); always ``S * F`` rows (time-major, then face), with
    ``l = -inf``.  Pad unused faces with zero rows of ``A`` and ``b = +inf``.
    """
    ts = as_times(sample_times)
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    S = ts.shape[0]
    if A.ndim != 3 or A.shape[0] != S or A.shape[2] != 2 or b.shape != A.shape[:2]:
        raise ValueError(f"expected A (S, F, 2), b (S, F) with S={S}; got {A.shape}, {b.shape}")
    # rows2 is block diagonal per axis ([r, 0] and [0, r]), so each row is [a_x r, a_y r]:
    # two broadcasts instead of an einsum over the zero blocks (called every cycle).
    R0 = basis.rows(ts, 0)  # (S, m)
    m = basis.m
    C = np.empty((S, A.shape[1], 2 * m))
    np.multiply(A[:, :, 0, None], R0[:, None, :], out=C[:, :, :m])
    np.multiply(A[:, :, 1, None], R0[:, None, :], out=C[:, :, m:])
    C = C.reshape(S * A.shape[1], 2 * m)
    u = b.reshape(-1).copy()
    return C, np.full(u.shape, -np.inf), u


def _direction_rows(R2: FloatArray, norm: str) -> FloatArray:
    dirs = _DIRECTIONS[norm]
    S, _, n = R2.shape
    return np.einsum("da,san->sdn", dirs, R2).reshape(S * dirs.shape[0], n)


def _check_norm(norm: str) -> None:
    if norm not in _DIRECTIONS:
        raise ValueError(f"norm must be 'octagon' or 'box', got {norm!r}")


def derivative_limits(
    basis: TrajectoryBasis,
    sample_times: ArrayLike,
    vmax: float | None,
    amax: float | None,
    norm: Literal["octagon", "box"] = "octagon",
    relax: float = 1.0,
) -> ConstraintBlock:
    """Eq. 21 ``d_min <= A_dyn D <= d_max``: speed and acceleration limits at ``sample_times``.

    * ``'box'`` (the paper's per-axis form): ``|v_x|, |v_y| <= vmax`` -- 2 two-sided rows per
      sample; an *outer* approximation of ``||v|| <= vmax`` (admits up to ``sqrt(2) vmax``).
    * ``'octagon'``: ``|e . v| <= vmax cos(pi/8)`` for ``e`` in ``x, y, (x+y)/sqrt2,
      (x-y)/sqrt2`` -- 4 two-sided rows per sample; the regular octagon inscribed in the ball,
      an *inner* approximation (``||v|| <= vmax`` guaranteed, at most 7.6 % conservative).

    ``relax`` (>= 1 in the infeasibility fallback) multiplies both limits.  A ``None`` limit is
    skipped.  Rows: all velocity rows (time-major, then direction), then acceleration rows.
    Note that a limit at ``t = 0`` conflicts with an initial state that already violates it.
    """
    _check_norm(norm)
    ts = as_times(sample_times)
    Cs, us = [], []
    for k, lim in ((1, vmax), (2, amax)):
        if lim is None:
            continue
        C = _direction_rows(basis.rows2(ts, k), norm)
        Cs.append(C)
        us.append(np.full(C.shape[0], float(lim) * _APOTHEM[norm] * relax))
    if not Cs:
        return empty_block(basis)
    u = np.concatenate(us)
    return np.vstack(Cs), -u, u


def control_point_regions(curve: PiecewiseBezier, A: ArrayLike, b: ArrayLike) -> ConstraintBlock:
    """Continuous-time eq. 20 for a :class:`PiecewiseBezier`: ``A_s P_{s,i} <= b_s`` for all
    control points ``i`` of segment ``s``; by the convex hull property the whole segment then
    lies in the polytope ``{p : A_s p <= b_s}``.

    ``A`` is (N, F, 2), ``b`` (N, F); rows ordered (segment, control point, face), ``l = -inf``.
    """
    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    N, d1 = curve.num_segments, curve.degree + 1
    if A.shape[0] != N or A.ndim != 3 or A.shape[2] != 2 or b.shape != A.shape[:2]:
        raise ValueError(f"expected A (N, F, 2), b (N, F) with N={N}; got {A.shape}, {b.shape}")
    Pm = block2(curve.control_point_map())  # (2m, 2m): [P_x; P_y]
    m = curve.m
    Px = Pm[:m].reshape(N, d1, 2 * m)
    Py = Pm[m:].reshape(N, d1, 2 * m)
    C = A[:, None, :, 0, None] * Px[:, :, None, :] + A[:, None, :, 1, None] * Py[:, :, None, :]
    C = C.reshape(-1, 2 * m)
    u = np.repeat(b[:, None, :], d1, axis=1).reshape(-1)
    return C, np.full(u.shape, -np.inf), u


def hodograph_limits(
    curve: PiecewiseBezier,
    k: int,
    limit: float,
    norm: Literal["octagon", "box"] = "octagon",
    relax: float = 1.0,
) -> ConstraintBlock:
    """Continuous-time eq. 21 for a :class:`PiecewiseBezier`: bound the control points of the
    k-th derivative (hodograph), hence the derivative everywhere (convex hull property).

    Same ``norm`` semantics as :func:`derivative_limits`; rows ordered (segment, hodograph
    control point, direction).
    """
    _check_norm(norm)
    E = curve.hodograph_map(k)  # (Kh, m)
    R2 = np.zeros((E.shape[0], 2, 2 * curve.m))
    R2[:, 0, : curve.m] = E
    R2[:, 1, curve.m :] = E
    C = _direction_rows(R2, norm)
    u = np.full(C.shape[0], float(limit) * _APOTHEM[norm] * relax)
    return C, -u, u
