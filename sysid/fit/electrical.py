"""The model for voltage/duty-commanded recordings: Coulomb + viscous + inertia behind a DC motor.

For ``input: duty`` / ``input: voltage`` recordings (``tau_cmd`` in volts) the fitted model is
``ComposedModel([DCMotor()])``:

    J*qdd = kt/R*(V - kt*qd) - Dv*qd - Dc*sign(qd).

From the velocity under a known voltage only kt/(R*J), (kt^2/R + Dv)/J and Dc/J are
identifiable (scaling J, kt/R, kt^2/R + Dv and Dc together leaves qd(t) unchanged; kt^2/R
trades against Dv). So two of {kt, R, J} must come from the metadata (``torque_constant``,
``resistance``, ``inertia``: datasheet or rig) and are held fixed; the others and Dc, Dv are
fitted. With fewer the fit stops with a one-line error naming the keys to add.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from sysid.fit.problem import FitResult, equation_error_coefficients
from sysid.recording.base import Recording
from sysid.recording.servo import closed_loop_reason
from sysid.recording.voltage import KNOWN_VALUES, input_kind, known_values, supply_voltage
from tribology import ComposedModel, CoulombViscous, DCMotor, RotorModel
from tribology.errors import FitError

STRUCTURAL = ("kt", "R", "J")  # two of these must be known
METADATA_KEY = {name: key for key, (name, _) in KNOWN_VALUES.items()}
EQUATION = "tau = kt/R*(V - kt*qd), ke = kt (SI); J*qdd = tau - Dv*qd - Dc*sign(qd)"


@dataclass
class ElectricalSetup:
    """How one motor's voltage recordings are fitted."""

    model: RotorModel
    free: list[str]
    fixed: dict[str, float]
    initial: dict[str, float]
    inputs: list[str]
    supply_voltage: float | None
    notes: list[str] = field(default_factory=list)


def dc_motor_model() -> ComposedModel:
    return ComposedModel([DCMotor()])


def model_for(model_name: str) -> RotorModel:
    """The rotor model a fit result or report names (``coulomb_viscous`` or ``coulomb_viscous+dc_motor``)."""
    return dc_motor_model() if "dc_motor" in model_name.split("+") else CoulombViscous()


def _known(recordings: Sequence[Recording], motor: str) -> dict[str, float]:
    known: dict[str, float] = {}
    for rec in recordings:
        for name, value in known_values(rec.meta, rec.label).items():
            if name in known and not math.isclose(known[name], value, rel_tol=1e-9):
                raise FitError(
                    f"motor {motor}: recordings disagree on {METADATA_KEY[name]} ({known[name]:g} and {value:g}); "
                    "fix the metadata or fit them separately"
                )
            known[name] = value
    return known


def _equation_error(recordings: Sequence[Recording]) -> tuple[float, float, float] | None:
    """Least squares V = a*qdd + b*qd + c*sign(qd) on moving samples: a = R*J/kt, b = R*Dv/kt + kt, c = R*Dc/kt."""
    return equation_error_coefficients(recordings)


def _initial(
    model: RotorModel, known: Mapping[str, float], coef: tuple[float, float, float] | None
) -> dict[str, float]:
    """Starting values: the known ones, the rest from the equation-error coefficients (else nominal)."""
    start = model.nominal()
    start.update(known)
    if coef is not None and coef[0] > 0:
        a, b, c = coef
        kt, R, J = start["kt"], start["R"], start["J"]
        if "kt" in known and "R" in known:
            J = a * kt / R
        elif "kt" in known and "J" in known:
            R = a * kt / J
        else:
            kt = R * J / a
        guess = {"kt": kt, "R": R, "J": J, "Dv": (b - kt) * kt / R, "Dc": c * kt / R}
        for name, value in guess.items():
            if name in known:
                continue
            prm = model.parameter(name)
            lo = prm.lower * 10 if prm.lower > 0 else 0.0
            start[name] = float(np.clip(value, lo, prm.upper)) if math.isfinite(value) else prm.nominal
        if start["Dv"] <= model.parameter("Dv").lower * 10:
            start["Dv"] = 0.1 * start["kt"] ** 2 / start["R"]  # damping mostly electrical: start Dv at a tenth of it
    return start


def electrical_setup(recordings: Sequence[Recording], motor: str = "1") -> ElectricalSetup | None:
    """The DC-motor fit for one motor's voltage/duty recordings, or None for torque-commanded ones.

    Raises FitError (one line) for recordings mixing torque and voltage commands, known values that
    disagree between recordings, or fewer than two of kt, R, J known (the keys to add are named).
    """
    for r in recordings:  # a servo's closed loop or a rig's known load: not fitted yet (fit and diagnosis alike)
        reason = closed_loop_reason(r.meta, r.label)
        if reason:
            raise FitError(reason)
    kinds = [input_kind(r.meta, r.label) for r in recordings]
    if all(k == "torque" for k in kinds):
        return None
    if any(k == "torque" for k in kinds):
        raise FitError(
            f"motor {motor}: recordings mix torque commands and voltage/duty commands (metadata input); "
            "fit them separately"
        )
    known = _known(recordings, motor)
    have = [n for n in STRUCTURAL if n in known]
    if len(have) < 2:
        need = ", ".join(
            f"{METADATA_KEY[n]} [{KNOWN_VALUES[METADATA_KEY[n]][1]}]" for n in STRUCTURAL if n not in known
        )
        raise FitError(
            f"motor {motor}: cannot separate kt, R and J from velocity under a voltage command (only kt/(R J), "
            f"(kt^2/R + Dv)/J and Dc/J are identifiable); add "
            f"{'two' if not have else 'one'} of {need} to the recording's metadata"
            + (f" (known: {METADATA_KEY[have[0]]})" if have else "")
        )
    model = dc_motor_model()
    for name, value in known.items():
        try:
            model.parameter(name).check(value)
        except ValueError as exc:
            raise FitError(f"motor {motor}: metadata {METADATA_KEY[name]}: {exc}") from None
    free = [n for n in model.parameter_names() if n not in known]
    supplies = {supply_voltage(r.meta, r.label) for r in recordings} - {None}
    return ElectricalSetup(
        model=model,
        free=free,
        fixed=dict(known),
        initial=_initial(model, known, _equation_error(recordings)),
        inputs=sorted(set(kinds)),
        supply_voltage=max(supplies) if supplies else None,
    )


def breakaway_torque(breakaway: dict, kt: float, R: float) -> dict:
    """Breakaway read off a voltage command, in N m: at rest there is no back-EMF, so tau = kt/R*V."""
    out = {k: v for k, v in breakaway.items()}
    g = kt / R
    for d in ("pos", "neg"):
        b = dict(breakaway[d])
        b["voltage"] = b.get("tau")
        b["tau"] = None if b.get("tau") is None else b["tau"] * g
        if b.get("tau_spread") is not None:
            b["tau_spread"] = b["tau_spread"] * g
        b["events"] = [{**e, "voltage": e["tau"], "tau": e["tau"] * g} for e in b.get("events", [])]
        out[d] = b
    return out


def electrical_summary(result: FitResult, setup: ElectricalSetup) -> dict[str, Any]:
    """The report's ``electrical`` block: the equation, the input, which values were fixed, the derived terms."""
    v = result.values()
    kt, R = v["kt"], v["R"]
    return {
        "model": "dc_motor",
        "equation": EQUATION,
        "input": setup.inputs[0] if len(setup.inputs) == 1 else setup.inputs,
        "command_units": "V",
        "supply_voltage": setup.supply_voltage,
        "fixed_from_metadata": {METADATA_KEY.get(n, n): val for n, val in setup.fixed.items()},
        "fitted": list(setup.free),
        "back_emf_damping": kt * kt / R,
        "torque_per_volt": kt / R,
        "stall_torque": None if setup.supply_voltage is None else kt / R * setup.supply_voltage,
        "no_load_speed": None
        if setup.supply_voltage is None
        else max(kt / R * setup.supply_voltage - v["Dc"], 0.0) / (v["Dv"] + kt * kt / R),
    }


def electrical_line(summary: Mapping[str, Any]) -> str:
    """One table line stating the electrical model."""
    fixed = ", ".join(f"{k} {val:.4g}" for k, val in summary["fixed_from_metadata"].items()) or "none"
    supply = summary.get("supply_voltage")
    extra = (
        f"; at {supply:g} V: stall {summary['stall_torque']:.4g} N m, no-load {summary['no_load_speed']:.4g} rad/s"
        if supply
        else ""
    )
    return (
        f"  electrical: {summary['equation']} (input {summary['input']}, command in V); fixed from metadata: {fixed}; "
        f"back-EMF damping kt^2/R {summary['back_emf_damping']:.4g} N m s/rad{extra}"
    )
