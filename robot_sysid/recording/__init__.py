"""Whole-robot balancing recordings: one row per control step (orientation, gyro, wheel states and torques).

``recording`` is the in-memory type (:class:`RobotRecording`); ``checks`` turns a file's columns into a
checked recording; ``csv_file`` and ``mcap_file`` are the two formats, ``load`` reads either by suffix;
``columns`` maps a foreign log's columns, units and frames onto it (:class:`ColumnMap`), ``derive`` makes
the fields a log lacks (the gyro from the orientation), ``sanity`` says what is off in a log that reads
fine. Imported on first use: the readers load pandas and the MCAP reader.
"""

_EXPORTS = {
    "RobotRecording": "robot_sysid.recording.recording",
    "RobotMcapRecorder": "robot_sysid.recording.mcap_file",
    "load_robot_recording": "robot_sysid.recording.load",
    "is_robot_recording": "robot_sysid.recording.load",
    "read_robot_csv": "robot_sysid.recording.csv_file",
    "write_robot_csv": "robot_sysid.recording.csv_file",
    "read_robot_mcap": "robot_sysid.recording.mcap_file",
    "write_robot_mcap": "robot_sysid.recording.mcap_file",
    "ColumnMap": "robot_sysid.recording.columns",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        import importlib

        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'robot_sysid.recording' has no attribute {name!r}")
