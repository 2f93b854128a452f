"""The twin's concealed physics: what differs between the emulated robot and the nominal model a user designs on.

Every change is written here on the MjSpec of the generated robot (or applied in the twin's own
loop, :mod:`rl.twin.run`), independently of any diagnosis code, so a diagnosis tested on the twin
is not checked against its own model edits. All values SI: m, kg, rad, s, N m, Hz.

In the model (``twin_model``): the torso's centre of mass and mass, the ball-floor contact pair's
friction (sliding, torsional, rolling), the wheel actuators' gear (torque constant error), the
wheel joints' Coulomb friction (``frictionloss``) and the wheel-ball contact pairs' friction and softness
(``solref``/``solimp``). In the loop: the IMU mounting tilt and the gyro bias (applied when the
sensors are sampled; the model's ``imu`` site stays nominal), the actuation latency (a command
queue at physics-step resolution, not MuJoCo's actuator ``delay``) and a periodic disturbance
torque on the torso (``xfrc_applied``), the one effect outside the diagnosis vocabulary besides the
structural differences of :mod:`rl.twin.structure` (another integrator, physics step or solver setting, rollers
of another shape or count, radii and wheel angles off, the ball-floor contact's softness, rolling friction at the
rollers, an off-diagonal torso inertia, the arms mounted off their place).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.mjcf_mapping import delay_nsample
from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from model_gen.rotations import rot_from_euler_zyx
from rl.twin.structure import (
    CHOICES,
    INTEGER_FIELDS,
    STRUCTURAL,
    StructureError,
    apply_structure,
    check_structure,
    set_softness,
    structural_params,
    structure_values,
)
from tribology.errors import BallbotError

TWIN_TIMESTEP = 0.001  # s, physics step of the twin (the generator's default is 0.002 s)


class TwinEffectError(BallbotError):
    """A concealed effect with a bad name or value."""


@dataclass(frozen=True)
class ConcealedEffects:
    """The concealed changes of the twin; every default is "none" (the nominal robot).

    com_offset [m]: shift of the torso body's centre of mass (its inertial frame) in the torso
    frame; total mass unchanged. torso_mass_scale: the torso body's mass (and inertia) times this.
    torsion_scale: ball-floor torsional friction times this. slide_friction, rolling_friction:
    ball-floor sliding / rolling friction coefficients (None = nominal). imu_tilt (roll, pitch)
    [rad]: the IMU reports the orientation and rates of a frame rotated by Ry(pitch) Rx(roll)
    relative to the nominal imu site. gyro_bias [rad/s] in the IMU frame. wheel_torque_scale:
    per wheel, the actuator gear (torque constant error / weak motor). latency [s]: a wheel
    command reaches the motors this much later (rounded up to whole physics steps).
    wheel_coulomb_scale: per wheel, the wheel joint's frictionloss times this; wheel_coulomb [N m]
    per wheel sets it instead (None = nominal). wheel_ball_friction: the roller-ball sliding friction
    coefficient (None = nominal). wheel_contact_timeconst [s], wheel_contact_dampratio,
    wheel_contact_dmin, wheel_contact_dmax, wheel_contact_width [m]: the wheel-ball contact pairs'
    solref / solimp (None = nominal). disturbance_amplitude [N m], disturbance_frequency [Hz],
    disturbance_axis [rad]: a torque A sin(2 pi f t) on the torso about the horizontal torso axis at
    that azimuth (0 = torso x); a sloshing payload, outside the diagnosis vocabulary.

    Structural differences (outside the vocabulary; :mod:`rl.twin.structure`): integrator (euler, implicit,
    implicitfast, rk4; None = the model's implicitfast), timestep [s] (the twin's physics step; None = the run's,
    0.001 s), solver_iterations, solver_tolerance, noslip_iterations (None = the model's), roller_primitive
    (ellipsoid, capsule, sphere), n_rollers per wheel (even), roller_radius_scale, wheel_radius_scale,
    ball_radius_scale (factors on the generator's radii), wheel_zenith_offset [rad] added to every wheel's
    zenith angle, wheel_azimuth_offset [rad] per wheel added to its azimuth (not 120 deg apart),
    floor_contact_timeconst [s], floor_contact_dampratio, floor_contact_dmin, floor_contact_dmax,
    floor_contact_width [m]: the ball-floor pair's solref / solimp, wheel_rolling_friction [m]: rolling friction
    at every roller-ball contact (condim 6), torso_inertia_offdiag (ixy, ixz, iyz) [kg m^2] in the torso's
    inertia tensor about its CoM, arm_offset [m]: both arms' shoulders moved in the torso frame.
    """

    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    torso_mass_scale: float = 1.0
    torsion_scale: float = 1.0
    slide_friction: float | None = None
    rolling_friction: float | None = None
    imu_tilt: tuple[float, float] = (0.0, 0.0)
    gyro_bias: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wheel_torque_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    latency: float = 0.0
    wheel_coulomb_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)
    wheel_coulomb: tuple[float, float, float] | None = None
    wheel_ball_friction: float | None = None
    wheel_contact_timeconst: float | None = None
    wheel_contact_dampratio: float | None = None
    wheel_contact_dmin: float | None = None
    wheel_contact_dmax: float | None = None
    wheel_contact_width: float | None = None
    disturbance_amplitude: float = 0.0
    disturbance_frequency: float = 0.0
    disturbance_axis: float = 0.0
    integrator: str | None = None
    timestep: float | None = None
    solver_iterations: int | None = None
    solver_tolerance: float | None = None
    noslip_iterations: int | None = None
    roller_primitive: str | None = None
    n_rollers: int | None = None
    roller_radius_scale: float = 1.0
    wheel_radius_scale: float = 1.0
    ball_radius_scale: float = 1.0
    wheel_zenith_offset: float = 0.0
    wheel_azimuth_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    floor_contact_timeconst: float | None = None
    floor_contact_dampratio: float | None = None
    floor_contact_dmin: float | None = None
    floor_contact_dmax: float | None = None
    floor_contact_width: float | None = None
    wheel_rolling_friction: float | None = None
    torso_inertia_offdiag: tuple[float, float, float] = (0.0, 0.0, 0.0)
    arm_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if v is None:
                continue
            if f.name in CHOICES:
                object.__setattr__(self, f.name, _choice(f.name, v))
                continue
            vals = (v,) if np.isscalar(v) else tuple(v)
            want = {"com_offset": 3, "imu_tilt": 2, "gyro_bias": 3, "wheel_torque_scale": N.N_WHEELS}
            want.update(wheel_coulomb_scale=N.N_WHEELS, wheel_coulomb=N.N_WHEELS, wheel_azimuth_offset=N.N_WHEELS)
            want.update(torso_inertia_offdiag=3, arm_offset=3)
            if f.name in want and len(vals) != want[f.name]:
                raise TwinEffectError(f"{f.name} needs {want[f.name]} values (got {len(vals)})")
            try:
                vals = tuple(float(x) for x in vals)
            except (TypeError, ValueError):
                raise TwinEffectError(f"{f.name}={v!r} is not a number") from None
            if not all(math.isfinite(x) for x in vals):
                raise TwinEffectError(f"{f.name}={v!r} must be finite")
            if f.name in INTEGER_FIELDS:
                if vals[0] != int(vals[0]):
                    raise TwinEffectError(f"{f.name}={v!r} must be a whole number")
                vals = (int(vals[0]),)
            object.__setattr__(self, f.name, vals if f.name in want else vals[0])
        positive = ("torso_mass_scale", "wheel_contact_timeconst", "wheel_contact_dampratio", "wheel_contact_width")
        for name in positive:
            v = getattr(self, name)
            if v is not None and v <= 0:
                raise TwinEffectError(f"{name}={v:g} must be positive")
        nonneg = ("torsion_scale", "slide_friction", "rolling_friction", "wheel_ball_friction", "latency")
        for name in (*nonneg, "disturbance_frequency"):
            v = getattr(self, name)
            if v is not None and v < 0:
                raise TwinEffectError(f"{name}={v:g} must not be negative")
        for name in ("wheel_torque_scale", "wheel_coulomb_scale", "wheel_coulomb"):
            v = getattr(self, name)
            if v is not None and min(v) < 0:
                raise TwinEffectError(f"{name}={v} must not be negative")
        if min(self.wheel_torque_scale) <= 0:
            raise TwinEffectError(f"wheel_torque_scale={self.wheel_torque_scale} must be positive")
        if self.wheel_coulomb is not None and self.wheel_coulomb_scale != (1.0, 1.0, 1.0):
            raise TwinEffectError("give wheel_coulomb [N m] or wheel_coulomb_scale, not both")
        for name in ("wheel_contact_dmin", "wheel_contact_dmax"):
            v = getattr(self, name)
            if v is not None and not 0 < v < 1:
                raise TwinEffectError(f"{name}={v:g} must be in (0, 1)")
        if any(abs(a) > math.radians(30.0) for a in self.imu_tilt):
            raise TwinEffectError(f"imu_tilt={self.imu_tilt} rad: more than 30 deg (is it in degrees?)")
        if np.linalg.norm(self.com_offset) > 0.3:
            raise TwinEffectError(f"com_offset={self.com_offset} m: more than 0.3 m (is it in mm?)")
        if self.latency > 0.2:
            raise TwinEffectError(f"latency={self.latency:g} s: more than 0.2 s (is it in ms?)")
        try:
            check_structure(self)
        except StructureError as exc:
            raise TwinEffectError(str(exc)) from None

    # -- what is not nominal ----------------------------------------------------------------------------------
    def active(self) -> list[str]:
        """Names of the fields that are not at their nominal value."""
        nominal = ConcealedEffects()
        return [f.name for f in fields(self) if getattr(self, f.name) != getattr(nominal, f.name)]

    def structural(self) -> list[str]:
        """Names of the active structural differences (outside the diagnosis vocabulary)."""
        return [n for n in self.active() if n in STRUCTURAL]

    @property
    def imu_rotation(self) -> np.ndarray:
        """R_site_imu: the reporting IMU frame in the nominal imu site's frame, Ry(pitch) Rx(roll)."""
        return rot_from_euler_zyx(self.imu_tilt[0], self.imu_tilt[1], 0.0)

    @property
    def has_disturbance(self) -> bool:
        return self.disturbance_amplitude != 0.0

    def disturbance_torque(self, t: float, R_torso: np.ndarray) -> np.ndarray:
        """World-frame torque [N m] of the periodic disturbance at time ``t`` [s] (torso orientation ``R_torso``)."""
        if not self.has_disturbance:
            return np.zeros(3)
        a = self.disturbance_axis
        axis = R_torso @ np.array([math.cos(a), math.sin(a), 0.0])
        return self.disturbance_amplitude * math.sin(2.0 * math.pi * self.disturbance_frequency * t) * axis

    def latency_steps(self, timestep: float) -> int:
        """The latency in whole physics steps of ``timestep`` [s] (rounded up; exact multiples stay)."""
        return int(math.ceil(self.latency / timestep - 1e-9)) if self.latency > 0 else 0

    def truth(self, m: mujoco.MjModel | None = None) -> dict[str, Any]:
        """JSON-safe statement of the concealed physics (SI units): ``effects`` names what is not nominal,
        ``values`` holds every field; with the compiled twin ``m`` also the resulting model values."""
        values: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            values[f.name] = list(v) if isinstance(v, tuple) else v
        out: dict[str, Any] = {
            "schema": "ballbot-sysid/twin-truth/1",
            "effects": self.active(),
            "values": values,
            "units": dict(UNITS),
            "imu_tilt_deg": [math.degrees(a) for a in self.imu_tilt],
            "latency_outside_model": "command queue in the twin's loop at physics-step resolution",
            "in_vocabulary": {n: n not in OUTSIDE_VOCABULARY and n not in STRUCTURAL for n in self.active()},
            "structural": self.structural(),
        }
        if m is not None:
            out["model"] = model_values(m)
            out["latency_physics_steps"] = self.latency_steps(float(m.opt.timestep))
            out["latency_applied_s"] = self.latency_steps(float(m.opt.timestep)) * float(m.opt.timestep)
        return out


UNITS = {
    "com_offset": "m",
    "torso_mass_scale": "1",
    "torsion_scale": "1",
    "slide_friction": "1",
    "rolling_friction": "m",
    "imu_tilt": "rad (roll, pitch)",
    "gyro_bias": "rad/s",
    "wheel_torque_scale": "1",
    "latency": "s",
    "wheel_coulomb_scale": "1",
    "wheel_coulomb": "N m",
    "wheel_ball_friction": "1",
    "wheel_contact_timeconst": "s",
    "wheel_contact_dampratio": "1",
    "wheel_contact_dmin": "1",
    "wheel_contact_dmax": "1",
    "wheel_contact_width": "m",
    "disturbance_amplitude": "N m",
    "disturbance_frequency": "Hz",
    "disturbance_axis": "rad (azimuth in the torso frame)",
    "integrator": "MuJoCo integrator name",
    "timestep": "s",
    "solver_iterations": "1",
    "solver_tolerance": "1",
    "noslip_iterations": "1",
    "roller_primitive": "roller collision primitive name",
    "n_rollers": "1 (per wheel)",
    "roller_radius_scale": "1",
    "wheel_radius_scale": "1",
    "ball_radius_scale": "1",
    "wheel_zenith_offset": "rad",
    "wheel_azimuth_offset": "rad (per wheel)",
    "floor_contact_timeconst": "s",
    "floor_contact_dampratio": "1",
    "floor_contact_dmin": "1",
    "floor_contact_dmax": "1",
    "floor_contact_width": "m",
    "wheel_rolling_friction": "m",
    "torso_inertia_offdiag": "kg m^2 (ixy, ixz, iyz)",
    "arm_offset": "m (torso frame)",
}
OUTSIDE_VOCABULARY = ("disturbance_amplitude", "disturbance_frequency", "disturbance_axis")

# --twin-effect NAME -> (field, component or None for all, factor): component None sets a scalar
# field or every component of a tuple field
_AXES = {"x": 0, "y": 1, "z": 2}
EFFECT_OPTIONS: dict[str, tuple[str, int | None, float]] = {
    **{f"com_offset_{a}": ("com_offset", i, 1.0) for a, i in _AXES.items()},
    "torso_mass_scale": ("torso_mass_scale", None, 1.0),
    "torsion_scale": ("torsion_scale", None, 1.0),
    "slide_friction": ("slide_friction", None, 1.0),
    "rolling_friction": ("rolling_friction", None, 1.0),
    "imu_roll": ("imu_tilt", 0, 1.0),
    "imu_pitch": ("imu_tilt", 1, 1.0),
    "imu_roll_deg": ("imu_tilt", 0, math.pi / 180.0),
    "imu_pitch_deg": ("imu_tilt", 1, math.pi / 180.0),
    **{f"gyro_bias_{a}": ("gyro_bias", i, 1.0) for a, i in _AXES.items()},
    "wheel_torque_scale": ("wheel_torque_scale", None, 1.0),
    **{f"wheel_torque_scale_{i}": ("wheel_torque_scale", i, 1.0) for i in range(N.N_WHEELS)},
    "latency": ("latency", None, 1.0),
    "latency_ms": ("latency", None, 1e-3),
    "wheel_coulomb_scale": ("wheel_coulomb_scale", None, 1.0),
    **{f"wheel_coulomb_scale_{i}": ("wheel_coulomb_scale", i, 1.0) for i in range(N.N_WHEELS)},
    "wheel_coulomb": ("wheel_coulomb", None, 1.0),
    **{f"wheel_coulomb_{i}": ("wheel_coulomb", i, 1.0) for i in range(N.N_WHEELS)},
    "wheel_ball_friction": ("wheel_ball_friction", None, 1.0),
    "wheel_contact_timeconst": ("wheel_contact_timeconst", None, 1.0),
    "wheel_contact_dampratio": ("wheel_contact_dampratio", None, 1.0),
    "wheel_contact_dmin": ("wheel_contact_dmin", None, 1.0),
    "wheel_contact_dmax": ("wheel_contact_dmax", None, 1.0),
    "wheel_contact_width": ("wheel_contact_width", None, 1.0),
    "disturbance_amplitude": ("disturbance_amplitude", None, 1.0),
    "disturbance_frequency": ("disturbance_frequency", None, 1.0),
    "disturbance_axis": ("disturbance_axis", None, 1.0),
    "disturbance_axis_deg": ("disturbance_axis", None, math.pi / 180.0),
    "integrator": ("integrator", None, 1.0),
    "timestep": ("timestep", None, 1.0),
    "timestep_ms": ("timestep", None, 1e-3),
    "solver_iterations": ("solver_iterations", None, 1.0),
    "solver_tolerance": ("solver_tolerance", None, 1.0),
    "noslip_iterations": ("noslip_iterations", None, 1.0),
    "roller_primitive": ("roller_primitive", None, 1.0),
    "n_rollers": ("n_rollers", None, 1.0),
    "roller_radius_scale": ("roller_radius_scale", None, 1.0),
    "wheel_radius_scale": ("wheel_radius_scale", None, 1.0),
    "ball_radius_scale": ("ball_radius_scale", None, 1.0),
    "wheel_zenith_offset": ("wheel_zenith_offset", None, 1.0),
    "wheel_zenith_offset_deg": ("wheel_zenith_offset", None, math.pi / 180.0),
    **{f"wheel_azimuth_offset_{i}": ("wheel_azimuth_offset", i, 1.0) for i in range(N.N_WHEELS)},
    **{f"wheel_azimuth_offset_{i}_deg": ("wheel_azimuth_offset", i, math.pi / 180.0) for i in range(N.N_WHEELS)},
    "floor_contact_timeconst": ("floor_contact_timeconst", None, 1.0),
    "floor_contact_dampratio": ("floor_contact_dampratio", None, 1.0),
    "floor_contact_dmin": ("floor_contact_dmin", None, 1.0),
    "floor_contact_dmax": ("floor_contact_dmax", None, 1.0),
    "floor_contact_width": ("floor_contact_width", None, 1.0),
    "wheel_rolling_friction": ("wheel_rolling_friction", None, 1.0),
    **{f"torso_inertia_{k}": ("torso_inertia_offdiag", i, 1.0) for i, k in enumerate(("ixy", "ixz", "iyz"))},
    **{f"arm_offset_{a}": ("arm_offset", i, 1.0) for a, i in _AXES.items()},
}


def _choice(name: str, value: Any) -> str:
    """A string-valued field (``CHOICES``), lower case; TwinEffectError naming the choices."""
    text = str(value).strip().lower()
    if text not in CHOICES[name]:
        raise TwinEffectError(f"{name}={value!r}: choose from {', '.join(CHOICES[name])}")
    return text


def parse_effects(items: list[str] | tuple[str, ...], base: ConcealedEffects | None = None) -> ConcealedEffects:
    """ConcealedEffects from ``NAME=VALUE`` items (``ballbot log --twin-effect``); TwinEffectError names a bad one.

    A name with a suffix (``_x``, ``_1``) sets one component, without it every component (e.g.
    ``wheel_coulomb_scale=2`` for the three wheels); ``_deg`` and ``_ms`` names take degrees and ms;
    ``integrator`` and ``roller_primitive`` take a name (``integrator=rk4``).
    """
    values: dict[str, Any] = {}
    base = base or ConcealedEffects()
    for item in items:
        name, sep, text = (s.strip() for s in str(item).partition("="))
        if not sep or not name or not text:
            raise TwinEffectError(f"bad --twin-effect {item!r}; expected NAME=VALUE, e.g. latency=0.015")
        if name not in EFFECT_OPTIONS:
            raise TwinEffectError(f"unknown --twin-effect {name!r}; choose from {', '.join(EFFECT_OPTIONS)}")
        field_, comp, factor = EFFECT_OPTIONS[name]
        if field_ in CHOICES:
            values[field_] = text
            continue
        try:
            x = float(text)
        except ValueError:
            raise TwinEffectError(f"bad --twin-effect {item!r}: {text!r} is not a number") from None
        if not math.isfinite(x):
            raise TwinEffectError(f"bad --twin-effect {item!r}: the value must be finite")
        x *= factor
        current = values.get(field_, getattr(base, field_))
        if comp is None:
            nominal = getattr(ConcealedEffects(), field_)
            n = len(nominal) if isinstance(nominal, tuple) else (N.N_WHEELS if field_ == "wheel_coulomb" else 0)
            values[field_] = (x,) * n if n else x
        else:
            if current is None:  # wheel_coulomb: the other wheels keep NaN until the model fills them
                current = (math.nan,) * N.N_WHEELS
            vals = list(current)
            vals[comp] = x
            values[field_] = tuple(vals)
    if "wheel_coulomb" in values and any(math.isnan(v) for v in values["wheel_coulomb"]):
        raise TwinEffectError("wheel_coulomb_<i> needs all three wheels (or wheel_coulomb=VALUE for every wheel)")
    try:
        return ConcealedEffects(**{**{f.name: getattr(base, f.name) for f in fields(base)}, **values})
    except TwinEffectError as exc:
        raise TwinEffectError(f"bad --twin-effect: {exc}") from None


# -- the model ------------------------------------------------------------------------------------------------
def wheel_ball_pairs(spec_or_model: mujoco.MjSpec | mujoco.MjModel) -> list[str]:
    """Names of the explicit contact pairs between the ball and a wheel roller (or a smooth wheel rim)."""
    if isinstance(spec_or_model, mujoco.MjSpec):
        names = [p.name for p in spec_or_model.pairs]
    else:
        m = spec_or_model
        names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_PAIR, i) or "" for i in range(m.npair)]
    return [n for n in names if N.is_wheel_ball_pair(n)]


def twin_spec(
    params: RobotParams | None = None, effects: ConcealedEffects | None = None, timestep: float = TWIN_TIMESTEP
) -> mujoco.MjSpec:
    """The generated robot (free ball, no virtual joint) with the concealed model changes, at ``timestep`` [s]
    (the structural ``effects.timestep`` instead when set)."""
    e = effects or ConcealedEffects()
    try:
        p = structural_params(params or RobotParams(), e)
        spec = build_robot_spec(p, virtual_joint=False, primitive=e.roller_primitive or "ellipsoid")
        spec.option.timestep = float(timestep)
        apply_structure(spec, e)
    except StructureError as exc:
        raise TwinEffectError(str(exc)) from None
    torso = spec.body(N.TORSO)
    torso.ipos = list(np.asarray(torso.ipos, float) + np.asarray(e.com_offset, float))
    if e.torso_mass_scale != 1.0:
        torso.mass = float(torso.mass) * e.torso_mass_scale
        torso.inertia = list(np.asarray(torso.inertia, float) * e.torso_mass_scale)
        if not math.isnan(float(torso.fullinertia[0])):  # the structural off-diagonal tensor
            torso.fullinertia = list(np.asarray(torso.fullinertia, float) * e.torso_mass_scale)
    floor = spec.pair(N.BALL_FLOOR_PAIR)
    if floor is None:
        raise TwinEffectError(f"the generated robot has no '{N.BALL_FLOOR_PAIR}' contact pair")
    fr = np.asarray(floor.friction, float).copy()  # (slide, slide, torsion, roll, roll)
    if e.slide_friction is not None:
        fr[0:2] = e.slide_friction
    fr[2] *= e.torsion_scale
    if e.rolling_friction is not None:
        fr[3:5] = e.rolling_friction
    floor.friction = list(fr)
    for k, name in enumerate(N.WHEEL_JOINTS):
        j = spec.joint(name)
        if e.wheel_coulomb is not None:
            j.frictionloss = float(e.wheel_coulomb[k])
        else:
            j.frictionloss = float(j.frictionloss) * e.wheel_coulomb_scale[k]
        a = spec.actuator(N.wheel_actuator(k))
        a.gear[0] = float(a.gear[0]) * e.wheel_torque_scale[k]
    soft = (
        e.wheel_contact_timeconst,
        e.wheel_contact_dampratio,
        e.wheel_contact_dmin,
        e.wheel_contact_dmax,
        e.wheel_contact_width,
    )
    if e.wheel_ball_friction is not None:
        for name in wheel_ball_pairs(spec):
            p = spec.pair(name)
            p.friction = [e.wheel_ball_friction, e.wheel_ball_friction, *list(p.friction)[2:]]
    if any(v is not None for v in soft):
        for name in wheel_ball_pairs(spec):
            set_softness(spec.pair(name), soft)
    return spec


BENCHMARK_TIMESTEP = 0.002  # s, physics step of a twin written for the benchmark (the generator's default)
NOT_IN_MJCF = ("gyro_bias", *OUTSIDE_VOCABULARY)  # concealed effects an MJCF file cannot carry


def twin_benchmark_spec(
    params: RobotParams | None = None, effects: ConcealedEffects | None = None, timestep: float = BENCHMARK_TIMESTEP
) -> mujoco.MjSpec:
    """The twin as an MJCF the benchmark (``ballbot eval --model``) runs: the model changes of ``twin_spec``, a
    latency as MuJoCo's native actuator delay on the wheel motors (zero-order hold, nsample =
    ceil(latency/timestep) + 1) and an IMU mounting tilt as the imu site's rotation (its gyro, orientation and
    accelerometer read in the tilted frame). TwinEffectError for effects an MJCF cannot carry (a gyro bias, the
    periodic disturbance torque)."""
    e = effects or ConcealedEffects()
    nominal = ConcealedEffects()
    kept_out = [name for name in NOT_IN_MJCF if getattr(e, name) != getattr(nominal, name)]
    if kept_out:
        raise TwinEffectError(
            f"{', '.join(kept_out)}: not expressible in an MJCF file (a sensor bias, an external torque); "
            "the twin's run (ballbot log --experiment balance) applies them"
        )
    spec = twin_spec(params, e, timestep)
    if e.latency > 0:
        for name in N.WHEEL_ACTUATORS:
            a = spec.actuator(name)
            a.delay = e.latency
            a.nsample = delay_nsample(e.latency, spec.option.timestep)
            a.interp = 0
    if e.imu_tilt != (0.0, 0.0):
        site = spec.site(N.SITE_IMU)
        q_tilt = np.zeros(4)
        mujoco.mju_mat2Quat(q_tilt, np.ascontiguousarray(e.imu_rotation).ravel())
        q_site = np.zeros(4)
        mujoco.mju_mulQuat(q_site, np.asarray(site.quat, float), q_tilt)
        site.quat = list(q_site)
    return spec


def twin_model(
    params: RobotParams | None = None, effects: ConcealedEffects | None = None, timestep: float = TWIN_TIMESTEP
) -> mujoco.MjModel:
    """The compiled twin: the generated robot with the concealed model changes (see ``twin_spec``)."""
    return twin_spec(params, effects, timestep).compile()


def model_values(m: mujoco.MjModel) -> dict[str, Any]:
    """The model fields the concealed changes touch, read back from a compiled robot (SI units)."""
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, N.TORSO)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, N.BALL_FLOOR_PAIR)
    joints = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in N.WHEEL_JOINTS]
    acts = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in N.WHEEL_ACTUATORS]
    wb = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, n) for n in wheel_ball_pairs(m)]
    out: dict[str, Any] = {
        "timestep_s": float(m.opt.timestep),
        "torso_ipos_m": [float(x) for x in m.body_ipos[torso]],
        "torso_mass_kg": float(m.body_mass[torso]),
        "total_mass_kg": float(m.body_subtreemass[0]),
        "wheel_gear": [float(m.actuator_gear[a, 0]) for a in acts],
        "wheel_frictionloss_Nm": [float(m.dof_frictionloss[m.jnt_dofadr[j]]) for j in joints],
    }
    if floor >= 0:
        out["ball_floor_friction"] = [float(x) for x in m.pair_friction[floor]]
    if wb:
        out["wheel_ball_friction"] = [float(x) for x in m.pair_friction[wb[0]]]
        out["wheel_ball_solref"] = [float(x) for x in m.pair_solref[wb[0]]]
        out["wheel_ball_solimp"] = [float(x) for x in m.pair_solimp[wb[0]]]
    return {**out, **structure_values(m)}
