"""Fixed-gain discrete LQR around upright on the reduced 10-state model (see docs/lqr.md).

Design: z[k+1] = A z[k] + B u[k] at 100 Hz (from :func:`rl.linearize.linearize`),
u = -K z with K from ``scipy.linalg.solve_discrete_are`` and diagonal Q, R.

Use in the benchmark:
- station keeping: z is the error to the goal (position in the heading frame, yaw
  error wrapped to [-pi, pi), tilt, velocity, rates); the position error is clamped to
  ``pos_clamp`` so a 0.5 m reset offset does not saturate the motors;
- velocity tracking: integral action. The position and yaw slots of z hold the time
  integrals of the velocity and yaw-rate errors (heading frame, clamped, i.e.
  anti-windup), the velocity slots hold v - v_cmd and wz - wz_cmd. This removes the
  steady-state error that the wheels' Coulomb friction and the floor's torsional
  friction would otherwise leave.

The design model is linearized with the wheel/roller ``frictionloss`` set to zero: the
Coulomb dead zone is not differentiable at rest (mjd_transitionFD would see the soft
creep regime of the friction constraint), so it stays in the simulation as an
unmodelled disturbance, exactly as on the robot.

Wheel actuator delay (MuJoCo actuator ``delay``): the design model is linearized without it
and the delay is put back into the reduced model as a history of the commands already sent,
x = [z, u[k-1], ..., u[k-h]]; the LQR gain is computed on that state and the controller
keeps the history of its own commands (docs/lqr.md, "Wheel actuator delay").
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import scipy.linalg

from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.names import N_WHEELS
from model_gen.rotations import euler_zyx, mat_from_quat, rot_z, wrap_angle
from rl.control.linearize import (
    REDUCED_STATE,
    InputDelay,
    Linearization,
    augment_input_delay,
    delay_free_model,
    input_delay,
    linearize,
)
from rl.tasks import Calibration, Observation, TrialSpec
from sysid.output import write_atomic
from tribology.errors import BallbotError

GRAVITY = 9.81  # m/s^2

# Bryson-style maxima: Q_ii = 1 / z_max^2, R_jj = 1 / u_max^2 (SI units)
DEFAULT_Q_MAX = {
    "px": 0.15,
    "py": 0.15,
    "roll": 0.05,
    "pitch": 0.05,
    "yaw": 0.3,
    "vx": 0.3,
    "vy": 0.3,
    "wx": 0.6,
    "wy": 0.6,
    "wz": 0.6,
}
DEFAULT_R_MAX = 0.577  # N m per wheel (R = 3 / (N m)^2)


class LQRError(BallbotError):
    """The Riccati equation has no stabilizing solution for the given weights."""


def parse_weights(text: str | None, names: tuple[str, ...], default: dict[str, float] | float) -> np.ndarray:
    """Weights from 'a,b,c,...' (all values, in state order) or 'name=value,...' (overrides)."""
    if isinstance(default, dict):
        w = np.array([1.0 / default[n] ** 2 for n in names])
    else:
        w = np.full(len(names), 1.0 / float(default) ** 2)
    if not text:
        return w
    parts = [p.strip() for p in text.split(",") if p.strip()]
    try:
        if all("=" in p for p in parts):
            for p in parts:
                k, v = p.split("=", 1)
                if k.strip() not in names:
                    raise BallbotError(f"unknown weight name {k.strip()!r} (names: {', '.join(names)})")
                w[names.index(k.strip())] = float(v)
        elif len(parts) == len(names):
            w = np.array([float(p) for p in parts])
        elif len(parts) == 1:
            w = np.full(len(names), float(parts[0]))
        else:
            raise BallbotError(f"expected {len(names)} weights or name=value pairs, got {text!r}")
    except ValueError:
        raise BallbotError(f"weights must be numbers: {text!r}") from None
    if (w < 0).any() or not np.isfinite(w).all():
        raise BallbotError(f"weights must be finite and non-negative: {text!r}")
    return w


@dataclass
class LQRDesign:
    """Gains and the facts about them (all SI)."""

    K: np.ndarray  # 3 x 10, u = -K z [N m]
    Q: np.ndarray
    R: np.ndarray
    A: np.ndarray
    B: np.ndarray
    dt: float
    eig_open: np.ndarray
    eig_closed: np.ndarray
    controllable: bool
    residual: np.ndarray
    ctrlrange: np.ndarray
    z_eq: np.ndarray
    model_path: str = ""
    meta: dict = field(default_factory=dict)
    delay: InputDelay | None = None  # wheel input delay accounted for (None: the model has none)
    K_history: np.ndarray | None = None  # 3 x 3h, gain on the command history u[k-1] ... u[k-h] [N m / N m]
    A_aug: np.ndarray | None = None  # delayed plant on [z, u[k-1], ..., u[k-h]] (augment_input_delay)
    B_aug: np.ndarray | None = None
    # the same law in predictor form, u = -K_pred z_hat - K_pred_history h with z_hat = predictor [z, h]
    # (z predicted ``delay.periods`` whole control periods ahead; split_predictor)
    predictor: np.ndarray | None = None  # 10 x (10 + 3h)
    K_pred: np.ndarray | None = None  # 3 x 10
    K_pred_history: np.ndarray | None = None  # 3 x 3h
    K_delay_free: np.ndarray | None = None  # 3 x 10, the LQR of the same model without the delay (for comparison)

    def controller_gains(self) -> dict:
        """LQRController fields that run this design: K (and K_history, predictor with a delay)."""
        if self.delay is None:
            return {"K": np.asarray(self.K, float)}
        if self.predictor is None:
            return {"K": np.asarray(self.K, float), "K_history": np.asarray(self.K_history, float)}
        return {
            "K": np.asarray(self.K_pred, float),
            "K_history": np.asarray(self.K_pred_history, float),
            "predictor": np.asarray(self.predictor, float),
        }

    def to_json(self) -> dict:
        c = lambda e: [[float(x.real), float(x.imag)] for x in e]  # noqa: E731
        return {
            "schema": "ballbot-sysid/lqr/1",
            "model": self.model_path,
            "dt_s": self.dt,
            "state": list(REDUCED_STATE),
            "input": list(N.WHEEL_ACTUATORS),
            "K": self.K.tolist(),
            "Q_diag": np.diag(self.Q).tolist(),
            "R_diag": np.diag(self.R).tolist(),
            "A": self.A.tolist(),
            "B": self.B.tolist(),
            "eig_open": c(self.eig_open),
            "eig_closed": c(self.eig_closed),
            "spectral_radius_closed": float(np.abs(self.eig_closed).max()),
            "controllable": self.controllable,
            "equilibrium_residual": self.residual.tolist(),
            "balance_tilt_rad": [float(self.z_eq[2]), float(self.z_eq[3])],
            "ctrlrange_Nm": self.ctrlrange.tolist(),
            **self.meta,
            **self._delay_json(),
        }

    def _delay_json(self) -> dict:
        """Keys of the input delay (zeros and no history without one); K above is the gain on z."""
        if self.delay is None:
            return {
                "input_delay_s": [0.0] * N_WHEELS,
                "input_delay_physics_steps": [0] * N_WHEELS,
                "input_history_periods": 0,
                "K_history": [[] for _ in range(N_WHEELS)],
            }
        out = {
            **self.delay.to_json(),
            "K_history": self.K_history.tolist(),
            "A_aug": self.A_aug.tolist(),
            "B_aug": self.B_aug.tolist(),
        }
        if self.predictor is not None:
            out.update(
                predictor_periods=min(self.delay.periods),
                predictor=self.predictor.tolist(),
                K_pred=self.K_pred.tolist(),
                K_pred_history=self.K_pred_history.tolist(),
            )
        out["K_delay_free"] = self.K_delay_free.tolist()
        return out


def design_model(m: mujoco.MjModel, source: str | Path | mujoco.MjSpec | None = None) -> mujoco.MjModel:
    """Copy of ``m`` used for linearization: without actuator delays (``delay_free_model``; ``source``:
    the MJCF path or MjSpec of ``m``, needed only when ``m`` has delays) and without the dry friction
    that sticks at rest (``frictionless_copy``)."""
    return frictionless_copy(delay_free_model(m, source))


def frictionless_copy(m: mujoco.MjModel) -> mujoco.MjModel:
    """Copy of ``m`` without the dry-friction terms that stick at rest (actuator delays stay).

    Removed: wheel and roller ``frictionloss`` (the Coulomb dead zone) and the ball-floor
    rolling friction. At rest both sit inside their friction cones, so a finite-difference
    linearization sees them as stiff constraints (a stuck wheel, a ball that does not
    roll) although their torque bound is tiny (rolling: mu_roll * N ~ 0.02 N m).
    The torsional ball-floor friction stays: it is the "ball does not spin" assumption.
    The noslip post-processor is switched off: it projects tiny slips exactly onto the
    friction cone, so finite differences of size eps ~ 1e-6 see rolling "stuck" (ball
    velocity decaying 17 % per step where the simulation at 1 cm/s loses 1 %).
    """
    from rl.randomization import ball_floor_geoms

    out = copy.deepcopy(m)
    idx = RobotIndex.from_model(out).require_free_ball()
    out.dof_frictionloss[list(idx.passive_dofs)] = 0.0
    out.opt.noslip_iterations = 0
    pairs, floor = ball_floor_geoms(out, idx)
    for p in pairs:
        out.pair_friction[p, 3:5] = 0.0
    if not pairs:
        for g in (*idx.ball_geoms, *floor):
            out.geom_friction[g, 2] = 0.0
    return out


def split_predictor(
    A_aug: np.ndarray, K_z: np.ndarray, K_history: np.ndarray, periods: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The augmented law u = -K_z z - K_history h in predictor form (None for ``periods`` 0).

    z_hat = M [z, h], the reduced state ``periods`` control periods ahead when the commands
    still in flight (h) arrive (rows of A_aug^periods; u[k] does not reach z before then);
    with K_pred = K_z Phi^-1 (Phi = M[:, :10]) and K_rest = K_history - K_pred Gamma
    (Gamma = M[:, 10:]), -K_pred z_hat - K_rest h equals the augmented law exactly. For a delay
    of whole control periods K_pred is the delay-free LQR gain and K_rest is zero (to rounding).
    Returns (M, K_pred, K_rest).
    """
    if periods <= 0:
        return None
    n = K_z.shape[1]
    M = np.linalg.matrix_power(A_aug, periods)[:n]
    K_pred = np.linalg.solve(M[:, :n].T, K_z.T).T
    return M, K_pred, K_history - K_pred @ M[:, n:]


def solve_lqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    try:
        P = scipy.linalg.solve_discrete_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LQRError(f"discrete Riccati equation has no stabilizing solution ({exc})") from None
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def design(
    m: mujoco.MjModel,
    q: str | None = None,
    r: str | None = None,
    model_path: str = "",
    lin: Linearization | None = None,
    source: str | Path | mujoco.MjSpec | None = None,
) -> LQRDesign:
    """Linearize ``m`` (friction- and delay-free design copy) and compute the LQR gains.

    With wheel actuator delays the gain is computed on the reduced state augmented with the
    command history (``augment_input_delay``, zero weight on the history): K is its part on z,
    K_history its part on u[k-1] ... u[k-h]. ``source`` (default ``model_path``): the MJCF path
    or MjSpec of ``m``, from which the delay-free copy is rebuilt.
    """
    lin = lin or linearize(design_model(m, source if source is not None else (model_path or None)))
    Q = np.diag(parse_weights(q, REDUCED_STATE, DEFAULT_Q_MAX))
    R = np.diag(parse_weights(r, N.WHEEL_JOINTS, DEFAULT_R_MAX))
    delay = input_delay(m, lin)
    K_history = A_aug = B_aug = split = K_delay_free = None
    if not any(delay.steps):
        delay = None
        K = solve_lqr(lin.A, lin.B, Q, R)
        eig_cl = np.linalg.eigvals(lin.A - lin.B @ K)
    else:
        A_aug, B_aug = augment_input_delay(lin, delay)
        n = lin.A.shape[0]
        Q_aug = np.zeros_like(A_aug)
        Q_aug[:n, :n] = Q
        K_aug = solve_lqr(A_aug, B_aug, Q_aug, R)
        K, K_history = K_aug[:, :n], K_aug[:, n:]
        eig_cl = np.linalg.eigvals(A_aug - B_aug @ K_aug)
        split = split_predictor(A_aug, K, K_history, min(delay.periods))
        K_delay_free = solve_lqr(lin.A, lin.B, Q, R)
    if np.abs(eig_cl).max() >= 1.0:
        raise LQRError(f"closed loop is not stable (spectral radius {np.abs(eig_cl).max():.4f})")
    ok, _ = lin.controllability()
    idx = RobotIndex.from_model(m).require_free_ball()
    meta = {
        "wheel_frictionloss_Nm": [float(m.dof_frictionloss[i]) for i in idx.wheel_dofs],
        "wheel_damping_Nms": [float(m.dof_damping[i]) for i in idx.wheel_dofs],
        "wheel_armature_kgm2": [float(m.dof_armature[i]) for i in idx.wheel_dofs],
    }
    return LQRDesign(
        K=K,
        Q=Q,
        R=R,
        A=lin.A,
        B=lin.B,
        dt=lin.dt,
        eig_open=np.linalg.eigvals(lin.A),
        eig_closed=eig_cl,
        controllable=ok,
        residual=lin.residual,
        ctrlrange=lin.ctrlrange,
        z_eq=lin.z_eq,
        model_path=model_path,
        meta=meta,
        delay=delay,
        K_history=K_history,
        A_aug=A_aug,
        B_aug=B_aug,
        K_delay_free=K_delay_free,
        **(dict(zip(("predictor", "K_pred", "K_pred_history"), split)) if split else {}),
    )


# The teacher: the LQR of the evaluation model without memory (clamped errors, no references or
# integrals), balancing about the tilt that puts the measured x_COM over the ball (random arms),
# plus a feed-forward of the model's (identified) wheel friction (``friction_feedforward``).
# Saturation keeps the balancing (differential) wheel torques and gives yaw what is left, at 2.2 N m
# per wheel: per-wheel clipping at 2.5 N m turned saturated balance torques into a spin and lost
# 35-45 % of the 5-deg-tilt trials; at 2.5 N m a lightly loaded wheel (random arms) climbed off the
# ball in 2 of 20 trials, at 2.2 N m in none (validation seed 1, docs/rl.md "Teacher").
TEACHER_OPTIONS: tuple[tuple[str, object], ...] = (
    ("static", True),
    ("com_tilt", True),
    ("saturation", "balance_first"),
    ("torque_limit", 2.2),
)
# velocity tracking also leans into the commanded turn and allows a larger velocity error, 0.45 m/s
# (faster transients; with per-wheel clipping 0.35 m/s already cost level-3 success, 95 -> 80 %;
# with the balance-first saturation 0.45 m/s keeps 100 % on levels 1-4, 0.6 m/s drops level 4 to 90 %);
# station keeping clamps the position error at 0.4 m instead of 0.25 m (returns at ~0.15 m/s
# instead of ~0.1 m/s after a 1 m excursion, so the 10-s range window sees the robot at the goal)
TEACHER_OPTIONS_TASK = {"velocity": (("turn_lean", True), ("vel_clamp", 0.45)), "station": (("pos_clamp", 0.4),)}
# Q overrides of the teacher's design (names of REDUCED_STATE, raw Q values): a stiffer yaw-rate
# loop (wz max 0.08 rad/s instead of 0.6) against the floor's torsional friction; velocity tracking
# stiffer still, wz max 0.05 rad/s (validation seed 1, 50 trials, levels 1 / 3 / 4: yaw-rate MAE
# 1.56 / 1.70 / 1.53 -> 1.28 / 1.45 / 1.28e-2 rad/s, vx and vy unchanged, 100 % success;
# docs/rl.md "Teacher")
TEACHER_Q = "wz=150"
TEACHER_Q_TASK = {"velocity": "wz=400", "station": TEACHER_Q}


def teacher_q(task: str) -> str:
    """Q overrides of the warm-start teacher of ``task`` (``ballbot eval --controller lqr-teacher``)."""
    return TEACHER_Q_TASK[task]


def teacher_options(m: mujoco.MjModel, task: str) -> tuple[tuple[str, object], ...]:
    """LQRController options of the warm-start teacher (``ballbot eval --controller lqr-teacher``)."""
    return TEACHER_OPTIONS + TEACHER_OPTIONS_TASK[task] + (("friction_ff", friction_feedforward(m)),)


@dataclass(frozen=True)
class FrictionFeedforward:
    """Wheel friction feed-forward of the LQR teacher: wheel rates from the measured motion, then Dc, Dv per wheel.

    rate_map: (N_WHEELS, 5) map from the reduced velocity (vx, vy, wx, wy, wz) in the heading
    frame to the wheel rates [rad/s]; coulomb [N m] and viscous [N m s/rad] per wheel.
    """

    rate_map: tuple[tuple[float, ...], ...]
    coulomb: tuple[float, ...]
    viscous: tuple[float, ...]

    def torque(self, velocity: np.ndarray, eps: float) -> np.ndarray:
        """Feed-forward wheel torques [N m] for the reduced velocity; tanh-smoothed Coulomb over ``eps`` rad/s."""
        rate = np.asarray(self.rate_map, float) @ np.asarray(velocity, float)
        return np.asarray(self.coulomb, float) * np.tanh(rate / eps) + np.asarray(self.viscous, float) * rate

    def to_json(self) -> list[float]:
        """Flat list (rate map row-major, then Dc, then Dv), the form recorded in training configs."""
        return [*(x for row in self.rate_map for x in row), *self.coulomb, *self.viscous]


def friction_feedforward(m: mujoco.MjModel) -> FrictionFeedforward:
    """The wheel friction feed-forward of model ``m`` for ``LQRController.friction_ff``.

    The rate map is the wheel-rate response to each reduced velocity (ball rolling without slip,
    upright, nominal arms: ``lift_velocity``); Dc, Dv are the wheel joints' frictionloss [N m] and
    damping [N m s/rad] of ``m`` (the identified values when the model was generated from a fit).
    """
    from rl.control.linearize import lift_velocity, upright_data

    idx = RobotIndex.from_model(m).require_free_ball()
    d = upright_data(m, idx)
    J = np.zeros((N_WHEELS, 5))
    for k in range(5):
        z = np.zeros(5)
        z[k] = 1.0
        J[:, k] = lift_velocity(m, d, idx, z)[list(idx.wheel_dofs)]
    dofs = list(idx.wheel_dofs)
    return FrictionFeedforward(
        rate_map=tuple(tuple(float(x) for x in row) for row in J),
        coulomb=tuple(float(x) for x in m.dof_frictionloss[dofs]),
        viscous=tuple(float(x) for x in m.dof_damping[dofs]),
    )


def balance_tilt(com_B: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) [rad] that put a CoM at ``com_B`` (torso frame, from the ball centre) above the ball centre."""
    cx, cy, cz = (float(c) for c in com_B)
    roll = math.atan2(cy, cz)
    return roll, -math.atan2(cx, math.hypot(cy, cz))


@dataclass
class LQRController:
    """The benchmark's LQR (implements rl.tasks.Controller). Picklable.

    A reference generator keeps the fixed-gain LQR inside its linear, traction-limited
    envelope: the reference velocity starts at the measured velocity and moves to its
    target with at most ``accel_max`` [m/s^2] (``yaw_accel_max`` [rad/s^2] for the yaw
    rate). Station keeping: the reference position starts at the measured position,
    integrates the reference velocity, and is steered to the goal at up to
    ``approach_speed`` [m/s] (gain ``approach_gain`` [1/s]); the LQR regulates the
    error to that reference. Velocity tracking: the target is the command and the
    position/yaw slots hold the integrated errors (integral action, clamped).
    """

    K: np.ndarray
    tilt_ref: tuple[float, float] = (0.0, 0.0)  # rad, balance (roll, pitch) of the nominal robot
    torque_limit: float = 2.5  # N m, traction limit: mu * N * r_wheel ~ 1.0 * 62 N * 0.05 m = 3.1 N m
    pos_clamp: float = 0.25  # m, position error clamp
    int_clamp: float = 0.3  # m (and rad), velocity-tracking integral clamp
    accel_max: float = 0.5  # m/s^2
    yaw_accel_max: float = 1.0  # rad/s^2
    approach_speed: float = 0.15  # m/s
    approach_gain: float = 0.5  # 1/s
    static: bool = False  # memoryless variant (imitation teacher): no reference generator, no integrals
    vel_clamp: float = 0.25  # m/s, static variant: velocity error clamp
    com_tilt: bool = False  # balance tilt from the measured x_COM instead of the nominal tilt_ref
    friction_ff: FrictionFeedforward | None = None  # wheel friction feed-forward (friction_feedforward(m))
    ff_eps: float = 0.5  # rad/s, wheel speed over which the Coulomb feed-forward reaches its value (tanh)
    turn_lean: bool = False  # velocity tracking: lean into the centripetal acceleration wz x v of the command
    saturation: str = (
        "clip"  # "clip" each wheel; "balance_first": keep the tilt (differential) torques, yaw gets the rest
    )
    name: str = "lqr"
    # against a wheel input delay (LQRDesign.controller_gains): gain on the history of the commands sent
    # u[k-1] ... u[k-h] (3 x 3h), and the predictor M (10 x (10 + 3h)): K then acts on z_hat = M [z, h], the
    # error state when the commands in flight have arrived, to which the clamps apply (None: K acts on z)
    K_history: np.ndarray | None = None
    predictor: np.ndarray | None = None
    _spec: TrialSpec | None = None
    _cal: Calibration | None = None
    _ip: np.ndarray = field(default_factory=lambda: np.zeros(2))
    _iy: float = 0.0
    _pref: np.ndarray | None = None
    _vref: np.ndarray | None = None
    _wref: float | None = None
    _hist: np.ndarray | None = None  # (h, 3) commands sent, newest first, net of the friction feed-forward [N m]

    def __post_init__(self) -> None:
        if self.saturation not in ("clip", "balance_first"):
            raise LQRError(f"saturation must be 'clip' or 'balance_first', not {self.saturation!r}")
        if not self.torque_limit > 0:
            raise LQRError(f"torque_limit must be positive (got {self.torque_limit})")
        if self.K_history is not None:
            self.K_history = np.asarray(self.K_history, float)
            if self.K_history.size == 0:
                self.K_history = None
            elif self.K_history.ndim != 2 or self.K_history.shape[1] % N_WHEELS:
                raise LQRError(f"K_history must be 3 x 3h (got shape {self.K_history.shape})")
        if self.predictor is not None:
            self.predictor = np.asarray(self.predictor, float)
            nz = len(REDUCED_STATE)
            nh = 0 if self.K_history is None else self.K_history.shape[1]
            if self.predictor.shape != (nz, nz + nh) or nh == 0:
                raise LQRError(
                    f"predictor must be {nz} x ({nz} + 3h) with K_history 3 x 3h (got {self.predictor.shape}, h = {nh})"
                )

    @classmethod
    def from_design(cls, d: LQRDesign, **kw) -> LQRController:
        return cls(tilt_ref=(float(d.z_eq[2]), float(d.z_eq[3])), **{**d.controller_gains(), **kw})

    def reset(self, spec: TrialSpec, calib: Calibration) -> None:
        self._spec, self._cal = spec, calib
        self._ip = np.zeros(2)
        self._iy = 0.0
        self._pref = self._vref = self._wref = None
        # the motors' delay line holds zeros at reset (wheel torques 0 while the trial is set up)
        self._hist = None if self.K_history is None else np.zeros((self.K_history.shape[1] // N_WHEELS, N_WHEELS))

    @staticmethod
    def _toward(x: np.ndarray, target: np.ndarray, step: float) -> np.ndarray:
        d = target - x
        n = float(np.linalg.norm(d))
        return target.copy() if n <= step else x + d * (step / n)

    def _motion(self, obs: Observation) -> tuple:
        """(Rt, roll, pitch, yaw, Rh, v_w, v_h, w_h): torso attitude, heading frame Rh = Rz(yaw),
        velocimeter velocity in the world (v_w) and heading frame (v_h) [m/s], gyro rate in the
        heading frame (w_h) [rad/s]."""
        cal = self._cal
        R_imu = mat_from_quat(obs.imu_quat)
        Rt = R_imu @ cal.R_imu_torso
        roll, pitch, yaw = euler_zyx(Rt)
        Rh = rot_z(yaw)
        v_w = Rt @ cal.R_B_torso.T @ obs.v_B
        return Rt, roll, pitch, yaw, Rh, v_w, Rh.T @ v_w, Rh.T @ (R_imu @ obs.gyro)

    def state(self, obs: Observation, limit: bool = True) -> np.ndarray:
        """Reduced error state estimated from the (noisy) sensors; ``limit=False``: without the clamps of the
        position and velocity errors (``limit_state`` applies them)."""
        cal = self._cal
        assert cal is not None and self._spec is not None, "reset() first"
        dt = cal.dt
        Rt, roll, pitch, yaw, Rh, v_w, v_h, w_h = self._motion(obs)
        r0, p0 = balance_tilt(obs.com_B) if self.com_tilt else self.tilt_ref
        if self.turn_lean and self._spec.task == "velocity":
            # a body-frame command (vx, vy) held while turning at wz needs a = wz (-vy, vx) in the heading frame;
            # the CoM leads the ball by h a / g, i.e. pitch + a_x / g and roll - a_y / g (small angles)
            c = np.asarray(obs.command, float)
            ax, ay = -c[2] * c[1], c[2] * c[0]
            r0, p0 = r0 - ay / GRAVITY, p0 + ax / GRAVITY
        roll, pitch = roll - r0, pitch - p0
        if self.static:  # a function of the current sensors only, so that a feed-forward policy can imitate it
            return self._static_state(obs, roll, pitch, yaw, v_h, w_h, Rh, Rt, limit)
        if self._spec.task == "station":
            p = obs.p_iphone - Rt @ cal.iphone_offset
            if self._pref is None:
                self._pref, self._vref = p[:2].copy(), v_w[:2].copy()
            to_goal = obs.goal[:2] - self._pref
            v_des = self.approach_gain * to_goal
            n = float(np.linalg.norm(v_des))
            if n > self.approach_speed:
                v_des *= self.approach_speed / n
            self._vref = self._toward(self._vref, v_des, self.accel_max * dt)
            self._pref = self._pref + self._vref * dt
            e = Rh.T @ np.array([p[0] - self._pref[0], p[1] - self._pref[1], 0.0])
            n = math.hypot(e[0], e[1])
            if limit and n > self.pos_clamp:
                e *= self.pos_clamp / n
            ev = Rh.T @ np.array([*(v_w[:2] - self._vref), 0.0])
            return np.array(
                [e[0], e[1], roll, pitch, wrap_angle(yaw - obs.goal[2]), ev[0], ev[1], w_h[0], w_h[1], w_h[2]]
            )
        c = np.asarray(obs.command, float)
        if self._vref is None:
            self._vref, self._wref = v_h[:2].copy(), float(w_h[2])
        self._vref = self._toward(self._vref, c[:2], self.accel_max * dt)
        self._wref = float(self._toward(np.array([self._wref]), c[2:3], self.yaw_accel_max * dt)[0])
        ev = v_h[:2] - self._vref
        ew = w_h[2] - self._wref
        self._ip = np.clip(self._ip + dt * ev, -self.int_clamp, self.int_clamp)
        self._iy = float(np.clip(self._iy + dt * ew, -self.int_clamp, self.int_clamp))
        return np.array([self._ip[0], self._ip[1], roll, pitch, self._iy, ev[0], ev[1], w_h[0], w_h[1], ew])

    def _static_state(
        self,
        obs: Observation,
        roll: float,
        pitch: float,
        yaw: float,
        v_h: np.ndarray,
        w_h: np.ndarray,
        Rh: np.ndarray,
        Rt: np.ndarray,
        limit: bool = True,
    ) -> np.ndarray:
        """Error state with clamped position/velocity errors instead of references and integrals."""

        def clamp(x: np.ndarray, r: float) -> np.ndarray:
            if not limit:
                return x
            n = float(np.linalg.norm(x))
            return x * (r / n) if n > r else x

        if self._spec.task == "station":
            p = obs.p_iphone - Rt @ self._cal.iphone_offset
            e = clamp((Rh.T @ np.array([p[0] - obs.goal[0], p[1] - obs.goal[1], 0.0]))[:2], self.pos_clamp)
            ev = clamp(v_h[:2], self.vel_clamp)
            return np.array(
                [e[0], e[1], roll, pitch, wrap_angle(yaw - obs.goal[2]), ev[0], ev[1], w_h[0], w_h[1], w_h[2]]
            )
        c = np.asarray(obs.command, float)
        ev = clamp(v_h[:2] - c[:2], self.vel_clamp)
        ew = float(np.clip(w_h[2] - c[2], -self.vel_clamp, self.vel_clamp)) if limit else float(w_h[2] - c[2])
        return np.array([0.0, 0.0, roll, pitch, 0.0, ev[0], ev[1], w_h[0], w_h[1], ew])

    def limit_state(self, z: np.ndarray) -> np.ndarray:
        """The clamps of ``state`` applied to an error state (the predicted one, with a wheel input delay)."""

        def clamp(x: np.ndarray, r: float) -> np.ndarray:
            n = float(np.linalg.norm(x))
            return x * (r / n) if n > r else x

        z = np.array(z, float)
        station = self._spec.task == "station"
        if self.static and not station:
            z[[0, 1, 4]] = 0.0  # no position or yaw feedback in static velocity tracking
            z[9] = float(np.clip(z[9], -self.vel_clamp, self.vel_clamp))
        if self.static:
            z[5:7] = clamp(z[5:7], self.vel_clamp)
        if station:
            z[0:2] = clamp(z[0:2], self.pos_clamp)
        elif not self.static:
            z[[0, 1, 4]] = np.clip(z[[0, 1, 4]], -self.int_clamp, self.int_clamp)
        return z

    def wheel_friction(self, obs: Observation) -> np.ndarray:
        """Feed-forward [N m] that cancels the identified wheel friction at the wheel rates implied by
        the measured motion (ball rolling, torso rotating): Dc tanh(w / eps) + Dv w."""
        *_, v_h, w_h = self._motion(obs)
        return self.friction_ff.torque(np.array([v_h[0], v_h[1], *w_h]), self.ff_eps)

    def act(self, obs: Observation) -> np.ndarray:
        if self.predictor is None:
            u = -self.K @ self.state(obs)
        else:  # the error state when the commands in flight have arrived, then the clamps
            z_hat = self.predictor @ np.concatenate([self.state(obs, limit=False), self._hist.reshape(-1)])
            u = -self.K @ self.limit_state(z_hat)
        if self.K_history is not None:
            u = u - self.K_history @ self._hist.reshape(-1)
        ff = self.wheel_friction(obs) if self.friction_ff is not None else None
        if ff is not None:
            u = u + ff
        if self.saturation == "balance_first":
            u = saturate_balance_first(u, self.torque_limit)
        else:
            u = np.clip(u, -self.torque_limit, self.torque_limit)
        if self.K_history is not None:
            # what the friction-free design model will see arrive: the sent torque less the part that cancels friction
            sent = u - ff if ff is not None else u
            self._hist = np.vstack([sent[None, :], self._hist[:-1]])
        return u


def saturate_balance_first(u: np.ndarray, limit: float) -> np.ndarray:
    """Wheel torques within +-limit [N m] that keep the differential part of ``u`` (what tilts and
    drives the ball; scaled down uniformly if it alone exceeds the limit) and give the common part
    (equal torque on the three wheels, which turns the robot about its axis) what is left.
    Continuous in ``u``; equals ``u`` inside the limits."""
    u = np.asarray(u, float)
    c = float(u.mean())
    diff = u - c
    peak = float(np.abs(diff).max())
    if peak > limit:
        diff = diff * (limit / peak)
    lo, hi = float((-limit - diff).max()), float((limit - diff).min())
    return diff + min(max(c, lo), hi)


def format_design(d: LQRDesign) -> str:
    """Human-readable gains, eigenvalues and checks."""
    lines = [
        f"LQR around upright, dt {d.dt * 1e3:.1f} ms, state {', '.join(REDUCED_STATE)}",
        f"controllable: {'yes' if d.controllable else 'NO'}",
        f"balance tilt (roll, pitch): {math.degrees(d.z_eq[2]):.3f}, {math.degrees(d.z_eq[3]):.3f} deg; "
        f"equilibrium drift over one period: {np.array2string(d.residual, precision=5)}",
        "K [N m per state unit] (rows wheel_0..2):",
    ]
    lines.append("  " + " ".join(f"{n:>9s}" for n in REDUCED_STATE))
    for row in d.K:
        lines.append("  " + " ".join(f"{x:9.3f}" for x in row))
    ol = sorted(d.eig_open, key=lambda e: -abs(e))
    if d.delay is not None:
        lines += format_delay(d)
    cl = sorted(d.eig_closed, key=lambda e: -abs(e))
    lines.append("open-loop eigenvalues |z|: " + " ".join(f"{abs(e):.4f}" for e in ol))
    lines.append("closed-loop eigenvalues: " + " ".join(f"{e.real:.4f}{e.imag:+.4f}j" for e in cl))
    lines.append(
        f"closed-loop spectral radius {np.abs(d.eig_closed).max():.4f} "
        f"(slowest time constant {-d.dt / math.log(np.abs(d.eig_closed).max()):.2f} s)"
    )
    return "\n".join(lines)


def format_delay(d: LQRDesign) -> list[str]:
    """Lines on the wheel input delay the gains account for and the gain on the command history."""
    dl = d.delay

    def per_wheel(xs: tuple, fmt: str) -> str:
        return fmt.format(xs[0]) if len(set(xs)) == 1 else " / ".join(fmt.format(x) for x in xs)

    split = [f"{p} control periods + {s} of {dl.n_substeps} physics steps" for p, s in zip(dl.periods, dl.sub)]
    lines = [
        f"input delay (wheel_0..2): {per_wheel(tuple(1e3 * x for x in dl.delay_s), '{:.1f}')} ms, accounted as "
        f"{per_wheel(dl.steps, '{}')} physics steps ({per_wheel(tuple(1e3 * x for x in dl.accounted_s), '{:.1f}')} ms"
        f" = {split[0] if len(set(split)) == 1 else ' / '.join(split)}); state augmented with the last "
        f"{dl.history} commands (u[k-1] ... u[k-{dl.history}])",
        f"K_history [N m per N m] (rows wheel_0..2; columns u[k-i] wheel_0..2 for i = 1 ... {dl.history}):",
    ]
    for row in d.K_history:
        lines.append("  " + " ".join(f"{x:7.3f}" for x in row))
    if d.predictor is not None:
        lines.append(
            f"run as a predictor: K_pred on the state predicted {min(dl.periods)} control periods ahead; "
            f"max |K_pred - K_delay_free| {np.abs(d.K_pred - d.K_delay_free).max():.2e}, "
            f"max |K_pred_history| {np.abs(d.K_pred_history).max():.2e} (both 0 for whole control periods)"
        )
    return lines


def write_json(d: LQRDesign, path: str | Path) -> Path:
    return write_atomic(path, json.dumps(d.to_json(), indent=2) + "\n")
