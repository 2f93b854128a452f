"""Candidate physics beyond Coulomb + viscous + inertia, composable onto the nominal model.

Each :class:`Effect` has named SI parameters and changes one hook of the rotor
model (the command path, the drive torque, the dry friction or the whole step).
``ComposedModel([Stribeck(), Latency()])`` is a :class:`~tribology.RotorModel`
usable for simulation, fitting and MJCF export like the nominal model. The
``mjcf`` text of every effect says how it lands in a MuJoCo model; the table that
applies it lives in ``model_gen.mjcf_mapping``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

from tribology._backend import NUMPY
from tribology._model import RotorModel
from tribology._parameter import Parameter
from tribology._stepping import shrink
from tribology.coulomb_viscous import CoulombViscous

LUGRE_MAX_STEP = 2.5e-4  # [s] longest step integrated in one linearly implicit LuGre update
LUGRE_SUBSTEPS = 10
LUGRE_RESTART_SPEED = 0.1  # [rad/s] below this a restart point counts as stuck (bristles hold the drive)


class Effect:
    """One piece of physics; override only the hooks it changes."""

    name: str = "effect"
    parameters: tuple[Parameter, ...] = ()
    replaces: tuple[str, ...] = ()  # nominal parameters this effect supersedes
    conflicts: tuple[str, ...] = ()  # effects it cannot be composed with (their hook is bypassed or needs Dc)
    integer: tuple[str, ...] = ()  # parameters held fixed at integer values during a fit
    max_delay: float = 0.0
    min_delay: float = 0.0
    n_extra_states: int = 0
    load_dependent: bool = False  # dry() uses the transmitted torque (then called with tau=)
    mjcf: str = ""
    description: str = ""

    def delay(self, p: Mapping[str, Any], d: Any) -> Any:
        return d

    def applied(self, p: Mapping[str, Any], tau: Any, xp) -> Any:
        return tau

    def to_torque(self, p: Mapping[str, Any], u: Any, xp) -> Any:
        """Command -> torque [N m], applied after every effect's delay() and applied() (e.g. volts -> N m)."""
        return u

    def damping(self, p: Mapping[str, Any]) -> Any:
        """Velocity-proportional torque coefficient added to Dv [N m s/rad] (e.g. back-EMF)."""
        return 0.0

    def drive(self, p: Mapping[str, Any], tau: Any, q: Any, xp) -> Any:
        return tau

    def dry(
        self, p: Mapping[str, Any], v: Any, q: Any, t: Any, temp: Any, F_pos: Any, F_neg: Any, xp, tau: Any = 0.0
    ) -> tuple[Any, Any]:
        """Dry friction (F_pos, F_neg) [N m]; ``tau`` (transmitted torque) is passed only when ``load_dependent``."""
        return F_pos, F_neg

    def null(self, nominal: Mapping[str, float]) -> dict[str, float]:
        """Parameter values at which the effect vanishes (the nominal model)."""
        return {}

    def magnitude(self, p: Mapping[str, float]) -> str:
        """Short human-readable statement of the fitted effect."""
        return ", ".join(f"{q.name}={p[q.name]:.4g} {q.units}" for q in self.parameters if q.name in p)


class Stribeck(Effect):
    """Friction falls from Ds at rest to Dc when sliding: F(v) = Dc + (Ds - Dc)*exp(-(v/ws)^2)."""

    name = "stribeck"
    parameters = (
        Parameter("Ds", "N m", 0.12, 0.0, 5.5, "static (breakaway) friction torque", "dcmotor/@lugre static", 0.1),
        Parameter("ws", "rad/s", 1.0, 0.01, 10.0, "Stribeck velocity", "dcmotor/@lugre stribeck", 1.0),
    )
    mjcf = "dcmotor lugre='stiffness damping coulomb=Dc static=Ds stribeck=ws'"

    def dry(self, p, v, q, t, temp, F_pos, F_neg, xp):
        e = xp.exp(-((v / p["ws"]) ** 2))
        return F_pos + (p["Ds"] - F_pos) * e, F_neg + (p["Ds"] - F_neg) * e

    def null(self, nominal):
        return {"Ds": nominal["Dc"], "ws": 1.0}


class CoulombAsymmetry(Effect):
    """Different dry friction in the two directions: Dc_pos for qd > 0, Dc_neg for qd < 0."""

    name = "coulomb_asymmetry"
    parameters = (
        Parameter("Dc_pos", "N m", 0.1, 0.0, 5.5, "Coulomb friction for positive velocity", "no native element", 0.1),
        Parameter("Dc_neg", "N m", 0.1, 0.0, 5.5, "Coulomb friction for negative velocity", "no native element", 0.1),
    )
    replaces = ("Dc",)
    mjcf = (
        "no native asymmetric frictionloss: frictionloss=(Dc_pos+Dc_neg)/2 and a constant actuator bias "
        "(Dc_neg-Dc_pos)/2 only while moving is not expressible; written as frictionloss=mean with the asymmetry in "
        "the provenance"
    )

    def dry(self, p, v, q, t, temp, F_pos, F_neg, xp):
        return p["Dc_pos"], p["Dc_neg"]

    def null(self, nominal):
        return {"Dc_pos": nominal["Dc"], "Dc_neg": nominal["Dc"]}


class Cogging(Effect):
    """Position-periodic torque ripple: tau_cog = amplitude*sin(harmonic*q + phase)."""

    name = "cogging"
    parameters = (
        Parameter("amplitude", "N m", 0.01, 0.0, 2.0, "cogging torque amplitude", "dcmotor/@cogging amplitude", 0.01),
        Parameter("harmonic", "1/rev", 12.0, 1.0, 200.0, "cycles per wheel revolution", "dcmotor/@cogging poles", 10.0),
        Parameter("phase", "rad", 0.0, -10.0, 10.0, "phase at q = 0", "dcmotor/@cogging phase", 1.0),
    )
    integer = ("harmonic",)
    mjcf = "dcmotor cogging='amplitude harmonic phase'"

    def drive(self, p, tau, q, xp):
        return tau + p["amplitude"] * xp.sin(p["harmonic"] * q + p["phase"])

    def null(self, nominal):
        return {"amplitude": 0.0, "harmonic": 1.0, "phase": 0.0}


class Latency(Effect):
    """Transport delay between command and applied torque [s].

    ``lower``/``upper`` bound the delay; the fit's lag stack spans only that range,
    so a narrow bracket (after a coarse search) keeps the fit cheap. A negative delay
    is not physics: it is a recording whose states lead their commands (a logger that
    pairs each command with the reply it caused), which the fit can express with the
    later commands and the diagnosis names as a timing offset.
    """

    name = "latency"
    mjcf = "actuator delay='delay' (nsample = ceil(delay/timestep) + 1)"

    def __init__(self, lower: float = 0.0, upper: float = 0.05):
        if not lower < upper or upper <= -1.0 or lower < -1.0:
            raise ValueError("latency bounds need -1 <= lower < upper (seconds)")
        nominal = min(max(0.005, lower), upper)
        self.parameters = (
            Parameter("delay", "s", nominal, lower, upper, "command-to-torque delay", "actuator/@delay", 0.01),
        )
        self.min_delay, self.max_delay = lower, upper

    def delay(self, p, d):
        return d + p["delay"]

    def null(self, nominal):
        return {"delay": min(max(0.0, self.min_delay), self.max_delay)}


class Deadzone(Effect):
    """Driver dead band: commands with |tau| <= width give no torque; beyond, tau - sign(tau)*width."""

    name = "deadzone"
    parameters = (
        Parameter("width", "N m", 0.02, 0.0, 1.0, "half-width of the driver's dead band", "no native element", 0.01),
    )
    mjcf = "no native dead band: applied in the controller/command path (ctrl shrink by width)"

    def applied(self, p, tau, xp):
        return shrink(tau, p["width"], p["width"], xp)

    def null(self, nominal):
        return {"width": 0.0}


class FrictionDrift(Effect):
    """Coulomb friction drifting linearly with time (``driver='time'``) or winding temperature."""

    name = "friction_drift"

    def __init__(self, driver: str = "time"):
        if driver not in ("time", "temperature"):
            raise ValueError("friction_drift driver must be 'time' or 'temperature'")
        self.driver = driver
        if driver == "time":
            self.parameters = (Parameter("Dc_rate", "N m/s", 0.0, -0.05, 0.05, "dDc/dt", "no native element", 1e-3),)
        else:
            self.parameters = (
                Parameter("Dc_temp", "N m/K", 0.0, -0.05, 0.05, "dDc/dT (T - 25 degC)", "no native element", 1e-3),
            )
        self.mjcf = (
            "frictionloss set to Dc at the operating point; drift is logged in provenance "
            "(MuJoCo frictionloss is constant)"
        )

    def dry(self, p, v, q, t, temp, F_pos, F_neg, xp):
        d = p["Dc_rate"] * t if self.driver == "time" else p["Dc_temp"] * (temp - 25.0)
        return xp.fmax(F_pos + d, 0.0), xp.fmax(F_neg + d, 0.0)

    def null(self, nominal):
        return {self.parameters[0].name: 0.0}


class PositionDependentFriction(Effect):
    """Coulomb friction varying over the wheel angle: Dc + a zero-mean periodic piecewise-linear profile at K knots."""

    name = "position_dependent_friction"

    def __init__(self, knots: int = 12):
        if knots < 3:
            raise ValueError("position_dependent_friction needs at least 3 knots")
        self.knots = knots
        self.parameters = tuple(
            Parameter(
                f"dDc_{i}",
                "N m",
                0.0,
                -1.0,
                1.0,
                f"friction offset at q = {2 * math.pi * i / knots:.3f} rad",
                "no native element",
                0.01,
            )
            for i in range(knots)
        )
        self.mjcf = "no native element (frictionloss is constant); mean offset folded into frictionloss"

    def offset(self, p, q, xp):
        """Zero-mean friction offset at angle q [N m] (the mean is Dc's business)."""
        k = self.knots
        mean = sum(p[f"dDc_{i}"] for i in range(k)) / k
        x = (q / (2 * math.pi)) * k
        total = 0.0
        for i in range(k):
            # periodic hat function centred on knot i
            d = x - i - k * xp.floor((x - i) / k + 0.5)
            total = total + (p[f"dDc_{i}"] - mean) * xp.fmax(0.0, 1.0 - xp.fabs(d))
        return total

    def dry(self, p, v, q, t, temp, F_pos, F_neg, xp):
        off = self.offset(p, q, xp)
        return xp.fmax(F_pos + off, 0.0), xp.fmax(F_neg + off, 0.0)

    def null(self, nominal):
        return {f"dDc_{i}": 0.0 for i in range(self.knots)}


class LoadFriction(Effect):
    """Dry friction rising with the transmitted torque: F = Dc + Kl*|tau| (BAM's model M3).

    ``tau`` is the drive torque after the command path (delay, dead band) and the
    drive-side torques (cogging); F_pos = F_neg. It is constant over a step, so the
    set-valued step stays exact. Steady sliding: tau = (Dc + Dv*|v|)/(1 - Kl)*sign(v);
    breakaway Dc/(1 - Kl). While the drive torque pushes along the motion or is zero,
    the model equals Coulomb + viscous with J, Dc, Dv divided by (1 - Kl): only a
    torque opposing the motion (braking) tells them apart. Not combined with ``lugre``
    (whose step has its own friction law).
    """

    name = "load_dependent_friction"
    parameters = (
        Parameter(
            "Kl", "1", 0.05, 0.0, 0.9, "dry friction added per N m of transmitted torque", "no native element", 0.1
        ),
    )
    load_dependent = True
    mjcf = (
        "no native element (frictionloss is constant, dcmotor has no torque-dependent loss); approximated by "
        "actuator gear x (1 - Kl) with frictionloss = Dc: exact while the torque drives or is zero, braking torque "
        "delivered at (1 - Kl) instead of (1 + Kl); the law is kept in the provenance"
    )

    def dry(self, p, v, q, t, temp, F_pos, F_neg, xp, tau=0.0):
        load = p["Kl"] * xp.fabs(tau)
        return F_pos + load, F_neg + load

    def null(self, nominal):
        return {"Kl": 0.0}


class BackdriveAsymmetry(Effect):
    """Higher dry friction while the load back-drives the motor: Dc + Db when the drive torque opposes the motion.

    A gearbox loses more to friction when its output drives its input (the load, e.g. a pendulum
    falling under gravity, turns the motor against the motor's torque) than when the motor drives
    the load. With ``tau`` the drive torque after the command path (a servo's kt/R*V, the back-EMF
    counted in the damping), the friction opposing positive motion is F_pos = Dc + Db*[tau < 0]
    and the one opposing negative motion F_neg = Dc + Db*[tau > 0]: Dc in the driving quadrants
    (sign(tau) = sign(qd)) and with the torque off, Dc + Db in the back-driven ones (BAM's
    directional load terms, models M5/M6, split by quadrant). A per-quadrant offset, not a torque
    scale: a friction proportional to |tau| in the back-driven quadrants only is, with kt/R free,
    the same family as ``load_dependent_friction`` (both change only the ratio of the torque
    delivered driving and braking). Constant over a step, so the set-valued step stays exact;
    steady sliding and breakaway are the Coulomb-viscous ones (the motor then drives the motion).
    """

    name = "backdrive_asymmetry"
    parameters = (
        Parameter(
            "Db",
            "N m",
            0.05,
            0.0,
            2.0,
            "dry friction added while the drive torque opposes the motion (load back-driving the motor)",
            "no native element",
            0.1,
        ),
    )
    load_dependent = True
    mjcf = (
        "no native element (frictionloss is constant and the same in every quadrant); written as frictionloss = Dc "
        "with the back-drive offset in the provenance"
    )

    def dry(self, p, v, q, t, temp, F_pos, F_neg, xp, tau=0.0):
        return F_pos + xp.where(tau < 0.0, p["Db"], 0.0), F_neg + xp.where(tau > 0.0, p["Db"], 0.0)

    def null(self, nominal):
        return {"Db": 0.0}


class LuGre(Effect):
    """LuGre bristle friction (pre-sliding), replacing the set-valued Coulomb term.

    F = sigma0*z + sigma1*dz/dt + Dv*v,  dz/dt = v - sigma0*|v|*z/g(v),
    g(v) = Dc + (Fs - Dc)*exp(-(v/vs)^2), sigma1 = 2*sqrt(J*sigma0) (critically damped bristles).
    Integrated with a linearly implicit step, stable at the fit's 2 ms step.
    """

    name = "lugre"
    parameters = (
        Parameter("sigma0", "N m/rad", 50.0, 0.1, 2000.0, "bristle stiffness", "dcmotor/@lugre stiffness", 50.0),
        Parameter("Fs", "N m", 0.12, 0.0, 5.5, "static friction", "dcmotor/@lugre static", 0.1),
        Parameter("vs", "rad/s", 1.0, 0.01, 10.0, "Stribeck velocity", "dcmotor/@lugre stribeck", 1.0),
    )
    n_extra_states = 1
    # its step has its own friction law: effects on the dry-friction hook would be bypassed
    conflicts = (
        "stribeck",
        "coulomb_asymmetry",
        "friction_drift",
        "position_dependent_friction",
        "load_dependent_friction",
        "backdrive_asymmetry",
    )
    mjcf = "dcmotor lugre='sigma0 2*sqrt(J*sigma0) Dc Fs vs'"

    def null(self, nominal):
        return {"sigma0": 2000.0, "Fs": nominal["Dc"], "vs": 1.0}


class ComposedModel(RotorModel):
    """Coulomb + viscous + inertia plus any :class:`Effect` list."""

    def __init__(self, effects: Sequence[Effect] = ()):
        self.effects = tuple(effects)
        names = [e.name for e in self.effects]
        if len(set(names)) != len(names):
            raise ValueError(f"effect listed twice: {names}")
        replaced = {r for e in self.effects for r in e.replaces}
        base = [p for p in CoulombViscous.parameters if p.name not in replaced]
        self.parameters = tuple(base) + tuple(p for e in self.effects for p in e.parameters)
        self.name = "+".join(["coulomb_viscous", *names])
        self.max_delay = max([0.0] + [e.max_delay for e in self.effects])
        self.min_delay = sum(getattr(e, "min_delay", 0.0) for e in self.effects)
        self.n_extra_states = sum(e.n_extra_states for e in self.effects)
        self.load_dependent = any(e.load_dependent for e in self.effects)
        self._lugre = next((e for e in self.effects if isinstance(e, LuGre)), None)

    def effect(self, name: str) -> Effect:
        for e in self.effects:
            if e.name == name:
                return e
        raise KeyError(name)

    def command_delay(self, p):
        d = 0.0
        for e in self.effects:
            d = e.delay(p, d)
        return d

    def applied_torque(self, p, tau_cmd, xp=NUMPY):
        for e in self.effects:
            tau_cmd = e.applied(p, tau_cmd, xp)
        for e in self.effects:  # conversions last: delay and dead band act on the command (e.g. volts), any order
            tau_cmd = e.to_torque(p, tau_cmd, xp)
        return tau_cmd

    def viscous(self, p):
        d = p["Dv"]
        for e in self.effects:
            d = d + e.damping(p)
        return d

    def drive_torque(self, p, tau, q, xp=NUMPY):
        for e in self.effects:
            tau = e.drive(p, tau, q, xp)
        return tau

    def dry_friction(self, p, v, q, t, temp, xp=NUMPY, tau=0.0):
        F_pos = p.get("Dc", 0.0) if "Dc" in p else 0.0
        F_neg = F_pos
        for e in self.effects:
            if e.load_dependent:
                F_pos, F_neg = e.dry(p, v, q, t, temp, F_pos, F_neg, xp, tau=tau)
            else:
                F_pos, F_neg = e.dry(p, v, q, t, temp, F_pos, F_neg, xp)
        return F_pos, F_neg

    def step_state(self, p, v, extra, q, tau, h, t=0.0, temp=25.0, xp=NUMPY, external=None):
        if self._lugre is None:
            return self.step(p, v, q, tau, h, t, temp, xp, external=external), extra
        # The bristle dynamics are fast: steps longer than LUGRE_MAX_STEP (the fit's 2 ms
        # samples, or a symbolic h) are split into LUGRE_SUBSTEPS linearly implicit substeps.
        numeric_short = isinstance(h, (int, float)) and h <= LUGRE_MAX_STEP
        n_sub = 1 if numeric_short else LUGRE_SUBSTEPS
        z = extra[0]
        drive = self.drive_torque(p, tau, q, xp) + (0.0 if external is None else external)
        for _ in range(n_sub):
            v, z = self._lugre_substep({**p, "Dv": self.viscous(p)}, v, z, drive, h / n_sub, xp)
        return v, (z,)

    def reset_extra(self, p, v, tau, xp=NUMPY):
        """Bristle deflection at a restart: holding the drive while stuck, at its sliding level while moving."""
        if self._lugre is None:
            return super().reset_extra(p, v, tau, xp)
        s0, Fs, vs, Fc = p["sigma0"], p["Fs"], p["vs"], p["Dc"]
        z_stuck = xp.fmin(xp.fmax(tau / s0, -Fs / s0), Fs / s0)
        g = Fc + (Fs - Fc) * xp.exp(-((v / vs) ** 2))
        return (xp.where(xp.fabs(v) < LUGRE_RESTART_SPEED, z_stuck, xp.sign(v) * g / s0),)

    @staticmethod
    def _lugre_substep(p, v, z, drive, h, xp):
        J, Dv = p["J"], p["Dv"]
        s0, Fs, vs, Fc = p["sigma0"], p["Fs"], p["vs"], p["Dc"]
        s1 = 2.0 * xp.sqrt(J * s0)
        g = xp.fmax(Fc + (Fs - Fc) * xp.exp(-((v / vs) ** 2)), 1e-6)
        alpha = 1.0 / (1.0 + h * s0 * xp.fabs(v) / g)
        v_new = (J * v + h * drive - (h * s0 * alpha + s1 * (alpha - 1.0)) * z) / (
            J + h * Dv + alpha * h * (h * s0 + s1)
        )
        return v_new, alpha * (z + h * v_new)

    def friction_torque(self, p, v, q=0.0, t=0.0, temp=25.0, xp=NUMPY):
        if self._lugre is None:
            return super().friction_torque(p, v, q, t, temp, xp)
        g = p["Dc"] + (p["Fs"] - p["Dc"]) * xp.exp(-((v / p["vs"]) ** 2))
        return self.viscous(p) * v + g * xp.sign(v)

    def breakaway(self, p):
        if self._lugre is not None:
            return float(p["Fs"]), float(p["Fs"])
        return super().breakaway(p)


def effect_by_name(name: str, **kwargs) -> Effect:
    """Build a candidate effect from its public name."""
    table = {
        "stribeck": Stribeck,
        "coulomb_asymmetry": CoulombAsymmetry,
        "cogging": Cogging,
        "latency": Latency,
        "deadzone": Deadzone,
        "friction_drift": FrictionDrift,
        "position_dependent_friction": PositionDependentFriction,
        "lugre": LuGre,
        "load_dependent_friction": LoadFriction,
        "backdrive_asymmetry": BackdriveAsymmetry,
    }
    try:
        return table[name](**kwargs)
    except KeyError:
        raise ValueError(f"unknown effect {name!r}; choose from {', '.join(table)}") from None


EFFECT_NAMES = (
    "stribeck",
    "coulomb_asymmetry",
    "cogging",
    "latency",
    "deadzone",
    "friction_drift",
    "lugre",
    "position_dependent_friction",
    "load_dependent_friction",
)
