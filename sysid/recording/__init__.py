"""Motor recordings: the in-memory type and the file formats (CSV, MCAP, foreign CAN logs, servo logs).

Whole-robot balancing recordings live with the rest of robot-level identification, in :mod:`robot_sysid.recording`.
"""

from sysid.recording.base import Recording
from sysid.recording.load import load_recordings

__all__ = ["Recording", "load_recordings"]
