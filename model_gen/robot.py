"""Full asRoBallet model built with ``mujoco.MjSpec``: floating torso, free ball, three
roller-level omni-wheels, 2-DoF head and two 4-DoF arms on position servos.

World frame: z up, the floor at z = 0, the ball resting on it. The torso frame
has its origin at the ball centre (site ``B``), so B is rigidly attached to the
torso as the paper's velocimeter frame. Contact is only through explicit pairs:
ball-floor (condim 6, slide/torsion/roll friction, rubber solimp) and every
roller-ball pair (condim 3, rubber solimp); all geoms have contype = conaffinity = 0.

Names are a contract (model_gen/names.py, docs/model-gen.md); nothing is looked up by index.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.omniwheel import add_omniwheel, roller_geom_names
from model_gen.params import ARM_RANGES, DutyDrive, ModelGenError, RobotParams
from model_gen.rotations import quat_from_axes
from model_gen.settle import Hold, settle_held

PROVENANCE_TEXT = "ballbot_provenance"

_CONE = {"elliptic": mujoco.mjtCone.mjCONE_ELLIPTIC, "pyramidal": mujoco.mjtCone.mjCONE_PYRAMIDAL}
_SOLVER = {"newton": mujoco.mjtSolver.mjSOL_NEWTON, "cg": mujoco.mjtSolver.mjSOL_CG, "pgs": mujoco.mjtSolver.mjSOL_PGS}
_INTEGRATOR = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


def wheel_names() -> list[str]:
    return list(N.WHEEL_JOINTS)


def servo_joint_names(p: RobotParams | None = None) -> list[str]:
    """The head and arm servo joints the robot ``p`` has (all of them for the default robot)."""
    p = p or RobotParams()
    head = list(N.HEAD_JOINTS) if p.body.head else []
    arms = [n for n in N.ARM_JOINTS if n not in N.HEAD_JOINTS] if p.body.arm else []
    return head + arms


def wheel_geometry(p: RobotParams) -> list[dict[str, np.ndarray]]:
    """Per wheel (torso frame, origin at the ball centre): contact normal n, drive direction e, axis a, centre c.

    The contact point is at ``zenith`` from the top and azimuth 0/120/240 deg (+ azimuth0);
    the wheel drives along the horizontal azimuthal direction e, its axis is a = n x e.
    Rolling without slip gives wheel rate w_i = -(r_ball/R_wheel) a_i . omega_ball (torso at rest).
    """
    out = []
    al = p.wheel.zenith
    dist = p.ball.radius + p.wheel.radius - p.wheel.preload
    for i in range(N.N_WHEELS):
        ph = p.wheel.azimuth0 + 2.0 * math.pi * i / N.N_WHEELS
        n = np.array([math.sin(al) * math.cos(ph), math.sin(al) * math.sin(ph), math.cos(al)])
        e = np.array([-math.sin(ph), math.cos(ph), 0.0])
        a = np.cross(n, e)
        out.append({"n": n, "e": e, "a": a, "c": dist * n})
    return out


def ik_matrix(p: RobotParams) -> np.ndarray:
    """3x3 map from ball angular velocity (world, torso upright and still) [rad/s] to wheel rates [rad/s]."""
    k = p.ball.radius / p.wheel.radius
    return np.array([-k * g["a"] for g in wheel_geometry(p)])


def wheel_rates_for_ball_velocity(p: RobotParams, vx: float, vy: float, yaw_rate: float = 0.0) -> np.ndarray:
    """Wheel rates [rad/s] that roll the ball at (vx, vy) [m/s] without slip (plus a ball yaw rate [rad/s])."""
    v = np.array([vx, vy, 0.0])
    omega = np.cross([0.0, 0.0, 1.0], v) / p.ball.radius + np.array([0.0, 0.0, yaw_rate])
    return ik_matrix(p) @ omega


def apply_options(spec: mujoco.MjSpec, p: RobotParams) -> None:
    """The paper's solver settings."""
    s = p.solver
    o = spec.option
    o.timestep = s.timestep
    o.cone = _CONE[s.cone]
    o.impratio = s.impratio
    o.solver = _SOLVER[s.solver]
    o.noslip_iterations = s.noslip_iterations
    o.iterations = s.iterations
    o.ls_iterations = s.ls_iterations
    o.integrator = _INTEGRATOR[s.integrator]
    spec.add_numeric(name="control_frame_skip", data=[float(s.frame_skip)], size=1)


def _add_servo_joint(
    body: mujoco.MjsBody, name: str, axis: list[float], rng: tuple[float, float], p: RobotParams
) -> None:
    m = p.servo_motor
    body.add_joint(
        name=name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=axis,
        range=list(rng),
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        damping=m.damping,
        frictionloss=m.frictionloss,
        armature=m.armature,
    )


def _link_geom(body: mujoco.MjsBody, link, direction: np.ndarray) -> None:
    """Capsule of the link's mass from the joint along ``direction`` (visual, no collision)."""
    end = np.asarray(direction, float) * link.length
    body.add_geom(
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, 0, 0, *end],
        size=[link.radius, 0, 0],
        mass=link.mass,
        contype=0,
        conaffinity=0,
        rgba=[0.75, 0.75, 0.78, 1],
    )


def build_robot_spec(
    p: RobotParams | None = None,
    virtual_joint: bool = False,
    smooth_wheels: bool = False,
    primitive: str = "ellipsoid",
    provenance: dict[str, Any] | None = None,
    ball_offset: Sequence[float] | None = None,
) -> mujoco.MjSpec:
    """Return the MjSpec of the full robot (not compiled).

    ``virtual_joint``: connect ball and torso with the low-damped ball joint
    ``virtual_ball_joint`` (training only) instead of giving the ball its own
    free joint; ``ball_offset`` [m] is the ball centre in the torso frame there (default
    the nominal (0, 0, 0); ``generate`` passes the free robot's settled offset, see
    :func:`settled_ball_offset`). ``smooth_wheels``: replace each wheel's rollers by one smooth
    cylinder (speed-benchmark reference only; not an omni-wheel).
    """
    p = p or RobotParams()
    spec = _new_spec(p)  # the order of the calls below is the element order of the written MJCF
    _add_floor(spec.worldbody)
    torso = _add_torso(spec.worldbody, p)
    _add_omniwheels(torso, p, primitive, smooth_wheels)
    _add_head(torso, p)
    _add_arms(torso, p)
    _add_ball(spec.worldbody, torso, p, virtual_joint, ball_offset)
    _add_contact_pairs(spec, p, smooth_wheels)
    _add_wheel_motors(spec, p)
    _add_servo_actuators(spec, p)
    _add_sensors(spec)
    set_provenance(
        spec,
        {
            "generator": "model_gen.robot",
            "kind": "robot",
            "virtual_joint": bool(virtual_joint),
            "smooth_wheels": bool(smooth_wheels),
            "roller_primitive": primitive,
            "params": p.to_json(),
            **(provenance or {}),
        },
    )
    return spec


def _new_spec(p: RobotParams) -> mujoco.MjSpec:
    """An empty spec named asRoBallet: radians, the solver options of ``p``, the viewer's frame and extent."""
    spec = mujoco.MjSpec()
    spec.modelname = "asRoBallet"
    spec.compiler.degree = False
    apply_options(spec, p)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.stat.extent = 1.5
    spec.stat.center = [0, 0, 0.6]
    return spec


def _add_floor(world: mujoco.MjsBody) -> None:
    """The sun and the floor plane at z = 0 (it touches only through the ball-floor pair)."""
    world.add_light(name="sun", pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    world.add_geom(
        name=N.FLOOR,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        contype=0,
        conaffinity=0,
        rgba=[0.55, 0.6, 0.65, 1],
    )


def _torso_mass(p: RobotParams) -> float:
    """Mass of the torso body [kg]: ``body.total_mass`` less the ball, the three wheels and the head and arm links.

    Raises ModelGenError when 0.5 kg or less is left.
    """
    body = p.body
    rollers = sum(
        (p.roller.fat_mass if (k % 2 == 0 or not p.wheel.alternating) else p.roller.thin_mass)
        for k in range(p.wheel.n_rollers)
    )
    m_wheels = 3 * (p.wheel.hub_mass + rollers)
    m_links = sum(l.mass for l in body.head) + 2 * sum(l.mass for l in body.arm)
    m_torso = body.total_mass - p.ball.mass - m_wheels - m_links
    if m_torso <= 0.5:
        raise ModelGenError(
            f"body.total_mass={body.total_mass:g} kg leaves {m_torso:.3g} kg for the torso "
            "after ball, wheels, head and arms; it must be larger"
        )
    return m_torso


def _add_torso(world: mujoco.MjsBody, p: RobotParams) -> mujoco.MjsBody:
    """The floating torso, origin at the ball centre at rest: explicit inertial, visual frame, sites B, imu, iphone."""
    body = p.body
    torso = world.add_body(name=N.TORSO, pos=[0, 0, p.ball.radius])
    torso.add_freejoint(name=N.TORSO_JOINT)
    torso.explicitinertial = True
    torso.mass = _torso_mass(p)
    torso.ipos = [0, 0, body.torso_com_height]
    torso.inertia = list(body.torso_inertia)
    frame = {"contype": 0, "conaffinity": 0, "rgba": [0.3, 0.3, 0.35, 1]}
    torso.add_geom(
        name="torso_frame", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.06, 0.09, 0.22], pos=[0, 0, 0.50], **frame
    )
    torso.add_geom(
        name="t_bar",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        fromto=[0, -body.shoulder_offset, body.shoulder_height, 0, body.shoulder_offset, body.shoulder_height],
        size=[0.03, 0, 0],
        **frame,
    )
    torso.add_geom(
        name="wheel_plate", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.13, 0.006, 0], pos=[0, 0, 0.20], **frame
    )
    torso.add_site(name=N.SITE_B, pos=[0, 0, 0], size=[0.01, 0, 0])
    torso.add_site(name=N.SITE_IMU, pos=list(body.imu_pos), size=[0.01, 0, 0])
    torso.add_site(name=N.SITE_IPHONE, pos=list(body.iphone_pos), size=[0.01, 0, 0])
    return torso


def _add_omniwheels(torso: mujoco.MjsBody, p: RobotParams, primitive: str, smooth: bool) -> None:
    """The three omni-wheels at their contact geometry (:func:`wheel_geometry`), roller 0 towards the ball."""
    for i, g in enumerate(wheel_geometry(p)):
        x = -g["n"]  # roller 0 points at the ball at q = 0
        z = g["a"]
        q = quat_from_axes(x, np.cross(z, x), z)
        add_omniwheel(torso, i, g["c"], q, p.wheel, p.roller, primitive, smooth=smooth)


def _add_head(torso: mujoco.MjsBody, p: RobotParams) -> None:
    """The 2-DoF head on the neck: yaw (z), then pitch (y); nothing when the robot has no head."""
    if not p.body.head:
        return
    head_yaw, head_pitch = N.HEAD_JOINTS
    h1 = torso.add_body(name=head_yaw, pos=[0, 0, p.body.neck_height])
    _add_servo_joint(h1, head_yaw, [0, 0, 1], (-3.14, 3.14), p)
    _link_geom(h1, p.body.head[0], np.array([0, 0, 1.0]))
    h2 = h1.add_body(name=head_pitch, pos=[0, 0, 0.052])
    _add_servo_joint(h2, head_pitch, [0, 1, 0], (-1.5, 1.5), p)
    _link_geom(h2, p.body.head[1], np.array([0.45, 0, 0.9]))


def _add_arms(torso: mujoco.MjsBody, p: RobotParams) -> None:
    """The two 4-DoF arms on the T-bar: shoulder pitch (y), roll (x), yaw (z), elbow (y); the left roll mirrored;
    nothing when the robot has no arms."""
    body = p.body
    if not body.arm:
        return
    axes = [[0, 1, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0]]
    for side in N.ARM_SIDES:
        sy = 1.0 if side == "left" else -1.0
        parent = torso
        offsets = [
            [0, sy * body.shoulder_offset, body.shoulder_height],
            [0, sy * 0.052, 0],
            [0, 0, -0.134],
            [0, 0, -0.125],
        ]
        dirs = [np.array([0, sy, 0.0]), np.array([0, 0, -1.0]), np.array([0, 0, -1.0]), np.array([1.0, 0, 0])]
        for k in range(4):
            lo, hi = ARM_RANGES[k]
            if side == "left" and k == 1:
                lo, hi = -hi, -lo  # mirrored roll range
            link = parent.add_body(name=f"arm_{side}_{k + 1}", pos=offsets[k])
            _add_servo_joint(link, f"arm_{side}_{k + 1}", axes[k], (lo, hi), p)
            _link_geom(link, body.arm[k], dirs[k])
            parent = link


def _add_ball(
    world: mujoco.MjsBody,
    torso: mujoco.MjsBody,
    p: RobotParams,
    virtual_joint: bool,
    ball_offset: Sequence[float] | None,
) -> None:
    """The ball: a free body resting on the floor, or with ``virtual_joint`` a torso child on the ball joint
    ``virtual_ball_joint`` at ``ball_offset`` [m]; a sphere (shell or solid inertia) with a yellow marker."""
    rb = p.ball.radius
    if virtual_joint:
        ball = torso.add_body(name=N.BALL, pos=list(ball_offset) if ball_offset is not None else [0, 0, 0])
        ball.add_joint(name=N.VIRTUAL_BALL_JOINT, type=mujoco.mjtJoint.mjJNT_BALL, damping=p.virtual_joint_damping)
    else:
        ball = world.add_body(name=N.BALL, pos=[0, 0, rb])
        ball.add_freejoint(name=N.BALL_JOINT)
    ball.add_geom(
        name=N.BALL,
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[rb, 0, 0],
        mass=p.ball.mass,
        typeinertia=(mujoco.mjtGeomInertia.mjINERTIA_SHELL if p.ball.shell else mujoco.mjtGeomInertia.mjINERTIA_VOLUME),
        contype=0,
        conaffinity=0,
        rgba=list(p.ball.rgba),
    )
    ball.add_geom(
        name="ball_marker",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.3 * rb, 0.02 * rb, 1.01 * rb * 0.3],
        pos=[0, 0, 0.72 * rb],
        mass=0,
        density=0,
        contype=0,
        conaffinity=0,
        rgba=[0.9, 0.8, 0.1, 1],
    )


def _add_contact_pairs(spec: mujoco.MjSpec, p: RobotParams, smooth_wheels: bool) -> None:
    """Ball-floor (condim 6: slide, torsion, rolling friction) and every roller-ball (or rim-ball) pair (condim 3),
    all with the ball's rubber solimp."""
    solimp = [*p.ball.rubber_solimp, 0.5, 2.0]
    sl, tor, roll = p.solver.floor_friction
    spec.add_pair(
        name=N.BALL_FLOOR_PAIR,
        geomname1=N.FLOOR,
        geomname2=N.BALL,
        condim=6,
        friction=[sl, sl, tor, roll, roll],
        solimp=solimp,
    )
    if smooth_wheels:
        wheel_geoms = [N.wheel_rim(i) for i in range(N.N_WHEELS)]
    else:
        wheel_geoms = [g for i in range(N.N_WHEELS) for g in roller_geom_names(i, p.wheel)]
    mu = p.solver.wheel_friction
    for g in wheel_geoms:
        spec.add_pair(
            name=N.wheel_ball_pair(g),
            geomname1=g,
            geomname2=N.BALL,
            condim=3,
            friction=[mu, mu, 0.005, 1e-4, 1e-4],
            solimp=solimp,
        )


def _add_wheel_motors(spec: mujoco.MjSpec, p: RobotParams) -> None:
    """The wheel joints' damping, frictionloss and armature, and one torque motor per wheel (+-torque_limit [N m]),
    or with ``p.wheel_drive`` one duty-driven geared DC motor per wheel (:func:`set_duty_dcmotor`)."""
    wm = p.wheel_motor
    for k, name in enumerate(N.WHEEL_JOINTS):
        j = spec.joint(name)
        j.damping[0] = wm.damping
        j.frictionloss = wm.frictionloss
        j.armature = wm.armature
        a = spec.add_actuator(name=N.wheel_actuator(k), target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        if p.wheel_drive is not None:
            j.armature = wm.armature + p.wheel_drive.reflected_inertia
            set_duty_dcmotor(a, p.wheel_drive)
            continue
        a.set_to_motor()
        a.gear[0] = 1.0
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [-wm.torque_limit, wm.torque_limit]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-wm.torque_limit, wm.torque_limit]
    if p.wheel_drive is not None:
        dd = p.wheel_drive
        values = [float(getattr(dd, f)) for f in N.WHEEL_DC_MOTOR_FIELDS]
        spec.add_numeric(name=N.WHEEL_DC_MOTOR, data=values, size=len(values))


def set_duty_dcmotor(a: mujoco.MjsActuator, dd: DutyDrive) -> None:
    """Make ``a`` MuJoCo's native ``dcmotor`` driven by the PWM duty (ctrl in [-1, 1], clipped there).

    The dcmotor with ``input="voltage"`` gives the actuator force K/R' (u - K gear qd) at the motor, times
    ``gear`` at the wheel, with K = sqrt(motorconst[0] motorconst[1]). Written per unit of supply,
    motorconst = kt/supply and resistance R' = R/supply^2, the command u is the duty: the wheel torque is
    gear kt/R (supply u - kt gear qd), the drive's (:class:`~model_gen.params.DutyDrive`) stall torque and
    back-EMF damping (gear kt)^2/R exactly. The duty limit +-1 is the driver's voltage limit (ctrlrange); the
    force is not limited (the motor's torque falls with speed by itself).
    """
    s = dd.supply
    a.set_to_dcmotor(
        motorconst=[dd.kt / s, dd.kt / s],
        resistance=dd.R / s**2,
        ctrlspec=int(mujoco.mjtCtrlInput.mjINPUT_VOLTAGE),
    )
    a.gear[0] = dd.gear
    a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.ctrlrange = [-1.0, 1.0]
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _add_servo_actuators(spec: mujoco.MjSpec, p: RobotParams) -> None:
    """One position servo per head and arm joint: its range as control range, +-torque_limit [N m] of force."""
    sm = p.servo_motor
    for name in servo_joint_names(p):
        j = spec.joint(name)
        a = spec.add_actuator(name=N.servo_actuator(name), target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=p.servo.kp, dampratio=p.servo.dampratio)
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = list(j.range)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-sm.torque_limit, sm.torque_limit]


def _add_sensors(spec: mujoco.MjSpec) -> None:
    """IMU (gyro, orientation, accelerometer), B velocimeter, phone pose, and each wheel joint's sensors."""
    S, O = mujoco.mjtSensor, mujoco.mjtObj
    spec.add_sensor(name=N.SENSOR_GYRO, type=S.mjSENS_GYRO, objtype=O.mjOBJ_SITE, objname=N.SITE_IMU)
    spec.add_sensor(name=N.SENSOR_IMU_QUAT, type=S.mjSENS_FRAMEQUAT, objtype=O.mjOBJ_SITE, objname=N.SITE_IMU)
    spec.add_sensor(name=N.SENSOR_ACC, type=S.mjSENS_ACCELEROMETER, objtype=O.mjOBJ_SITE, objname=N.SITE_IMU)
    spec.add_sensor(name=N.SENSOR_B_VEL, type=S.mjSENS_VELOCIMETER, objtype=O.mjOBJ_SITE, objname=N.SITE_B)
    spec.add_sensor(name=N.SENSOR_IPHONE_POS, type=S.mjSENS_FRAMEPOS, objtype=O.mjOBJ_SITE, objname=N.SITE_IPHONE)
    spec.add_sensor(name=N.SENSOR_IPHONE_QUAT, type=S.mjSENS_FRAMEQUAT, objtype=O.mjOBJ_SITE, objname=N.SITE_IPHONE)
    for name in N.WHEEL_JOINTS:
        add_joint_sensors(spec, name)


def add_joint_sensors(spec: mujoco.MjSpec, joint: str) -> None:
    """Position, velocity and actuator-torque sensors of ``joint``, named by :func:`model_gen.names.joint_sensors`."""
    S, O = mujoco.mjtSensor, mujoco.mjtObj
    s_pos, s_vel, s_tau = N.joint_sensors(joint)
    spec.add_sensor(name=s_pos, type=S.mjSENS_JOINTPOS, objtype=O.mjOBJ_JOINT, objname=joint)
    spec.add_sensor(name=s_vel, type=S.mjSENS_JOINTVEL, objtype=O.mjOBJ_JOINT, objname=joint)
    spec.add_sensor(name=s_tau, type=S.mjSENS_JOINTACTFRC, objtype=O.mjOBJ_JOINT, objname=joint)


def set_provenance(spec: mujoco.MjSpec, info: dict[str, Any]) -> None:
    """Store ``info`` as JSON in ``<custom><text name="ballbot_provenance">`` (replacing an earlier one)."""
    data = json.dumps(info, sort_keys=True, default=str)
    existing = spec.text(PROVENANCE_TEXT)
    if existing is not None:
        existing.data = data
    else:
        spec.add_text(name=PROVENANCE_TEXT, data=data)


def read_provenance(model: mujoco.MjModel) -> dict[str, Any]:
    """The provenance JSON stored in a compiled model (empty dict when absent)."""
    tid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_TEXT, PROVENANCE_TEXT)
    if tid < 0:
        return {}
    adr, size = model.text_adr[tid], model.text_size[tid]
    raw = bytes(model.text_data[adr : adr + size]).split(b"\0", 1)[0].decode()
    return json.loads(raw)


def measure_speed(
    model: mujoco.MjModel,
    seconds: float = 2.0,
    seed: int = 0,
    torque: float = 0.2,
    reset_every: float = 0.5,
    settle: float = 0.1,
) -> dict[str, float]:
    """Physics steps per second of ``model`` on this core (wall time of ``mj_step`` only).

    Protocol: settle ``settle`` s from the initial pose, then step ``seconds`` of
    simulated time with uniform random wheel torques in [-torque, torque] N m
    changed every control period (frame_skip steps), restoring the settled state
    every ``reset_every`` s so an unbalanced robot stays on its ball (contacts
    are counted; the mean is returned).
    """
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(model)
    wheels = [
        i for i in (mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in N.WHEEL_ACTUATORS) if i >= 0
    ]
    h = model.opt.timestep
    for _ in range(int(round(settle / h))):
        mujoco.mj_step(model, d)
    spec_state = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(model, spec_state)
    saved = np.empty(size)
    mujoco.mj_getState(model, d, saved, spec_state)
    nid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_NUMERIC, "control_frame_skip")
    skip = int(model.numeric_data[model.numeric_adr[nid]]) if nid >= 0 else 5
    n = int(round(seconds / h))
    reset_n = max(1, int(round(reset_every / h)))
    contacts = 0
    elapsed = 0.0
    for k in range(n):
        if k % reset_n == 0:
            mujoco.mj_setState(model, d, saved, spec_state)
        if k % skip == 0:
            for a in wheels:
                d.ctrl[a] = rng.uniform(-torque, torque)
        t0 = time.perf_counter()
        mujoco.mj_step(model, d)
        elapsed += time.perf_counter() - t0
        contacts += d.ncon
    sps = n / elapsed
    return {"steps_per_s": sps, "realtime_factor": sps * h, "mean_contacts": contacts / n, "steps": n}


def wheel_ball_normal_force(m: mujoco.MjModel, d: mujoco.MjData) -> float:
    """Sum of the normal forces [N] of all wheel-roller / ball contacts in ``d`` (after mj_forward)."""
    ball = m.body(N.BALL).id
    f6 = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        b1, b2 = m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]
        if ball in (b1, b2) and 0 not in (b1, b2):
            mujoco.mj_contactForce(m, d, i, f6)
            total += f6[0]
    return total


def settled_ball_offset(
    p: RobotParams | None = None, primitive: str = "ellipsoid", seconds: float = 1.5, tol: float = 0.01
) -> np.ndarray:
    """Ball centre in the torso frame [m] for the virtual-joint twin, so that its wheel-ball normal
    forces at rest equal those of the free robot settled upright on its ball.

    The free robot rests its weight on the wheel-ball contacts (about 178 N in total for the
    default robot). The virtual-joint twin fixes the ball to the torso; at the nominal offset its
    wheels touch the ball only with the geometric preload (about 19 N), so its traction limit is
    several times lower than the free robot's, and a policy trained on it learns to use that
    model's physics (it falls on the free robot). The offset is found by a secant search on the
    vertical position (MuJoCo's soft-contact force for a given overlap depends on the
    constraint's effective mass, which differs between the two trees), to ``tol`` relative force.
    """
    m = build_robot_spec(p, virtual_joint=False, primitive=primitive).compile()
    d = mujoco.MjData(m)
    idx = RobotIndex.from_model(m)
    upright = np.array([1.0, 0.0, 0.0, 0.0])
    holds = [
        Hold(idx.torso_qadr, d.qpos[idx.torso_qadr : idx.torso_qadr + 2].copy(), upright),
        Hold(idx.ball_qadr, d.qpos[idx.ball_qadr : idx.ball_qadr + 2].copy(), upright),
    ]
    # held upright and in place; free vertically
    settle_held(m, d, int(seconds / m.opt.timestep), holds, {idx.torso_dadr + 2: 1.0, idx.ball_dadr + 2: 1.0})
    d.qvel[:] = 0.0
    mujoco.mj_forward(m, d)
    target = wheel_ball_normal_force(m, d)

    def force(z: float) -> float:
        mv = build_robot_spec(p, virtual_joint=True, primitive=primitive, ball_offset=(0.0, 0.0, z)).compile()
        dv = mujoco.MjData(mv)
        mujoco.mj_forward(mv, dv)
        return wheel_ball_normal_force(mv, dv) - target

    z0, z1 = 0.0, 0.001
    f0, f1 = force(z0), force(z1)
    for _ in range(12):
        if abs(f1) <= tol * target or f1 == f0:
            break
        z0, z1, f0 = z1, z1 - f1 * (z1 - z0) / (f1 - f0), f1
        f1 = force(z1)
    if abs(f1) > tol * target:
        raise ModelGenError(f"virtual joint: no ball offset gives the free robot's wheel-ball force {target:.1f} N")
    return np.array([0.0, 0.0, z1])
