"""Motor recordings: the in-memory type and the file formats (CSV, MCAP, foreign CAN logs); robot recordings
(a whole balancing robot per control step: :mod:`sysid.recording.robot`)."""

from sysid.recording.base import Recording
from sysid.recording.load import load_recordings

# robot recordings, imported on first use (the robot reader loads pandas and the MCAP reader)
_ROBOT = {
    "RobotRecording": "sysid.recording.robot",
    "RobotMcapRecorder": "sysid.recording.robot",
    "load_robot_recording": "sysid.recording.robot",
    "is_robot_recording": "sysid.recording.robot",
    "read_robot_csv": "sysid.recording.robot",
    "write_robot_csv": "sysid.recording.robot",
    "read_robot_mcap": "sysid.recording.robot",
    "write_robot_mcap": "sysid.recording.robot",
    "ColumnMap": "sysid.recording.robot_columns",
}

__all__ = ["Recording", "load_recordings", *_ROBOT]


def __getattr__(name: str):
    if name in _ROBOT:
        import importlib

        return getattr(importlib.import_module(_ROBOT[name]), name)
    raise AttributeError(f"module 'sysid.recording' has no attribute {name!r}")
