"""Motor recordings: the in-memory type and the file formats (CSV, MCAP, foreign CAN logs)."""

from sysid.recording.base import Recording
from sysid.recording.load import load_recordings

__all__ = ["Recording", "load_recordings"]
