"""CSV recordings (format: docs/recording-format.md).

Columns ``t, tau_cmd, q, qd`` are required, ``tau_meas, temp_c, motor`` optional; a duty or
voltage command (:mod:`sysid.recording.voltage`), a servo's goal position and torque-enable
flag instead of ``tau_cmd`` (:mod:`sysid.recording.servo`) and encoder counts without ``qd``
(:mod:`sysid.recording.encoder`) are converted on reading.
Leading lines ``# key: value`` are metadata (e.g. ``# motor_model: rs05``); a
value that parses as JSON is stored as such.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sysid.provenance import sha256_file
from sysid.recording.base import OPTIONAL_COLUMNS, REQUIRED_COLUMNS, Recording
from sysid.recording.encoder import counts_to_state
from sysid.recording.servo import servo_columns
from sysid.recording.text_file import read_text
from sysid.recording.voltage import command_column, input_kind, to_volts
from tribology.errors import RecordingError


def parse_header_meta(lines: list[str]) -> dict[str, Any]:
    """Metadata of a CSV file's ``# key: value`` lines; a value that parses as JSON is stored as such."""
    meta: dict[str, Any] = {}
    for line in lines:
        body = line.lstrip("#").strip()
        if ":" not in body:
            continue
        key, value = body.split(":", 1)
        value = value.strip()
        try:
            meta[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            meta[key.strip()] = value
    return meta


def _source_columns(columns: list[str], meta: dict[str, Any], where: str) -> tuple[dict[str, str | None], bool]:
    """Which CSV column feeds each Recording field (qd None: derived from encoder counts), and whether q is in counts.

    The command is ``tau_cmd``, or ``duty``/``voltage`` for those inputs (sysid.recording.voltage); the angle is
    ``q`` [rad], or encoder counts in ``counts`` (no ``q`` column) or in ``q`` with ``q_units: counts``.
    """
    units = meta.get("q_units", "rad")
    if units not in ("rad", "counts"):
        raise RecordingError(f"{where}: metadata q_units is {units!r}; expected rad or counts")
    q_col = "counts" if "counts" in columns and "q" not in columns else "q"
    counts = units == "counts" or q_col == "counts"
    qd_col = "qd" if "qd" in columns or not counts else None
    return {"t": "t", "tau_cmd": command_column(columns, meta, where), "q": q_col, "qd": qd_col}, counts


def read_csv(path: str | Path) -> list[Recording]:
    """Load one CSV file; one recording per motor (split on the ``motor`` column)."""
    path = Path(path)
    df, header, body_lines = _read_table(path)
    meta = parse_header_meta(header)
    source, counts = _source_columns(list(df.columns), meta, str(path))
    needed = [source[c] for c in REQUIRED_COLUMNS if source[c] is not None]
    servo = input_kind(meta, str(path)) == "servo"  # goal_position, torque_enable (supply_v) instead of tau_cmd
    if servo:
        needed.insert(2, "torque_enable")
    missing = [c for c in needed if c not in df.columns]
    if missing and "tau_cmd_0" in df.columns:  # robot_sysid's column names: one torque per wheel
        raise RecordingError(
            f"{path} is a robot recording (tau_cmd_k, q_k, qd_k per wheel), not a motor recording: diagnose it alone "
            f"with ballbot diagnose {path}"
        )
    if missing:
        raise RecordingError(
            f"{path}: missing column(s) {', '.join(missing)}; need {', '.join(needed)} "
            f"(found {', '.join(df.columns) or 'none'})"
            + (
                "; encoder counts without qd: a counts column and metadata counts_per_rev, gear_ratio"
                if missing == ["qd"]
                else ""
            )
        )
    if len(df) == 0:
        raise RecordingError(f"{path}: header only, no samples")
    if len(df) != len(body_lines) - 1:
        raise RecordingError(
            f"{path}: {len(body_lines) - 1} data lines but {len(df)} rows parsed (a quoted field spanning lines?)"
        )
    file_lines = np.asarray(body_lines[1:], dtype=int)  # file line of each data row
    numeric = [*needed, *[c for c in OPTIONAL_COLUMNS if c in df.columns]]
    if servo and "supply_v" in df.columns:
        numeric.append("supply_v")
    for col in numeric:
        values = pd.to_numeric(df[col], errors="coerce")
        bad = values.isna() & df[col].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise RecordingError(
                f"{path}: column {col} at file line {file_lines[row]} is not a number ({df[col].iloc[row]!r})"
            )
        df[col] = values
    digest = sha256_file(path)
    groups = [(str(meta.get("motor", "1")), df)]
    if "motor" in df.columns:
        if df["motor"].isna().any():
            row = int(np.flatnonzero(df["motor"].isna().to_numpy())[0])
            raise RecordingError(f"{path}: column motor is empty at file line {file_lines[row]} (truncated file?)")
        groups = [(str(m), g) for m, g in df.groupby(df["motor"].astype(str), sort=False)]
    return [_motor_recording(g, motor, file_lines, source, counts, servo, meta, path, digest) for motor, g in groups]


def _read_table(path: Path) -> tuple[pd.DataFrame, list[str], list[int]]:
    """The CSV file's columns (names stripped), its ``#`` metadata lines and the file line of the header and of
    each data row; raises for an empty file, a file pandas cannot parse and a repeated column name."""
    lines = read_text(path, "CSV").splitlines()
    header = [ln for ln in lines if ln.startswith("#")]
    body_lines = [i + 1 for i, ln in enumerate(lines) if ln.strip() and not ln.startswith("#")]
    body = "\n".join(lines[i - 1] for i in body_lines)
    if not body.strip():
        raise RecordingError(f"{path}: empty file (no header, no samples)")
    try:
        df = pd.read_csv(io.StringIO(body), skipinitialspace=True)
    except (pd.errors.ParserError, ValueError) as exc:
        raise RecordingError(f"{path}: cannot parse CSV ({str(exc).splitlines()[0]})") from None
    try:
        names = [c.strip() for c in next(csv.reader([lines[body_lines[0] - 1]]))]  # pandas renames repeats "qd.1"
    except csv.Error as exc:
        raise RecordingError(f"{path}: cannot parse the CSV header ({exc})") from None
    repeated = sorted({c for c in names if c and names.count(c) > 1})  # empty names: trailing commas
    if repeated:
        raise RecordingError(f"{path}: column(s) {', '.join(repeated)} appear more than once in the header")
    if not isinstance(df.index, pd.RangeIndex):  # the data rows have one field more than the header
        if lines[body_lines[1] - 1].rstrip().endswith(",") if len(body_lines) > 1 else False:
            df = pd.read_csv(io.StringIO(body), skipinitialspace=True, index_col=False)  # a trailing comma
        else:
            df = df.reset_index(drop=True)  # a leading row counter or time stamp: pandas made it the index
    df.columns = [str(c).strip() for c in df.columns]
    return df, header, body_lines


def _motor_recording(
    g: pd.DataFrame,
    motor: str,
    file_lines: np.ndarray,
    source: dict[str, str | None],
    counts: bool,
    servo: bool,
    meta: dict[str, Any],
    path: Path,
    digest: str,
) -> Recording:
    """The recording of one motor's rows ``g`` (``file_lines``: the file line of each row of the file; ``source``:
    the column of each field, ``counts``: q in encoder counts, ``servo``: a servo's goal instead of a command).
    Counts, a servo's goal and a duty/voltage command are converted to radians and volts."""
    lines = file_lines[np.asarray(g.index, dtype=int)]
    opt = {c: g[c].to_numpy(float) for c in OPTIONAL_COLUMNS if c in g.columns}
    where, g_meta = f"{path} (motor {motor})", dict(meta)

    def sample(k: int) -> str:
        return f"sample {k} (file line {int(lines[k])})"

    t = g["t"].to_numpy(float)
    q = g[source["q"]].to_numpy(float)
    qd = g[source["qd"]].to_numpy(float) if source["qd"] else None
    if counts:  # encoder counts -> output-shaft radians, qd derived when the file has none
        q, qd = counts_to_state(t, q, g_meta, where, sample, qd)
    extras: dict[str, np.ndarray] = {}
    if servo:  # tau_cmd: the voltage the firmware applied, rebuilt from goal, q, qd
        supply = g["supply_v"].to_numpy(float) if "supply_v" in g.columns else None
        goal, enable = g["goal_position"].to_numpy(float), g["torque_enable"].to_numpy(float)
        extras = servo_columns(t, q, qd, goal, enable, supply, g_meta, where, sample)
        tau_cmd, duty = extras.pop("tau_cmd"), None
    else:
        tau_cmd, duty = to_volts(g[source["tau_cmd"]].to_numpy(float), g_meta, where, sample)  # volts for duty
    return Recording(
        t=t,
        tau_cmd=tau_cmd,
        q=q,
        qd=qd,
        duty=duty,
        tau_meas=opt.get("tau_meas"),
        temp_c=opt.get("temp_c"),
        motor=motor,
        meta=g_meta,
        source=str(path),
        sha256=digest,
        file_lines=lines,
        **extras,
    )


def write_csv(path: str | Path, recordings: list[Recording] | Recording, meta: dict[str, Any] | None = None) -> Path:
    """Write recordings to CSV (a ``motor`` column when there are several)."""
    recs = [recordings] if isinstance(recordings, Recording) else list(recordings)
    path = Path(path)
    frames = []
    for rec in recs:
        cols = {"t": rec.t, "tau_cmd": rec.tau_cmd, "q": rec.q, "qd": rec.qd}
        if rec.duty is not None:  # input: duty: write the duty as recorded (reading multiplies by supply_voltage)
            cols = {"t": rec.t, "duty": rec.duty, "q": rec.q, "qd": rec.qd}
        if rec.goal_position is not None:  # input: servo: the goal and flag (reading rebuilds tau_cmd)
            cols = {"t": rec.t, "goal_position": rec.goal_position, "torque_enable": rec.torque_enable}
            cols.update({"q": rec.q, "qd": rec.qd})
            if rec.supply_v is not None:
                cols["supply_v"] = rec.supply_v
        if rec.tau_meas is not None:
            cols["tau_meas"] = rec.tau_meas
        if rec.temp_c is not None:
            cols["temp_c"] = rec.temp_c
        frame = pd.DataFrame(cols)
        if len(recs) > 1:
            frame.insert(0, "motor", rec.motor)
        frames.append(frame)
    header_meta = dict(meta if meta is not None else recs[0].meta)
    if len(recs) == 1:
        header_meta.setdefault("motor", recs[0].motor)
    with open(path, "w") as f:
        for key, value in header_meta.items():
            f.write(f"# {key}: {json.dumps(value, sort_keys=True)}\n")
        pd.concat(frames).to_csv(f, index=False, float_format="%.9g")
    return path
