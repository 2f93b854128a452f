"""CSV recordings (format: docs/recording-format.md).

Columns ``t, tau_cmd, q, qd`` are required, ``tau_meas, temp_c, motor`` optional.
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

from sysid.errors import RecordingError
from sysid.provenance import sha256_file
from sysid.recording.base import OPTIONAL_COLUMNS, REQUIRED_COLUMNS, Recording


def _parse_meta(lines: list[str]) -> dict[str, Any]:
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


def read_csv(path: str | Path) -> list[Recording]:
    """Load one CSV file; one recording per motor (split on the ``motor`` column)."""
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, expected a CSV file")
    try:
        text = path.read_bytes().decode("utf-8-sig")  # a byte-order mark is not part of the first line
    except UnicodeDecodeError:
        raise RecordingError(f"{path}: not a UTF-8 text CSV file") from None
    lines = text.splitlines()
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
    missing = [c for c in REQUIRED_COLUMNS if c not in df.columns]
    if missing:
        raise RecordingError(
            f"{path}: missing column(s) {', '.join(missing)}; need {', '.join(REQUIRED_COLUMNS)} "
            f"(found {', '.join(df.columns) or 'none'})"
        )
    if len(df) == 0:
        raise RecordingError(f"{path}: header only, no samples")
    if len(df) != len(body_lines) - 1:
        raise RecordingError(
            f"{path}: {len(body_lines) - 1} data lines but {len(df)} rows parsed (a quoted field spanning lines?)"
        )
    file_lines = np.asarray(body_lines[1:], dtype=int)  # file line of each data row
    for col in [*REQUIRED_COLUMNS, *[c for c in OPTIONAL_COLUMNS if c in df.columns]]:
        values = pd.to_numeric(df[col], errors="coerce")
        bad = values.isna() & df[col].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise RecordingError(
                f"{path}: column {col} at file line {file_lines[row]} is not a number ({df[col].iloc[row]!r})"
            )
        df[col] = values
    meta = _parse_meta(header)
    digest = sha256_file(path)
    groups = [(str(meta.get("motor", "1")), df)]
    if "motor" in df.columns:
        if df["motor"].isna().any():
            row = int(np.flatnonzero(df["motor"].isna().to_numpy())[0])
            raise RecordingError(f"{path}: column motor is empty at file line {file_lines[row]} (truncated file?)")
        groups = [(str(m), g) for m, g in df.groupby(df["motor"].astype(str), sort=False)]
    recordings = []
    for motor, g in groups:
        opt = {c: g[c].to_numpy(float) for c in OPTIONAL_COLUMNS if c in g.columns}
        recordings.append(
            Recording(
                t=g["t"].to_numpy(float),
                tau_cmd=g["tau_cmd"].to_numpy(float),
                q=g["q"].to_numpy(float),
                qd=g["qd"].to_numpy(float),
                tau_meas=opt.get("tau_meas"),
                temp_c=opt.get("temp_c"),
                motor=motor,
                meta=dict(meta),
                source=str(path),
                sha256=digest,
                file_lines=file_lines[np.asarray(g.index, dtype=int)],
            )
        )
    return recordings


def write_csv(path: str | Path, recordings: list[Recording] | Recording, meta: dict[str, Any] | None = None) -> Path:
    """Write recordings to CSV (a ``motor`` column when there are several)."""
    recs = [recordings] if isinstance(recordings, Recording) else list(recordings)
    path = Path(path)
    frames = []
    for rec in recs:
        cols = {"t": rec.t, "tau_cmd": rec.tau_cmd, "q": rec.q, "qd": rec.qd}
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
