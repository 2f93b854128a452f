"""Robot recordings as MCAP: one JSON ``ballbot.RobotStep`` message per control step on ``/robot/step``.

The metadata record ``ballbot.robot_recording`` comes first, ``ballbot.robot_run_end`` on a clean
close. :class:`RobotMcapRecorder` streams a live run (through
:class:`sysid.recording.mcap_io.JsonMcapWriter`), :func:`write_robot_mcap` writes a recording,
:func:`read_robot_mcap` reads one, a cut-off file up to its last complete chunk. Format:
docs/recording-format.md, "Robot recordings". SI units, radians.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from robot_sysid.recording.checks import Table, build_recording
from robot_sysid.recording.columns import (
    ARM_PREFIX,
    VECTOR_GROUPS,
    WHEEL_GROUPS,
    ColumnMap,
    as_column_map,
    wheel_columns,
)
from robot_sysid.recording.recording import RobotRecording, writable_meta
from sysid.provenance import sha256_file, tool_version
from sysid.recording.mcap_io import JsonMcapWriter, read_mcap_raw
from tribology.errors import RecordingError

__all__ = ["ROBOT_SCHEMA", "ROBOT_TOPIC", "RobotMcapRecorder", "read_robot_mcap", "write_robot_mcap"]

ROBOT_SCHEMA = "ballbot.RobotStep"
ROBOT_TOPIC = "/robot/step"
ROBOT_METADATA = "ballbot.robot_recording"
ROBOT_END_METADATA = "ballbot.robot_run_end"
ROBOT_FORMAT = "ballbot-robot/1"
END_STATUSES = ("complete", "aborted", "interrupted", "error")


def _vector(description: str, size: int | None = None) -> dict[str, Any]:
    spec: dict[str, Any] = {"type": "array", "items": {"type": ["number", "null"]}, "description": description}
    if size is not None:
        spec["minItems"] = spec["maxItems"] = size
    return spec


ROBOT_STEP_SCHEMA: dict[str, Any] = {
    "title": ROBOT_SCHEMA,
    "description": "One control step of a balancing robot. SI units, radians; null: a non-finite value.",
    "type": "object",
    "properties": {
        "t": {"type": "number", "description": "step time [s]"},
        "tau_cmd": _vector("wheel torque commands [N m], held until the next step"),
        "q": _vector("unwrapped wheel angles [rad]"),
        "qd": _vector("wheel rates [rad/s]"),
        "tau_meas": _vector("measured wheel torques [N m]"),
        "gyro": _vector("IMU angular rate [rad/s], IMU frame", 3),
        "quat": _vector("IMU frame orientation in the world, w x y z", 4),
        "rpy": _vector("IMU frame roll, pitch, yaw [rad], ZYX: R = Rz(yaw) Ry(pitch) Rx(roll)", 3),
        "acc": _vector("IMU specific force [m/s^2], IMU frame", 3),
        "xy": _vector("ball centre position, world [m]", 2),
        "vxy": _vector("ball centre velocity, world [m/s]", 2),
        "cmd_vel": _vector("commanded vx, vy [m/s] and yaw rate [rad/s]", 3),
        "arms": {
            "type": "object",
            "additionalProperties": {"type": ["number", "null"]},
            "description": "arm/head joint angles [rad] by joint name",
        },
    },
    "required": ["t", "tau_cmd", "q", "qd", "gyro"],
}


def _floats(name: str, value: Any, size: int | None) -> list[float | None]:
    a = np.asarray(value, dtype=float).ravel()
    if size is not None and a.size != size:
        raise ValueError(f"RobotMcapRecorder.step: {name} has {a.size} values, expected {size}")
    return [float(v) if math.isfinite(v) else None for v in a.tolist()]


class RobotMcapRecorder(JsonMcapWriter):
    """Streaming MCAP writer of a robot run: one ``ballbot.RobotStep`` message per :meth:`step` on
    ``/robot/step``, metadata ``ballbot.robot_recording`` first, ``ballbot.robot_run_end`` on :meth:`close`.

    The open chunk is closed and the file flushed at least every ``flush_interval`` seconds (and whenever a
    chunk reaches ``chunk_size`` bytes), so a killed run keeps what was written up to then. As a context
    manager it closes with status ``complete``, ``interrupted`` (KeyboardInterrupt) or ``aborted`` (another
    exception). Non-finite values are written as null (the reader names them).
    """

    def __init__(
        self,
        path: str | Path,
        meta: Mapping[str, Any],
        chunk_size: int = 32 * 1024,
        flush_interval: float = 0.25,
        start_unix_ns: int | None = None,
    ):
        super().__init__(path, chunk_size, flush_interval, start_unix_ns)
        record = {"tool_version": tool_version(), **meta, "start_unix_ns": self.start_unix_ns, "format": ROBOT_FORMAT}
        self.add_metadata(ROBOT_METADATA, record)
        self._channel = self.json_channel(ROBOT_TOPIC, self.json_schema(ROBOT_SCHEMA, ROBOT_STEP_SCHEMA))
        self._file.flush()  # the header reaches the file at once: a run killed before its first chunk is readable
        self.n_wheels: int | None = None
        self.steps = 0

    def step(
        self,
        t: float,
        tau_cmd,
        q,
        qd,
        gyro,
        quat=None,
        rpy=None,
        acc=None,
        tau_meas=None,
        xy=None,
        vxy=None,
        cmd_vel=None,
        arms: Mapping[str, float] | None = None,
    ) -> None:
        """Write one control step (t [s]; arrays per wheel of the first step's length; see the schema)."""
        if self.closed:
            return
        cmd = _floats("tau_cmd", tau_cmd, self.n_wheels)
        if self.n_wheels is None:
            if not cmd:
                raise ValueError("RobotMcapRecorder.step: tau_cmd is empty; expected one value per wheel")
            self.n_wheels = len(cmd)
        if quat is None and rpy is None:
            raise ValueError("RobotMcapRecorder.step: give quat (w, x, y, z) or rpy (roll, pitch, yaw)")
        w = self.n_wheels
        msg: dict[str, Any] = {
            "t": float(t),
            "tau_cmd": cmd,
            "q": _floats("q", q, w),
            "qd": _floats("qd", qd, w),
            "gyro": _floats("gyro", gyro, 3),
        }
        for name, value, size in (
            ("quat", quat, 4),
            ("rpy", rpy, 3),
            ("acc", acc, 3),
            ("tau_meas", tau_meas, w),
            ("xy", xy, 2),
            ("vxy", vxy, 2),
            ("cmd_vel", cmd_vel, 3),
        ):
            if value is not None:
                msg[name] = _floats(name, value, size)
        if arms is not None:
            msg["arms"] = {str(k): (float(v) if math.isfinite(float(v)) else None) for k, v in arms.items()}
        ns = max(0, self.start_unix_ns + round(float(t) * 1e9)) if math.isfinite(float(t)) else self.start_unix_ns
        if not math.isfinite(msg["t"]):
            msg["t"] = None
        self.write(self._channel, ns, msg)
        self.steps += 1
        self.maybe_flush()

    def close(self, end: Mapping[str, Any] | None = None) -> None:
        """Write the run-end record (``status`` complete, aborted, interrupted or error; ``steps``; whatever
        ``end`` adds) and the summary, and close the file. Later calls do nothing."""
        if self.closed:
            return
        record = {"status": "complete", "steps": self.steps, **(end or {})}
        if record["status"] not in END_STATUSES:
            raise ValueError(f"RobotMcapRecorder.close: status {record['status']!r}; expected one of {END_STATUSES}")
        self.finish(ROBOT_END_METADATA, record)

    def __enter__(self) -> RobotMcapRecorder:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if kind is None:
            self.close()
        else:
            status = "interrupted" if issubclass(kind, KeyboardInterrupt) else "aborted"
            self.close({"status": status, "message": f"{kind.__name__}: {exc}"[:500]})


def write_robot_mcap(rec: RobotRecording, path: str | Path) -> Path:
    """Write ``rec`` as a robot MCAP (one message per sample; floats exact, orientation as quaternions)."""
    meta = writable_meta(rec.meta, rec.derived)
    start = meta.pop("start_unix_ns", None)
    meta.pop("format", None)
    end = rec.meta.get("run_end")
    recorder = RobotMcapRecorder(
        path, meta, flush_interval=math.inf, start_unix_ns=start if isinstance(start, int) else None
    )
    opt = {k: getattr(rec, k) for k in ("acc", "tau_meas", "xy", "vxy", "cmd_vel")}
    for k in range(rec.n):
        recorder.step(
            rec.t[k],
            rec.tau_cmd[k],
            rec.q[k],
            rec.qd[k],
            rec.gyro[k],
            quat=rec.quat[k],
            arms=None if rec.arms is None else {j: a[k] for j, a in rec.arms.items()},
            **{name: None if a is None else a[k] for name, a in opt.items()},
        )
    recorder.close(dict(end) if isinstance(end, Mapping) and end.get("status") in END_STATUSES else None)
    return Path(path)


def _flatten(messages: list, where: str) -> dict[str, list]:
    """Step messages -> flat columns (``tau_cmd: [a, b]`` -> ``tau_cmd_0, tau_cmd_1``); absent values None."""
    n = len(messages)
    cols: dict[str, list] = {}
    sizes: dict[str, int] = {}

    def put(name: str, i: int, value: Any, what: str) -> None:
        if value is not None and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise RecordingError(f"{where}: message {i}: {what} is {value!r}, not a number")
        cols.setdefault(name, [None] * n)[i] = value

    for i, m in enumerate(messages):
        if not isinstance(m, dict):
            raise RecordingError(f"{where}: message {i} on {ROBOT_TOPIC} is not a JSON object")
        for key, value in m.items():
            if key == "t":
                put("t", i, value, "t")
            elif key in WHEEL_GROUPS or key in VECTOR_GROUPS:
                if not isinstance(value, list):
                    raise RecordingError(f"{where}: message {i}: {key} is {value!r}, expected a list of numbers")
                expect = sizes.setdefault(key, len(VECTOR_GROUPS[key]) if key in VECTOR_GROUPS else len(value))
                if len(value) != expect:
                    raise RecordingError(f"{where}: message {i}: {key} has {len(value)} values, expected {expect}")
                names = VECTOR_GROUPS[key] if key in VECTOR_GROUPS else wheel_columns(key, expect)
                for j, (name, v) in enumerate(zip(names, value)):
                    put(name, i, v, f"{key}[{j}]")
            elif key == "arms":
                if not isinstance(value, dict):
                    raise RecordingError(f"{where}: message {i}: arms is {value!r}, expected an object")
                for joint, v in value.items():
                    put(ARM_PREFIX + str(joint), i, v, f"arms[{joint!r}]")
            # other keys: later format versions; ignored
    return cols


def read_robot_mcap(path: str | Path, columns: str | Path | ColumnMap | Mapping | None = None) -> RobotRecording:
    """A robot recording from MCAP (``/robot/step`` messages). A cut-off file or a run without its end record
    is read up to its last complete chunk, with a warning."""
    path = Path(path)
    cmap = as_column_map(columns)
    raw = read_mcap_raw(path)
    steps = [ch.topic for ch in raw["channels"].values() if _schema_name(raw, ch) == ROBOT_SCHEMA]
    topic = steps[0] if steps else ROBOT_TOPIC
    meta0 = raw["metadata"].get(ROBOT_METADATA)
    messages = raw["messages"].get(topic, [])
    if meta0 is None and not steps:
        if raw["truncated"] and not raw["messages"]:
            raise RecordingError(f"{path}: truncated MCAP with no complete data ({raw['truncated_reason']})")
        if "ballbot.recording" in raw["metadata"]:
            raise RecordingError(f"{path}: a motor recording (ballbot log), not a robot recording; use ballbot fit")
        raise RecordingError(f"{path}: MCAP has no {ROBOT_SCHEMA} messages; not a robot recording")
    if not messages:
        what = "truncated before the first flushed data chunk" if raw["truncated"] else f"no messages on {topic}"
        raise RecordingError(f"{path}: {what}; nothing to read")
    where = str(path)
    warnings = []
    meta = dict(meta0 or {})
    meta["truncated"] = raw["truncated"]
    if raw["truncated"]:
        meta["truncated_reason"] = raw["truncated_reason"]
        warnings.append(f"{where}: truncated recording ({raw['truncated_reason']}); the end is missing")
    end = raw["metadata"].get(ROBOT_END_METADATA)
    if end is None:
        warnings.append(f"{where}: no run-end record: the run did not close cleanly (killed?)")
    else:
        meta["run_end"] = end
        status = str(end.get("status", "complete"))
        if status != "complete":
            detail = str(end.get("message", "")).strip()
            warnings.append(f"{where}: the run ended {status!r}" + (f": {detail}" if detail else ""))
    flat = _flatten(messages, where)

    def get(column: str, label: str) -> np.ndarray:
        return np.array([np.nan if v is None else v for v in flat[column]], dtype=float)

    def sample(k: int) -> str:
        return f"sample {k}"

    table = Table(where, list(flat), len(messages), get, sample)
    return build_recording(table, cmap, {**meta, **cmap.meta}, where, sha256_file(path), warnings)


def _schema_name(raw: Mapping[str, Any], channel) -> str:
    schema = raw["schemas"].get(channel.schema_id)
    return schema.name if schema is not None else ""
