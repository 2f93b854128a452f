"""Servo recordings (``input: servo``) and the bench rig in a recording's metadata.

A position-controlled servo logs its goal position, torque-enable flag and supply voltage per
sample, and one firmware P gain per file. Metadata:

- ``input: servo``; ``servo``: ``{"family": "mx64", "kp": 32, "kd_duty": 0.0, "torque_off": "coast"}``
  (family from :data:`tribology.servo.SERVO_FAMILIES`; ``kp`` the firmware register value;
  ``kd_duty`` [duty s/rad] and ``torque_off`` optional);
- ``supply_voltage`` [V]: the nominal supply (per-sample ``supply_v`` overrides it where logged);
- ``rig``: ``{"kind": "pendulum", "mass": 0.5, "length": 0.15, ...}`` (:class:`tribology.rig.BenchRig`;
  optional, any input kind; default a free wheel).

On reading, ``tau_cmd`` becomes the voltage the firmware applied, rebuilt from the measured
angle and velocity (:meth:`tribology.servo.ServoInput.voltage`), so every later stage sees a
voltage-commanded recording plus the servo's own columns.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from tribology.errors import RecordingError
from tribology.rig import BenchRig
from tribology.servo import ServoInput, servo_family

SERVO_KEYS = ("family", "kp", "kd_duty", "torque_off")


def servo_input(meta: Mapping[str, Any], where: str) -> ServoInput:
    """The servo's input path from ``meta["servo"]``; one-line RecordingError for a missing or bad value."""
    raw = meta.get("servo")
    if not isinstance(raw, Mapping):
        raise RecordingError(
            f'{where}: input: servo needs metadata servo: {{"family": ..., "kp": ...}} (found {raw!r})'
        )
    extra = sorted(set(raw) - set(SERVO_KEYS))
    if extra:
        raise RecordingError(f"{where}: metadata servo has unknown key(s) {', '.join(extra)}")
    for key in ("family", "kp"):
        if key not in raw:
            raise RecordingError(f"{where}: metadata servo lacks {key!r}")
    try:
        servo_family(raw["family"])
    except ValueError as exc:
        raise RecordingError(f"{where}: {exc}") from None
    for key in ("kp", "kd_duty"):
        v = raw.get(key, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise RecordingError(f"{where}: metadata servo {key} is {v!r}; expected a non-negative number")
    try:
        return ServoInput(str(raw["family"]), float(raw["kp"]), float(raw.get("kd_duty", 0.0)), raw.get("torque_off"))
    except ValueError as exc:
        raise RecordingError(f"{where}: metadata servo: {exc}") from None


def rig_from_meta(meta: Mapping[str, Any], where: str) -> BenchRig:
    """The rig in ``meta["rig"]`` (a free wheel when absent); one-line RecordingError for a bad description."""
    if "rig" not in meta:
        return BenchRig()
    try:
        return BenchRig.from_json(meta["rig"])
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"{where}: metadata {exc}") from None


def servo_columns(
    t: np.ndarray,
    q: np.ndarray,
    qd: np.ndarray,
    goal: np.ndarray,
    enable: np.ndarray,
    supply: np.ndarray | None,
    meta: dict[str, Any],
    where: str,
    sample: Callable[[int], str],
) -> dict[str, np.ndarray]:
    """Checked servo columns and ``tau_cmd`` [V] rebuilt by the firmware model; records ``command_units``."""
    servo = servo_input(meta, where)
    rig_from_meta(meta, where)
    enable = np.asarray(enable, dtype=float)
    bad = np.flatnonzero(~np.isin(enable, (0.0, 1.0)))
    if bad.size:
        k = int(bad[0])
        raise RecordingError(f"{where}: torque_enable is {enable[k]:g} at {sample(k)}; expected true/false (1/0)")
    goal = np.asarray(goal, dtype=float)
    for name, a in (("goal_position", goal), ("q", q), ("qd", qd)):
        nonfinite = np.flatnonzero(~np.isfinite(a))
        if nonfinite.size:
            raise RecordingError(f"{where}: {name} is not finite at {sample(int(nonfinite[0]))}")
    if supply is None:
        if "supply_voltage" not in meta:
            raise RecordingError(f"{where}: a servo recording needs supply_voltage [V] (metadata) or supply_v samples")
        nominal = meta["supply_voltage"]
        if isinstance(nominal, bool) or not isinstance(nominal, (int, float)) or not nominal > 0:
            raise RecordingError(f"{where}: metadata supply_voltage is {nominal!r}; expected a positive number in V")
        supply = np.full(t.size, float(nominal))
    supply = np.asarray(supply, dtype=float)
    low = np.flatnonzero(~(supply > 0.5))
    if low.size:
        k = int(low[0])
        raise RecordingError(
            f"{where}: supply_v is {supply[k]:g} at {sample(k)}; expected the servo's supply voltage in V"
        )
    meta["command_units"] = "V"
    volts = np.asarray(servo.voltage(goal, q, qd, supply, enable > 0.5, xp=np), dtype=float)
    return {"tau_cmd": volts, "goal_position": goal, "torque_enable": enable, "supply_v": supply}


def closed_loop_reason(meta: Mapping[str, Any], where: str) -> str | None:
    """Why a servo recording or a rig with known load cannot go through the open-loop stages (or None).

    ``ballbot fit`` and ``ballbot diagnose`` take servo recordings to the closed-loop fit and diagnosis
    (:mod:`sysid.fit.servo`, :mod:`sysid.diagnosis.servo`) before they get here; the open-loop stages refuse them.
    """
    from sysid.recording.voltage import input_kind

    if input_kind(meta, where) == "servo":
        return (
            f"{where}: a servo recording (input: servo) closes its loop on the angle: it is fitted and diagnosed in "
            "closed loop (sysid.fit.servo, sysid.diagnosis.servo), not by the open-loop voltage fit"
        )
    rig = rig_from_meta(meta, where)
    if rig.kind != "wheel" or rig.inertia:
        return f"{where}: rig {rig.kind} with known inertia/gravity: the fit does not yet separate the rig's load"
    return None
