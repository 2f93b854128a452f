"""Bench rig: one RobStride 05 + one omni-wheel on a fixed stand (wheel in the air).

Same wheel, rollers, joint and actuator names as wheel 0 of the robot
(``wheel_0``, ``roller_0_r``, ``wheel_0_motor``, sensors ``wheel_0_pos/vel/torque``),
and the robot's solver settings, so friction tuned here transfers to the robot.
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

BENCH_HEIGHT = 0.25  # m, wheel axis above the floor

WHEEL = N.wheel_joint(0)  # the rig has one wheel: wheel 0 of the robot's name contract


def build_bench_spec(
    p: RobotParams | None = None, primitive: str = "ellipsoid", provenance: dict[str, Any] | None = None
) -> mujoco.MjSpec:
    """MjSpec of the bench: a static stand and ``wheel_0`` with its axis horizontal (world x)."""
    p = p or RobotParams()
    spec = mujoco.MjSpec()
    spec.modelname = "ballbot_bench"
    apply_options(spec, p)
    world = spec.worldbody
    world.add_light(name="sun", pos=[0, 0, 2], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(name=N.FLOOR, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.5, 0.5, 0.05], contype=0, conaffinity=0)
    world.add_geom(
        name="stand",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.03, 0.06, BENCH_HEIGHT / 2],
        pos=[-0.07, 0, BENCH_HEIGHT / 2],
        contype=0,
        conaffinity=0,
        rgba=[0.4, 0.4, 0.45, 1],
    )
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
