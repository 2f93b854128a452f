"""The paper's two tasks and four levels, one trial's definition, and what a controller sees (the controller interface).

Units: SI (m, s, rad, N m) everywhere.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from tribology.errors import BallbotError

TASKS = ("velocity", "station")


LEVELS = (1, 2, 3, 4)


CONTROL_DT = 0.01  # s (100 Hz, frame_skip 5 at dt 0.002)


def physics_steps(m, period: float = CONTROL_DT) -> int:
    """Physics steps of model ``m`` (its ``opt.timestep``) in one control period [s], at least 1."""
    return max(1, int(round(period / m.opt.timestep)))


HORIZON = {"velocity": 1000, "station": 2000}  # control steps


TILT_LIMIT = math.radians(20.0)  # rad, roll or pitch beyond this ends a trial as a failure


COMMAND_RANGE = (-0.5, 0.5)  # V_min, V_max for vx [m/s], vy [m/s], wz [rad/s]


GYRO_NOISE_STD = 0.009  # rad/s, N(0, 0.009) per axis, every step


VELOCITY_RESETS = ("rolling", "torso", "rest")
"""How the initial velocities enter the state (``TrialSpec.velocity_reset``):

- ``rolling`` (this benchmark's default, the paper's training reset): v ~ U(-0.5, 0.5) m/s per
  axis and w ~ U(-0.1, 0.1) rad/s; the ball rolls without slip at v, the torso moves with it and
  turns at w about the ball centre, wheel and roller rates match the wheel-ball contacts;
- ``torso`` (the public implementation's reset, which sets only the floating base's qvel): the
  same v and w on the torso alone (v at the ball centre); ball, wheels and rollers start at
  rest, so the contacts share the momentum in the first steps;
- ``rest``: v = 0 and w = 0, the robot starts at rest (only the command is a step). The paper's
  evaluation list perturbs the initial state only at level 3 (tilt) and does not say whether its
  trials keep the training reset's velocities; this is the other reading.
Every mode draws the same random numbers, so the trials differ only in their initial velocities.
"""


LEVEL_NAMES = {
    1: "Fixed home position P0",
    2: "Fixed P0 & random friction",
    3: "Fixed P0 & random orientation",
    4: "Random arm pose",
}


class ScenarioError(BallbotError):
    """A bad task/level/trial request."""


@dataclass(frozen=True)
class Level:
    """One difficulty level: which assumptions of the nominal model it breaks."""

    number: int
    name: str
    random_arms: bool = False
    torsion_range: tuple[float, float] | None = None  # ball-floor torsional friction, U(lo, hi)
    tilt_range_deg: float = 0.0  # roll and pitch each U(-x, x) deg at reset


LEVEL_SPECS = {
    1: Level(1, LEVEL_NAMES[1]),
    2: Level(2, LEVEL_NAMES[2], torsion_range=(0.01, 0.5)),
    3: Level(3, LEVEL_NAMES[3], tilt_range_deg=5.0),
    4: Level(4, LEVEL_NAMES[4], random_arms=True),
}


@dataclass(frozen=True)
class TrialSpec:
    """Everything that defines one trial (picklable, JSON-able)."""

    task: str
    level: int
    trial: int
    seed: int
    command: tuple[float, float, float]  # body-frame (vx [m/s], vy [m/s], wz [rad/s]); zeros for station
    goal: tuple[float, float, float]  # world (x [m], y [m], yaw [rad]) for station keeping
    yaw: float  # rad
    roll: float  # rad
    pitch: float  # rad
    xy: tuple[float, float]  # m, initial ball position
    v: tuple[float, float]  # m/s, initial horizontal velocity (world)
    w: tuple[float, float, float]  # rad/s, initial torso angular velocity (body frame)
    arm_targets: tuple[float, ...] | None  # servo targets [rad] by RobotIndex.arm_actuators order
    torsion: float | None  # ball-floor torsional friction [m], None = model value
    gyro_noise: float = GYRO_NOISE_STD
    horizon: int = 0
    velocity_reset: str = "rolling"  # one of VELOCITY_RESETS: how v and w enter the initial state
    # friction values of this trial (rl.randomization.sample_randomization); None = the model's own
    randomization: dict[str, Any] | None = None

    def to_json(self) -> dict:
        return asdict(self)


@dataclass
class Observation:
    """What a controller may see at one control step (sensors as named in model_gen, noise added).

    gyro [rad/s] (imu frame, with N(0, gyro_noise) per axis), imu_quat (w, x, y, z, world
    from imu frame), v_B [m/s] (velocimeter in frame B), p_iphone [m] (world), com_B [m]
    (robot CoM relative to the ball centre in the torso frame, the paper's x_COM),
    command (vx, vy, wz) body frame, goal (x, y, yaw) world, prev_action [N m].
    """

    t: float
    gyro: np.ndarray
    imu_quat: np.ndarray
    v_B: np.ndarray
    p_iphone: np.ndarray
    com_B: np.ndarray
    command: np.ndarray
    goal: np.ndarray
    prev_action: np.ndarray


@dataclass
class Calibration:
    """Rigid transforms measured once at reset (servos hold the arms and head still).

    R_imu_torso: torso orientation in the imu frame, R_B_torso likewise for site B,
    iphone_offset: iPhone site minus ball centre, in torso coordinates [m].
    """

    R_imu_torso: np.ndarray
    R_B_torso: np.ndarray
    iphone_offset: np.ndarray
    wheel_ctrlrange: np.ndarray  # (3, 2) N m
    dt: float = CONTROL_DT


@runtime_checkable
class Controller(Protocol):
    """A wheel-torque controller at 100 Hz. LQR implements it; a PPO policy plugs in the same way."""

    name: str

    def reset(self, spec: TrialSpec, calib: Calibration) -> None:
        """Called once per trial before the first step."""

    def act(self, obs: Observation) -> np.ndarray:
        """Wheel torques [N m], shape (3,), in the order wheel_0..2 (clipped to the motor limits)."""
