"""Piecewise Bezier trajectory basis (the paper's future-work option, Sec. VII).

Drop-in alternative to :class:`planner.polynomial.PolynomialBasis` (same ``rows``, ``rows2``,
``derivative_gram``, ``evaluate``, ``shift``), so the costs (eq. 12-18) and constraints
(eq. 19-21) accept either.

**Decision variables are the control points themselves**::

    D = [P_x (m entries); P_y (m entries)],   m = num_segments * (degree + 1)

with each axis ordered segment-major: ``[P_{0,0}, ..., P_{0,d}, P_{1,0}, ..., P_{N-1,d}]``.
Segment ``s`` covers ``[s h, (s+1) h]``, ``h = T / N``, with local time ``u = (t - s h)/h`` and
``x(t) = sum_i P_{s,i} B_{i,d}(u)`` (Bernstein polynomials).  Segments are independent until the
``continuity()`` equality rows tie them together (C^r at each junction); these rows must be
added to the QP.  ``control_point_map()`` is consequently an identity selection, and by the
convex hull property a segment whose control points lie in a convex polytope lies in it
entirely (see :func:`planner.constraints.control_point_regions`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from math import comb

import numpy as np
from numpy.typing import ArrayLike

from .polynomial import (
    FloatArray,
    PolynomialBasis,
    as_times,
    block2,
    cached,
    falling_factorial,
    two_axis,
)


def bernstein_to_power(degree: int) -> FloatArray:
    """``Mb`` (d+1, d+1): power coefficients in ``u`` of ``sum_i P_i B_{i,d}(u)`` are ``Mb @ P``.

    ``B_{i,d}(u) = C(d,i) u^i (1-u)^(d-i) = sum_{j>=i} C(d,i) C(d-i, j-i) (-1)^(j-i) u^j``.
    """
    d = degree
    Mb = np.zeros((d + 1, d + 1))
    for i in range(d + 1):
        for j in range(i, d + 1):
            Mb[j, i] = comb(d, i) * comb(d - i, j - i) * (-1.0) ** (j - i)
    return Mb


def difference_matrix(degree: int, k: int) -> FloatArray:
    """k-th forward difference ``(d-k+1, d+1)``.

    ``(Delta^k P)_i = sum_r (-1)^(k-r) C(k,r) P_{i+r}``.
    """
    d = degree
    out = np.zeros((d - k + 1, d + 1))
    for i in range(d - k + 1):
        for r in range(k + 1):
            out[i, i + r] = (-1.0) ** (k - r) * comb(k, r)
    return out


@dataclass(frozen=True)
class PiecewiseBezier:
    """``num_segments`` Bezier pieces of ``degree`` on ``[0, horizon]``, equal durations.

    ``continuity_order`` r (``-1 <= r <= degree``) is the highest derivative made continuous at
    the junctions by :meth:`continuity` (``-1``: no rows).  Times outside ``[0, T]`` use the
    first/last segment's polynomial extrapolation; a time exactly on a junction uses the later
    segment (equal to the earlier one up to order r once ``continuity()`` holds).
    """

    num_segments: int
    degree: int
    horizon: float = 3.0
    continuity_order: int = 2
    fit_nodes_per_segment: int = 0  # 0 -> degree + 2 Gauss-Legendre nodes (used by ``shift``)
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)
    _local: PolynomialBasis = field(init=False, repr=False, compare=False, hash=False)
    _Mb: FloatArray = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if self.num_segments < 1 or self.degree < 0:
            raise ValueError("num_segments must be >= 1 and degree >= 0")
        if not self.horizon > 0:
            raise ValueError(f"horizon must be positive, got {self.horizon}")
        if not -1 <= self.continuity_order <= self.degree:
            raise ValueError("continuity_order must lie in [-1, degree]")
        object.__setattr__(self, "horizon", float(self.horizon))
        nq = self.fit_nodes_per_segment or self.degree + 2
        if nq < self.degree + 1:
            raise ValueError("fit_nodes_per_segment must be >= degree + 1")
        object.__setattr__(self, "fit_nodes_per_segment", int(nq))
        object.__setattr__(self, "_local", PolynomialBasis(self.degree, self.segment_duration))
        object.__setattr__(self, "_Mb", bernstein_to_power(self.degree))

    # ------------------------------------------------------------------ sizes
    @property
    def segment_duration(self) -> float:
        """``h = T / num_segments``."""
        return self.horizon / self.num_segments

    @property
    def m(self) -> int:
        """Control points per axis (``num_segments * (degree + 1)``)."""
        return self.num_segments * (self.degree + 1)

    @property
    def n_vars(self) -> int:
        """Length of ``D`` (``2 m``)."""
        return 2 * self.m

    # ------------------------------------------------------------------ rows
    def _rows(self, ts: FloatArray, k: int) -> FloatArray:
        h = self.segment_duration
        seg = np.clip(np.floor(ts / h).astype(int), 0, self.num_segments - 1)
        local = self._local._rows(ts - seg * h, k) @ self._Mb  # (S, d+1)
        out = np.zeros((ts.shape[0], self.num_segments, self.degree + 1))
        out[np.arange(ts.shape[0]), seg] = local
        return out.reshape(ts.shape[0], self.m)

    def rows(self, ts: ArrayLike, k: int = 0) -> FloatArray:
        """``(len(ts), m)`` map from one axis' control points to ``d^k x/dt^k`` at ``ts``.

        Cached and read-only, like :meth:`PolynomialBasis.rows`.
        """
        ts = as_times(ts)
        key = ("rows", k, ts.shape[0], ts.tobytes())
        return cached(self._cache, key, lambda: self._rows(ts, k))

    def rows2(self, ts: ArrayLike, k: int = 0) -> FloatArray:
        """Two-axis rows ``(len(ts), 2, 2m)`` (same layout as :meth:`PolynomialBasis.rows2`)."""
        ts = as_times(ts)
        return cached(
            self._cache,
            ("rows2", k, ts.shape[0], ts.tobytes()),
            lambda: two_axis(self.rows(ts, k)),
        )

    def derivative_gram(self, k: int) -> FloatArray:
        """``M`` (m, m) with ``P^T M P = int_0^T (d^k x/dt^k)^2 dt``: exact, block-diagonal."""

        def build() -> FloatArray:
            G = self._Mb.T @ self._local.derivative_gram(k) @ self._Mb
            return np.kron(np.eye(self.num_segments), G)

        return cached(self._cache, ("gram", k), build)

    def evaluate(self, coeffs: ArrayLike, ts: ArrayLike, k: int = 0) -> FloatArray:
        """k-th derivative of the 2-D curve ``D`` (2m,) at ``ts``: shape ``(len(ts), 2)``."""
        P = np.asarray(coeffs, dtype=float).reshape(2, self.m)
        return self.rows(ts, k) @ P.T

    # ------------------------------------------------------------------ structure
    def continuity(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """C^r junction equalities ``(C, l, u)`` on ``D`` (l == u == 0).

        Per axis, rows are ordered (junction, derivative order 0..r); the two axes are stacked
        axis-major (``block2``): ``2 (N-1)(r+1)`` rows in all.
        """

        def build() -> FloatArray:
            N, d, r = self.num_segments, self.degree, self.continuity_order
            h = self.segment_duration
            rows = np.zeros((N - 1, r + 1, N, d + 1))
            for q in range(r + 1):
                end = self._local._rows(np.array([h]), q)[0] @ self._Mb
                start = self._local._rows(np.array([0.0]), q)[0] @ self._Mb
                rows[np.arange(N - 1), q, np.arange(N - 1)] = end
                rows[np.arange(N - 1), q, np.arange(1, N)] = -start
            return block2(rows.reshape((N - 1) * (r + 1), self.m))

        C = cached(self._cache, ("continuity",), build)
        z = np.zeros(C.shape[0])
        return C, z, z.copy()

    def control_point_map(self) -> FloatArray:
        """``(Kx, m)`` map from one axis' decision entries to its control points (``Kx == m``).

        The decision variables *are* the control points, so this is the identity; control
        point ``i`` of segment ``s`` is row ``s * (degree + 1) + i``.  Use ``block2`` for both axes.
        """
        return cached(self._cache, ("cpmap",), lambda: np.eye(self.m))

    def hodograph_map(self, k: int) -> FloatArray:
        """``(N (d-k+1), m)``: control points of the k-th time derivative, per segment.

        ``d^k x/dt^k`` on segment s is a Bezier curve of degree ``d-k`` with control points
        ``h^-k d!/(d-k)! Delta^k P_s``; bounding them bounds the derivative (convex hull).
        """

        def build() -> FloatArray:
            d = self.degree
            scale = falling_factorial(np.array([d]), k)[0] * self.segment_duration ** (-k)
            E = scale * difference_matrix(d, k)
            return np.kron(np.eye(self.num_segments), E)

        return cached(self._cache, ("hodograph", k), build)

    def control_points(self, coeffs: ArrayLike) -> FloatArray:
        """Control points of ``D`` as ``(num_segments, degree + 1, 2)``."""
        P = np.asarray(coeffs, dtype=float).reshape(2, self.num_segments, self.degree + 1)
        return np.moveaxis(P, 0, -1)

    # ------------------------------------------------------------------ time shift
    def _fit_operator(self) -> tuple[FloatArray, FloatArray]:
        """Fit times ``tau`` and ``F`` (m, len(tau)) with ``F @ y`` the constrained LS fit."""
        key = ("fit",)
        hit = self._cache.get(key)
        if hit is None:
            h, N = self.segment_duration, self.num_segments
            xg, wg = np.polynomial.legendre.leggauss(self.fit_nodes_per_segment)
            tau = ((np.arange(N)[:, None] + 0.5 * (xg[None, :] + 1.0)) * h).reshape(-1)
            w = np.tile(0.5 * h * wg, N)
            R = self._rows(tau, 0)
            Cc = self.continuity()[0][: (N - 1) * (self.continuity_order + 1), : self.m]
            nc = Cc.shape[0]
            K = np.zeros((self.m + nc, self.m + nc))
            K[: self.m, : self.m] = R.T @ (w[:, None] * R)
            K[: self.m, self.m :] = Cc.T
            K[self.m :, : self.m] = Cc
            rhs = np.zeros((self.m + nc, tau.shape[0]))
            rhs[: self.m] = (R * w[:, None]).T
            F = np.linalg.solve(K, rhs)[: self.m]
            F.flags.writeable = False
            hit = (tau, F)
            self._cache[key] = hit
        return hit

    def shift(self, coeffs: ArrayLike, dt: float) -> FloatArray:
        """Least-squares refit of ``t -> x(t + dt)`` on the same knots (continuity kept exactly).

        The shifted curve's knots move by ``dt``, so in general it is not representable on the
        fixed knots; we take the L2-best fit (Gauss-Legendre quadrature on each segment) subject
        to the ``continuity()`` equalities.  Exact when the shifted curve is representable, e.g.
        ``dt`` a multiple of the segment duration, or a curve that is one polynomial of degree
        ``<= degree``.  Initial velocity/acceleration are only approximately preserved.
        """
        tau, F = self._fit_operator()
        P = np.asarray(coeffs, dtype=float).reshape(2, self.m)
        y = self._rows(tau + float(dt), 0) @ P.T  # (len(tau), 2)
        return (F @ y).T.reshape(-1)
