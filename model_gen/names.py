"""The robot name contract: every body, joint, actuator, site, sensor and contact name the generator writes.

The generator (:mod:`model_gen.robot`, :mod:`model_gen.omniwheel`, :mod:`model_gen.bench_rig`)
writes these names and every reader (:mod:`model_gen.index`, the controllers, the benchmark,
the environments) looks them up from here, so a renamed element breaks in one place.
"""

from __future__ import annotations

N_WHEELS = 3  # omni-wheels on the ball (the bench rig has one: wheel 0)

# bodies and the joints that make the robot float
TORSO = "torso"
TORSO_JOINT = "torso_free"  # free joint of the torso
BALL = "ball"  # body and its sphere geom
BALL_JOINT = "ball_free"  # free joint of the ball (the free robot)
VIRTUAL_BALL_JOINT = "virtual_ball_joint"  # ball joint of the ball inside the torso (the training twin)
FLOOR = "floor"
BALL_FLOOR_PAIR = "ball_floor"

# sites and sensors
SITE_B = "B"  # ball-centre site on the torso (the paper's frame B)
SITE_IMU = "imu"
SITE_IPHONE = "iphone"
SENSOR_GYRO = "imu_gyro"  # gyro, imu frame [rad/s]
SENSOR_IMU_QUAT = "imu_quat"  # orientation of the imu frame (w, x, y, z)
SENSOR_ACC = "imu_acc"  # accelerometer, imu frame [m/s^2]
SENSOR_B_VEL = "B_vel"  # velocimeter at site B, frame B [m/s]
SENSOR_IPHONE_POS = "iphone_pos"  # world position of the localisation phone [m]
SENSOR_IPHONE_QUAT = "iphone_quat"
SENSOR_DIMS = {
    SENSOR_GYRO: 3,
    SENSOR_IMU_QUAT: 4,
    SENSOR_ACC: 3,
    SENSOR_B_VEL: 3,
    SENSOR_IPHONE_POS: 3,
    SENSOR_IPHONE_QUAT: 4,
}

# duty-driven geared DC wheels: <numeric> with (kt [N m/A], R [ohm], supply [V], gear, rotor_inertia [kg m^2])
WHEEL_DC_MOTOR = "wheel_dc_motor"
WHEEL_DC_MOTOR_FIELDS = ("kt", "R", "supply", "gear", "rotor_inertia")

# head and arm servos
HEAD_JOINTS = ("head_yaw", "head_pitch")
ARM_SIDES = ("left", "right")
ARM_LINKS = 4
ARM_JOINTS = (*HEAD_JOINTS, *(f"arm_{s}_{k}" for s in ARM_SIDES for k in range(1, ARM_LINKS + 1)))
ROLLER_PREFIX = "roller_"

# free-joint layout (MuJoCo): qpos = position (3) + quaternion (4), qvel = linear (3) + angular (3)
FREE_POS = slice(0, 3)
FREE_QUAT = slice(3, 7)
FREE_LIN = slice(0, 3)
FREE_ANG = slice(3, 6)


def wheel_joint(i: int) -> str:
    """Hinge joint (and body) of wheel ``i``."""
    return f"wheel_{i}"


def wheel_actuator(i: int) -> str:
    """Torque motor of wheel ``i``."""
    return f"wheel_{i}_motor"


def wheel_rim(i: int) -> str:
    return f"wheel_{i}_rim"


def wheel_hub(i: int) -> str:
    return f"wheel_{i}_hub"


def roller(wheel: int, k: int) -> str:
    """Body, hinge joint and geom of roller ``k`` of wheel ``wheel``."""
    return f"{ROLLER_PREFIX}{wheel}_{k}"


def wheel_ball_pair(geom: str) -> str:
    """Contact pair between the ball and a roller (or smooth wheel rim) geom."""
    return f"{BALL}_{geom}"


def is_wheel_ball_pair(name: str) -> bool:
    """Whether a contact pair name is one of the ball-roller (ball-rim) pairs."""
    return name.startswith(f"{BALL}_") and name != BALL_FLOOR_PAIR


def servo_actuator(joint: str) -> str:
    """Position servo of a head or arm joint."""
    return f"{joint}_servo"


def joint_sensors(joint: str) -> tuple[str, str, str]:
    """(position, velocity, actuator torque) sensors of a joint."""
    return f"{joint}_pos", f"{joint}_vel", f"{joint}_torque"


def at(adr: int, part: slice) -> slice:
    """``part`` of a free joint whose qpos (or qvel) starts at ``adr``: ``d.qpos[at(adr, FREE_QUAT)]``."""
    return slice(adr + part.start, adr + part.stop)


WHEEL_JOINTS = tuple(wheel_joint(i) for i in range(N_WHEELS))
WHEEL_ACTUATORS = tuple(wheel_actuator(i) for i in range(N_WHEELS))
