"""Load recordings from any supported file into :class:`~sysid.recording.Recording` objects."""

from __future__ import annotations

from pathlib import Path

from sysid.errors import RecordingError
from sysid.recording.base import Recording

CAN_LOG_SUFFIXES = (".asc", ".blf", ".log", ".trc")


def load_recordings(paths: str | Path | list[str | Path]) -> list[Recording]:
    """Read CSV, MCAP or foreign python-can logs; one Recording per motor per file."""
    if isinstance(paths, (str, Path)):
        paths = [paths]
    out: list[Recording] = []
    for raw in paths:
        path = Path(raw)
        suffix = path.suffix.lower()
        if not path.exists():
            raise RecordingError(f"{path}: no such file")
        if suffix == ".csv":
            from sysid.recording.csv_file import read_csv

            out.extend(read_csv(path))
        elif suffix == ".mcap":
            from sysid.recording.mcap_file import read_mcap

            out.extend(r.prefer_device_time() for r in read_mcap(path))
        elif suffix in CAN_LOG_SUFFIXES:
            from sysid.recording.can_log import import_can_log

            out.extend(r.prefer_device_time() for r in import_can_log(path))
        else:
            raise RecordingError(
                f"{path}: unknown recording type {suffix or '(no suffix)'}; expected .csv, .mcap or "
                + ", ".join(CAN_LOG_SUFFIXES)
            )
    return out
