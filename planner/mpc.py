"""Unicycle MPC tracker: the paper's ground-robot tracker (section VI: 2 s horizon, 10 Hz).

The robot is a kinematic unicycle x = (p, theta), u = (v, omega), discretised with the MPC step
h (0.1 s = 10 Hz) over K = horizon / h steps (forward Euler, as the env's unicycle)::

    p_{k+1} = p_k + h v_k (cos theta_k, sin theta_k),     theta_{k+1} = theta_k + h omega_k.

Each solve linearises this model around a nominal input sequence (the previous solution,
shifted by the time elapsed since it; the measured inputs held at the start) rolled out from
the measured state, so that the predicted positions are affine in the inputs:
p_k = pbar_k + M_v (v - vbar) + M_w (w - wbar) (linear time-varying MPC; one Gauss-Newton
step per control cycle, two from a cold start, each backtracked on the nonlinear cost; the
nominal improves from cycle to cycle). The QP (solved by the planner's backend)::

    minimise  sum_k q_pos |p_k - p_ref(k h)|^2 + q_final |p_K - p_ref(K h)|^2
              + r_v |v|^2 + r_w |w|^2 + r_dv |D v|^2 + r_dw |D w|^2 + r_trust |u - ubar|^2
    subject to |v_k| <= v_max,  |omega_k| <= omega_max,  |v_k - v_{k-1}| <= a_max h
               (v_{-1} = the measured forward speed),

D the first difference with the measured input before the first step.

Only the position of the plan is tracked: the heading follows from the unicycle model, so a plan
at rest (no defined direction) costs nothing to track. The angular rate limit is not in the
observation; rate changes of omega are penalised instead (`r_dw`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from planner.qp import QPResult, QPStatus, make_backend


@dataclass(frozen=True)
class MPCWeights:
    """Cost weights of `UnicycleMPC` (positions in m, inputs in m/s and rad/s)."""

    q_pos: float = 10.0  # per-step position error
    q_final: float = 20.0  # extra weight on the last step's position
    r_v: float = 0.01  # forward speed
    r_w: float = 0.01  # yaw rate
    r_dv: float = 1.0  # change of forward speed between steps
    r_dw: float = 0.05  # change of yaw rate between steps
    r_trust: float = 0.01  # distance from the nominal (keeps the linearisation valid)


class UnicycleMPC:
    """Linear time-varying MPC that tracks a position reference with a unicycle.

    `UnicycleMPC(horizon=2.0, step=0.1, backend='proxsuite')`; call `solve(...)` once per
    control cycle with the plan sampled at `step, 2 step, ..., horizon` from now. Returns the
    first input (v, omega) and the QP result; on a failed QP the caller falls back (the planner
    uses the offset-point law).
    """

    def __init__(self, horizon: float = 2.0, step: float = 0.1, backend: str = "proxsuite",
                 weights: MPCWeights | None = None) -> None:
        if not (step > 0 and horizon >= step):
            raise ValueError(f"UnicycleMPC needs 0 < step <= horizon; got step={step}, "
                             f"horizon={horizon}")
        self.h = float(step)
        self.K = K = int(round(horizon / step))
        self.w = weights or MPCWeights()
        self.times = self.h * np.arange(1, K + 1)  # reference times of p_1 .. p_K
        self.backend = make_backend(backend, 2 * K, 3 * K)
        # constant rows: v bounds, omega bounds, forward-speed rate (v_k - v_{k-1})
        I = np.eye(K)
        D = I - np.eye(K, k=-1)
        Z = np.zeros((K, K))
        self._C = np.block([[I, Z], [Z, I], [D, Z]])
        # the parts of the QP that do not change between cycles
        w = self.w
        qk = np.full(K, w.q_pos)
        qk[-1] += w.q_final
        self._Q = np.repeat(qk, 2)  # position weight per row (k, axis)
        DtD = D.T @ D
        self._H_const = np.zeros((2 * K, 2 * K))  # smoothness and regularisation
        self._H_const[:K, :K] = 2.0 * w.r_dv * DtD
        self._H_const[K:, K:] = 2.0 * w.r_dw * DtD
        reg = np.concatenate((np.full(K, w.r_v + w.r_trust), np.full(K, w.r_w + w.r_trust)))
        self._H_const[np.diag_indices(2 * K)] += 2.0 * reg
        self.u_nominal: np.ndarray | None = None  # (K, 2) the last solution, the next nominal

    def reset(self) -> None:
        self.u_nominal = None
        self.backend.reset()

    # --- model --------------------------------------------------------------------------------
    def rollout(self, p: np.ndarray, theta: float, u: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """Positions p_1..p_K (K, 2) and headings theta_0..theta_{K-1} of the nonlinear model."""
        h = self.h
        th = theta + h * np.concatenate(([0.0], np.cumsum(u[:-1, 1])))
        steps = h * u[:, 0:1] * np.column_stack((np.cos(th), np.sin(th)))
        return p + np.cumsum(steps, axis=0), th

    def sensitivities(self, theta_nom: np.ndarray, v_nom: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """M_v, M_w (K, 2, K): d p_k / d v_j and d p_k / d omega_j at the nominal.

        p_k depends on v_j (j < k) through h (cos, sin)(theta_j) and on omega_i through every
        later heading: d p_k / d omega_i = sum_{i < j < k} h^2 v_j (-sin, cos)(theta_j).
        """
        K, h = self.K, self.h
        c = np.column_stack((np.cos(theta_nom), np.sin(theta_nom)))  # (K, 2)
        n = np.column_stack((-c[:, 1], c[:, 0]))
        k = np.arange(1, K + 1)[:, None]
        j = np.arange(K)[None, :]
        before = (j < k).astype(float)  # (K rows: p_1..p_K, K cols: input index)
        M_v = h * before[:, None, :] * c.T[None, :, :]
        W = (h * h) * v_nom[:, None] * n  # (K, 2)
        P = np.vstack((np.zeros(2), np.cumsum(W, axis=0)))  # P[m] = sum_{j<m} W_j
        M_w = (P[1:, :, None] - P[None, 1:, :].transpose(0, 2, 1)) * before[:, None, :]
        return M_v, M_w

    # --- one cycle ----------------------------------------------------------------------------
    def solve(self, p: np.ndarray, theta: float, v_meas: float, w_meas: float,
              p_ref: np.ndarray, v_max: float, w_max: float, a_max: float,
              elapsed: float = 0.0, time_limit: float = math.inf) -> tuple[np.ndarray, QPResult]:
        """First input (v, omega) tracking `p_ref` (K, 2) at `times`, and the QP result.

        `elapsed`: time since the previous solve; its inputs shifted by it are the nominal.
        `time_limit` (s) bounds the QP solves together (TIME_LIMIT when reached).
        """
        t0 = time.perf_counter()
        cold = self.u_nominal is None
        u_nom = self.nominal(elapsed, v_meas, w_meas)
        roll = self.rollout(p, theta, u_nom)
        j_nom = self._cost(roll[0], v_meas, w_meas, p_ref, u_nom)
        # From rest the yaw rate has no effect on the linearised positions (d p / d omega is
        # proportional to the nominal speed): a cold start takes a second Gauss-Newton step.
        for _ in range(2 if cold else 1):
            sol, res = self._solve_linearised(roll, v_meas, w_meas, p_ref, v_max, w_max,
                                              a_max, u_nom,
                                              time_limit - (time.perf_counter() - t0))
            if sol is None:
                self.u_nominal = None
                self.backend.reset()
                return np.array([v_meas, w_meas]), res
            # Backtracking on the nonlinear cost: a full step from a slow nominal overshoots
            # (the linearisation makes turning look cheap) and can oscillate between +-omega_max.
            for alpha in (1.0, 0.5, 0.25, 0.125):
                trial = u_nom + alpha * (sol - u_nom)
                trial_roll = self.rollout(p, theta, trial)
                j = self._cost(trial_roll[0], v_meas, w_meas, p_ref, trial)
                if j <= j_nom:
                    break
            u_nom, j_nom, roll = trial, j, trial_roll  # the shortest step if none descends
        self.u_nominal = u_nom
        return u_nom[0].copy(), res

    def cost(self, p: np.ndarray, theta: float, v_meas: float, w_meas: float,
             p_ref: np.ndarray, u: np.ndarray) -> float:
        """The QP's objective evaluated on the nonlinear model (without the trust term)."""
        return self._cost(self.rollout(p, theta, u)[0], v_meas, w_meas, p_ref, u)

    def _cost(self, pos: np.ndarray, v_meas: float, w_meas: float, p_ref: np.ndarray,
              u: np.ndarray) -> float:
        """`cost` from the positions `pos` (K, 2) that `u` rolls out to."""
        w = self.w
        err = ((pos - p_ref) ** 2).sum(axis=1)
        dv = np.diff(np.concatenate(([v_meas], u[:, 0])))
        dw = np.diff(np.concatenate(([w_meas], u[:, 1])))
        return float(w.q_pos * err.sum() + w.q_final * err[-1] + w.r_v * (u[:, 0] ** 2).sum()
                     + w.r_w * (u[:, 1] ** 2).sum() + w.r_dv * (dv ** 2).sum()
                     + w.r_dw * (dw ** 2).sum())

    def _solve_linearised(self, roll, v_meas, w_meas, p_ref, v_max, w_max, a_max, u_nom,
                          time_limit: float = math.inf):
        """One Gauss-Newton step around `u_nom`, whose rollout (positions, headings) is `roll`."""
        K, h, w = self.K, self.h, self.w
        p_nom, th_nom = roll
        M_v, M_w = self.sensitivities(th_nom, u_nom[:, 0])
        M = np.concatenate((M_v, M_w), axis=2).reshape(2 * K, 2 * K)  # rows (k, axis)
        u0 = u_nom.T.reshape(-1)  # [v_0..v_{K-1}, w_0..w_{K-1}]
        d = (p_nom - p_ref).reshape(-1) - M @ u0  # p - p_ref = d + M u
        MQ = M.T * self._Q
        H = 2.0 * MQ @ M + self._H_const
        g = 2.0 * MQ @ d - 2.0 * w.r_trust * u0
        # smoothness (v_k - v_{k-1})^2 with v_{-1} = measured, same for omega
        g[0] -= 2.0 * w.r_dv * v_meas
        g[K] -= 2.0 * w.r_dw * w_meas
        dv = a_max * h
        l = np.concatenate((np.full(K, -v_max), np.full(K, -w_max), np.full(K, -dv)))
        u = np.concatenate((np.full(K, v_max), np.full(K, w_max), np.full(K, dv)))
        l[2 * K] += v_meas  # first rate row: v_0 - v_meas within +-dv
        u[2 * K] += v_meas
        if l[2 * K] > u[2 * K] or l[2 * K] > v_max or u[2 * K] < -v_max:
            # measured speed beyond the limits (noise): let the first step only move toward them
            l[2 * K], u[2 * K] = -np.inf, np.inf
        res = self.backend.solve(0.5 * (H + H.T), g, self._C, l, u, time_limit=time_limit)
        if res.status is not QPStatus.SOLVED or res.x is None:
            return None, res
        return res.x.reshape(2, K).T, res

    def nominal(self, elapsed: float, v_meas: float, w_meas: float) -> np.ndarray:
        """The previous solution shifted by `elapsed` (held at its end); else hold the
        measured inputs."""
        K, h = self.K, self.h
        if self.u_nominal is None:
            return np.tile([v_meas, w_meas], (K, 1)).astype(float)
        t_prev = h * np.arange(K)
        t_new = elapsed + t_prev
        return np.column_stack([np.interp(t_new, t_prev, self.u_nominal[:, i]) for i in range(2)])

