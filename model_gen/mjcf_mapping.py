"""One table from ``tribology`` effect models to MuJoCo's native elements.

``EFFECTS[name]`` says which MJCF element carries each parameter of the
``tribology`` model/effect ``name`` and holds the function that writes the values
into an :class:`mujoco.MjSpec` joint/actuator pair. Effects with no native
MuJoCo element are listed too, with ``native=False`` and the reason; applying
them raises :class:`MappingError` instead of silently approximating (pass
``approximate=True`` to accept the documented approximation, which is then
recorded in the returned notes).

Verified by experiment with MuJoCo 4.0.1 (see tests/model_gen/test_mapping.py):
``dcmotor`` with ``input="ff"`` delivers the commanded torque exactly (its
driver compensates back-EMF); its ``cogging`` adds ``amplitude*sin(poles*q +
phase)``, the sign convention of ``tribology.effects.Cogging``; actuator
``delay`` needs ``nsample`` > 0 (history buffer). MuJoCo 4.1.0: ``input="voltage"``
gives ``K/R*(ctrl - K*qd)`` with ``K = sqrt(motorconst[0]*motorconst[1])``, so the
``dc_motor`` row writes ``motorconst = (kt, kt)`` (tests/model_gen/test_dc_motor_rig.py).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import mujoco

from model_gen.params import ModelGenError


class MappingError(ModelGenError):
    """An effect cannot be expressed with MuJoCo's native elements (or a value is out of range)."""


# Current-controlled driver constants used when a wheel actuator becomes a dcmotor.
# With input="ff" the torque command is delivered exactly, so these only matter
# for bookkeeping: RobStride 05 torque constant (5.5 N m at 11 A) and 1 Ohm.
DCMOTOR_K = 0.5  # N m/A
DCMOTOR_R = 1.0  # Ohm


@dataclass
class Target:
    """Where values go: the spec, the wheel joint and its actuator, the model time step and the wheel's own inertia."""

    spec: mujoco.MjSpec
    joint: str
    actuator: str
    timestep: float = 0.002
    own_inertia: float = 0.0  # kg m^2, wheel + rollers about the motor axis (already simulated as bodies)
    J: float | None = None  # total rotor inertia (needed by LuGre's sigma1 rule)
    dcmotor: dict[str, list[float]] = field(default_factory=dict)  # accumulated dcmotor attributes


@dataclass(frozen=True)
class Mapping_:
    """One row of the table."""

    effect: str
    params: tuple[str, ...]
    mjcf: str
    native: bool
    apply: Callable[[Target, Mapping[str, float], bool], list[str]]
    note: str = ""


def _value(values: Mapping[str, float], name: str, effect: str) -> float:
    if name not in values:
        raise MappingError(f"effect {effect}: parameter {name!r} is missing")
    v = float(values[name])
    if not math.isfinite(v):
        raise MappingError(f"effect {effect}: parameter {name}={values[name]!r} is not finite")
    return v


def _joint(t: Target) -> mujoco.MjsJoint:
    j = t.spec.joint(t.joint)
    if j is None:
        raise MappingError(f"model has no joint named {t.joint!r}")
    return j


def _actuator(t: Target) -> mujoco.MjsActuator:
    a = t.spec.actuator(t.actuator)
    if a is None:
        raise MappingError(f"model has no actuator named {t.actuator!r}")
    return a


def _to_dcmotor(t: Target, **attrs: list[float]) -> None:
    """Turn the torque actuator into a dcmotor, merging attributes set by other rows: feed-forward torque input,
    or with the dc_motor row's identified ``motorconst``/``resistance`` a voltage input (ctrl in volts)."""
    t.dcmotor.update(attrs)
    a = _actuator(t)
    ctrlrange, forcerange = list(a.ctrlrange), list(a.forcerange)
    voltage = "resistance" in t.dcmotor
    a.set_to_dcmotor(
        motorconst=t.dcmotor.get("motorconst", [DCMOTOR_K, DCMOTOR_K]),
        resistance=t.dcmotor.get("resistance", [DCMOTOR_R])[0],
        cogging=t.dcmotor.get("cogging", [0.0, 0.0, 0.0]),
        lugre=t.dcmotor.get("lugre", [0.0] * 5),
        ctrlspec=int(mujoco.mjtCtrlInput.mjINPUT_VOLTAGE if voltage else mujoco.mjtCtrlInput.mjINPUT_FF),
    )
    if voltage:  # volts: the torque limits of the torque motor do not apply (limit ctrl to the supply upstream)
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_FALSE
        return
    a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.ctrlrange = ctrlrange
    a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
    a.forcerange = forcerange


# --- rows ------------------------------------------------------------------------------------------------------
def apply_coulomb_viscous(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
    J, Dc, Dv = (_value(v, k, "coulomb_viscous") for k in ("J", "Dc", "Dv"))
    if J <= t.own_inertia:
        raise MappingError(
            f"J={J:.4g} kg m^2 is not larger than the wheel's own inertia {t.own_inertia:.4g} kg m^2 about the motor "
            "axis (J is rotor + wheel; unit mistake, e.g. g cm^2?)"
        )
    if Dc < 0 or Dv < 0:
        raise MappingError(f"Dc={Dc:g} N m and Dv={Dv:g} N m s/rad must be non-negative")
    j = _joint(t)
    j.armature = J - t.own_inertia
    j.frictionloss = Dc
    j.damping[0] = Dv
    return [
        f"{t.joint}: armature={J - t.own_inertia:.6g} (J {J:.6g} - wheel {t.own_inertia:.6g}) kg m^2, "
        f"frictionloss={Dc:.6g} N m, damping={Dv:.6g} N m s/rad"
    ]


def lugre_stiffness(J: float, timestep: float) -> float:
    """Bristle stiffness [N m/rad] whose bristle mode sqrt(sigma0/J) is 0.3/timestep (stable at that step)."""
    return J * (0.3 / timestep) ** 2


def apply_stribeck(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
    Dc, Ds, ws = (_value(v, k, "stribeck") for k in ("Dc", "Ds", "ws"))
    J = t.J if t.J is not None else _joint(t).armature + t.own_inertia
    s0 = lugre_stiffness(J, t.timestep)
    s1 = 2.0 * math.sqrt(J * s0)
    _to_dcmotor(t, lugre=[s0, s1, Dc, Ds, ws])
    _joint(t).frictionloss = 0.0  # LuGre replaces the set-valued Coulomb term
    return [
        f"{t.actuator}: dcmotor lugre=({s0:.4g} {s1:.4g} {Dc:.4g} {Ds:.4g} {ws:.4g}) with a stiff bristle "
        f"(sqrt(sigma0/J) = 0.3/dt); joint frictionloss set to 0"
    ]


def apply_lugre(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
    s0, Fs, vs = (_value(v, k, "lugre") for k in ("sigma0", "Fs", "vs"))
    Dc = _value(v, "Dc", "lugre")
    J = t.J if t.J is not None else _joint(t).armature + t.own_inertia
    s1 = 2.0 * math.sqrt(J * s0)
    _to_dcmotor(t, lugre=[s0, s1, Dc, Fs, vs])
    _joint(t).frictionloss = 0.0
    return [
        f"{t.actuator}: dcmotor lugre=({s0:.4g} {s1:.4g} {Dc:.4g} {Fs:.4g} {vs:.4g}), sigma1 = 2 sqrt(J sigma0); "
        "viscous Dv stays on joint damping; joint frictionloss set to 0"
    ]


def apply_cogging(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
    amp, harmonic, phase = (_value(v, k, "cogging") for k in ("amplitude", "harmonic", "phase"))
    poles = round(harmonic)
    if abs(poles - harmonic) > 1e-9 or poles < 1:
        raise MappingError(f"effect cogging: harmonic={harmonic:g} must be a positive integer (dcmotor poles)")
    _to_dcmotor(t, cogging=[amp, float(poles), phase])
    return [f"{t.actuator}: dcmotor cogging=({amp:.4g} {poles} {phase:.4g})"]


def apply_dc_motor(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
    kt, R = _value(v, "kt", "dc_motor"), _value(v, "R", "dc_motor")
    if kt <= 0 or R <= 0:
        raise MappingError(f"effect dc_motor: kt={kt:g} N m/A and R={R:g} ohm must be positive")
    _to_dcmotor(t, motorconst=[kt, kt], resistance=[R])  # ke = kt in SI units (MuJoCo uses sqrt(Kt*Ke))
    return [
        f"{t.actuator}: dcmotor input=voltage motorconst=({kt:.6g} {kt:.6g}) resistance={R:.6g} ohm: ctrl is the "
        f"terminal voltage [V], torque kt/R*(V - kt*qd), back-EMF damping kt^2/R = {kt * kt / R:.4g} N m s/rad on top "
        "of joint damping Dv; ctrl and force unlimited (clip ctrl to the supply voltage in the controller)"
    ]


def delay_nsample(delay: float, timestep: float, headroom: float = 1.0) -> int:
    """History samples an actuator needs to hold ``headroom`` x ``delay`` [s] at physics ``timestep`` [s]:
    a zoh delay d reads the newest sample at or before t - d, ceil(d / timestep) steps back, plus the current one
    (so a buffer of nsample holds (nsample - 1) x timestep; rl.randomization.wheel_delay_capacity)."""
    return int(math.ceil(headroom * delay / timestep - 1e-9)) + 1


def apply_latency(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
    delay = _value(v, "delay", "latency")
    if delay < 0:
        raise MappingError(f"effect latency: delay={delay:g} s must be non-negative")
    a = _actuator(t)
    a.delay = delay
    a.nsample = delay_nsample(delay, t.timestep)
    a.interp = 0  # zero-order hold, as a CAN command is held
    return [f"{t.actuator}: delay={delay:.4g} s, nsample={a.nsample}, interp=zoh"]


def _not_native(effect: str, reason: str, approx: Callable[[Target, Mapping[str, float]], list[str]] | None = None):
    def apply(t: Target, v: Mapping[str, float], approximate: bool = False) -> list[str]:
        if approximate and approx is not None:
            return [f"APPROXIMATION ({effect}): " + n for n in approx(t, v)]
        raise MappingError(f"effect {effect} has no native MuJoCo element: {reason}")

    return apply


def _approx_asymmetry(t: Target, v: Mapping[str, float]) -> list[str]:
    pos, neg = _value(v, "Dc_pos", "coulomb_asymmetry"), _value(v, "Dc_neg", "coulomb_asymmetry")
    _joint(t).frictionloss = 0.5 * (pos + neg)
    return [
        f"{t.joint}: frictionloss = mean(Dc_pos, Dc_neg) = {0.5 * (pos + neg):.4g} N m; asymmetry "
        f"{pos - neg:+.4g} N m dropped"
    ]


def _approx_pdf(t: Target, v: Mapping[str, float]) -> list[str]:
    offs = [float(x) for k, x in v.items() if k.startswith("dDc_")]
    mean = sum(offs) / len(offs) if offs else 0.0
    j = _joint(t)
    j.frictionloss = max(0.0, j.frictionloss + mean)
    return [f"{t.joint}: frictionloss += mean offset {mean:+.4g} N m; position dependence dropped"]


def _approx_load(t: Target, v: Mapping[str, float]) -> list[str]:
    Kl = _value(v, "Kl", "load_dependent_friction")
    if not 0.0 <= Kl < 1.0:
        raise MappingError(f"effect load_dependent_friction: Kl={Kl:g} must be in [0, 1)")
    a = _actuator(t)
    a.gear[0] = a.gear[0] * (1.0 - Kl)
    return [
        f"{t.actuator}: gear x (1 - Kl) = {a.gear[0]:.4g} for F = Dc + Kl*|tau| (Kl {Kl:.4g}); exact while the torque "
        f"drives the motion or is zero, a braking torque is delivered at (1 - Kl) instead of (1 + Kl)"
    ]


def _approx_backdrive(t: Target, v: Mapping[str, float]) -> list[str]:
    Db = _value(v, "Db", "backdrive_asymmetry")
    if Db < 0.0:
        raise MappingError(f"effect backdrive_asymmetry: Db={Db:g} N m must be non-negative")
    return [
        f"{t.joint}: frictionloss kept at Dc; the back-drive friction offset Db = {Db:.4g} N m (while the drive "
        "torque opposes the motion) dropped"
    ]


def _approx_drift(t: Target, v: Mapping[str, float]) -> list[str]:
    return [f"{t.joint}: frictionloss kept at Dc at the operating point; drift {dict(v)} dropped"]


EFFECTS: dict[str, Mapping_] = {
    "coulomb_viscous": Mapping_(
        "coulomb_viscous",
        ("J", "Dc", "Dv"),
        "joint armature = J - wheel own inertia; joint frictionloss = Dc (+ solreffriction/solimpfriction tuned by "
        "model_gen.identified); joint damping = Dv",
        True,
        apply_coulomb_viscous,
    ),
    "stribeck": Mapping_(
        "stribeck",
        ("Dc", "Ds", "ws"),
        "actuator -> dcmotor input=ff, lugre='sigma0 sigma1 Dc Ds ws' with a stiff bristle; frictionloss 0",
        True,
        apply_stribeck,
        "Stribeck curve through LuGre's g(v); pre-sliding compliance added by the bristle",
    ),
    "lugre": Mapping_(
        "lugre",
        ("sigma0", "Fs", "vs", "Dc"),
        "actuator -> dcmotor input=ff, lugre='sigma0 2*sqrt(J*sigma0) Dc Fs vs'; Dv on joint damping; frictionloss 0",
        True,
        apply_lugre,
    ),
    "cogging": Mapping_(
        "cogging",
        ("amplitude", "harmonic", "phase"),
        "actuator -> dcmotor input=ff, cogging='amplitude harmonic phase' (poles = harmonic, integer)",
        True,
        apply_cogging,
    ),
    "dc_motor": Mapping_(
        "dc_motor",
        ("kt", "R"),
        "actuator -> dcmotor input=voltage, motorconst='kt kt', resistance=R (ctrl in volts)",
        True,
        apply_dc_motor,
        "voltage-driven DC motor: torque kt/R*(V - kt*qd), inductance neglected",
    ),
    "latency": Mapping_(
        "latency", ("delay",), "actuator delay=delay, nsample=ceil(delay/timestep)+1, interp=zoh", True, apply_latency
    ),
    "coulomb_asymmetry": Mapping_(
        "coulomb_asymmetry",
        ("Dc_pos", "Dc_neg"),
        "none: joint frictionloss is symmetric",
        False,
        _not_native(
            "coulomb_asymmetry", "joint frictionloss is symmetric (one value for both directions)", _approx_asymmetry
        ),
        "approximation: frictionloss = mean; a constant bias torque would act at rest too, so it is not used",
    ),
    "deadzone": Mapping_(
        "deadzone",
        ("width",),
        "none: no dead band on actuator input",
        False,
        _not_native(
            "deadzone", "MuJoCo actuators have no dead band on ctrl; apply it in the controller's command path"
        ),
        "must be applied in the controller/command path (shrink ctrl by width)",
    ),
    "friction_drift": Mapping_(
        "friction_drift",
        ("Dc_rate | Dc_temp",),
        "none: frictionloss is constant",
        False,
        _not_native("friction_drift", "joint frictionloss is constant in time and temperature", _approx_drift),
        "approximation: Dc at the operating point",
    ),
    "position_dependent_friction": Mapping_(
        "position_dependent_friction",
        ("dDc_0..dDc_{K-1}",),
        "none: frictionloss does not depend on q",
        False,
        _not_native(
            "position_dependent_friction", "joint frictionloss does not depend on the joint angle", _approx_pdf
        ),
        "approximation: mean offset folded into frictionloss",
    ),
    "load_dependent_friction": Mapping_(
        "load_dependent_friction",
        ("Kl",),
        "none: frictionloss is constant and dcmotor has no torque-dependent loss",
        False,
        _not_native(
            "load_dependent_friction",
            "joint frictionloss and dcmotor friction (lugre) do not depend on the transmitted torque",
            _approx_load,
        ),
        "approximation: actuator gear x (1 - Kl), frictionloss = Dc (exact unless the torque brakes the motion)",
    ),
    "backdrive_asymmetry": Mapping_(
        "backdrive_asymmetry",
        ("Db",),
        "none: frictionloss is the same in every quadrant (motor driving the load or back-driven by it)",
        False,
        _not_native(
            "backdrive_asymmetry",
            "joint frictionloss and dcmotor friction do not depend on the sign of the motor torque against the motion",
            _approx_backdrive,
        ),
        "approximation: frictionloss = Dc (exact while the motor drives the motion or is off)",
    ),
}


def apply_effect(name: str, target: Target, values: Mapping[str, float], approximate: bool = False) -> list[str]:
    """Apply one row of :data:`EFFECTS`; returns notes describing what was set (for provenance)."""
    if name not in EFFECTS:
        raise MappingError(f"unknown effect {name!r}; the mapping table has {', '.join(EFFECTS)}")
    return EFFECTS[name].apply(target, values, approximate)


def apply_model(model_name: str, target: Target, values: Mapping[str, float], approximate: bool = False) -> list[str]:
    """Apply a (possibly composed, ``"coulomb_viscous+cogging+latency"``) tribology model name."""
    parts = model_name.split("+")
    if parts[0] != "coulomb_viscous":
        raise MappingError(f"model {model_name!r}: the first term must be coulomb_viscous")
    notes = apply_effect("coulomb_viscous", target, values, approximate)
    for part in parts[1:]:
        notes += apply_effect(part, target, values, approximate)
    return notes


def table_markdown() -> str:
    """The table as Markdown (docs/model-gen.md embeds its output)."""
    rows = ["| effect | parameters | MJCF | native |", "|---|---|---|---|"]
    for m in EFFECTS.values():
        rows.append(f"| {m.effect} | {', '.join(m.params)} | {m.mjcf} | {'yes' if m.native else 'no: ' + m.note} |")
    return "\n".join(rows)
