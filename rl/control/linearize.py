"""Linearization of the roller-level ballbot around upright, reduced to a controllable state.

The full MuJoCo state in tangent space has ``2*nv + na`` entries (about 122 for the
robot: two free joints, three wheels, 36 rollers, 10 servo joints).  Most of it is not
a state a balancing controller can or should act on: roller angles/rates are slaved to
the ball by contact, wheel angles are cyclic, the ball's vertical position is fixed by the
floor, the ball's orientation is irrelevant (a sphere), servo joints are held.

We therefore linearize the full transition with :func:`mujoco.mjd_transitionFD` (one
physics step, tangent space, free joints through ``mj_differentiatePos``/
``mj_integratePos``), compose it over one control period (5 physics steps = 0.01 s),
and reduce it to the 10-dimensional state (heading frame, SI units)

    z = [px, py, roll, pitch, yaw, vx, vy, wx, wy, wz]

(ball-centre position [m], torso ZYX Euler roll/pitch/yaw [rad], ball-centre velocity
[m/s], torso angular velocity [rad/s]) with an explicit lift ``L`` (reduced -> full,
built from rigid motions of the robot about the ball centre, no-slip ball rolling and
the wheel/roller velocities that satisfy every wheel-ball contact) and a projection
``P`` (full -> reduced, the Jacobian of the reduced-state map), so that
``A_r = P A^N L`` and ``B_r = P (sum_k A^k) B_wheels``.

Wheel actuators with MuJoCo's actuator ``delay`` (what ``ballbot diagnose --write-model`` writes
for a latency finding) cannot be linearized as they are (``mjd_transitionFD`` refuses models
with a history buffer): :func:`delay_free_model` rebuilds the model without the delays, and
:func:`augment_input_delay` adds the delay back to the reduced model as a history of the
commands already sent (docs/lqr.md, "Wheel actuator delay").
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from model_gen.index import RobotIndex
from model_gen.rotations import euler_zyx, rot_from_euler_zyx, rot_z, wrap_angle
from model_gen.state import (  # noqa: F401 - re-exported: the linearization's users import them from here
    lift_velocity,
    match_passive_rates,
    restart_history,
    set_rigid_pose,
    upright_data,
)
from rl.tasks import physics_steps
from tribology.errors import BallbotError

REDUCED_STATE = ("px", "py", "roll", "pitch", "yaw", "vx", "vy", "wx", "wy", "wz")


REDUCED_UNITS = ("m", "m", "rad", "rad", "rad", "m/s", "m/s", "rad/s", "rad/s", "rad/s")


class UncontrollableError(BallbotError):
    """The reduced linearization is not controllable from the wheel torques."""


class DelayModelError(BallbotError):
    """A model with actuator delays cannot be rebuilt without them (no MJCF source to rebuild from)."""


def wheel_delays(m: mujoco.MjModel, idx: RobotIndex | None = None) -> np.ndarray:
    """Actuator ``delay`` [s] of each wheel motor (RobotIndex order), 0 where there is none."""
    idx = idx or RobotIndex.from_model(m)
    return np.array([float(m.actuator_delay[a]) for a in idx.wheel_actuators])


def wheel_delay_steps(m: mujoco.MjModel, idx: RobotIndex | None = None) -> np.ndarray:
    """Input delay of each wheel motor in whole physics steps, as MuJoCo applies it.

    With ``interp`` zoh the force at time t uses the newest command sample at or before
    t - delay, so a delay of 7.5 physics steps acts as 8: ceil(delay / timestep) (the
    1e-9 guards exact multiples, as ``model_gen.mjcf_mapping.apply_latency`` does); a
    history shorter than that (``nsample`` < ceil) delays by ``nsample`` steps (measured,
    MuJoCo 4.1). Linear/cubic interpolation is treated as zoh (off by < 1 physics step).
    """
    idx = idx or RobotIndex.from_model(m)
    out = []
    for a in idx.wheel_actuators:
        delay = float(m.actuator_delay[a])
        n = int(math.ceil(delay / m.opt.timestep - 1e-9)) if delay > 0 else 0
        nsample = int(m.actuator_history[a, 0])
        out.append(min(n, nsample) if nsample > 0 else n)
    return np.array(out, dtype=int)


def _source_spec(m: mujoco.MjModel, source: str | Path | mujoco.MjSpec | None) -> mujoco.MjSpec:
    """An MjSpec that compiles to ``m`` (its in-memory changes written back with ``copy_back``)."""
    if isinstance(source, mujoco.MjSpec):
        spec = source.copy()
    elif source:
        spec = mujoco.MjSpec.from_file(str(source))
    else:
        # no source given: the XML MuJoCo keeps of the model it loaded last; works when ``m`` is that model
        with tempfile.TemporaryDirectory(prefix="ballbot_delay_free_") as tmp:
            path = Path(tmp) / "model.xml"
            try:
                mujoco.mj_saveLastXML(str(path), m)
            except Exception as exc:  # noqa: BLE001 - MuJoCo raises ValueError or its own errors here
                raise DelayModelError(
                    "the model has actuator delays, which the linearization cannot take; rebuilding it "
                    f"without them needs its MJCF (pass the model path): {str(exc).strip().splitlines()[0]}"
                ) from None
            spec = mujoco.MjSpec.from_file(str(path))
    try:
        spec.compile()
        spec.copy_back(m)  # values changed on the compiled model (e.g. by a caller) go into the copy too
    except ValueError as exc:
        raise DelayModelError(f"the model does not match its MJCF source: {str(exc).strip().splitlines()[0]}") from None
    return spec


def delay_free_model(m: mujoco.MjModel, source: str | Path | mujoco.MjSpec | None = None) -> mujoco.MjModel:
    """``m`` without actuator and sensor delays (``m`` itself when it has none), for ``mjd_transitionFD``.

    Done with MjSpec: the compiled-model fields cannot express it, since ``actuator_delay = 0``
    and ``actuator_history = 0`` on a copy still leave the size ``nhistory`` > 0, and
    ``mjd_transitionFD`` refuses any model with a history buffer. The spec comes from
    ``source`` (an MJCF path or an MjSpec of ``m``), else from MuJoCo's copy of the XML it
    loaded last; ``copy_back(m)`` carries values changed on ``m`` after compiling. Every
    actuator and sensor loses its delay (``delay = 0``, ``nsample = 0``); only the wheel
    motors' delay matters to the design (the servos hold, the sensors are not in the
    transition), and it is accounted for by :func:`augment_input_delay`.
    """
    if m.nhistory == 0:
        return m
    spec = _source_spec(m, source)
    for el in (*spec.actuators, *spec.sensors):
        el.delay = 0.0
        el.nsample = 0
    out = spec.compile()
    if (out.nq, out.nv, out.nu, out.na) != (m.nq, m.nv, m.nu, m.na) or out.nhistory != 0:
        raise DelayModelError("rebuilding the model without actuator delays changed its dimensions")
    return out


def reduced_state(
    m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, goal: tuple[float, float, float] = (0.0, 0.0, 0.0)
) -> np.ndarray:
    """True reduced state (see REDUCED_STATE) in the heading frame, relative to ``goal``.

    Needs ``d.xpos/xmat`` and ``d.cvel`` (after mj_forward or mj_step).
    """
    R = d.xmat[idx.torso].reshape(3, 3)
    roll, pitch, yaw = euler_zyx(R)
    Rh = rot_z(yaw)
    p = d.xpos[idx.ball]
    v6 = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, idx.ball, v6, 0)
    w6 = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, idx.torso, w6, 0)
    e_p = Rh.T @ np.array([p[0] - goal[0], p[1] - goal[1], 0.0])
    v_h = Rh.T @ v6[3:]
    w_h = Rh.T @ w6[:3]
    return np.array([e_p[0], e_p[1], roll, pitch, wrap_angle(yaw - goal[2]), v_h[0], v_h[1], w_h[0], w_h[1], w_h[2]])


def lift_matrix(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, delta: float = 1e-6) -> np.ndarray:
    """L: (2nv+na) x 10 tangent-space perturbation for a unit reduced-state perturbation."""
    nx = 2 * m.nv + m.na
    L = np.zeros((nx, 10))
    q0 = d.qpos.copy()
    dq = np.zeros(m.nv)
    for j in range(5):
        z = np.zeros(5)
        z[j] = delta
        q1 = set_rigid_pose(m, q0, idx, np.array([z[0], z[1], 0.0]), rot_from_euler_zyx(z[2], z[3], z[4]))
        mujoco.mj_differentiatePos(m, dq, delta, q0, q1)
        L[: m.nv, j] = dq
    for j in range(5):
        e = np.zeros(5)
        e[j] = 1.0
        L[m.nv : 2 * m.nv, 5 + j] = lift_velocity(m, d, idx, e)
    return L


def projection_matrix(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex, delta: float = 1e-6) -> np.ndarray:
    """P: 10 x (2nv+na), the Jacobian of :func:`reduced_state` in tangent space (central differences)."""
    nx = 2 * m.nv + m.na
    P = np.zeros((10, nx))
    dd = mujoco.MjData(m)
    q0, v0 = d.qpos.copy(), d.qvel.copy()

    def f(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        dd.qpos[:] = q
        dd.qvel[:] = v
        mujoco.mj_kinematics(m, dd)
        mujoco.mj_comPos(m, dd)
        mujoco.mj_comVel(m, dd)
        return reduced_state(m, dd, idx)

    for i in range(m.nv):
        e = np.zeros(m.nv)
        e[i] = delta
        qp, qm = q0.copy(), q0.copy()
        mujoco.mj_integratePos(m, qp, e, 1.0)
        mujoco.mj_integratePos(m, qm, -e, 1.0)
        zp, zm = f(qp, v0), f(qm, v0)
        dz = zp - zm
        dz[4] = wrap_angle(dz[4])
        P[:, i] = dz / (2 * delta)
        P[:, m.nv + i] = (f(q0, v0 + e) - f(q0, v0 - e)) / (2 * delta)
    return P


def balance_tilt(
    m: mujoco.MjModel, idx: RobotIndex | None = None, arm_targets: np.ndarray | None = None, iterations: int = 2
) -> tuple[float, float]:
    """(roll, pitch) [rad] that puts the CoM of everything above the ball over the ball centre.

    At this tilt the robot is in equilibrium with zero wheel torque (gravity passes through
    the ball centre); the LQR is linearized here and regulates the tilt to it.
    """
    idx = idx or RobotIndex.from_model(m).require_free_ball()
    roll = pitch = 0.0
    for _ in range(iterations):
        d = upright_data(m, idx, arm_targets=arm_targets, tilt=(roll, pitch), settle_steps=200)
        R = d.xmat[idx.torso].reshape(3, 3)
        c = R.T @ (d.subtree_com[idx.torso] - d.xpos[idx.ball])
        roll = math.atan2(c[1], c[2])
        pitch = math.atan2(-c[0], math.hypot(c[1], c[2]))
    return roll, pitch


@dataclass
class Linearization:
    """Reduced discrete model z[k+1] = A z[k] + B u[k] at the control period ``dt`` [s]."""

    A: np.ndarray  # 10 x 10
    B: np.ndarray  # 10 x 3, input = wheel torques [N m]
    dt: float
    physics_dt: float
    n_substeps: int
    L: np.ndarray
    P: np.ndarray
    A_full: np.ndarray  # one physics step, tangent space
    B_full: np.ndarray  # one physics step, wheel columns only
    residual: np.ndarray  # reduced drift at u = 0 over one control period (equilibrium check)
    ctrlrange: np.ndarray  # 3 x 2 wheel torque limits [N m]
    z_eq: np.ndarray  # reduced state at the linearization point (roll/pitch = balance tilt)
    state_names: tuple[str, ...] = REDUCED_STATE

    def controllability(self, tol: float = 1e-8) -> tuple[bool, list[str]]:
        """PBH test on every eigenvalue; returns (controllable, descriptions of uncontrollable modes)."""
        return controllability(self.A, self.B, tol)


def controllability(A: np.ndarray, B: np.ndarray, tol: float = 1e-8) -> tuple[bool, list[str]]:
    """Popov-Belevitch-Hautus test of (A, B) with a relative tolerance.

    An eigenvalue lambda is uncontrollable when the smallest singular value of
    [A - lambda I, B] is below ``tol`` times the norm of [A, B]; the description names
    the reduced states that dominate its left eigenvector.
    """
    n = A.shape[0]
    scale = max(np.linalg.norm(np.hstack([A, B]), 2), 1e-300)
    lam, W = np.linalg.eig(A.T)
    bad = []
    for k, lk in enumerate(lam):
        M = np.hstack([A - lk * np.eye(n), B])
        smin = np.linalg.svd(M, compute_uv=False)[-1]
        if smin < tol * scale:
            w = np.abs(W[:, k])
            names = [REDUCED_STATE[i] for i in np.argsort(w)[::-1][:3] if w[i] > 0.2 * w.max()]
            bad.append(f"eigenvalue {lk.real:.4f}{lk.imag:+.4f}j in {'/'.join(names)}")
    return (not bad), bad


@dataclass(frozen=True)
class InputDelay:
    """Wheel input delay as the reduced discrete model sees it (per wheel, RobotIndex order).

    ``steps`` physics steps = ``periods`` whole control periods + ``sub`` physics steps
    (0 <= sub < n_substeps); within a control period the first ``sub`` physics steps still
    apply u[k - periods - 1], the rest u[k - periods]. ``history`` is the number of past
    commands u[k-1] ... u[k-history] the model needs.
    """

    delay_s: tuple[float, ...]  # s, the actuators' ``delay``
    steps: tuple[int, ...]  # physics steps MuJoCo delays by (wheel_delay_steps)
    n_substeps: int  # physics steps per control period
    physics_dt: float  # s

    @property
    def periods(self) -> tuple[int, ...]:
        return tuple(n // self.n_substeps for n in self.steps)

    @property
    def sub(self) -> tuple[int, ...]:
        return tuple(n % self.n_substeps for n in self.steps)

    @property
    def history(self) -> int:
        return max((p + (s > 0) for p, s in zip(self.periods, self.sub)), default=0)

    @property
    def accounted_s(self) -> tuple[float, ...]:
        """Delay [s] the design accounts for: whole physics steps (>= the actuator delay)."""
        return tuple(n * self.physics_dt for n in self.steps)

    def to_json(self) -> dict:
        return {
            "input_delay_s": list(self.delay_s),
            "input_delay_physics_steps": list(self.steps),
            "input_delay_accounted_s": list(self.accounted_s),
            "input_delay_control_periods": [n / self.n_substeps for n in self.steps],
            "input_history_periods": self.history,
        }


def input_delay(m: mujoco.MjModel, lin: Linearization, idx: RobotIndex | None = None) -> InputDelay:
    """The wheel input delay of ``m`` (the delayed model) at the control period of ``lin``."""
    idx = idx or RobotIndex.from_model(m)
    return InputDelay(
        delay_s=tuple(float(x) for x in wheel_delays(m, idx)),
        steps=tuple(int(n) for n in wheel_delay_steps(m, idx)),
        n_substeps=lin.n_substeps,
        physics_dt=lin.physics_dt,
    )


def delayed_input_matrices(lin: Linearization, delay: InputDelay) -> list[np.ndarray]:
    """C_0 ... C_h (each 10 x 3) of z[k+1] = A z[k] + sum_i C_i u[k-i] for the delayed plant.

    Physics step j of period k applies u[k - p] for j >= s and u[k - p - 1] for j < s
    (wheel delay p N + s steps), so wheel w's column of B splits into
    B0 = P sum_{i < N - s} A^i B_w (to C_p) and B1 = P sum_{N - s <= i < N} A^i B_w (to C_{p+1}),
    with B0 + B1 = B_r (one physics step A, B_w: ``lin.A_full``, ``lin.B_full``).
    """
    N = lin.n_substeps
    C = [np.zeros_like(lin.B) for _ in range(delay.history + 1)]
    for w, (p, s) in enumerate(zip(delay.periods, delay.sub)):
        if s == 0:
            C[p][:, w] += lin.B[:, w]
            continue
        Ai = np.linalg.matrix_power(lin.A_full, N - s)
        b1 = np.zeros(lin.A_full.shape[0])
        for _ in range(s):  # sum_{i = N-s}^{N-1} A^i B_w
            b1 += Ai @ lin.B_full[:, w]
            Ai = lin.A_full @ Ai
        B1 = lin.P @ b1
        C[p][:, w] += lin.B[:, w] - B1
        C[p + 1][:, w] += B1
    return C


def augment_input_delay(lin: Linearization, delay: InputDelay) -> tuple[np.ndarray, np.ndarray]:
    """(A_a, B_a) of the delayed plant on the state x = [z, u[k-1], ..., u[k-h]] (10 + 3 h).

    x[k+1] = A_a x[k] + B_a u[k]: the first block row is the reduced model with the delayed
    input (:func:`delayed_input_matrices`), the others shift the command history.
    """
    C = delayed_input_matrices(lin, delay)
    h, n, nu = delay.history, lin.A.shape[0], lin.B.shape[1]
    A = np.zeros((n + nu * h, n + nu * h))
    B = np.zeros((n + nu * h, nu))
    A[:n, :n] = lin.A
    for i in range(1, h + 1):
        A[:n, n + nu * (i - 1) : n + nu * i] = C[i]
    B[:n] = C[0]
    if h:
        B[n : n + nu] = np.eye(nu)
        for i in range(1, h):
            A[n + nu * i : n + nu * (i + 1), n + nu * (i - 1) : n + nu * i] = np.eye(nu)
    return A, B


def linearize(
    m: mujoco.MjModel,
    d0: mujoco.MjData | None = None,
    control_dt: float = 0.01,
    eps: float = 1e-6,
    centered: bool = True,
    check: bool = True,
) -> Linearization:
    """Linearize ``m`` around upright (or around ``d0``) and reduce it; see the module docstring.

    Raises ModelInterfaceError for missing names, UncontrollableError when (A_r, B_r)
    fails the PBH test.
    """
    idx = RobotIndex.from_model(m).require_free_ball()
    d = d0 if d0 is not None else upright_data(m, idx, tilt=balance_tilt(m, idx))
    nsub = physics_steps(m, control_dt)
    nx = 2 * m.nv + m.na
    A = np.zeros((nx, nx))
    Bf = np.zeros((nx, m.nu))
    dd = mujoco.MjData(m)
    mujoco.mj_copyData(dd, m, d)
    mujoco.mjd_transitionFD(m, dd, eps, centered, A, Bf, None, None)
    Bw = Bf[:, list(idx.wheel_actuators)]
    L = lift_matrix(m, d, idx)
    P = projection_matrix(m, d, idx)
    AN = np.eye(nx)
    BN = np.zeros_like(Bw)
    for _ in range(nsub):
        BN = A @ BN + Bw
        AN = A @ AN
    Ar = P @ AN @ L
    Br = P @ BN
    # equilibrium drift: reduced state change over one period from d at u = 0
    dd = mujoco.MjData(m)
    mujoco.mj_copyData(dd, m, d)
    dd.ctrl[list(idx.wheel_actuators)] = 0.0
    z0 = reduced_state(m, dd, idx)
    for _ in range(nsub):
        mujoco.mj_step(m, dd)
    res = reduced_state(m, dd, idx) - z0
    ctrlrange = np.array(
        [m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else [-np.inf, np.inf] for a in idx.wheel_actuators],
        dtype=float,
    )
    lin = Linearization(
        A=Ar,
        B=Br,
        dt=nsub * m.opt.timestep,
        physics_dt=float(m.opt.timestep),
        n_substeps=nsub,
        L=L,
        P=P,
        A_full=A,
        B_full=Bw,
        residual=res,
        ctrlrange=ctrlrange,
        z_eq=z0,
    )
    if check:
        ok, bad = lin.controllability()
        if not ok:
            hint = " (wheel torques do not reach the ball: B is zero)" if np.abs(Br).max() < 1e-12 else ""
            raise UncontrollableError(
                f"linearization around upright is uncontrollable from the wheel torques{hint}: " + "; ".join(bad[:4])
            )
    return lin
