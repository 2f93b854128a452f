"""Servo logs in the JSON layout of Rhoban's BAM recorder (``bam/dynamixel/record.py``, ``bam/feetech/record.py``).

One JSON object per run: metadata ``mass`` [kg], ``length`` [m] (the pendulum: a point mass at
that length; ``arm_mass`` [kg] optional, a uniform rod; this project adds ``arm_inertia`` and
``added_inertia`` [kg m^2] when the rig has them, :class:`tribology.rig.BenchRig`), ``kp``
(firmware P gain), ``vin`` [V] (supply), ``motor`` (servo family: mx64, mx106, xl320, sts3215, xm430, xc330m288t,
xl330: :data:`tribology.servo.SERVO_FAMILIES`),
``trajectory`` (name), any other keys (``id``, ``baudrate``, ``dt``, ...) kept in
``meta["bam"]``; and ``entries``, one per host loop iteration: ``timestamp`` [s], ``position``
[rad] (wrapped to one turn, 0 = arm hanging down), ``goal_position`` [rad], ``torque_enable``
(bool), and as the servo reports them ``speed`` [rad/s], ``load`` (register units, not read),
``input_volts`` [V], ``temp`` [degC]. Without ``speed`` the velocity is derived from the
positions (:func:`sysid.recording.encoder.derive_velocity`).

The reader gives one :class:`~sysid.recording.Recording` with ``input: servo`` (docs/recording-format.md,
"Servo logs"); the writer turns such a recording back into this layout.
"""

from __future__ import annotations

import gzip
import json
import math
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from sysid.provenance import sha256_file
from sysid.recording.base import Recording
from sysid.recording.encoder import derive_velocity, velocity_window
from sysid.recording.servo import rig_from_meta, servo_columns, servo_input
from sysid.recording.text_file import read_json
from tribology.errors import RecordingError
from tribology.servo import servo_family

REQUIRED_META = ("mass", "length", "kp", "motor", "entries")
RIG_KEYS = ("mass", "length", "arm_mass", "arm_inertia", "added_inertia")  # the last two: this project's additions
REQUIRED_ENTRY = ("timestamp", "position", "goal_position", "torque_enable")
OPTIONAL_ENTRY = {"speed": "qd", "input_volts": "supply_v", "temp": "temp_c"}
READ = ("vin", "trajectory")
# this project's keys, kept at top level (firmware_hz: the emulator's control rate, which the servo fit replays)
PASSED_THROUGH = ("synthetic", "truth", "seed", "generator", "effects", "firmware_hz")


def _number(value: Any, what: str, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise RecordingError(f"{where}: {what} is {value!r}; expected a finite number")
    return float(value)


def _column(entries: list, key: str, where: str, flag: bool = False) -> np.ndarray:
    out = np.empty(len(entries))
    for k, e in enumerate(entries):
        v = e[key]
        if flag:
            if not isinstance(v, bool) and v not in (0, 1):
                raise RecordingError(f"{where}: entry {k} {key} is {v!r}; expected true or false")
            out[k] = float(v)
        else:
            out[k] = _number(v, f"entry {k} {key}", where)
    return out


def _log_data(path: Path) -> Any:
    """The parsed JSON of a ``.json`` or gzip-compressed ``.json.gz`` servo log; one-line RecordingError."""
    not_json = "not valid JSON ({msg} at line {lineno} column {colno})"
    if not path.name.lower().endswith(".gz"):
        return read_json(path, "not a UTF-8 JSON file", not_json)
    try:
        raw = gzip.decompress(path.read_bytes())
    except (OSError, EOFError, zlib.error) as exc:
        raise RecordingError(f"{path}: not a readable gzip file ({exc})") from None
    try:
        return json.loads(raw.decode("utf-8-sig"))
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a UTF-8 JSON file once decompressed") from None
    except json.JSONDecodeError as exc:
        raise RecordingError(f"{path}: " + not_json.format(msg=exc.msg, lineno=exc.lineno, colno=exc.colno)) from None


MOVING_SPAN = 0.05  # rad: an angle span under torque beyond which the servo is driven (29 counts of 4096)


def _check_metadata_against_samples(meta: dict[str, Any], q: np.ndarray, enable: np.ndarray, where: str) -> None:
    """One-line RecordingError where ``kp`` or ``vin`` contradicts the samples (no drive, yet the servo moves)."""
    driven = enable > 0.5
    span = float(np.ptp(q[driven])) if driven.any() else 0.0
    vin = float(meta["supply_voltage"])
    if not vin > 0.0:
        raise RecordingError(
            f"{where}: vin is {vin:g} V, but a servo needs its supply voltage (the arm spans {span:.3g} rad under "
            "torque); give the supply in V"
        )
    kp = float(meta["servo"]["kp"])
    if kp == 0.0 and span > MOVING_SPAN:
        raise RecordingError(
            f"{where}: kp is 0, but the arm spans {span:.3g} rad with torque enabled: a zero P gain applies no "
            "duty; give the firmware P gain the log was recorded with (the register value)"
        )


def read_bam_json(path: str | Path) -> list[Recording]:
    """The servo recording of one BAM JSON log (``.json`` or ``.json.gz``); one-line RecordingError if malformed."""
    path = Path(path)
    where = str(path)
    if path.is_dir():
        raise RecordingError(f"{where}: is a directory, expected a JSON servo log")
    data = _log_data(path)
    if not isinstance(data, dict):
        raise RecordingError(f"{where}: expected a JSON object with the servo log's metadata and entries")
    missing = [k for k in REQUIRED_META if k not in data]
    if missing:
        raise RecordingError(
            f"{where}: servo log lacks key(s) {', '.join(missing)} (a BAM log has mass, length, kp, vin, motor, "
            "trajectory, entries)"
        )
    try:
        family = servo_family(data["motor"]).name
    except ValueError as exc:
        raise RecordingError(f"{where}: motor: {exc}") from None
    entries = data["entries"]
    if not isinstance(entries, list) or not entries:
        raise RecordingError(f"{where}: entries is {'empty' if entries == [] else type(entries).__name__}; no samples")
    for k, e in enumerate(entries):
        if not isinstance(e, dict):
            raise RecordingError(f"{where}: entry {k} is not a JSON object")
        lacks = [key for key in REQUIRED_ENTRY if key not in e]
        if lacks:
            raise RecordingError(f"{where}: entry {k} lacks {', '.join(lacks)}")
    rig = {"kind": "pendulum", **{k: _number(data[k], k, where) for k in RIG_KEYS if k in data}}
    vin = _number(data["vin"], "vin", where) if "vin" in data else servo_family(family).supply_voltage
    meta: dict[str, Any] = {
        "format": "bam-json",
        "input": "servo",
        "servo": {"family": family, "kp": _number(data["kp"], "kp", where)},
        "supply_voltage": vin,
        "rig": rig,
        "trajectory": data.get("trajectory"),
        "bam": {k: v for k, v in data.items() if k not in {*REQUIRED_META, *RIG_KEYS, *READ, *PASSED_THROUGH}},
        **{k: data[k] for k in PASSED_THROUGH if k in data},
    }
    rig_from_meta(meta, where)
    servo_input(meta, where)
    t = _column(entries, "timestamp", where)
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        k = int(back[0]) + 1
        what = "repeats" if t[k] == t[k - 1] else "goes backwards"
        raise RecordingError(f"{where}: timestamp {what} at entry {k} ({t[k]:.6g} s after {t[k - 1]:.6g} s)")
    position = _column(entries, "position", where)
    q = np.unwrap(position)
    if np.any(q != position):
        meta["unwrapped"] = True  # positions crossed +-pi: unwrapped to a continuous angle
    cols = {"goal": _column(entries, "goal_position", where), "enable": _column(entries, "torque_enable", where, True)}
    _check_metadata_against_samples(meta, q, cols["enable"], where)
    opt = {}
    for key, name in OPTIONAL_ENTRY.items():
        present = [key in e for e in entries]
        if any(present) and not all(present):
            raise RecordingError(f"{where}: entry {present.index(False)} lacks {key} (other entries have it)")
        if all(present):
            opt[name] = _column(entries, key, where)
    if "qd" in opt:
        qd = opt["qd"]
    else:
        if t.size < 3:
            raise RecordingError(f"{where}: {t.size} entries without speed: too few to derive the velocity")
        qd = derive_velocity(t, q, velocity_window(meta, float(np.median(np.diff(t))), where))
        meta["velocity_from"] = "position"

    def sample(k: int) -> str:
        return f"entry {k}"

    fields = servo_columns(t, q, qd, cols["goal"], cols["enable"], opt.get("supply_v"), meta, where, sample)
    motor = str(data["id"]) if isinstance(data.get("id"), (int, str)) and not isinstance(data.get("id"), bool) else "1"
    return [
        Recording(
            t=t,
            q=q,
            qd=qd,
            temp_c=opt.get("temp_c"),
            motor=motor,
            meta=meta,
            source=where,
            sha256=sha256_file(path),
            **fields,
        )
    ]


def bam_log(rec: Recording, load: np.ndarray | None = None) -> dict[str, Any]:
    """A servo recording (``input: servo``) as a BAM JSON object; ``load`` the register values per sample."""
    where = rec.label
    servo = servo_input(rec.meta, where)
    rig = rig_from_meta(rec.meta, where)
    if rig.kind != "pendulum" or rec.goal_position is None or rec.torque_enable is None:
        raise RecordingError(f"{where}: a BAM log needs a servo recording on a pendulum rig")
    supply = rec.supply_v if rec.supply_v is not None else np.full(rec.n, float(rec.meta["supply_voltage"]))
    out: dict[str, Any] = {
        "mass": rig.mass,
        "length": rig.length,
        **{k: getattr(rig, k) for k in RIG_KEYS[2:] if getattr(rig, k)},
        "kp": servo.kp,
        "vin": float(rec.meta.get("supply_voltage", servo.spec.supply_voltage)),
        "motor": servo.family,
        "trajectory": rec.meta.get("trajectory"),
        **{k: rec.meta[k] for k in PASSED_THROUGH if k in rec.meta},
    }
    wrapped = (rec.q + math.pi) % (2.0 * math.pi) - math.pi  # the servo reports one turn
    entries = []
    for k in range(rec.n):
        e: dict[str, Any] = {"position": float(wrapped[k]), "speed": float(rec.qd[k])}
        if load is not None:
            e["load"] = int(load[k])
        e["input_volts"] = float(supply[k])
        if rec.temp_c is not None:
            e["temp"] = float(rec.temp_c[k])
        e["timestamp"] = float(rec.t[k])
        e["goal_position"] = float(rec.goal_position[k])
        e["torque_enable"] = bool(rec.torque_enable[k] > 0.5)
        entries.append(e)
    out["entries"] = entries
    return out


def write_bam_json(path: str | Path, rec: Recording, load: np.ndarray | None = None) -> Path:
    """Write ``rec`` as a BAM JSON servo log (floats in their shortest exact form)."""
    path = Path(path)
    path.write_text(json.dumps(bam_log(rec, load)))
    return path
