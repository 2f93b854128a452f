"""Torque-limited trajectory optimisation of the recovery on the MuJoCo model itself (iLQR).

Research code of scripts/recovery_trajopt.py (docs/results.md "Trajectory optimisation on MuJoCo"),
imported from this folder; no package uses it.

The reduced linear model of ``rl.control.mpc`` neither bounds the simulated recovery nor rules out
a faster one (it over-predicts the roller drag at speed, docs/results.md). This module optimises the
recovery on the roller-level simulator: the wheel torques of the first ``horizon`` control periods
from one trial's true initial state, every wheel within ``limit`` [N m], minimising the benchmark's
tracking errors, by iterative LQR (Gauss-Newton, Levenberg-Marquardt regularised) with the
derivatives of MuJoCo's own step, ``mujoco.mjd_transitionFD``, chained over the control period's
substeps (zero-order hold). Control-limited (box-QP) steps keep every wheel within the limit,
and a step is accepted only if the plan stays within a hard tilt and lowers the cost, optionally
with the cost of what follows the plan (the controller taking over) added. The plan knows the
state and the command exactly (clairvoyant) and sees no sensor noise: what it reaches is the best
transient found under the limit, a target for any controller, not a proof that nothing does
better (iLQR stops where its steps no longer lower the cost enough).

State: MuJoCo's tangent state (dq, qvel) of size 2 nv; outputs: y = (vx, vy) of the velocimeter in
frame B [m/s], the torso's body yaw rate wz and roll and pitch rates [rad/s], and roll and pitch
[rad] (the benchmark's signals). Units SI.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.rotations import euler_zyx
from rl.tasks import physics_steps

OUTPUTS = ("vx", "vy", "wz", "wx", "wy", "roll", "pitch")
TRACKED = (0, 1, 2)  # indices of OUTPUTS compared with the command (vx, vy, wz)
ROLL_PITCH = (5, 6)
FD_EPS = 1e-6  # mjd_transitionFD perturbation
STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class RecoveryCost:
    """Cost of a recovery plan (SI units squared, summed over the control periods 1..N).

    Running: ``tracking_weights`` e^2 of the tracked outputs (e = y - command) plus ``tilt_weight``
    (|tilt| - soft_tilt)_+^2 per roll/pitch and ``control_weight`` |u|^2 on the wheel torques [N m]; a
    plan whose roll or pitch passes ``hard_tilt`` costs infinity. Terminal (period N, for the
    hand-over to a feedback controller): ``terminal_weight`` times the tracked errors and the roll and
    pitch rates, ``terminal_tilt_weight`` times the roll and pitch from ``balance_tilt``."""

    command: tuple[float, float, float]
    tracking_weights: tuple[float, float, float] = (1.0, 1.0, 10.0)  # vx, vy [per (m/s)^2], wz [per (rad/s)^2]
    soft_tilt: float = math.radians(12.0)  # rad, the benchmark fails a trial at 20 deg
    tilt_weight: float = 1000.0
    hard_tilt: float = math.radians(18.0)  # rad, a plan passing it is rejected
    control_weight: float = 1e-6
    terminal_weight: float = 10.0
    terminal_tilt_weight: float = 10.0
    balance_tilt: tuple[float, float] = (0.0, 0.0)  # rad, roll and pitch of the upright balance

    def residual(self, y: np.ndarray, terminal: bool) -> tuple[np.ndarray, np.ndarray]:
        """(r, weights): the cost of one period is sum(weights * r^2); r is linear in y where active."""
        e = np.zeros(len(OUTPUTS))
        w = np.zeros(len(OUTPUTS))
        e[list(TRACKED)] = y[list(TRACKED)] - np.asarray(self.command, float)
        w[list(TRACKED)] = np.asarray(self.tracking_weights) * (self.terminal_weight if terminal else 1.0)
        if terminal:
            e[3:5], w[3:5] = y[3:5], self.terminal_weight
            e[5:7], w[5:7] = y[5:7] - np.asarray(self.balance_tilt), self.terminal_tilt_weight
        else:
            over = np.abs(y[5:7]) - self.soft_tilt
            e[5:7] = np.where(over > 0, np.sign(y[5:7]) * over, 0.0)
            w[5:7] = np.where(over > 0, self.tilt_weight, 0.0)
        return e, w

    def period_cost(self, y: np.ndarray, terminal: bool = False) -> float:
        """The output cost of one control period, sum(weights * r^2) of ``residual``."""
        e, w = self.residual(y, terminal)
        return float((w * e**2).sum())


@dataclass
class Plan:
    """An optimised recovery: wheel torques [N m] per control period, the feedback gains (N, 3, 2nv) of the
    last backward pass (which may be a rejected attempt's), the cost per accepted iteration (the first: the
    initial guess) and ``iterations``, the backward passes run, a final rejected one included."""

    torques: np.ndarray
    cost_history: list[float]
    outputs: np.ndarray  # (N + 1, len(OUTPUTS)) along the plan
    gains: np.ndarray | None = None
    iterations: int = 0
    info: dict = field(default_factory=dict)


class ControlPeriod:
    """One control period of ``m`` (wheel torques held for ``nsub`` substeps) from MjData states."""

    def __init__(
        self, m: mujoco.MjModel, d0: mujoco.MjData, idx: RobotIndex | None = None, fd_eps: float = FD_EPS
    ) -> None:
        self.m, self.idx, self.fd_eps = m, idx or RobotIndex.from_model(m), fd_eps
        self.d = mujoco.MjData(m)
        mujoco.mj_copyData(self.d, m, d0)
        self.x0 = self.get_state(d0)
        self.nsub = physics_steps(m)
        self.wheels = list(self.idx.wheel_actuators)
        self.nx = 2 * m.nv + m.na

    def get_state(self, d: mujoco.MjData) -> np.ndarray:
        s = np.empty(mujoco.mj_stateSize(self.m, STATE))
        mujoco.mj_getState(self.m, d, s, STATE)
        return s

    def set_state(self, s: np.ndarray) -> None:
        mujoco.mj_setState(self.m, self.d, s, STATE)

    def step(self, s: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Full integration state after one period from ``s`` with wheel torques ``u`` [N m]."""
        self.set_state(s)
        self.d.ctrl[self.wheels] = u
        for _ in range(self.nsub):
            mujoco.mj_step(self.m, self.d)
        return self.get_state(self.d)

    def linearize(self, s: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) of one period at (s, u): tangent state (2nv + na) and the wheel torques."""
        self.set_state(s)
        self.d.ctrl[self.wheels] = u
        A = np.eye(self.nx)
        B = np.zeros((self.nx, len(self.wheels)))
        Aj = np.zeros((self.nx, self.nx))
        Bj = np.zeros((self.nx, self.m.nu))
        for _ in range(self.nsub):
            mujoco.mjd_transitionFD(self.m, self.d, self.fd_eps, 0, Aj, Bj, None, None)
            A, B = Aj @ A, Aj @ B + Bj[:, self.wheels]
            mujoco.mj_step(self.m, self.d)
        return A, B

    def outputs(self, s: np.ndarray) -> np.ndarray:
        """OUTPUTS at state ``s``."""
        self.set_state(s)
        mujoco.mj_forward(self.m, self.d)
        return self._outputs()

    def _outputs(self) -> np.ndarray:
        d, idx = self.d, self.idx
        roll, pitch, _ = euler_zyx(d.xmat[idx.torso].reshape(3, 3))
        w = d.qvel[idx.torso_dadr + 3 : idx.torso_dadr + 6]  # free joint: body-frame angular velocity
        vb = idx.sensor(d, N.SENSOR_B_VEL)
        return np.array([vb[0], vb[1], w[2], w[0], w[1], roll, pitch])

    def output_jacobian(self, s: np.ndarray, eps: float = 1e-6) -> np.ndarray:
        """d OUTPUTS / d tangent state at ``s`` (central differences over the torso's free joint, the only
        coordinates the outputs depend on)."""
        m, idx = self.m, self.idx
        J = np.zeros((len(OUTPUTS), self.nx))
        self.set_state(s)
        q0, v0 = self.d.qpos.copy(), self.d.qvel.copy()
        for k in range(6):
            dof = idx.torso_dadr + k
            cols = []
            for sign in (1.0, -1.0):
                dq = np.zeros(m.nv)
                dq[dof] = sign * eps
                qp = q0.copy()
                mujoco.mj_integratePos(m, qp, dq, 1.0)
                self.d.qpos[:], self.d.qvel[:] = qp, v0
                mujoco.mj_forward(m, self.d)
                yq = self._outputs()
                self.d.qpos[:], self.d.qvel[:] = q0, v0
                self.d.qvel[dof] += sign * eps
                mujoco.mj_forward(m, self.d)
                cols.append((yq, self._outputs()))
            J[:, dof] = (cols[0][0] - cols[1][0]) / (2 * eps)
            J[:, m.nv + dof] = (cols[0][1] - cols[1][1]) / (2 * eps)
        return J

    def tangent(self, s: np.ndarray, ref: np.ndarray) -> np.ndarray:
        """Tangent-space difference s - ref (dq from ref to s, qvel, act)."""
        m = self.m
        self.set_state(ref)
        q_ref, v_ref, a_ref = self.d.qpos.copy(), self.d.qvel.copy(), self.d.act.copy()
        self.set_state(s)
        dq = np.zeros(m.nv)
        mujoco.mj_differentiatePos(m, dq, 1.0, q_ref, self.d.qpos)
        return np.concatenate([dq, self.d.qvel - v_ref, self.d.act - a_ref])


def box_qp(H: np.ndarray, g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """min 0.5 x'Hx + g'x with lo <= x <= hi (H positive definite, lo <= hi) for the few controls of one
    period, exactly: every choice of each component free, at lo or at hi, the feasible candidate of least
    cost. Returns (x, free) where ``free`` marks the components not held at a bound."""
    best, best_x, best_free = math.inf, np.clip(np.zeros_like(g), lo, hi), np.zeros(len(g), bool)
    for choice in itertools.product((0, 1, 2), repeat=len(g)):  # 0 free, 1 at lo, 2 at hi
        c = np.array(choice)
        free = c == 0
        x = np.where(c == 1, lo, hi).astype(float)
        if free.any():
            held = ~free
            x[free] = np.linalg.solve(H[np.ix_(free, free)], -(g[free] + H[np.ix_(free, held)] @ x[held]))
            if np.any(x[free] < lo[free] - 1e-12) or np.any(x[free] > hi[free] + 1e-12):
                continue
        f = 0.5 * x @ H @ x + g @ x
        if f < best - 1e-15:
            best, best_x, best_free = f, x, free
    return best_x, best_free


def rollout(
    period: ControlPeriod,
    u: np.ndarray,
    limit: float,
    ref: tuple[list[np.ndarray], np.ndarray, np.ndarray, np.ndarray] | None = None,
    alpha: float = 1.0,
) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """States, wheel torques and outputs of a plan from the period's initial state. With
    ``ref = (states, u, k, K)``: the iLQR forward pass u = clip(u_ref + alpha k + K dx, +-limit)."""
    states, us = [period.x0], []
    for t in range(len(u)):
        ut = np.clip(u[t], -limit, limit)
        if ref is not None:
            s_ref, u_ref, k, K = ref
            ut = np.clip(u_ref[t] + alpha * k[t] + K[t] @ period.tangent(states[-1], s_ref[t]), -limit, limit)
        us.append(ut)
        states.append(period.step(states[-1], ut))
    y = np.array([period.outputs(s) for s in states])
    return states, np.array(us), y


def plan_cost(cost: RecoveryCost, y: np.ndarray, u: np.ndarray) -> float:
    """The plan's cost; infinite when roll or pitch passes ``cost.hard_tilt`` (the plan must stay up)."""
    if np.abs(y[:, list(ROLL_PITCH)]).max() > cost.hard_tilt:
        return math.inf
    total = cost.control_weight * float((u**2).sum())
    for t in range(1, len(y)):
        total += cost.period_cost(y[t], terminal=t == len(y) - 1)
    return total


def optimize_recovery(
    m: mujoco.MjModel,
    d0: mujoco.MjData,
    cost: RecoveryCost,
    initial_torques: np.ndarray,
    limit: float,
    iterations: int = 10,
    rtol: float = 1e-3,
    idx: RobotIndex | None = None,
    fd_eps: float = FD_EPS,
    feedback_mask: np.ndarray | None = None,
    tail: Callable[[np.ndarray], float] | None = None,
) -> Plan:
    """Control-limited iLQR from ``initial_torques`` (N, 3) [N m] (e.g. a feedback controller's, which
    the first rollout reproduces exactly) on the recovery of ``d0``. ``feedback_mask`` (broadcast on
    the gains): which tangent coordinates the forward pass feeds back. ``tail(final_state)``: the cost
    of what follows the plan (e.g. the controller taking over; infinite if it falls), added to the
    plan's cost when a step is accepted or rejected (the derivatives do not see it)."""
    period = ControlPeriod(m, d0, idx, fd_eps)
    after = tail or (lambda _state: 0.0)
    states, u, y = rollout(period, np.asarray(initial_torques, float), limit)
    J = plan_cost(cost, y, u) + after(states[-1])
    history, mu, K, done, steps = [J], 1e-6, None, 0, []
    for _ in range(iterations):
        derivs = [period.linearize(states[t], u[t]) for t in range(len(u))]
        jac = [period.output_jacobian(s) for s in states]
        accepted, J2 = False, J
        while not accepted and mu < 1e3:
            k, K = backward_pass(cost, derivs, jac, y, u, limit, mu)
            if feedback_mask is not None:
                K = K * feedback_mask
            for alpha in (1.0, 0.5, 0.25, 0.1, 0.03):
                s2, u2, y2 = rollout(period, u, limit, (states, u, k, K), alpha)
                J2 = plan_cost(cost, y2, u2)
                if J2 < J:
                    J2 += after(s2[-1])
                if J2 < J:
                    states, u, y, accepted = s2, u2, y2, True
                    steps.append(alpha)
                    break
            mu = mu / 3 if accepted else mu * 10
        done += 1
        if not accepted:
            break
        rel, J = (J - J2) / J, J2
        history.append(J)
        if rel < rtol:
            break
    return Plan(
        torques=u,
        cost_history=history,
        outputs=y,
        gains=K,
        iterations=done,
        info={"limit_Nm": limit, "horizon": len(u), "final_regularization": mu, "line_search_steps": steps},
    )


def backward_pass(
    cost: RecoveryCost,
    derivs: Sequence[tuple[np.ndarray, np.ndarray]],
    jac: Sequence[np.ndarray],
    y: np.ndarray,
    u: np.ndarray,
    limit: float,
    mu: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Newton backward pass of control-limited iLQR: feed-forward k (N, 3) within the torque box
    and gains K (N, 3, nx), zero on the torques held at a limit; ``mu`` regularises the control Hessian."""
    N = len(u)
    e, wt = cost.residual(y[N], terminal=True)
    Vx = jac[N].T @ (wt * e)
    Vxx = jac[N].T @ (wt[:, None] * jac[N])
    k = np.zeros_like(u)
    K = np.zeros((N, u.shape[1], len(Vx)))
    r = cost.control_weight
    for t in range(N - 1, -1, -1):
        A, B = derivs[t]
        lx = np.zeros(len(Vx))
        lxx = np.zeros((len(Vx), len(Vx)))
        if t > 0:
            e, wt = cost.residual(y[t], terminal=False)
            lx, lxx = jac[t].T @ (wt * e), jac[t].T @ (wt[:, None] * jac[t])
        Qx = lx + A.T @ Vx
        Qu = r * u[t] + B.T @ Vx
        Qxx = lxx + A.T @ Vxx @ A
        Quu = r * np.eye(len(Qu)) + B.T @ Vxx @ B
        Qux = B.T @ Vxx @ A
        H = Quu + mu * np.eye(len(Qu))
        k[t], free = box_qp(H, Qu, -limit - u[t], limit - u[t])
        if free.any():
            K[t][free] = -np.linalg.solve(H[np.ix_(free, free)], Qux[free])
        Vx = Qx + K[t].T @ Quu @ k[t] + K[t].T @ Qu + Qux.T @ k[t]
        Vxx = Qxx + K[t].T @ Quu @ K[t] + K[t].T @ Qux + Qux.T @ K[t]
        Vxx = 0.5 * (Vxx + Vxx.T)
    return k, K


class PlannedRecovery:
    """A benchmark controller (rl.tasks.Controller) that sends a plan's torques for its first periods and
    then hands over to ``feedback``. The plan is open loop: it replays exactly only on the model and
    initial state it was optimised for (what the clairvoyant evaluation of scripts/recovery_trajopt.py does)."""

    def __init__(self, torques: np.ndarray, feedback) -> None:
        self.torques = np.asarray(torques, float)
        self.feedback = feedback
        self.k = 0
        self.name = f"planned recovery + {getattr(feedback, 'name', 'feedback')}"

    def reset(self, spec, calib) -> None:
        self.k = 0
        self.feedback.reset(spec, calib)

    def act(self, obs) -> np.ndarray:
        u = self.feedback.act(obs)  # keeps a stateful feedback's estimate current during the plan
        if self.k < len(self.torques):
            u = self.torques[self.k]
        self.k += 1
        return u
