"""The name-to-address index of a generated robot: every body, joint, actuator, site and sensor address by name."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

from model_gen import names as N
from tribology.errors import BallbotError


class ModelInterfaceError(BallbotError):
    """The model lacks a body/joint/actuator/site/sensor the controller needs (by name)."""


_REQUIRED_SENSORS = (N.SENSOR_GYRO, N.SENSOR_IMU_QUAT, N.SENSOR_B_VEL, N.SENSOR_IPHONE_POS)


@dataclass(frozen=True)
class RobotIndex:
    """Every address the controllers, the benchmark and the environments use, looked up by name.

    Works on both robot variants: the free robot (ball on its own free joint) and the training
    twin (ball on ``virtual_ball_joint`` inside the torso, ``virtual`` True). ``ball_qadr`` and
    ``ball_dadr`` are the addresses of whichever ball joint the model has.
    """

    torso: int
    ball: int
    torso_qadr: int
    torso_dadr: int
    ball_joint: int
    virtual: bool
    ball_qadr: int
    ball_dadr: int
    ball_geoms: tuple[int, ...]
    wheel_joints: tuple[int, ...]
    wheel_dofs: tuple[int, ...]
    wheel_actuators: tuple[int, ...]
    passive_dofs: tuple[int, ...]  # wheel and roller hinge dofs
    arm_joints: tuple[int, ...]  # joint ids of head/arm servo joints present
    arm_actuators: tuple[int, ...]  # matching servo actuator ids
    arm_qadr: tuple[int, ...]
    arm_dadr: tuple[int, ...]
    arm_ranges: np.ndarray  # (n_arm, 2) servo control range [rad] (joint range if the servo is unlimited)
    site_B: int
    site_imu: int
    site_iphone: int
    ball_radius: float  # m
    sensors: dict[str, tuple[int, int]] = field(default_factory=dict)  # name -> (adr, dim)

    @classmethod
    def from_model(cls, m: mujoco.MjModel) -> RobotIndex:
        """Look everything up by name; one ModelInterfaceError lists all that is missing."""
        missing: list[str] = []
        B, J, A, S, SE = (
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_JOINT,
            mujoco.mjtObj.mjOBJ_ACTUATOR,
            mujoco.mjtObj.mjOBJ_SITE,
            mujoco.mjtObj.mjOBJ_SENSOR,
        )

        def need(objtype: mujoco.mjtObj, name: str, kind: str) -> int:
            i = mujoco.mj_name2id(m, objtype, name)
            if i < 0:
                missing.append(f"{kind} '{name}'")
            return i

        torso = need(B, N.TORSO, "body")
        ball = need(B, N.BALL, "body")
        jt = need(J, N.TORSO_JOINT, "joint")
        jv = mujoco.mj_name2id(m, J, N.VIRTUAL_BALL_JOINT)
        jb = jv if jv >= 0 else need(J, N.BALL_JOINT, "joint")
        wj = [need(J, name, "joint") for name in N.WHEEL_JOINTS]
        wa = [need(A, name, "actuator") for name in N.WHEEL_ACTUATORS]
        sB, sI, sP = need(S, N.SITE_B, "site"), need(S, N.SITE_IMU, "site"), need(S, N.SITE_IPHONE, "site")
        sensors = {}
        for name in _REQUIRED_SENSORS:
            i = need(SE, name, "sensor")
            if i >= 0:
                dim = N.SENSOR_DIMS[name]
                if int(m.sensor_dim[i]) != dim:
                    missing.append(f"sensor '{name}' with dimension {dim} (has {int(m.sensor_dim[i])})")
                sensors[name] = (int(m.sensor_adr[i]), int(m.sensor_dim[i]))
        if missing:
            raise ModelInterfaceError("model lacks " + ", ".join(missing) + " (see the model_gen name contract)")
        if m.jnt_type[jt] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelInterfaceError(f"joint '{N.TORSO_JOINT}' must be a free joint")
        if jv < 0 and m.jnt_type[jb] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelInterfaceError(f"joint '{N.BALL_JOINT}' must be a free joint")
        for w in range(N.N_WHEELS):
            if m.actuator_trntype[wa[w]] != mujoco.mjtTrn.mjTRN_JOINT or m.actuator_trnid[wa[w], 0] != wj[w]:
                raise ModelInterfaceError(f"actuator '{N.wheel_actuator(w)}' must drive joint '{N.wheel_joint(w)}'")
        passive = [int(m.jnt_dofadr[j]) for j in wj]
        for j in range(m.njnt):
            name = mujoco.mj_id2name(m, J, j) or ""
            if name.startswith(N.ROLLER_PREFIX) and m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE:
                passive.append(int(m.jnt_dofadr[j]))
        arm_j, arm_a = [], []
        for name in N.ARM_JOINTS:
            j, a = mujoco.mj_name2id(m, J, name), mujoco.mj_name2id(m, A, N.servo_actuator(name))
            if j >= 0 and a >= 0:
                arm_j.append(j)
                arm_a.append(a)
        ball_geoms = tuple(g for g in range(m.ngeom) if m.geom_bodyid[g] == ball)
        if not ball_geoms:
            raise ModelInterfaceError(f"model lacks a geom on body '{N.BALL}'")
        sph = [g for g in ball_geoms if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE]
        r = float(m.geom_size[sph[0], 0]) if sph else float(m.geom_rbound[ball_geoms[0]])
        return cls(
            torso=torso,
            ball=ball,
            torso_qadr=int(m.jnt_qposadr[jt]),
            torso_dadr=int(m.jnt_dofadr[jt]),
            ball_joint=jb,
            virtual=jv >= 0,
            ball_qadr=int(m.jnt_qposadr[jb]),
            ball_dadr=int(m.jnt_dofadr[jb]),
            ball_geoms=ball_geoms,
            wheel_joints=tuple(wj),
            wheel_dofs=tuple(int(m.jnt_dofadr[j]) for j in wj),
            wheel_actuators=tuple(wa),
            passive_dofs=tuple(passive),
            arm_joints=tuple(arm_j),
            arm_actuators=tuple(arm_a),
            arm_qadr=tuple(int(m.jnt_qposadr[j]) for j in arm_j),
            arm_dadr=tuple(int(m.jnt_dofadr[j]) for j in arm_j),
            arm_ranges=_arm_ranges(m, arm_j, arm_a),
            site_B=sB,
            site_imu=sI,
            site_iphone=sP,
            ball_radius=r,
            sensors=sensors,
        )

    def require_free_ball(self) -> RobotIndex:
        """This index, or a ModelInterfaceError when the ball sits on the virtual joint (benchmark, LQR)."""
        if self.virtual:
            raise ModelInterfaceError(
                f"joint '{N.BALL_JOINT}' must be a free joint (evaluate without the virtual ball joint)"
            )
        return self

    def sensor(self, d: mujoco.MjData, name: str) -> np.ndarray:
        adr, dim = self.sensors[name]
        return d.sensordata[adr : adr + dim]


def _arm_ranges(m: mujoco.MjModel, joints: list[int], actuators: list[int]) -> np.ndarray:
    out = []
    for j, a in zip(joints, actuators, strict=True):
        if m.actuator_ctrllimited[a]:
            out.append(m.actuator_ctrlrange[a])
        elif m.jnt_limited[j]:
            out.append(m.jnt_range[j])
        else:
            out.append([-math.pi / 2, math.pi / 2])
    return np.asarray(out, dtype=float).reshape(-1, 2)


def com_in_torso(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> np.ndarray:
    """The paper's x_COM: CoM of the robot without the ball minus the ball centre, torso frame [m]."""
    if idx.virtual:  # the ball is inside the torso subtree: take it out
        mt, mb = m.body_subtreemass[idx.torso], m.body_subtreemass[idx.ball]
        com = (d.subtree_com[idx.torso] * mt - d.subtree_com[idx.ball] * mb) / (mt - mb)
    else:
        com = d.subtree_com[idx.torso]
    return d.xmat[idx.torso].reshape(3, 3).T @ (com - d.xpos[idx.ball])
