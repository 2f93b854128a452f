"""Typed, unit-checked parameters of the asRoBallet model, with defaults from the paper.

Every length is in m, mass in kg, angle in rad, torque in N m, time in s.
Sources: ``shared/reference/asroballet-paper.tex`` (ball 220 mm, three ETH-type
omni-wheels at 120 deg with 12 alternating rollers, RobStride 05 wheel motors
rated 5.5 N m, RobStride 01 servos 17 N m, solver and contact settings) and the
public hand-written model (ball 3.02 kg, roller masses/radii, wheel hub,
45 deg zenith, link masses, total about 16.4 kg); see docs/model-gen.md.

Each value is checked against a plausible physical range when the object is
built; a violation raises :class:`ModelGenError` with one line naming the field
(``wheel.n_rollers``, ``ball.radius`` ...), which the CLI shows as is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

from tribology.errors import BallbotError


class ModelGenError(BallbotError):
    """A model-generation input is missing, malformed or physically implausible."""


def _check(owner: str, name: str, value: float, lo: float, hi: float, units: str, hint: str = "") -> float:
    """Return ``value`` as float or raise ModelGenError naming ``owner.name``."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ModelGenError(f"{owner}.{name}={value!r} is not a number") from None
    if not math.isfinite(v):
        raise ModelGenError(f"{owner}.{name}={value!r} must be finite")
    if not (lo <= v <= hi):
        extra = f" ({hint})" if hint else ""
        raise ModelGenError(
            f"{owner}.{name}={v:g} {units} is outside the physical range [{lo:g}, {hi:g}] {units}{extra}"
        )
    return v


def _positive(owner: str, name: str, value: float, lo: float, hi: float, units: str) -> float:
    v = _check(owner, name, value, -math.inf, math.inf, units)
    if v <= 0.0:
        raise ModelGenError(f"{owner}.{name}={v:g} {units} must be positive")
    hint = "is it in mm or g?" if v > hi else "is it in the wrong unit?"
    return _check(owner, name, v, lo, hi, units, hint)


@dataclass(frozen=True)
class BallParams:
    """The SBR-coated hollow steel ball (paper: 220 mm; public model: 3.02 kg)."""

    radius: float = 0.110  # m (220 mm diameter)
    mass: float = 3.02  # kg
    shell: bool = True  # hollow: thin-shell inertia 2/3 m r^2
    rubber_solimp: tuple[float, float, float] = (0.85, 0.99, 0.003)  # paper's rubber layer (width 3 mm)
    rgba: tuple[float, float, float, float] = (0.15, 0.15, 0.15, 1.0)

    def __post_init__(self) -> None:
        _positive("ball", "radius", self.radius, 0.02, 1.0, "m")
        _positive("ball", "mass", self.mass, 0.05, 50.0, "kg")
        d0, d1, w = self.rubber_solimp
        _check("ball", "rubber_solimp[0]", d0, 1e-4, 0.9999, "")
        _check("ball", "rubber_solimp[1]", d1, 1e-4, 0.9999, "")
        _positive("ball", "rubber_solimp[2]", w, 1e-5, 0.05, "m")


@dataclass(frozen=True)
class RollerParams:
    """Roller of an ETH-type omni-wheel: load-bearing (fat) and spacer (thin) alternate in one plane."""

    fat_radius: float = 0.0115  # m, maximum radius of the load-bearing roller
    fat_mass: float = 0.016  # kg
    thin_radius: float = 0.007  # m, maximum radius of the spacer roller
    thin_mass: float = 0.0086  # kg
    damping: float = 1e-6  # N m s/rad, roller bearing (nearly free)
    armature: float = 0.0  # kg m^2

    def __post_init__(self) -> None:
        _positive("roller", "fat_radius", self.fat_radius, 1e-3, 0.1, "m")
        _positive("roller", "thin_radius", self.thin_radius, 1e-3, 0.1, "m")
        _positive("roller", "fat_mass", self.fat_mass, 1e-4, 1.0, "kg")
        _positive("roller", "thin_mass", self.thin_mass, 1e-4, 1.0, "kg")
        _check("roller", "damping", self.damping, 0.0, 1.0, "N m s/rad")
        _check("roller", "armature", self.armature, 0.0, 1.0, "kg m^2")


@dataclass(frozen=True)
class WheelParams:
    """Three omni-wheels at 120 deg, each touching the ball at ``zenith`` from the top."""

    radius: float = 0.050  # m, outer (rolling) radius of the roller envelope
    n_rollers: int = 12
    alternating: bool = True  # fat/thin alternate (needs an even count)
    zenith: float = math.radians(45.0)  # rad, angle of the contact point from the ball's top
    azimuth0: float = 0.0  # rad, azimuth of wheel_0's contact point
    hub_mass: float = 0.105  # kg (axle + hub, public model)
    hub_radius: float = 0.030  # m, visual/inertia cylinder of the hub
    hub_halfwidth: float = 0.012  # m
    preload: float = 0.0005  # m, geometric overlap of wheels into the ball at the initial pose
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)

    def __post_init__(self) -> None:
        _positive("wheel", "radius", self.radius, 0.005, 0.5, "m")
        if isinstance(self.n_rollers, bool) or int(self.n_rollers) != self.n_rollers:
            raise ModelGenError(f"wheel.n_rollers={self.n_rollers!r} must be an integer")
        if self.n_rollers < 3:
            raise ModelGenError(f"wheel.n_rollers={self.n_rollers}: an omni-wheel needs at least 3 rollers")
        if self.n_rollers > 64:
            raise ModelGenError(f"wheel.n_rollers={self.n_rollers}: more than 64 rollers per wheel is not supported")
        if self.alternating and self.n_rollers % 2:
            raise ModelGenError(f"wheel.n_rollers={self.n_rollers}: alternating fat/thin rollers need an even count")
        _check("wheel", "zenith", self.zenith, math.radians(5.0), math.radians(85.0), "rad", "angles are in radians")
        _check("wheel", "azimuth0", self.azimuth0, -2 * math.pi, 2 * math.pi, "rad")
        _positive("wheel", "hub_mass", self.hub_mass, 1e-3, 5.0, "kg")
        _positive("wheel", "hub_radius", self.hub_radius, 1e-3, 0.5, "m")
        _positive("wheel", "hub_halfwidth", self.hub_halfwidth, 1e-3, 0.2, "m")
        _check("wheel", "preload", self.preload, 0.0, 0.005, "m")
        if self.hub_radius >= self.radius:
            raise ModelGenError(
                f"wheel.hub_radius={self.hub_radius:g} m must be smaller than wheel.radius={self.radius:g} m"
            )


@dataclass(frozen=True)
class MotorParams:
    """Motor limits (RobStride manuals) and nominal friction of a joint."""

    torque_limit: float  # N m
    velocity_limit: float  # rad/s (documented; MuJoCo has no native velocity limit)
    damping: float = 0.0  # N m s/rad
    frictionloss: float = 0.0  # N m
    armature: float = 0.0  # kg m^2

    def __post_init__(self) -> None:
        _positive("motor", "torque_limit", self.torque_limit, 0.01, 500.0, "N m")
        _positive("motor", "velocity_limit", self.velocity_limit, 0.1, 1000.0, "rad/s")
        _check("motor", "damping", self.damping, 0.0, 100.0, "N m s/rad")
        _check("motor", "frictionloss", self.frictionloss, 0.0, 100.0, "N m")
        _check("motor", "armature", self.armature, 0.0, 10.0, "kg m^2")


@dataclass(frozen=True)
class DutyDrive:
    """A geared brushed DC wheel motor on a PWM driver: the wheel command is the duty d in [-1, 1].

    The terminal voltage is V = supply * d; with the quasi-static electrical model (inductance
    neglected, ke = kt in SI) the torque at the wheel is gear * kt / R * (V - kt * gear * qd): a stall
    torque ``gear kt supply d / R`` and a back-EMF damping ``(gear kt)^2 / R`` [N m s/rad] at the wheel;
    the free-running speed is ``supply d / (kt gear)``. The rotor's inertia appears at the wheel as
    ``gear^2 rotor_inertia``. kt, R and rotor_inertia are the motor's own (motor shaft), gear is motor turns per
    wheel turn; a fit at the wheel (``ballbot fit`` of a duty sweep) gives gear * kt and the reflected inertia
    (docs/model-gen.md, "Duty-driven geared DC wheels").
    """

    kt: float  # N m/A (= V s/rad), motor shaft
    R: float  # ohm, winding + driver
    supply: float  # V, the driver's supply (duty 1)
    gear: float = 1.0  # motor turns per wheel turn
    rotor_inertia: float = 0.0  # kg m^2, about the motor shaft

    def __post_init__(self) -> None:
        _positive("wheel_motor", "kt", self.kt, 1e-5, 20.0, "N m/A")
        _positive("wheel_motor", "R", self.R, 1e-3, 500.0, "ohm")
        _positive("wheel_motor", "supply", self.supply, 0.5, 1000.0, "V")
        _positive("wheel_motor", "gear", self.gear, 1.0, 5000.0, "")
        _check("wheel_motor", "rotor_inertia", self.rotor_inertia, 0.0, 0.1, "kg m^2")

    @property
    def stall_torque(self) -> float:
        """Torque at the wheel at duty 1 and rest [N m]: gear kt supply / R."""
        return self.gear * self.kt * self.supply / self.R

    @property
    def free_speed(self) -> float:
        """Wheel speed at duty 1 without load or friction [rad/s]: supply / (kt gear)."""
        return self.supply / (self.kt * self.gear)

    @property
    def back_emf_damping(self) -> float:
        """Viscous damping of the back-EMF at the wheel [N m s/rad]: (gear kt)^2 / R."""
        return (self.gear * self.kt) ** 2 / self.R

    @property
    def reflected_inertia(self) -> float:
        """The rotor's inertia about the wheel axis [kg m^2]: gear^2 rotor_inertia."""
        return self.gear**2 * self.rotor_inertia


def robstride05(**kw: float) -> MotorParams:
    """Wheel motor: RobStride 05, +-5.5 N m, +-50 rad/s; friction defaults = public model (Dv 0.007, Dc 0.1)."""
    return MotorParams(
        **{"torque_limit": 5.5, "velocity_limit": 50.0, "damping": 0.007, "frictionloss": 0.1, "armature": 3.0e-4, **kw}
    )


def robstride01(**kw: float) -> MotorParams:
    """Head/arm servo: RobStride 01, +-17 N m, +-44 rad/s."""
    return MotorParams(
        **{"torque_limit": 17.0, "velocity_limit": 44.0, "damping": 0.01, "frictionloss": 0.1, "armature": 0.005, **kw}
    )


@dataclass(frozen=True)
class ServoParams:
    """Position servo gains (paper: arms and neck on position servos; public model kp 100, dampratio 1)."""

    kp: float = 100.0  # N m/rad
    dampratio: float = 1.0

    def __post_init__(self) -> None:
        _positive("servo", "kp", self.kp, 0.01, 1e5, "N m/rad")
        _positive("servo", "dampratio", self.dampratio, 0.01, 10.0, "")


@dataclass(frozen=True)
class LinkParams:
    """One rigid link of the head or an arm: mass [kg], CoM offset [m] and a capsule for inertia/visuals."""

    name: str
    mass: float
    length: float  # m, capsule length along the link's own axis
    radius: float  # m

    def __post_init__(self) -> None:
        _positive(self.name, "mass", self.mass, 1e-3, 20.0, "kg")
        _positive(self.name, "length", self.length, 1e-3, 2.0, "m")
        _positive(self.name, "radius", self.radius, 1e-3, 0.5, "m")


# Joint ranges [rad] of the public model.
ARM_RANGES: tuple[tuple[float, float], ...] = ((-3.0892, 2.6704), (-2.2515, 1.5882), (-2.618, 2.618), (-1.0472, 2.0944))
HEAD_RANGES: tuple[tuple[float, float], ...] = ((-3.14, 3.14), (-1.5, 1.5))


@dataclass(frozen=True)
class BodyParams:
    """Torso/T-frame, 2-DoF head and two 4-DoF arms (each optional: no links, no joints, no servos).

    The torso mass is whatever is left of ``total_mass`` after ball, wheels,
    head and arms, so the compiled model weighs ``total_mass``. ``head = ()`` builds no head and
    ``arm = ()`` no arms (a robot that is torso, wheels and ball only).
    """

    total_mass: float = 16.4  # kg, whole robot including the ball
    torso_com_height: float = 0.47  # m above the ball centre (public model: base + torso links)
    torso_inertia: tuple[float, float, float] = (0.66, 0.63, 0.045)  # kg m^2 about the torso CoM
    shoulder_height: float = 0.83  # m above the ball centre
    shoulder_offset: float = 0.159  # m, lateral offset of each shoulder
    neck_height: float = 0.914  # m above the ball centre
    imu_pos: tuple[float, float, float] = (0.005, -0.017, 0.272)  # m, in the torso frame
    iphone_pos: tuple[float, float, float] = (0.035, 0.0, 0.47)  # m, on the spine
    head: tuple[LinkParams, ...] = (
        LinkParams("head_yaw_link", 0.60, 0.05, 0.04),
        LinkParams("head_pitch_link", 0.42, 0.10, 0.075),
    )
    arm: tuple[LinkParams, ...] = (
        LinkParams("arm_1_link", 0.43, 0.05, 0.04),
        LinkParams("arm_2_link", 0.46, 0.134, 0.04),
        LinkParams("arm_3_link", 0.46, 0.125, 0.046),
        LinkParams("arm_4_link", 0.41, 0.24, 0.03),
    )

    def __post_init__(self) -> None:
        _positive("body", "total_mass", self.total_mass, 1.0, 200.0, "kg")
        _positive("body", "torso_com_height", self.torso_com_height, 0.01, 3.0, "m")
        for i, v in enumerate(self.torso_inertia):
            _positive("body", f"torso_inertia[{i}]", v, 1e-5, 100.0, "kg m^2")
        if len(self.head) not in (0, 2) or len(self.arm) not in (0, 4):
            raise ModelGenError(
                "body.head needs 2 links and body.arm 4 links (2-DoF head, 4-DoF arms), or none (no head, no arms)"
            )


@dataclass(frozen=True)
class SolverParams:
    """The paper's solver settings (elliptic cone, impratio 10, Newton, noslip 1, dt 2 ms, frame skip 5)."""

    timestep: float = 0.002  # s
    frame_skip: int = 5  # control every 10 ms (100 Hz)
    cone: str = "elliptic"
    impratio: float = 10.0
    solver: str = "newton"
    noslip_iterations: int = 1
    iterations: int = 50
    ls_iterations: int = 20
    integrator: str = "implicitfast"
    floor_friction: tuple[float, float, float] = (1.0, 0.01, 1e-4)  # slide, torsion, roll (condim 6)
    wheel_friction: float = 1.0  # roller-ball sliding friction (condim 3)

    def __post_init__(self) -> None:
        _positive("solver", "timestep", self.timestep, 1e-5, 0.05, "s")
        if self.cone not in ("elliptic", "pyramidal"):
            raise ModelGenError(f"solver.cone={self.cone!r} must be elliptic or pyramidal")
        if self.solver not in ("newton", "cg", "pgs"):
            raise ModelGenError(f"solver.solver={self.solver!r} must be newton, cg or pgs")
        if self.integrator not in ("euler", "implicitfast", "implicit", "rk4"):
            raise ModelGenError(f"solver.integrator={self.integrator!r} is not a MuJoCo integrator")
        _positive("solver", "impratio", self.impratio, 1e-3, 1e4, "")
        _check("solver", "floor_friction[0]", self.floor_friction[0], 0.0, 10.0, "")
        _check("solver", "wheel_friction", self.wheel_friction, 0.0, 10.0, "")


@dataclass(frozen=True)
class RobotParams:
    """Everything the generators need; build variants with :func:`dataclasses.replace`."""

    ball: BallParams = field(default_factory=BallParams)
    wheel: WheelParams = field(default_factory=WheelParams)
    roller: RollerParams = field(default_factory=RollerParams)
    body: BodyParams = field(default_factory=BodyParams)
    wheel_motor: MotorParams = field(default_factory=robstride05)
    servo_motor: MotorParams = field(default_factory=robstride01)
    servo: ServoParams = field(default_factory=ServoParams)
    solver: SolverParams = field(default_factory=SolverParams)
    virtual_joint_damping: float = 0.01  # N m s/rad, training-only ball joint (public model)
    # duty-driven geared DC wheels (ctrl = PWM duty); None: torque-commanded wheel motors (wheel_motor)
    wheel_drive: DutyDrive | None = None

    def __post_init__(self) -> None:
        if self.roller.fat_radius >= self.wheel.radius or self.roller.thin_radius >= self.wheel.radius:
            raise ModelGenError(
                f"roller radii ({self.roller.fat_radius:g}, {self.roller.thin_radius:g} m) must be smaller than "
                f"wheel.radius={self.wheel.radius:g} m"
            )
        _check("robot", "virtual_joint_damping", self.virtual_joint_damping, 0.0, 10.0, "N m s/rad")

    def to_json(self) -> dict[str, Any]:
        """Plain-dict form (for provenance)."""

        def conv(obj: Any) -> Any:
            if hasattr(obj, "__dataclass_fields__"):
                return {f.name: conv(getattr(obj, f.name)) for f in fields(obj)}
            if isinstance(obj, (tuple, list)):
                return [conv(v) for v in obj]
            return obj

        out = conv(self)
        if self.wheel_drive is None:  # torque-commanded wheels: the record stays what it was before duty drives
            del out["wheel_drive"]
        return out


def with_overrides(params: RobotParams, overrides: dict[str, Any]) -> RobotParams:
    """Apply dotted overrides such as ``{"wheel.n_rollers": 8, "ball.radius": 0.12}``."""
    groups: dict[str, dict[str, Any]] = {}
    for key, value in overrides.items():
        group, _, name = key.partition(".")
        if not name:
            raise ModelGenError(f"override {key!r} must look like group.field (e.g. wheel.n_rollers)")
        sub = getattr(params, group, None)
        if sub is None or not hasattr(sub, "__dataclass_fields__"):
            raise ModelGenError(f"override {key!r}: unknown parameter group {group!r}")
        if name not in sub.__dataclass_fields__:
            raise ModelGenError(f"override {key!r}: {group} has no field {name!r}")
        groups.setdefault(group, {})[name] = value
    for group, kw in groups.items():
        sub = getattr(params, group)
        kw = {
            k: (
                type(getattr(sub, k))(v)
                if isinstance(getattr(sub, k), (int, float))
                and not isinstance(getattr(sub, k), bool)
                and isinstance(v, str)
                else v
            )
            for k, v in kw.items()
        }
        params = replace(params, **{group: replace(sub, **kw)})
    return params
