"""The robot-level vocabulary: physical effects a roller-level robot model can leave out, each with its parameters.

Each effect names its parameters (:class:`tribology.Parameter`, the descriptor the motor effects
use too: nominal value, bounds, units, a typical size, where it lands in the MJCF; the nominal is
read from the model where the model has one), how it changes a compiled model for the prediction
(``on_model``) or the command/sensor path (``on_path``), how it lands in the MJCF (``on_spec``, the
native element in ``mjcf``), and what a recording must contain to test it (``excitation``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.rotations import mat_from_quat, quat_from_mat, rot_from_euler_zyx
from robot_sysid.diagnosis.predict import CommandSensorPath
from tribology import Parameter
from tribology.errors import BallbotError


class RobotDiagnosisError(BallbotError):
    """A robot diagnosis input cannot be used (model, recording or option)."""


@dataclass(frozen=True)
class Excitation:
    """What a recording shows, for deciding which effects it can test."""

    duration: float  # s
    max_yaw_rate: float  # rad/s (gyro z, 95th percentile)
    turning_s: float  # s with |yaw rate| > 0.3 rad/s
    max_speed: float  # m/s, ball speed 95th percentile (localisation or wheel rates)
    moving_s: float  # s with ball speed > 0.05 m/s
    floor_demand: float  # predicted peak ratio of floor friction force to normal force (friction used)
    wheel_demand: float  # predicted peak ratio of roller tangential to normal force
    torque_rms: float  # N m, wheel command rms
    torsion_demand: float = 0.0  # peak spin torque the floor must give (yaw inertia x yaw acceleration) / its limit


@dataclass(frozen=True)
class RobotEffect:
    """A named physical effect of the whole robot; ``nominal`` reads the parameters' values from a model (default:
    the descriptors' nominal values, for an effect the model does not carry)."""

    name: str
    physics: str
    params: tuple[Parameter, ...]
    mjcf: str
    native: bool
    nominal: Callable[[mujoco.MjModel, RobotIndex], dict[str, float]] | None = None
    on_model: Callable[[mujoco.MjModel, RobotIndex, Mapping[str, float]], None] | None = None
    on_path: Callable[[CommandSensorPath, Mapping[str, float]], CommandSensorPath] | None = None
    on_spec: Callable[[mujoco.MjSpec, Mapping[str, float]], list[str]] | None = None
    excitation: Callable[[Excitation], str | None] = lambda e: None  # reason it is not testable, or None
    # reason the effect does not apply to this model (e.g. a duty drive's limit on a torque-driven robot), or None
    applies: Callable[[mujoco.MjModel, RobotIndex], str | None] = lambda m, idx: None
    # a change in one direction the recording cannot show (the effect is still tested the other way), or None
    one_way: Callable[[Excitation], str | None] = lambda e: None
    # the physical differences the parameter lumps together (an aggregate: the CoM offset is the first moment of
    # all the mass above the ball); a finding of it stands for any of them, and the report says so
    aggregate_of: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.nominal is None:
            values = {p.name: p.nominal for p in self.params}
            object.__setattr__(self, "nominal", lambda m, idx: dict(values))

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.params)


def floor_pair(m: mujoco.MjModel, idx: RobotIndex) -> int:
    """The explicit ball-floor contact pair (the generator writes one, named BALL_FLOOR_PAIR)."""
    p = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, N.BALL_FLOOR_PAIR)
    if p < 0:
        raise RobotDiagnosisError(f"model lacks the ball-floor contact pair '{N.BALL_FLOOR_PAIR}'")
    return p


def _spec_pair(spec: mujoco.MjSpec) -> mujoco.MjsPair:
    for p in spec.pairs:
        if p.name == N.BALL_FLOOR_PAIR:
            return p
    raise RobotDiagnosisError(f"model lacks the ball-floor contact pair '{N.BALL_FLOOR_PAIR}'")


def _spec_named(items, name: str, kind: str):
    for it in items:
        if it.name == name:
            return it
    raise RobotDiagnosisError(f"model lacks {kind} '{name}'")


# --- torso centre of mass ---------------------------------------------------------------------------


def _refresh_constants(m: mujoco.MjModel) -> None:
    """Recompute what the compiler derives from the inertias (subtree masses, the constraints' inverse weights)."""
    mujoco.mj_setConst(m, mujoco.MjData(m))


def _com_model(m, idx, v):
    m.body_ipos[idx.torso, 0] += v["dx"]
    m.body_ipos[idx.torso, 1] += v["dy"]
    _refresh_constants(m)


def _com_spec(spec, v):
    b = _spec_named(spec.bodies, N.TORSO, "body")
    b.ipos = [b.ipos[0] + v["dx"], b.ipos[1] + v["dy"], b.ipos[2]]
    return [f"body {N.TORSO}: inertial pos += ({v['dx']:+.4f}, {v['dy']:+.4f}, 0) m"]


# --- ball-floor contact -----------------------------------------------------------------------------


def _floor_nominal(k: int, key: str):
    def nominal(m, idx):
        return {key: float(m.pair_friction[floor_pair(m, idx), k])}

    return nominal


def _floor_model(ks: tuple[int, ...], key: str):
    def on_model(m, idx, v):
        p = floor_pair(m, idx)
        for k in ks:
            m.pair_friction[p, k] = v[key]

    return on_model


def _floor_spec(ks: tuple[int, ...], key: str, label: str):
    def on_spec(spec, v):
        p = _spec_pair(spec)
        f = list(p.friction)
        for k in ks:
            f[k] = v[key]
        p.friction = f
        return [f"pair {N.BALL_FLOOR_PAIR}: friction[{','.join(map(str, ks))}] ({label}) = {v[key]:.4g}"]

    return on_spec


def _needs_turning(e: Excitation) -> str | None:
    if e.turning_s < 2.0:
        return (
            f"the robot turns (|yaw rate| > 0.3 rad/s) for {e.turning_s:.1f} s only; record turns in place at "
            "1-1.5 rad/s that start and stop hard (within 0.3 s), one every 2-3 s"
        )
    return None


SPIN_NEAR_LIMIT = 0.6  # spin torque / the model's limit from which a higher torsional friction can show


def _spin_stays_stuck(e: Excitation) -> str | None:
    if e.torsion_demand < SPIN_NEAR_LIMIT:
        return (
            f"the floor's spin torque peaks at {e.torsion_demand:.2f} of the model's torsional friction limit "
            "(yaw inertia x yaw acceleration), so the ball never spins on the floor: a higher coefficient cannot "
            f"show, only one below ~{e.torsion_demand:.2f} x the model's; turns that start and stop harder "
            "(a spin torque above the limit) test a higher one"
        )
    return None


def _needs_floor_slip(e: Excitation) -> str | None:
    if e.floor_demand < 0.45:
        return (
            f"the floor friction force never exceeds {e.floor_demand:.2f} of the normal force (predicted), far inside "
            "any plausible friction cone, so the coefficient cannot show; it needs accelerations near the slip limit "
            "(hard braking or a push that slides the ball)"
        )
    return None


def _needs_moving(e: Excitation) -> str | None:
    if e.moving_s < 5.0:
        return f"the ball rolls (> 5 cm/s) for {e.moving_s:.1f} s only; record velocity steps or driving"
    return None


def _needs_wheel_slip(e: Excitation) -> str | None:
    if e.wheel_demand < 0.45:
        return (
            f"the roller-ball friction force never exceeds {e.wheel_demand:.2f} of its normal force (predicted); "
            "it needs wheel torques near the traction limit"
        )
    return None


# --- torso mass -------------------------------------------------------------------------------------


def _mass_model(m, idx, v):
    m.body_mass[idx.torso] *= v["mass_scale"]
    m.body_inertia[idx.torso] *= v["mass_scale"]
    _refresh_constants(m)


def _mass_spec(spec, v):
    b = _spec_named(spec.bodies, N.TORSO, "body")
    b.mass = float(b.mass) * v["mass_scale"]
    b.inertia = list(np.asarray(b.inertia, float) * v["mass_scale"])
    return [f"body {N.TORSO}: mass and inertia x {v['mass_scale']:.4g} (mass {float(b.mass):.4g} kg)"]


# --- wheel-ball contacts ----------------------------------------------------------------------------


def wheel_ball_pairs(m: mujoco.MjModel) -> list[int]:
    """Ids of the explicit ball-roller (ball-rim) contact pairs."""
    ids = [i for i in range(m.npair) if N.is_wheel_ball_pair(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_PAIR, i) or "")]
    if not ids:
        raise RobotDiagnosisError("model has no ball-roller contact pairs (names 'ball_<roller geom>')")
    return ids


def _spec_wheel_pairs(spec: mujoco.MjSpec) -> list[mujoco.MjsPair]:
    pairs = [p for p in spec.pairs if N.is_wheel_ball_pair(p.name)]
    if not pairs:
        raise RobotDiagnosisError("model has no ball-roller contact pairs (names 'ball_<roller geom>')")
    return pairs


def _wheel_mu_nominal(m, idx):
    return {"mu_wheel": float(np.mean(m.pair_friction[wheel_ball_pairs(m), 0]))}


def _wheel_mu_model(m, idx, v):
    ids = wheel_ball_pairs(m)
    m.pair_friction[ids, 0] = v["mu_wheel"]
    m.pair_friction[ids, 1] = v["mu_wheel"]


def _wheel_mu_spec(spec, v):
    pairs = _spec_wheel_pairs(spec)
    for p in pairs:
        p.friction = [v["mu_wheel"], v["mu_wheel"], *list(p.friction)[2:]]
    return [f"{len(pairs)} ball-roller pairs: friction[0:2] (sliding) = {v['mu_wheel']:.4g}"]


def _soft_nominal(m, idx):
    return {"timeconst": float(np.mean(m.pair_solref[wheel_ball_pairs(m), 0]))}


def _soft_model(m, idx, v):
    m.pair_solref[wheel_ball_pairs(m), 0] = v["timeconst"]


def _soft_spec(spec, v):
    pairs = _spec_wheel_pairs(spec)
    for p in pairs:
        p.solref = [v["timeconst"], *list(p.solref)[1:]]
    return [f"{len(pairs)} ball-roller pairs: solref[0] (contact time constant) = {v['timeconst']:.4g} s"]


# --- wheel motors -----------------------------------------------------------------------------------


def _wheel_dofs_mean(field: str, key: str):
    """A nominal that reads ``key`` as the mean of the model's ``field`` over the wheel dofs."""

    def nominal(m, idx):
        return {key: float(np.mean(getattr(m, field)[list(idx.wheel_dofs)]))}

    return nominal


_dc_nominal = _wheel_dofs_mean("dof_frictionloss", "Dc")


def _dc_model(m, idx, v):
    m.dof_frictionloss[list(idx.wheel_dofs)] = v["Dc"]


def _dc_spec(spec, v):
    for name in N.WHEEL_JOINTS:
        _spec_named(spec.joints, name, "joint").frictionloss = v["Dc"]
    return [f"joints {', '.join(N.WHEEL_JOINTS)}: frictionloss = {v['Dc']:.4g} N m"]


def _scale_path(path, v):
    return replace(path, torque_scale=tuple(v[f"scale_{i}"] for i in range(N.N_WHEELS)))


def _scale_spec(spec, v):
    notes = []
    for i, name in enumerate(N.WHEEL_ACTUATORS):
        a = _spec_named(spec.actuators, name, "actuator")
        s = v[f"scale_{i}"]
        if a.gaintype == mujoco.mjtGain.mjGAIN_DCMOTOR:
            notes.append(_scale_dcmotor(a, name, s))
            continue
        g = list(a.gear)
        g[0] *= s
        a.gear = g
        notes.append(f"actuator {name}: gear x {s:.4g}")
    return notes


def _scale_dcmotor(a: mujoco.MjsActuator, name: str, s: float) -> str:
    """A voltage- or duty-driven dcmotor whose command acts ``s`` times as strongly, its back-EMF unchanged (the
    path's torque scale multiplies its ctrl): motorconst K/s and resistance R/s^2 give (g K/R)(s u - K g qd)."""
    prm = list(a.gainprm)
    prm[0] /= s * s  # resistance
    prm[1] /= s  # sqrt(kt ke)
    a.gainprm = prm
    return f"actuator {name}: dcmotor command gain x {s:.4g} (motorconst / {s:.4g}, resistance / {s * s:.4g})"


# --- geared DC wheels: damping, rotor inertia, the driver's voltage limit -------------------------------


def _damping_model(m, idx, v):
    m.dof_damping[list(idx.wheel_dofs)] = v["Dv"]


def _damping_spec(spec, v):
    for name in N.WHEEL_JOINTS:
        j = _spec_named(spec.joints, name, "joint")
        d = list(j.damping)
        d[0] = v["Dv"]
        j.damping = d
    return [f"joints {', '.join(N.WHEEL_JOINTS)}: damping = {v['Dv']:.4g} N m s/rad"]


def _armature_model(m, idx, v):
    m.dof_armature[list(idx.wheel_dofs)] = v["armature"]
    _refresh_constants(m)


def _armature_spec(spec, v):
    for name in N.WHEEL_JOINTS:
        _spec_named(spec.joints, name, "joint").armature = v["armature"]
    return [f"joints {', '.join(N.WHEEL_JOINTS)}: armature = {v['armature']:.4g} kg m^2"]


def _limit_path(path, v):
    return replace(path, limit_scale=v["limit_scale"])


def _limit_spec(spec, v):
    notes = []
    for name in N.WHEEL_ACTUATORS:
        a = _spec_named(spec.actuators, name, "actuator")
        a.ctrlrange = [v["limit_scale"] * float(c) for c in a.ctrlrange]
        notes.append(
            f"actuator {name}: ctrlrange x {v['limit_scale']:.4g} = [{a.ctrlrange[0]:.4g}, {a.ctrlrange[1]:.4g}]"
        )
    return notes


def is_duty_driven(m: mujoco.MjModel, idx: RobotIndex) -> bool:
    """Whether every wheel actuator is a duty-driven dcmotor (a voltage input limited to +-1: PWM duty)."""
    wa = list(idx.wheel_actuators)
    return bool(
        np.all(m.actuator_gaintype[wa] == mujoco.mjtGain.mjGAIN_DCMOTOR)
        and np.all(m.actuator_ctrllimited[wa] > 0)
        and np.allclose(m.actuator_ctrlrange[wa], [-1.0, 1.0])
    )


def _needs_duty_drive(m: mujoco.MjModel, idx: RobotIndex) -> str | None:
    if not is_duty_driven(m, idx):
        return 'the wheel actuators are not duty-driven dcmotors (wheel_motor.input = "duty")'
    return None


# the written delay buffer holds this multiple of the found delay: room for a randomized delay around it
# (rl.randomization wheel_delay); the buffer's length does not change the delayed command
DELAY_HEADROOM = 1.5


def _latency_path(path, v):
    return replace(path, latency=v["delay"])


def _latency_spec(spec, v):
    from model_gen.mjcf_mapping import delay_nsample

    notes = []
    for name in N.WHEEL_ACTUATORS:
        a = _spec_named(spec.actuators, name, "actuator")
        a.delay = v["delay"]
        a.nsample = delay_nsample(v["delay"], spec.option.timestep, DELAY_HEADROOM)
        a.interp = 0
        notes.append(f"actuator {name}: delay = {v['delay']:.4g} s, nsample = {a.nsample}, interp = zoh")
    return notes


# --- the IMU ----------------------------------------------------------------------------------------


def _tilt_path(path, v):
    return replace(path, imu_tilt=(v["roll"], v["pitch"]))


def _tilt_spec(spec, v):
    s = _spec_named(spec.sites, N.SITE_IMU, "site")
    q0 = np.array(s.quat, float)
    R0 = np.eye(3)
    if np.linalg.norm(q0) > 0:
        R0 = mat_from_quat(q0 / np.linalg.norm(q0))
    s.quat = list(quat_from_mat(R0 @ rot_from_euler_zyx(v["roll"], v["pitch"], 0.0)))
    return [
        f"site {N.SITE_IMU}: rotated by roll {np.degrees(v['roll']):+.3f} deg, pitch {np.degrees(v['pitch']):+.3f} deg"
    ]


def _bias_path(path, v):
    return replace(path, gyro_bias=(v["bx"], v["by"], v["bz"]))


_TORSO = f"<body name='{N.TORSO}'>"
_FLOOR = f"<pair name='{N.BALL_FLOOR_PAIR}'>"
_ROLLERS = "<pair name='ball_<roller>'>"

ROBOT_EFFECTS: tuple[RobotEffect, ...] = (
    RobotEffect(
        name="torso_com_offset",
        physics="the centre of mass of everything above the ball (torso, arms, head, a payload) is not where the "
        "CAD puts it (horizontal offset, expressed as the torso's)",
        params=tuple(
            Parameter(
                name=f"d{axis}",
                units="m",
                nominal=0.0,
                lower=-0.06,
                upper=0.06,
                description=f"torso centre-of-mass offset along {axis}",
                mjcf=f"{_TORSO} inertial pos[{k}]",
                scale=0.01,
            )
            for k, axis in enumerate("xy")
        ),
        mjcf=f"{_TORSO} inertial pos (explicit inertial)",
        native=True,
        on_model=_com_model,
        on_spec=_com_spec,
        aggregate_of=(
            "the torso's own centre of mass",
            "the arms' or head's rest position",
            "a payload's position",
            "a tilted IMU mounting (in balance a CoM offset ~ CoM height x IMU tilt)",
        ),
    ),
    RobotEffect(
        name="imu_mount_tilt",
        physics="the IMU is mounted tilted against the torso frame",
        params=tuple(
            Parameter(
                name=angle,
                units="rad",
                nominal=0.0,
                lower=-0.1,
                upper=0.1,
                description=f"IMU mounting {angle} against the torso frame",
                mjcf=f"<site name='{N.SITE_IMU}'> quat, rotated by the {angle}",
                scale=0.01,
            )
            for angle in ("roll", "pitch")
        ),
        mjcf=f"<site name='{N.SITE_IMU}'> quat (the imu sensors' frame)",
        native=True,
        on_path=_tilt_path,
        on_spec=_tilt_spec,
        aggregate_of=(
            "the IMU's mounting",
            "a horizontal offset of the centre of mass above the ball (in balance ~ CoM height x tilt)",
        ),
    ),
    RobotEffect(
        name="gyro_bias",
        physics="the gyro reads a constant offset",
        params=tuple(
            Parameter(
                name=f"b{axis}",
                units="rad/s",
                nominal=0.0,
                lower=-0.2,
                upper=0.2,
                description=f"gyro offset about the IMU's {axis}",
                mjcf="none (MuJoCo sensors have no bias attribute)",
                scale=0.01,
            )
            for axis in "xyz"
        ),
        mjcf="none: MuJoCo sensors have no bias attribute; subtract it from the gyro before the controller",
        native=False,
        on_path=_bias_path,
    ),
    RobotEffect(
        name="actuation_latency",
        physics="the wheel torque acts later than it is commanded (bus, driver and loop delay)",
        params=(
            Parameter(
                name="delay",
                units="s",
                nominal=0.0,
                lower=0.0,
                upper=0.06,
                description="command-to-torque delay of the wheels",
                mjcf="<motor> delay (nsample, interp='zoh') of the wheel actuators",
                scale=0.01,
            ),
        ),
        mjcf="<motor> delay, nsample, interp='zoh' on the wheel actuators",
        native=True,
        on_path=_latency_path,
        on_spec=_latency_spec,
    ),
    RobotEffect(
        name="wheel_torque_scale",
        physics="a wheel delivers a different torque than commanded (torque-constant error, a weak motor)",
        params=tuple(
            Parameter(
                name=f"scale_{i}",
                units="-",
                nominal=1.0,
                lower=0.4,
                upper=1.6,
                description=f"delivered / commanded torque of wheel {i}",
                mjcf=f"<motor name='{name}'> gear[0], scaled",
                scale=0.1,
            )
            for i, name in enumerate(N.WHEEL_ACTUATORS)
        ),
        mjcf="<motor> gear of each wheel actuator",
        native=True,
        on_path=_scale_path,
        on_spec=_scale_spec,
    ),
    RobotEffect(
        name="wheel_coulomb_friction",
        physics="the wheel motors' Coulomb friction differs from the model's",
        params=(
            Parameter(
                name="Dc",
                units="N m",
                nominal=0.1,
                lower=0.0,
                upper=0.6,
                description="Coulomb friction torque of the wheel motors",
                mjcf="<joint> frictionloss of the wheel joints",
                scale=0.05,
            ),
        ),
        mjcf="<joint> frictionloss of the wheel joints",
        native=True,
        nominal=_dc_nominal,
        on_model=_dc_model,
        on_spec=_dc_spec,
        excitation=_needs_moving,
    ),
    RobotEffect(
        name="ball_floor_torsional_friction",
        physics="the ball resists spinning on the floor more or less than modelled (torsional friction)",
        params=(
            Parameter(
                name="mu_torsion",
                units="m",
                nominal=0.01,
                lower=1e-5,
                upper=0.2,
                description="ball-floor torsional friction coefficient",
                mjcf=f"{_FLOOR} friction[2]",
                scale=0.01,
                probes=(0.2, 0.5, 2.0, 5.0),
            ),
        ),
        mjcf=f"{_FLOOR} friction[2] (condim 6)",
        native=True,
        nominal=_floor_nominal(2, "mu_torsion"),
        on_model=_floor_model((2,), "mu_torsion"),
        on_spec=_floor_spec((2,), "mu_torsion", "torsional"),
        excitation=_needs_turning,
        one_way=_spin_stays_stuck,
    ),
    RobotEffect(
        name="ball_floor_sliding_friction",
        physics="the ball-floor sliding friction coefficient differs from the model's",
        params=(
            Parameter(
                name="mu_slide",
                units="-",
                nominal=1.0,
                lower=0.05,
                upper=2.0,
                description="ball-floor sliding friction coefficient",
                mjcf=f"{_FLOOR} friction[0:2]",
                scale=0.2,
            ),
        ),
        mjcf=f"{_FLOOR} friction[0:2]",
        native=True,
        nominal=_floor_nominal(0, "mu_slide"),
        on_model=_floor_model((0, 1), "mu_slide"),
        on_spec=_floor_spec((0, 1), "mu_slide", "sliding"),
        excitation=_needs_floor_slip,
    ),
    RobotEffect(
        name="ball_floor_rolling_resistance",
        physics="the ball loses energy rolling on the floor (rolling friction)",
        params=(
            Parameter(
                name="mu_roll",
                units="m",
                nominal=1e-4,
                lower=0.0,
                upper=0.02,
                description="ball-floor rolling friction coefficient",
                mjcf=f"{_FLOOR} friction[3:5]",
                scale=0.002,
            ),
        ),
        mjcf=f"{_FLOOR} friction[3:5]",
        native=True,
        nominal=_floor_nominal(3, "mu_roll"),
        on_model=_floor_model((3, 4), "mu_roll"),
        on_spec=_floor_spec((3, 4), "mu_roll", "rolling"),
        excitation=_needs_moving,
    ),
    RobotEffect(
        name="torso_mass",
        physics="the torso is heavier or lighter than the CAD says (mass and inertia scaled together)",
        params=(
            Parameter(
                name="mass_scale",
                units="-",
                nominal=1.0,
                lower=0.5,
                upper=2.0,
                description="torso mass and inertia over the model's",
                mjcf=f"{_TORSO} inertial mass and diaginertia, scaled",
                scale=0.1,
            ),
        ),
        mjcf=f"{_TORSO} inertial mass and diaginertia",
        native=True,
        on_model=_mass_model,
        on_spec=_mass_spec,
        aggregate_of=(
            "the torso's mass",
            "a payload's or the arms' mass (taken as the torso's, inertia in proportion)",
        ),
    ),
    RobotEffect(
        name="wheel_ball_friction",
        physics="the rollers grip the ball less or more than modelled (traction, slip under high wheel torque)",
        params=(
            Parameter(
                name="mu_wheel",
                units="-",
                nominal=1.0,
                lower=0.05,
                upper=2.0,
                description="roller-ball sliding friction coefficient",
                mjcf=f"{_ROLLERS} friction[0:2]",
                scale=0.2,
            ),
        ),
        mjcf=f"{_ROLLERS} friction[0:2] of the ball-roller pairs",
        native=True,
        nominal=_wheel_mu_nominal,
        on_model=_wheel_mu_model,
        on_spec=_wheel_mu_spec,
        excitation=_needs_wheel_slip,
    ),
    RobotEffect(
        name="wheel_contact_softness",
        physics="the ball's rubber layer is softer or stiffer than modelled (the roller-ball contacts' time constant)",
        params=(
            Parameter(
                name="timeconst",
                units="s",
                nominal=0.02,
                lower=0.004,
                upper=0.2,
                description="roller-ball contact time constant",
                mjcf=f"{_ROLLERS} solref[0]",
                scale=0.01,
                probes=(0.25, 0.5, 2.0, 4.0),
            ),
        ),
        mjcf=f"{_ROLLERS} solref[0] of the ball-roller pairs",
        native=True,
        nominal=_soft_nominal,
        on_model=_soft_model,
        on_spec=_soft_spec,
    ),
    RobotEffect(
        name="wheel_viscous_damping",
        physics="the wheels' torque falls with their speed more or less than modelled: a drive's back-EMF "
        "(kt^2/R, times gear^2 at the wheel) that a torque model leaves out, or gear and bearing friction on top "
        "of the back-EMF a duty-driven dcmotor has",
        params=(
            Parameter(
                name="Dv",
                units="N m s/rad",
                nominal=0.007,
                lower=0.0,
                upper=0.5,
                description="viscous damping of the wheel joints (besides a dcmotor actuator's back-EMF)",
                mjcf="<joint> damping of the wheel joints",
                scale=0.02,
            ),
        ),
        mjcf="<joint> damping of the wheel joints",
        native=True,
        nominal=_wheel_dofs_mean("dof_damping", "Dv"),
        on_model=_damping_model,
        on_spec=_damping_spec,
        excitation=_needs_moving,
    ),
    RobotEffect(
        name="wheel_rotor_inertia",
        physics="the wheel drives are heavier or lighter to spin up than modelled: the rotor's inertia times "
        "gear^2 at the wheel (a geared motor's dominates the wheel's own)",
        params=(
            Parameter(
                name="armature",
                units="kg m^2",
                nominal=3.0e-4,
                lower=0.0,
                upper=0.02,
                description="rotor inertia reflected to each wheel joint (joint armature)",
                mjcf="<joint> armature of the wheel joints",
                scale=3.0e-4,
                probes=(0.25, 0.5, 2.0, 4.0),
            ),
        ),
        mjcf="<joint> armature of the wheel joints",
        native=True,
        nominal=_wheel_dofs_mean("dof_armature", "armature"),
        on_model=_armature_model,
        on_spec=_armature_spec,
    ),
)

DUTY_EFFECTS: tuple[RobotEffect, ...] = (
    RobotEffect(
        name="driver_voltage_limit",
        physics="the PWM driver saturates below full duty (its output stage drops voltage, or the supply sags): at "
        "speed the back-EMF eats the little voltage left and the wheel torque falls short sooner than modelled",
        params=(
            Parameter(
                name="limit_scale",
                units="-",
                nominal=1.0,
                lower=0.2,
                upper=1.0,
                description="largest duty the driver delivers over the model's duty limit (1): V_max / supply",
                mjcf="<general dyntype='dcmotor'> ctrlrange of the wheel actuators, scaled",
                scale=0.1,
            ),
        ),
        mjcf="ctrlrange of the wheel dcmotor actuators (the duty limit)",
        native=True,
        on_path=_limit_path,
        on_spec=_limit_spec,
        applies=_needs_duty_drive,
    ),
)
"""Effects of duty-driven geared DC wheels only (``applies`` says why not on other robots)."""

EFFECT_BY_NAME: dict[str, RobotEffect] = {e.name: e for e in (*ROBOT_EFFECTS, *DUTY_EFFECTS)}


def effects_for_model(m: mujoco.MjModel, idx: RobotIndex | None = None) -> tuple[RobotEffect, ...]:
    """The vocabulary for ``m``: :data:`ROBOT_EFFECTS`, plus :data:`DUTY_EFFECTS` when its wheels are duty-driven."""
    idx = idx or RobotIndex.from_model(m)
    return tuple(e for e in (*ROBOT_EFFECTS, *DUTY_EFFECTS) if e.applies(m, idx) is None)


def apply_effects(
    m: mujoco.MjModel,
    idx: RobotIndex,
    effects: tuple[RobotEffect, ...],
    values: Mapping[str, Mapping[str, float]],
    path: CommandSensorPath | None = None,
) -> tuple[mujoco.MjModel, CommandSensorPath]:
    """A changed copy of ``m`` and the command/sensor path with ``values[effect][param]`` applied."""
    import copy

    out = copy.deepcopy(m) if any(e.on_model for e in effects) else m
    path = path or CommandSensorPath()
    for e in effects:
        v = values[e.name]
        if e.on_model:
            e.on_model(out, idx, v)
        if e.on_path:
            path = e.on_path(path, v)
    return out, path


def write_effects(spec: mujoco.MjSpec, effects: tuple[RobotEffect, ...], values) -> list[str]:
    """Apply the effects to an MjSpec (native elements); returns one note per change, and one per non-native effect."""
    notes = []
    for e in effects:
        if e.on_spec is None:
            notes.append(f"{e.name}: not written ({e.mjcf})")
            continue
        notes.extend(e.on_spec(spec, values[e.name]))
    return notes
