"""Roller-level MuJoCo models of the asRoBallet ballbot, built with MjSpec from typed parameters and fit reports.

Public API (implementation in the private-by-convention submodules):

* :func:`generate` - write the robot or bench-rig MJCF (optionally from fit reports) and report size and speed.
* :func:`build_robot_spec`, :func:`build_bench_spec` - the MjSpec builders.
* :class:`RobotParams` and its parts - parameters with SI units and the paper's defaults.
* :data:`EFFECTS` - the table from ``tribology`` models to MJCF elements.
* :func:`replay_torque` - replay a torque command on the bench rig.
"""

from model_gen.bench_rig import build_bench_spec, wheel_own_inertia
from model_gen.identified import generate, load_fits, tune_friction_softness
from model_gen.mjcf_mapping import EFFECTS, MappingError, apply_model
from model_gen.omniwheel import rolling_radius_profile
from model_gen.params import (
    BallParams,
    BodyParams,
    ModelGenError,
    MotorParams,
    RobotParams,
    RollerParams,
    ServoParams,
    SolverParams,
    WheelParams,
)
from model_gen.replay import replay_recording, replay_torque
from model_gen.robot import (
    build_robot_spec,
    ik_matrix,
    measure_speed,
    read_provenance,
    wheel_rates_for_ball_velocity,
)

__all__ = [
    "EFFECTS",
    "BallParams",
    "BodyParams",
    "MappingError",
    "ModelGenError",
    "MotorParams",
    "RobotParams",
    "RollerParams",
    "ServoParams",
    "SolverParams",
    "WheelParams",
    "apply_model",
    "build_bench_spec",
    "build_robot_spec",
    "generate",
    "ik_matrix",
    "load_fits",
    "measure_speed",
    "read_provenance",
    "replay_recording",
    "replay_torque",
    "rolling_radius_profile",
    "tune_friction_softness",
    "wheel_own_inertia",
    "wheel_rates_for_ball_velocity",
]
