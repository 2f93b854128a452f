"""Whole-robot balancing recordings: one row per control step (orientation, gyro, wheel states and torques).

``files`` is the in-memory type (:class:`RobotRecording`) and its CSV and MCAP formats; ``columns`` maps a
foreign log's columns, units and frames onto it (:class:`ColumnMap`). Imported on first use: the readers load
pandas and the MCAP reader.
"""

_EXPORTS = {
    "RobotRecording": "robot_sysid.recording.files",
    "RobotMcapRecorder": "robot_sysid.recording.files",
    "load_robot_recording": "robot_sysid.recording.files",
    "is_robot_recording": "robot_sysid.recording.files",
    "read_robot_csv": "robot_sysid.recording.files",
    "write_robot_csv": "robot_sysid.recording.files",
    "read_robot_mcap": "robot_sysid.recording.files",
    "write_robot_mcap": "robot_sysid.recording.files",
    "ColumnMap": "robot_sysid.recording.columns",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'robot_sysid.recording' has no attribute {name!r}")
