"""Fixtures for the rl tests: a small MjSpec stand-in of the roller-level robot.

The stand-in follows the model_gen name contract (bodies, joints, actuators, sites,
sensors) with a coarse geometry: 3 omni-wheels at 120 deg with N capsule rollers each.
It exists so that the LQR/benchmark machinery can be tested on a model whose
parts can be removed (missing names) or disabled (uncontrollable); the real checks
run on ``model_gen``'s generated robot where it is available.
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

R_BALL = 0.11  # m
R_HUB = 0.040  # m, roller-centre radius of the omni-wheel
R_ROLLER = 0.011  # m
ZENITH = math.radians(45.0)


def _quat_from_z(z: np.ndarray) -> list[float]:
    """Quaternion (w, x, y, z) rotating the local z axis onto ``z``."""
    z = z / np.linalg.norm(z)
    ref = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(ref, z))
    if c > 1 - 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    if c < -1 + 1e-12:
        return [0.0, 1.0, 0.0, 0.0]
    ax = np.cross(ref, z)
    ax /= np.linalg.norm(ax)
    ang = math.acos(c)
    return [math.cos(ang / 2), *(math.sin(ang / 2) * ax)]


def _mat_to_quat(mat: np.ndarray) -> list[float]:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(mat, float).reshape(9))
    return list(q)


def build_standin(
    n_rollers: int = 12,
    wheel_frictionloss: float = 0.1,
    wheel_motors: bool = True,
    arms: bool = True,
    sensors: bool = True,
) -> mujoco.MjSpec:
    """Return an MjSpec of a coarse roller-level ballbot that follows the name contract."""
    s = mujoco.MjSpec()
    s.modelname = "standin_ballbot"
    o = s.option
    o.timestep = 0.002
    o.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    o.impratio = 10
    o.solver = mujoco.mjtSolver.mjSOL_NEWTON
    o.noslip_iterations = 1
    ball, torso = _add_ball_and_torso(s)
    for w in range(3):
        _add_wheel(s, torso, w, n_rollers, wheel_frictionloss, wheel_motors)
    # the ball collides with rollers (group 2) and floor (group 1)
    ball.geoms[0].contype = 1
    ball.geoms[0].conaffinity = 3
    if arms:
        _add_head_and_arms(s, torso)
    if sensors:
        _add_sensors(s)
    return s


def _add_ball_and_torso(s: mujoco.MjSpec) -> tuple[mujoco.MjsBody, mujoco.MjsBody]:
    """The floor, the ball (radius R_BALL, 3 kg) and the torso (9 kg) with its sites B, imu and iphone."""
    wb = s.worldbody
    wb.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[5, 5, 0.1],
        condim=6,
        friction=[1.0, 0.01, 1e-4],
        contype=1,
        conaffinity=1,
    )
    ball = wb.add_body(name="ball", pos=[0, 0, R_BALL])
    ball.add_freejoint(name="ball_free")
    ball.add_geom(
        name="ball_geom",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[R_BALL, 0, 0],
        mass=3.0,
        condim=6,
        friction=[1.0, 0.01, 1e-4],
        solimp=[0.85, 0.99, 0.003, 0.5, 2],
        contype=1,
        conaffinity=1,
    )
    torso = wb.add_body(name="torso", pos=[0, 0, R_BALL])
    torso.add_freejoint(name="torso_free")
    torso.add_geom(
        name="torso_geom",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.08, 0.12, 0],
        pos=[0, 0, 0.32],
        mass=9.0,
        contype=0,
        conaffinity=0,
    )
    torso.add_site(name="B", pos=[0, 0, 0])
    torso.add_site(name="imu", pos=[0, 0, 0.2])
    torso.add_site(name="iphone", pos=[0, 0, 0.5])
    return ball, torso


def _add_wheel(
    s: mujoco.MjSpec, torso: mujoco.MjsBody, w: int, n_rollers: int, frictionloss: float, motor: bool
) -> None:
    """Omni-wheel ``w`` (of 3, at 120 deg, zenith ZENITH) with ``n_rollers`` capsule rollers, and its motor."""
    r_wheel = R_HUB + R_ROLLER
    half_len = 0.8 * R_HUB * math.tan(math.pi / n_rollers)
    beta = 2 * math.pi * w / 3
    n = np.array([math.sin(ZENITH) * math.cos(beta), math.sin(ZENITH) * math.sin(beta), math.cos(ZENITH)])
    d = np.array([-math.sin(beta), math.cos(beta), 0.0])
    a = np.cross(n, d)
    rot = np.column_stack([n, d, a])  # wheel frame: x = n (out), y = d, z = axis
    wheel = torso.add_body(name=f"wheel_{w}", pos=list((R_BALL + r_wheel) * n), quat=_mat_to_quat(rot))
    wheel.add_joint(
        name=f"wheel_{w}",
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=[0, 0, 1],
        damping=0.007,
        frictionloss=frictionloss,
        armature=0.002,
    )
    wheel.add_geom(
        name=f"wheel_{w}_hub",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.03, 0.01, 0],
        mass=0.25,
        contype=0,
        conaffinity=0,
    )
    for r in range(n_rollers):
        g = 2 * math.pi * r / n_rollers
        e = np.array([-math.cos(g), -math.sin(g), 0.0])  # radial, local wheel frame
        t = np.array([math.sin(g), -math.cos(g), 0.0])  # tangent = roller axis
        rb = wheel.add_body(name=f"roller_{w}_{r}", pos=list(R_HUB * e), quat=_quat_from_z(t))
        rb.add_joint(
            name=f"roller_{w}_{r}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], damping=1e-5, armature=1e-6
        )
        rb.add_geom(
            name=f"roller_{w}_{r}_geom",
            type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            size=[R_ROLLER, half_len, 0],
            mass=0.01,
            condim=3,
            friction=[1.0, 0.005, 1e-4],
            contype=2,
            conaffinity=0,
        )
    if motor:
        act = s.add_actuator(name=f"wheel_{w}_motor", target=f"wheel_{w}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.ctrllimited = 1
        act.ctrlrange = [-5.5, 5.5]


def _add_head_and_arms(s: mujoco.MjSpec, torso: mujoco.MjsBody) -> None:
    """The head (yaw, pitch) and two 4-joint arms on the torso, each joint with a position servo."""
    head = torso.add_body(name="head", pos=[0, 0, 0.5])
    head.add_joint(name="head_yaw", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1], armature=0.02)
    head.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.02, 0.015, 0], mass=0.2, contype=0, conaffinity=0)
    hp = head.add_body(name="head_p", pos=[0, 0, 0.03])
    hp.add_joint(name="head_pitch", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0], armature=0.02)
    hp.add_geom(
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[0.05, 0, 0],
        pos=[0.03, 0, 0.03],
        mass=0.6,
        contype=0,
        conaffinity=0,
    )
    servos = [("head_yaw", 1.5), ("head_pitch", 0.8)]
    for side, sy in (("left", 1.0), ("right", -1.0)):
        parent = torso
        pos = [0, sy * 0.12, 0.42]
        axes = [[0, 1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0]]
        for k in range(4):
            body = parent.add_body(name=f"arm_{side}_{k + 1}", pos=pos)
            body.add_joint(name=f"arm_{side}_{k + 1}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=axes[k], armature=0.02)
            body.add_geom(
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                size=[0.02, 0.04, 0],
                pos=[0, 0, -0.05],
                mass=0.35,
                contype=0,
                conaffinity=0,
            )
            servos.append((f"arm_{side}_{k + 1}", 1.5))
            parent, pos = body, [0, 0, -0.1]
    for jname, lim in servos:
        act = s.add_actuator(name=f"{jname}_servo", target=jname, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=60.0, kv=3.0)
        act.ctrllimited = 1
        act.ctrlrange = [-lim, lim]
        act.forcelimited = 1
        act.forcerange = [-17, 17]


def _add_sensors(s: mujoco.MjSpec) -> None:
    """The IMU, torso and wheel sensors of the name contract."""

    def sensor(name: str, typ, objtype, objname: str) -> None:
        s.add_sensor(name=name, type=typ, objtype=objtype, objname=objname)

    site = mujoco.mjtObj.mjOBJ_SITE
    sensor("imu_gyro", mujoco.mjtSensor.mjSENS_GYRO, site, "imu")
    sensor("imu_quat", mujoco.mjtSensor.mjSENS_FRAMEQUAT, site, "imu")
    sensor("imu_acc", mujoco.mjtSensor.mjSENS_ACCELEROMETER, site, "imu")
    sensor("B_vel", mujoco.mjtSensor.mjSENS_VELOCIMETER, site, "B")
    sensor("iphone_pos", mujoco.mjtSensor.mjSENS_FRAMEPOS, site, "iphone")
    for w in range(3):
        sensor(f"wheel_{w}_pos", mujoco.mjtSensor.mjSENS_JOINTPOS, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}")
        sensor(f"wheel_{w}_vel", mujoco.mjtSensor.mjSENS_JOINTVEL, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}")
        sensor(f"wheel_{w}_torque", mujoco.mjtSensor.mjSENS_JOINTACTFRC, mujoco.mjtObj.mjOBJ_JOINT, f"wheel_{w}")


def write_standin(path: Path, **kw) -> Path:
    """Compile the stand-in and write it as MJCF to ``path``."""
    spec = build_standin(**kw)
    spec.compile()
    path.write_text(spec.to_xml())
    return path


def generated_robot(tmp_dir: Path) -> Path:
    """Path of the robot from model_gen if its generator is present, else the stand-in."""
    try:
        import model_gen

        gen = getattr(model_gen, "generate", None)
    except ImportError:  # pragma: no cover - model_gen is part of the package
        gen = None
    out = tmp_dir / "robot.xml"
    if gen is not None:
        path, _info = gen(None, kind="robot", virtual_joint=False, out=out, speed_seconds=0.05)
        return Path(path)
    return write_standin(out)


@pytest.fixture(scope="session")
def standin_xml(tmp_path_factory) -> Path:
    return write_standin(tmp_path_factory.mktemp("standin") / "standin.xml")


@pytest.fixture(scope="session")
def robot_xml(tmp_path_factory) -> Path:
    return generated_robot(tmp_path_factory.mktemp("robot"))


@pytest.fixture(scope="session")
def standin_no_motors_xml(tmp_path_factory) -> Path:
    """Stand-in that follows the name contract except for the wheel motors."""
    return write_standin(tmp_path_factory.mktemp("standin") / "no_motors.xml", wheel_motors=False)
