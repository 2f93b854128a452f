"""Bench rigs: one RobStride 05 + one omni-wheel on a fixed stand (wheel in the air), or a pendulum arm.

Same wheel, rollers, joint and actuator names as wheel 0 of the robot
(``wheel_0``, ``roller_0_r``, ``wheel_0_motor``, sensors ``wheel_0_pos/vel/torque``),
and the robot's solver settings, so friction tuned here transfers to the robot.
The pendulum rig (:func:`build_pendulum_spec`, a :class:`tribology.rig.BenchRig`) keeps the
joint, actuator and sensor names, so replay and the mapping table work on it unchanged.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.omniwheel import add_omniwheel
from model_gen.params import RobotParams
from model_gen.robot import add_joint_sensors, apply_options, set_provenance
from model_gen.rotations import quat_from_axes
from tribology.rig import BenchRig

BENCH_HEIGHT = 0.25  # m, wheel axis above the floor

WHEEL = N.wheel_joint(0)  # the rig has one wheel: wheel 0 of the robot's name contract


def build_bench_spec(
    p: RobotParams | None = None, primitive: str = "ellipsoid", provenance: dict[str, Any] | None = None
) -> mujoco.MjSpec:
    """MjSpec of the bench: a static stand and ``wheel_0`` with its axis horizontal (world x)."""
    p = p or RobotParams()
    spec, world = _bench_world("ballbot_bench", p, BENCH_HEIGHT)
    world.add_geom(
        name="motor",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.04, 0.02, 0],
        pos=[-0.03, 0, BENCH_HEIGHT],
        quat=[0.7071068, 0, 0.7071068, 0],
        contype=0,
        conaffinity=0,
        rgba=[0.1, 0.1, 0.1, 1],
    )
    q = quat_from_axes(np.array([0, 0, -1.0]), np.array([0, 1.0, 0]), np.array([1.0, 0, 0]))
    add_omniwheel(world, 0, np.array([0.0, 0.0, BENCH_HEIGHT]), q, p.wheel, p.roller, primitive)
    _add_wheel_motor(spec, p)
    set_provenance(
        spec,
        {
            "generator": "model_gen.bench_rig",
            "kind": "bench",
            "roller_primitive": primitive,
            "params": p.to_json(),
            **(provenance or {}),
        },
    )
    return spec


PENDULUM_ARM = "pendulum_arm"  # the arm body of the pendulum rig
PENDULUM_MASS_SITE = "pendulum_mass"  # site at the point mass


def build_pendulum_spec(
    rig: BenchRig, p: RobotParams | None = None, provenance: dict[str, Any] | None = None
) -> mujoco.MjSpec:
    """MjSpec of the pendulum rig: the motor axis horizontal (world x) on the stand, the arm hanging down at q = 0.

    The arm body carries the rig's mass as an explicit inertial: mass m + m_arm at the centre of mass
    (m*l + m_arm*l/2)/(m + m_arm) below the axis and, about the axis, m*l^2 + m_arm*l^2/3 + arm_inertia
    + added_inertia (tribology.rig.BenchRig.inertia); gravity is the rig's. The motor's own inertia is the
    joint's armature (the identified J, applied by :func:`model_gen.identified.generate`).
    """
    if rig.kind != "pendulum":
        raise ValueError(f"build_pendulum_spec needs a pendulum rig, got {rig.kind!r}")
    p = p or RobotParams()
    height = max(BENCH_HEIGHT, rig.length + 0.05)  # the arm clears the floor
    spec, world = _bench_world("ballbot_pendulum_bench", p, height)
    spec.option.gravity = [0.0, 0.0, -rig.gravity]
    arm = world.add_body(name=PENDULUM_ARM, pos=[0.0, 0.0, height])
    m_total = rig.mass + rig.arm_mass
    com = (rig.mass * rig.length + 0.5 * rig.arm_mass * rig.length) / m_total
    i_com = rig.inertia - m_total * com * com  # parallel axis: what is left about the centre of mass
    arm.explicitinertial = True
    arm.mass = m_total
    arm.ipos = [0.0, 0.0, -com]
    arm.inertia = [max(i_com, 1e-9)] * 3
    arm.add_joint(name=WHEEL, type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1.0, 0.0, 0.0])
    arm.add_geom(
        name="pendulum_rod",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, 0, 0, 0, 0, -rig.length],
        size=[0.006, 0, 0],
        contype=0,
        conaffinity=0,
        mass=0.0,
        rgba=[0.7, 0.7, 0.7, 1],
    )
    arm.add_geom(
        name="pendulum_weight",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        pos=[0, 0, -rig.length],
        size=[0.02, 0, 0],
        contype=0,
        conaffinity=0,
        mass=0.0,
        rgba=[0.8, 0.3, 0.2, 1],
    )
    arm.add_site(name=PENDULUM_MASS_SITE, pos=[0, 0, -rig.length])
    _add_wheel_motor(spec, p)
    set_provenance(
        spec,
        {
            "generator": "model_gen.bench_rig",
            "kind": "bench",
            "rig": rig.to_json(),
            "params": p.to_json(),
            **(provenance or {}),
        },
    )
    return spec


def wheel_own_inertia(spec_or_model: mujoco.MjSpec | mujoco.MjModel, joint: str = N.wheel_joint(0)) -> float:
    """Inertia [kg m^2] of the wheel body and its rollers about the wheel joint axis (armature excluded).

    Read from the joint-space mass matrix of the compiled model; the roller
    spin axes are perpendicular to the wheel axis, so they do not add to it.
    """
    if isinstance(spec_or_model, mujoco.MjSpec):
        model = spec_or_model.copy().compile() if hasattr(spec_or_model, "copy") else spec_or_model.compile()
    else:
        model = spec_or_model
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, joint)
    if jid < 0:
        raise KeyError(f"model has no joint {joint!r}")
    dof = model.jnt_dofadr[jid]
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    return float(M[dof, dof] - model.dof_armature[dof])


def _add_wheel_motor(spec: mujoco.MjSpec, p: RobotParams) -> None:
    """The wheel joint's damping, friction and armature, its torque motor (limited) and its joint sensors."""
    wm = p.wheel_motor
    j = spec.joint(WHEEL)
    j.damping[0] = wm.damping
    j.frictionloss = wm.frictionloss
    j.armature = wm.armature
    a = spec.add_actuator(name=N.wheel_actuator(0), target=WHEEL, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    a.set_to_motor()
    a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.ctrlrange = [-wm.torque_limit, wm.torque_limit]
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.forcerange = [-wm.torque_limit, wm.torque_limit]
    add_joint_sensors(spec, WHEEL)


def _bench_world(name: str, p: RobotParams, height: float) -> tuple[mujoco.MjSpec, mujoco.MjsBody]:
    """A bench spec with the solver options, a light, the floor and a stand of ``height`` [m]; (spec, world body)."""
    spec = mujoco.MjSpec()
    spec.modelname = name
    apply_options(spec, p)
    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 2], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(name=N.FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.5, 0.5, 0.05], contype=0, conaffinity=0)
    world.add_geom(
        name="stand",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.03, 0.06, height / 2],
        pos=[-0.07, 0, height / 2],
        contype=0,
        conaffinity=0,
        rgba=[0.4, 0.4, 0.45, 1],
    )
    return spec, world
