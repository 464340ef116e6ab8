"""Forward simulation of peers (paper section V-A, eq. 2) and their sizes (section V-B).

A peer's state ``(p, v, a)`` was stamped ``age`` seconds ago (its message latency), so the
position predicted for a sample time ``t`` measured from now uses the forward time
``tau = age + t`` (eq. 2 with ``t - t_delta = age + t``).

Models (``model=``):

- ``'constant_acceleration'`` (default): ``p + v tau + a tau^2 / 2``. This is the kinematics of
  a constant acceleration, and it is consistent with the transmitted state: its derivative at
  ``tau = 0`` is ``v`` and its second derivative is ``a``.
- ``'paper'``: eq. 2 as printed, ``p + v tau + a tau^2``. Its second derivative is ``2 a``, so
  it predicts twice the transmitted acceleration; kept to reproduce the paper.
- ``'constant_velocity'``: ``p + v tau`` (ignores a noisy acceleration).

Optional limits (off by default, so the models above are exact):

- ``vmax``: once the predicted speed ``|v + a_eff tau|`` reaches ``vmax`` the acceleration
  stops and the peer keeps that velocity. A peer already faster than ``vmax`` and still
  speeding up keeps its current velocity. (``a_eff`` is ``a``, ``2 a`` for 'paper', 0.)
- ``no_reverse``: a braking peer (``v . a < 0``) is not extrapolated into driving backwards:
  at ``tau_r = -|v|^2 / (v . a_eff)``, where the predicted velocity would stop pointing along
  the current one (``v(tau) . v <= 0``), the acceleration stops. A pure brake (``a`` opposite
  to ``v``) comes to rest there; the along-track part is zero at that instant in any case.
"""

from __future__ import annotations

import numpy as np

from mrenv.sensors import footprint_radius

__all__ = ["PREDICTION_MODELS", "peer_radius", "predict_peers"]

# Factor on a: position = p + v tau + 0.5 * factor * a * tau^2.
PREDICTION_MODELS: dict[str, float] = {
    "constant_acceleration": 1.0,
    "paper": 2.0,
    "constant_velocity": 0.0,
}


def _limit_times(v: np.ndarray, a: np.ndarray, vmax: float | None, no_reverse: bool) -> np.ndarray:
    """Per peer, the forward time after which the acceleration is switched off (inf: never)."""
    K = v.shape[0]
    t_stop = np.full(K, np.inf)
    vv = np.einsum("ki,ki->k", v, v)
    va = np.einsum("ki,ki->k", v, a)
    aa = np.einsum("ki,ki->k", a, a)
    moving_acc = aa > 0.0
    if vmax is not None:
        vmax = float(vmax)
        if vmax <= 0.0:
            raise ValueError(f"vmax must be > 0, got {vmax}")
        c = vv - vmax * vmax  # < 0: currently below vmax
        disc = va * va - aa * c
        with np.errstate(invalid="ignore", divide="ignore"):
            root = (-va + np.sqrt(np.maximum(disc, 0.0))) / aa  # time |v(tau)| = vmax, later root
        below = c < 0.0
        t_v = np.where(below, root, np.where((va >= 0.0) | (disc < 0.0), 0.0, root))
        t_v = np.where(moving_acc, t_v, np.inf)
        t_stop = np.minimum(t_stop, np.maximum(t_v, 0.0))
    if no_reverse:
        braking = (va < 0.0) & moving_acc
        with np.errstate(invalid="ignore", divide="ignore"):
            t_r = np.where(braking, -vv / va, np.inf)
        t_stop = np.minimum(t_stop, t_r)
    return t_stop


def predict_peers(
    p: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    age: np.ndarray | float,
    sample_times: np.ndarray,
    model: str = "constant_acceleration",
    *,
    vmax: float | None = None,
    no_reverse: bool = False,
) -> np.ndarray:
    """Predicted positions ``(K, S, 2)`` of K peers at S sample times from now (eq. 2).

    ``p, v, a``: ``(K, 2)`` states stamped ``age`` (scalar or ``(K,)``) seconds ago;
    ``sample_times``: ``(S,)`` seconds from now. See the module docstring for the models and
    the optional ``vmax`` / ``no_reverse`` limits.
    """
    try:
        factor = PREDICTION_MODELS[model]
    except KeyError:
        allowed = ", ".join(repr(k) for k in PREDICTION_MODELS)
        raise ValueError(f"unknown prediction model {model!r}; allowed: {allowed}") from None
    p = np.asarray(p, dtype=np.float64).reshape(-1, 2)
    K = p.shape[0]
    v = np.asarray(v, dtype=np.float64).reshape(K, 2)
    a_eff = factor * np.asarray(a, dtype=np.float64).reshape(K, 2)
    age = np.broadcast_to(np.asarray(age, dtype=np.float64), (K,))
    t = np.asarray(sample_times, dtype=np.float64).reshape(-1)
    tau = age[:, None] + t[None, :]  # (K, S) forward time since the stamp
    if (vmax is None and not no_reverse) or factor == 0.0:
        return (
            p[:, None, :]
            + v[:, None, :] * tau[..., None]
            + (0.5 * a_eff)[:, None, :] * (tau * tau)[..., None]
        )
    t_stop = _limit_times(v, a_eff, vmax, no_reverse)  # (K,)
    tau_a = np.minimum(tau, t_stop[:, None])  # accelerating part
    tau_c = tau - tau_a  # coasting part, at the velocity reached at t_stop
    t_fin = np.where(np.isfinite(t_stop), t_stop, 0.0)
    v_stop = v + a_eff * t_fin[:, None]
    return (
        p[:, None, :]
        + v[:, None, :] * tau_a[..., None]
        + (0.5 * a_eff)[:, None, :] * (tau_a * tau_a)[..., None]
        + v_stop[:, None, :] * tau_c[..., None]
    )


# Section V-B: a circle peer as its radius, a box peer as its circumscribed circle (the paper
# uses a square of the diagonal; the circle is the smallest rotation-invariant cover).
peer_radius = footprint_radius
