"""Voltage- and duty-commanded recordings (brushed gear motors on a PWM driver).

Metadata ``input`` says what the command column holds: ``torque`` (the default, N m),
``duty`` (PWM duty in [-1, 1]; needs ``supply_voltage`` [V]) or ``voltage`` (terminal
voltage [V]; ``supply_voltage`` optional, then checked against); ``servo`` is a
position-controlled servo (goal position, :mod:`sysid.recording.servo`). The command column is
``duty`` / ``voltage`` or ``tau_cmd``. After loading, ``Recording.tau_cmd`` holds the
terminal voltage [V] for both (``duty * supply_voltage``; the recorded duty is kept in
``Recording.duty``): every consumer replays ``tau_cmd`` through the model's command path,
which for a ``dc_motor`` model turns volts into torque. Known electrical and mechanical
values to hold fixed in the fit: ``torque_constant`` [N m/A], ``resistance`` [ohm],
``inertia`` [kg m^2] (output shaft).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from tribology.errors import RecordingError

INPUTS = ("torque", "duty", "voltage", "servo")
VOLTAGE_INPUTS = ("duty", "voltage", "servo")  # tau_cmd holds volts (servo: rebuilt, sysid.recording.servo)
COMMAND_COLUMNS = ("duty", "voltage")
DUTY_LIMIT = 1.05  # |duty| above this is no PWM duty (percent? 0..255?)
VOLTAGE_MAX = 1000.0  # V; without a supply voltage, a larger command is in mV (or not volts at all)
# metadata key -> (model parameter, units): values known from a datasheet or the rig, held fixed in the fit
KNOWN_VALUES = {"torque_constant": ("kt", "N m/A"), "resistance": ("R", "ohm"), "inertia": ("J", "kg m^2")}


def input_kind(meta: Mapping[str, Any], where: str) -> str:
    """The declared command input (``torque`` when the metadata says nothing)."""
    kind = meta.get("input", "torque")
    if not isinstance(kind, str) or kind.strip().lower() not in INPUTS:
        raise RecordingError(f"{where}: metadata input is {kind!r}; expected one of {', '.join(INPUTS)}")
    return kind.strip().lower()


def is_voltage_input(meta: Mapping[str, Any]) -> bool:
    """True for duty/voltage recordings (``tau_cmd`` holds volts); no error for a bad ``input`` (validate names it)."""
    kind = meta.get("input")
    return isinstance(kind, str) and kind.strip().lower() in VOLTAGE_INPUTS


def _number(meta: Mapping[str, Any], key: str, where: str, units: str) -> float:
    v = meta[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise RecordingError(f"{where}: metadata {key} is {v!r}; expected a positive number in {units}")
    return float(v)


def supply_voltage(meta: Mapping[str, Any], where: str) -> float | None:
    """``supply_voltage`` [V]; required for ``input: duty``."""
    if "supply_voltage" not in meta:
        if input_kind(meta, where) == "duty":
            raise RecordingError(
                f"{where}: input: duty needs metadata supply_voltage (the driver's supply in V) to turn duty into volts"
            )
        return None
    return _number(meta, "supply_voltage", where, "V")


def known_values(meta: Mapping[str, Any], where: str) -> dict[str, float]:
    """Known model parameters from the metadata (``torque_constant`` -> kt, ``resistance`` -> R, ``inertia`` -> J)."""
    return {name: _number(meta, key, where, units) for key, (name, units) in KNOWN_VALUES.items() if key in meta}


def command_column(columns: Sequence[str], meta: Mapping[str, Any], where: str) -> str:
    """The CSV column holding the command: ``duty``/``voltage`` for those inputs if present, else ``tau_cmd``."""
    kind = input_kind(meta, where)
    if kind == "servo":  # the goal position; tau_cmd is rebuilt from it (sysid.recording.servo)
        return "goal_position"
    named = [c for c in COMMAND_COLUMNS if c in columns]
    if kind == "torque":
        if named:
            raise RecordingError(
                f"{where}: column {named[0]} but no metadata input: {named[0]}; add '# input: {named[0]}'"
                + (" and '# supply_voltage: V'" if named[0] == "duty" else "")
            )
        return "tau_cmd"
    wrong = [c for c in named if c != kind]
    if wrong:
        raise RecordingError(f"{where}: column {wrong[0]} does not match metadata input: {kind}")
    if kind in columns and "tau_cmd" in columns:
        raise RecordingError(f"{where}: both {kind} and tau_cmd columns; give the command in one of them")
    return kind if kind in columns else "tau_cmd"


def to_volts(
    u: np.ndarray, meta: dict[str, Any], where: str, sample: Callable[[int], str]
) -> tuple[np.ndarray, np.ndarray | None]:
    """(terminal voltage [V], duty or None) from the command column; torque commands pass through unchanged.

    Records ``meta["command_units"]`` (``V`` or ``N m``) and, for duty, the supply used.
    """
    kind = input_kind(meta, where)
    u = np.asarray(u, dtype=float)
    if kind == "torque":
        return u, None
    if kind == "servo":
        raise RecordingError(f"{where}: a servo recording's command is rebuilt by sysid.recording.servo, not to_volts")
    supply = supply_voltage(meta, where)
    meta["command_units"] = "V"
    if kind == "voltage":
        return u, None
    finite = np.isfinite(u)
    over = np.flatnonzero(finite & (np.abs(u) > DUTY_LIMIT))
    if over.size:
        k = int(over[0])
        raise RecordingError(
            f"{where}: duty is {u[k]:g} at {sample(k)}, outside [-{DUTY_LIMIT:g}, {DUTY_LIMIT:g}] "
            "(duty in percent or in timer counts? give it as a fraction of the supply)"
        )
    return u * supply, u


def check_voltage(v: np.ndarray, meta: Mapping[str, Any], where: str, sample: Callable[[int], str]) -> None:
    """The voltage command within the supply (5 % margin), or below 1 kV when the supply is not given."""
    supply = supply_voltage(meta, where)
    limit = DUTY_LIMIT * supply if supply is not None else VOLTAGE_MAX
    k = int(np.argmax(np.abs(v)))
    if abs(v[k]) > limit:
        cause = f"beyond the supply_voltage {supply:g} V" if supply is not None else f"beyond {VOLTAGE_MAX:g} V"
        raise RecordingError(
            f"{where}: |tau_cmd| (voltage) reaches {abs(v[k]):g} V at {sample(k)}, {cause} "
            "(command in mV, a duty with input: voltage, or a wrong supply_voltage?)"
        )


def voltage_warnings(v: np.ndarray, meta: Mapping[str, Any], where: str) -> list[str]:
    supply = supply_voltage(meta, where)
    if supply is None:
        return []
    sat = int(np.count_nonzero(np.abs(v) >= 0.995 * supply))
    return [f"{where}: {sat} command sample(s) at the {supply:g} V supply (duty saturated)"] if sat else []
