"""Polynomial trajectory basis of the decentralized QP planner (paper eq. 10-11).

The paper writes each axis as ``x(t) = sum_j alpha_j t^j`` with degree ``2n-1`` (eq. 10) and
stacks the coefficients into ``D`` (eq. 11).  Raw monomials in ``t`` over a 3 s horizon are badly
scaled (``t^7`` reaches ~2e3 while ``t^0`` is 1), so this module uses the *normalised* power
basis ``x(t) = sum_j c_j s^j`` with ``s = t / T``; it spans exactly the same polynomials, and
``alpha_j = c_j / T^j``.

Decision-vector layout (shared by every planner module)::

    D = [c_x (m entries); c_y (m entries)],   m = degree + 1

Time is measured from the planning instant: ``t = 0`` is "now" and ``t = T`` (the paper's
``t_h``) is the end of the horizon.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from math import comb
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

_CACHE_MAX = 64


@runtime_checkable
class TrajectoryBasis(Protocol):
    """What costs and constraints need from a basis (polynomial or piecewise Bezier)."""

    degree: int
    horizon: float

    @property
    def m(self) -> int:
        """Number of coefficients per axis; the decision vector has ``2 m`` entries."""
        ...

    def rows(self, ts: ArrayLike, k: int = 0) -> FloatArray: ...

    def rows2(self, ts: ArrayLike, k: int = 0) -> FloatArray: ...

    def derivative_gram(self, k: int) -> FloatArray: ...

    def evaluate(self, coeffs: ArrayLike, ts: ArrayLike, k: int = 0) -> FloatArray: ...

    def shift(self, coeffs: ArrayLike, dt: float) -> FloatArray: ...


def block2(M: ArrayLike) -> FloatArray:
    """Two-axis block-diagonal ``diag(M, M)`` acting on ``D = [c_x; c_y]``."""
    M = np.asarray(M, dtype=float)
    r, c = M.shape
    out = np.zeros((2 * r, 2 * c))
    out[:r, :c] = M
    out[r:, c:] = M
    return out


def falling_factorial(j: NDArray[np.int64], k: int) -> FloatArray:
    """``j! / (j-k)!`` elementwise (0 where ``j < k``)."""
    j = np.asarray(j)
    out = np.ones(j.shape, dtype=float)
    for i in range(k):
        out *= j - i
    out[j < k] = 0.0
    return out


def _times_key(ts: FloatArray, k: int) -> tuple[int, int, bytes]:
    return (k, ts.shape[0], ts.tobytes())


@dataclass(frozen=True)
class PolynomialBasis:
    """Single polynomial of ``degree`` per axis on ``[0, horizon]`` (paper eq. 10-11).

    Normalised power basis ``x(t) = sum_j c_j (t/T)^j``.  The k-th time derivative is
    ``sum_j c_j T^-k j!/(j-k)! s^(j-k)``.  With the paper's ``degree = 2n - 1``, ``n = 3``
    (quintic, 6 coefficients per axis) is the usual choice; ``initial_state`` needs
    ``degree >= 2`` to pin the acceleration.

    Results of ``rows`` / ``derivative_gram`` are cached (read-only arrays) so that calling
    them every planning cycle with the same sample times costs a dictionary look-up.
    """

    degree: int
    horizon: float = 3.0
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        if int(self.degree) != self.degree or self.degree < 0:
            raise ValueError(f"degree must be a non-negative integer, got {self.degree}")
        if not self.horizon > 0:
            raise ValueError(f"horizon must be positive, got {self.horizon}")
        object.__setattr__(self, "degree", int(self.degree))
        object.__setattr__(self, "horizon", float(self.horizon))

    @property
    def m(self) -> int:
        """Coefficients per axis (``degree + 1``)."""
        return self.degree + 1

    @property
    def n_vars(self) -> int:
        """Length of the decision vector ``D`` (``2 m``)."""
        return 2 * self.m

    # ------------------------------------------------------------------ rows
    def _rows(self, ts: FloatArray, k: int) -> FloatArray:
        j = np.arange(self.m)
        ff = falling_factorial(j, k) * self.horizon ** (-k)
        expo = np.maximum(j - k, 0)
        s = ts[:, None] / self.horizon
        return ff[None, :] * s ** expo[None, :]

    def rows(self, ts: ArrayLike, k: int = 0) -> FloatArray:
        """Matrix ``(len(ts), m)`` mapping one axis' coefficients to ``d^k x/dt^k`` at ``ts``.

        Times outside ``[0, T]`` extrapolate the polynomial.  The returned array is cached and
        read-only; copy it before modifying.
        """
        ts = as_times(ts)
        return cached(self._cache, ("rows",) + _times_key(ts, k), lambda: self._rows(ts, k))

    def rows2(self, ts: ArrayLike, k: int = 0) -> FloatArray:
        """Two-axis rows, shape ``(len(ts), 2, 2m)``: ``rows2[i, a] @ D`` is axis ``a``'s value.

        ``rows2(ts, k).reshape(-1, 2m)`` therefore orders rows time-major
        ``[x(t0), y(t0), x(t1), y(t1), ...]``.
        """
        ts = as_times(ts)
        return cached(
            self._cache, ("rows2",) + _times_key(ts, k), lambda: two_axis(self.rows(ts, k))
        )

    # ------------------------------------------------------------------ grams
    def derivative_gram(self, k: int) -> FloatArray:
        """Closed-form ``M`` (m, m) with ``c^T M c = int_0^T (d^k x/dt^k)^2 dt`` (eq. 12-13).

        ``M_ij = T^(1-2k) ff(i,k) ff(j,k) / (i + j - 2k + 1)`` for ``i, j >= k`` (else 0),
        where ``ff(j, k) = j!/(j-k)!``.
        """
        return cached(self._cache, ("gram", k), lambda: power_gram(self.degree, self.horizon, k))

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, coeffs: ArrayLike, ts: ArrayLike, k: int = 0) -> FloatArray:
        """k-th derivative of the 2-D trajectory ``D`` (2m,) at ``ts``: shape ``(len(ts), 2)``."""
        C = np.asarray(coeffs, dtype=float).reshape(2, self.m)
        return self.rows(ts, k) @ C.T

    # ------------------------------------------------------------------ time shift
    def shift_matrix(self, dt: float) -> FloatArray:
        """``S`` (m, m) with ``S @ c`` the coefficients of ``t -> x(t + dt)`` (exact).

        With ``delta = dt / T``: ``c'_i = sum_{j >= i} C(j, i) delta^(j - i) c_j``.
        """
        binom = cached(self._cache, ("binom",), lambda: binomial_upper(self.m))
        j = np.arange(self.m)
        expo = j[None, :] - j[:, None]
        return binom * (float(dt) / self.horizon) ** np.maximum(expo, 0)

    def shift(self, coeffs: ArrayLike, dt: float) -> FloatArray:
        """Re-express ``D`` (planned ``dt`` seconds ago) from the new planning instant.

        Returns ``D'`` with ``x'(t) = x(t + dt)`` for all t, over a horizon of the same
        length (the tail beyond the old horizon is the polynomial's extrapolation).  Exact.
        Used to warm start the QP and for the "follow the previous solution" fallback.
        """
        C = np.asarray(coeffs, dtype=float).reshape(2, self.m)
        return (C @ self.shift_matrix(dt).T).reshape(-1)


def power_gram(degree: int, horizon: float, k: int) -> FloatArray:
    """Gram of the k-th derivative for the normalised power basis on ``[0, horizon]``."""
    j = np.arange(degree + 1)
    ff = falling_factorial(j, k)
    denom = (j[:, None] + j[None, :] - 2 * k + 1).astype(float)
    mask = (j[:, None] >= k) & (j[None, :] >= k)
    M = np.zeros((degree + 1, degree + 1))
    M[mask] = (np.outer(ff, ff)[mask] / denom[mask]) * horizon ** (1 - 2 * k)
    return M


def binomial_upper(m: int) -> FloatArray:
    """Upper-triangular ``B_ij = C(j, i)`` (zero below the diagonal), shape (m, m)."""
    B = np.zeros((m, m))
    for i in range(m):
        for j in range(i, m):
            B[i, j] = comb(j, i)
    return B


def two_axis(r: FloatArray) -> FloatArray:
    """Per-axis rows ``r`` (S, m) to two-axis rows (S, 2, 2m) on ``D = [c_x; c_y]``."""
    S, m = r.shape
    out = np.zeros((S, 2, 2 * m))
    out[:, 0, :m] = r
    out[:, 1, m:] = r
    return out


def as_times(ts: ArrayLike) -> FloatArray:
    """Sample times as a contiguous 1-D float array."""
    return np.ascontiguousarray(np.atleast_1d(np.asarray(ts, dtype=float)).reshape(-1))


def cached(cache: dict, key: tuple, build: Callable[[], FloatArray]) -> FloatArray:
    """Look ``key`` up in ``cache``; build, freeze (read-only) and store it on a miss."""
    hit = cache.get(key)
    if hit is None:
        hit = build()
        hit.flags.writeable = False
        if len(cache) >= _CACHE_MAX:
            cache.clear()
        cache[key] = hit
    return hit
