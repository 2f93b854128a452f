"""Any robot recording file: read one by its suffix, or tell one from a motor recording.

SI units, radians; formats: docs/recording-format.md, "Robot recordings".
"""

from __future__ import annotations

import csv
from collections.abc import Mapping
from pathlib import Path

from robot_sysid.recording.columns import ColumnMap
from robot_sysid.recording.csv_file import read_robot_csv
from robot_sysid.recording.mcap_file import ROBOT_METADATA, ROBOT_SCHEMA, read_robot_mcap
from robot_sysid.recording.recording import RobotRecording
from tribology.errors import RecordingError

__all__ = ["is_robot_recording", "load_robot_recording"]

TEXT_SUFFIXES = (".csv", ".txt")  # text logs: one header row, one row per control step


def load_robot_recording(path: str | Path, columns: str | Path | ColumnMap | Mapping | None = None) -> RobotRecording:
    """Read a robot recording by suffix (``.csv``, or a ``.txt`` text log, whose separator the map's ``sep`` names;
    ``.mcap``), through the column map ``columns`` if given."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in TEXT_SUFFIXES:
        return read_robot_csv(path, columns)
    if suffix == ".mcap":
        return read_robot_mcap(path, columns)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    kind = suffix or "(no suffix)"
    raise RecordingError(f"{path}: unknown robot recording type {kind}; expected .csv, .txt or .mcap")


def is_robot_recording(path: str | Path) -> bool:
    """True for a robot recording (CSV or ``.txt`` header with ``tau_cmd_0``, a ``.txt`` one also separated by
    whitespace; MCAP with the robot schema or metadata), False
    for a motor recording and for anything unreadable. Reads only the start of the file."""
    path = Path(path)
    try:
        suffix = path.suffix.lower()
        if suffix in TEXT_SUFFIXES:
            with open(path, "rb") as f:
                head = f.read(1 << 20).decode("utf-8-sig", errors="replace")
            for line in head.splitlines():
                if line.strip() and not line.startswith("#"):
                    cells = [c.strip() for c in next(csv.reader([line]))]
                    return "tau_cmd_0" in cells or (suffix == ".txt" and "tau_cmd_0" in line.split())
            return False
        if suffix == ".mcap":
            from mcap.records import Channel, Message, Metadata, Schema
            from mcap.stream_reader import StreamReader

            with open(path, "rb") as f:
                for k, rec in enumerate(StreamReader(f, validate_crcs=False).records):
                    if isinstance(rec, Metadata) and rec.name == ROBOT_METADATA:
                        return True
                    if isinstance(rec, Schema) and rec.name == ROBOT_SCHEMA:
                        return True
                    if isinstance(rec, Message) or (isinstance(rec, Channel) and k > 10_000):
                        return False
            return False
    except Exception:  # unreadable, not MCAP, cut off: not a robot recording we can tell
        return False
    return False
