"""MCAP recordings of motor experiments: a streaming writer and the reader.

Layout (documented in ``docs/recording-format.md``):

- ``/motor/<id>/command`` (schema ``ballbot.MotorCommand``): every command sent;
- ``/motor/<id>/state`` (schema ``ballbot.MotorState``): every feedback reply,
  with host receive time ``t_host`` and device time ``t_device`` kept apart;
- ``/can/raw`` (schema ``ballbot.CanFrame``): every frame sent and received, so
  a recording can be decoded again (:func:`read_mcap` with ``from_raw=True``);
- ``/events`` (schema ``ballbot.Event``): start, abort, interrupt, end;
- ``/motor/<id>/servo`` (schema ``ballbot.ServoCommand``, servo recordings only): the goal
  position, torque-enable flag and supply voltage the host wrote/read with each command;
- metadata record ``ballbot.recording`` (written first) and
  ``ballbot.run_end`` (written on a clean close).

Messages are JSON. ``log_time`` = ``start_unix_ns`` + ``t_host`` in ns. The
writer streams (:class:`sysid.recording.mcap_io.JsonMcapWriter`): chunks of at most
``chunk_size`` bytes, and at least every ``flush_interval`` seconds the open chunk is
closed and the file flushed, so a process killed with SIGKILL leaves a file readable up
to its last flushed chunk.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sysid.provenance import sha256_file
from sysid.recording.base import Recording
from sysid.recording.mcap_io import JsonMcapWriter, read_mcap_raw
from sysid.recording.servo import servo_columns
from sysid.recording.voltage import input_kind
from tribology.errors import RecordingError

SCHEMAS: dict[str, dict[str, Any]] = {
    "ballbot.MotorCommand": {
        "title": "ballbot.MotorCommand",
        "description": "Operation-control (type 1) command sent to one motor. SI units.",
        "type": "object",
        "properties": {
            "seq": {
                "type": "integer",
                "description": "poll cycle number; the state reply with the same seq answers it",
            },
            "t_host": {"type": "number", "description": "host monotonic send time [s] since the recording start"},
            "motor": {"type": "integer", "description": "CAN id of the motor"},
            "tau": {"type": "number", "description": "torque feed-forward as encoded (u16-quantised) [N m]"},
            "tau_requested": {"type": "number", "description": "torque the profile asked for, before limits [N m]"},
            "angle": {"type": "number", "description": "position set-point [rad] (0: torque mode)"},
            "velocity": {"type": "number", "description": "velocity set-point [rad/s] (0: torque mode)"},
            "kp": {"type": "number", "description": "position gain [N m/rad] (0: torque mode)"},
            "kd": {"type": "number", "description": "velocity gain [N m s/rad] (0: torque mode)"},
            "phase": {"type": "string", "enum": ["experiment", "shutdown"]},
        },
        "required": ["seq", "t_host", "motor", "tau"],
    },
    "ballbot.MotorState": {
        "title": "ballbot.MotorState",
        "description": "Feedback (type 2) reply of one motor, decoded with the motor's scaling table.",
        "type": "object",
        "properties": {
            "seq": {"type": "integer", "description": "seq of the command this reply answers"},
            "t_host": {"type": "number", "description": "host monotonic receive time [s] since the recording start"},
            "t_device": {
                "type": ["number", "null"],
                "description": (
                    "interface/device timestamp of the frame [s] on its own clock (python-can Message.timestamp)"
                ),
            },
            "motor": {"type": "integer"},
            "q": {"type": "number", "description": "unwrapped cumulative angle [rad]"},
            "angle": {"type": "number", "description": "raw wrapped angle field [rad], +-4*pi"},
            "qd": {"type": "number", "description": "velocity [rad/s]"},
            "tau": {"type": "number", "description": "measured torque [N m]"},
            "temp_c": {"type": "number", "description": "winding temperature [degC]"},
            "mode": {"type": "integer", "description": "0 reset, 1 calibration, 2 run"},
            "faults": {
                "type": "integer",
                "description": (
                    "fault bits: 1 undervoltage, 2 overcurrent, 4 overtemperature, 8 encoder, 16 stall, 32 uncalibrated"
                ),
            },
        },
        "required": ["seq", "t_host", "motor", "q", "qd", "tau", "temp_c", "mode", "faults"],
    },
    "ballbot.CanFrame": {
        "title": "ballbot.CanFrame",
        "description": "One raw CAN frame as sent (tx) or received (rx) by the host.",
        "type": "object",
        "properties": {
            "t_host": {"type": "number", "description": "host monotonic time [s] since the recording start"},
            "t_device": {"type": ["number", "null"], "description": "python-can Message.timestamp [s] (rx only)"},
            "dir": {"type": "string", "enum": ["tx", "rx"]},
            "id": {"type": "integer", "description": "arbitration id"},
            "ext": {"type": "boolean", "description": "29-bit extended id"},
            "data": {"type": "string", "description": "payload, hex"},
        },
        "required": ["t_host", "dir", "id", "ext", "data"],
    },
    "ballbot.ServoCommand": {
        "title": "ballbot.ServoCommand",
        "description": "What the host gave a position-controlled servo with command seq (input: servo). SI units.",
        "type": "object",
        "properties": {
            "seq": {"type": "integer", "description": "seq of the command and of the state reply it goes with"},
            "t_host": {"type": "number", "description": "host monotonic time [s] since the recording start"},
            "motor": {"type": "integer"},
            "goal_position": {"type": "number", "description": "goal position [rad]"},
            "torque_enable": {"type": "boolean", "description": "torque enabled"},
            "supply_v": {"type": ["number", "null"], "description": "supply voltage the servo reported [V]"},
        },
        "required": ["seq", "t_host", "motor", "goal_position", "torque_enable"],
    },
    "ballbot.Event": {
        "title": "ballbot.Event",
        "description": "Runner event: start, abort (with reason), interrupt, end, warning.",
        "type": "object",
        "properties": {
            "t_host": {"type": "number"},
            "kind": {"type": "string"},
            "motor": {"type": ["integer", "null"]},
            "message": {"type": "string"},
        },
        "required": ["t_host", "kind", "message"],
    },
}

RECORDING_METADATA = "ballbot.recording"
END_METADATA = "ballbot.run_end"


class McapRecorder(JsonMcapWriter):
    """Streaming MCAP writer for one experiment (see the module docstring for the layout).

    ``metadata`` values are stored as JSON strings under the ``ballbot.recording``
    record. Call :meth:`maybe_flush` regularly (the runner does, every cycle) and
    :meth:`close` once; after :meth:`close` further calls are ignored.
    """

    def __init__(
        self,
        path: str | Path,
        motors: list[int],
        metadata: Mapping[str, Any],
        chunk_size: int = 32 * 1024,
        flush_interval: float = 0.25,
        raw_frames: bool = True,
        start_unix_ns: int | None = None,
        servo: bool = False,
    ):
        super().__init__(path, chunk_size, flush_interval, start_unix_ns)
        self.raw_frames = raw_frames
        self.add_metadata(RECORDING_METADATA, {"start_unix_ns": self.start_unix_ns, **metadata})
        used = [name for name in SCHEMAS if servo or name != "ballbot.ServoCommand"]  # other files keep their schemas
        sid = {name: self.json_schema(name, SCHEMAS[name]) for name in used}
        self._cmd: dict[int, int] = {}
        self._state: dict[int, int] = {}
        for m in motors:
            self._cmd[m] = self.json_channel(f"/motor/{m}/command", sid["ballbot.MotorCommand"], {"motor": str(m)})
            self._state[m] = self.json_channel(f"/motor/{m}/state", sid["ballbot.MotorState"], {"motor": str(m)})
        self._servo = {  # servo recordings only
            m: self.json_channel(f"/motor/{m}/servo", sid["ballbot.ServoCommand"], {"motor": str(m)})
            for m in (motors if servo else [])
        }
        self._raw = self.json_channel("/can/raw", sid["ballbot.CanFrame"])
        self._events = self.json_channel("/events", sid["ballbot.Event"])
        self.messages = 0

    def _add(self, channel: int, t_host: float, payload: dict) -> None:
        if self.closed:
            return
        self.write(channel, self.start_unix_ns + int(t_host * 1e9), payload)
        self.messages += 1

    def command(
        self,
        motor: int,
        seq: int,
        t_host: float,
        tau: float,
        tau_requested: float,
        phase: str = "experiment",
        angle: float = 0.0,
        velocity: float = 0.0,
        kp: float = 0.0,
        kd: float = 0.0,
    ) -> None:
        self._add(
            self._cmd[motor],
            t_host,
            {
                "seq": seq,
                "t_host": t_host,
                "motor": motor,
                "tau": tau,
                "tau_requested": tau_requested,
                "angle": angle,
                "velocity": velocity,
                "kp": kp,
                "kd": kd,
                "phase": phase,
            },
        )

    def state(
        self,
        motor: int,
        seq: int,
        t_host: float,
        t_device: float | None,
        q: float,
        angle: float,
        qd: float,
        tau: float,
        temp_c: float,
        mode: int,
        faults: int,
    ) -> None:
        self._add(
            self._state[motor],
            t_host,
            {
                "seq": seq,
                "t_host": t_host,
                "t_device": t_device,
                "motor": motor,
                "q": q,
                "angle": angle,
                "qd": qd,
                "tau": tau,
                "temp_c": temp_c,
                "mode": mode,
                "faults": faults,
            },
        )

    def servo(
        self, motor: int, seq: int, t_host: float, goal_position: float, torque_enable: bool, supply_v: float | None
    ) -> None:
        """The goal [rad], torque-enable flag and supply [V] that go with command ``seq`` (``servo=True`` only)."""
        self._add(
            self._servo[motor],
            t_host,
            {
                "seq": seq,
                "t_host": t_host,
                "motor": motor,
                "goal_position": goal_position,
                "torque_enable": bool(torque_enable),
                "supply_v": supply_v,
            },
        )

    def frame(self, t_host: float, msg, direction: str) -> None:
        """Raw CAN frame (a ``can.Message``) sent ("tx") or received ("rx")."""
        if self.raw_frames:
            self._add(
                self._raw,
                t_host,
                {
                    "t_host": t_host,
                    "t_device": msg.timestamp if direction == "rx" else None,
                    "dir": direction,
                    "id": msg.arbitration_id,
                    "ext": msg.is_extended_id,
                    "data": bytes(msg.data).hex(),
                },
            )

    def event(self, t_host: float, kind: str, message: str, motor: int | None = None) -> None:
        self._add(self._events, t_host, {"t_host": t_host, "kind": kind, "motor": motor, "message": message})

    def close(self, end: Mapping[str, Any] | None = None) -> None:
        """Write the ``ballbot.run_end`` metadata (unless ``end`` is None) and the summary; close the file."""
        self.finish(END_METADATA, end)


# -- reading ------------------------------------------------------------------------------
def _is_json_type(value, name: str) -> bool:
    """``value`` is of JSON-schema type ``name`` (booleans are not numbers; non-finite numbers are left to the
    units sanity layer, which names the sample)."""
    if name == "null":
        return value is None
    if name == "boolean":
        return isinstance(value, bool)
    if name == "string":
        return isinstance(value, str)
    if isinstance(value, bool):
        return False
    if name == "integer":  # JSON has one number type: 3.0 is an integer; the decoded columns are int64
        integral = isinstance(value, int) or (isinstance(value, float) and value.is_integer())
        return integral and -(2**63) <= value < 2**63
    if name == "number":
        return isinstance(value, (int, float))
    return True


def _checked(messages: list, schema: str, topic: str, path: Path) -> list[dict]:
    """``messages`` if each is an object with its schema's required fields of the declared types."""
    spec = SCHEMAS[schema]
    props = spec["properties"]
    for i, m in enumerate(messages):
        if not isinstance(m, dict):
            raise RecordingError(f"{path}: message {i} on {topic} is not a JSON object")
        for key in spec.get("required", ()):
            if key not in m:
                raise RecordingError(f"{path}: message {i} on {topic} lacks field {key!r}")
        for key, value in m.items():
            declared = props.get(key, {}).get("type")
            names = [declared] if isinstance(declared, str) else list(declared or [])
            if names and not any(_is_json_type(value, n) for n in names):
                raise RecordingError(f"{path}: message {i} on {topic}: field {key!r} is {value!r}, expected {declared}")
    return messages


def read_mcap(path: str | Path, from_raw: bool = False) -> list[Recording]:
    """One :class:`Recording` per motor from a ``ballbot log`` MCAP file.

    Sample k: ``t`` = host receive time of the k-th state reply [s], ``tau_cmd`` =
    torque of the command it answers (held until the next reply), ``q`` the
    unwrapped angle, ``t_device`` the device/interface stamp. ``from_raw=True``
    decodes the raw ``/can/raw`` frames again with the recorded scaling table
    instead of using the decoded channels. A cut-off file is read up to its last
    complete chunk and marked ``meta['truncated'] = True``.
    """
    path = Path(path)
    raw = read_mcap_raw(path)
    meta0 = raw["metadata"].get(RECORDING_METADATA)
    if meta0 is None:
        if raw["truncated"] and not raw["messages"]:
            raise RecordingError(f"{path}: truncated MCAP with no complete data ({raw['truncated_reason']})")
        if "ballbot.robot_recording" in raw["metadata"]:  # robot_sysid's robot MCAP
            raise RecordingError(
                f"{path} is a robot recording, not a motor recording: diagnose it alone with ballbot diagnose {path}"
            )
        raise RecordingError(f"{path}: MCAP has no '{RECORDING_METADATA}' metadata; not a ballbot log recording")
    state_topics = sorted(t for t in raw["messages"] if t.startswith("/motor/") and t.endswith("/state"))
    if not state_topics:
        what = "truncated before the first flushed data chunk" if raw["truncated"] else "no motor state channels"
        raise RecordingError(f"{path}: {what}; nothing to read")
    digest = sha256_file(path)
    base_meta = dict(meta0)
    base_meta["truncated"] = raw["truncated"]
    if raw["truncated"]:
        base_meta["truncated_reason"] = raw["truncated_reason"]
    if END_METADATA in raw["metadata"]:
        base_meta["run_end"] = raw["metadata"][END_METADATA]
    base_meta["events"] = raw["messages"].get("/events", [])
    base_meta["motor_model"] = str(base_meta.get("motor_model", "rs05"))
    if from_raw:
        return _from_raw_frames(raw, base_meta, path, digest)
    out = [rec for topic in state_topics if (rec := _motor_recording(raw, topic, base_meta, path, digest)) is not None]
    if not out:
        raise RecordingError(f"{path}: state replies found but no matching commands; nothing to read")
    return out


def _from_raw_frames(raw: dict[str, Any], base_meta: dict[str, Any], path: Path, digest: str) -> list[Recording]:
    """The recordings decoded again from the ``/can/raw`` frames with the recorded scaling table."""
    from sysid.can.protocol import ScaleTable
    from sysid.recording.can_log import frames_to_recordings

    scale_json = base_meta.get("scaling")
    try:
        scale = ScaleTable(**scale_json) if isinstance(scale_json, dict) else None
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"{path}: metadata 'scaling' is not a RobStride scaling table ({exc})") from None
    raw_frames = _checked(raw["messages"].get("/can/raw", []), "ballbot.CanFrame", "/can/raw", path)
    try:
        frames = [
            (m["t_host"], m.get("t_device"), m["id"], bytes.fromhex(m["data"]), m["dir"] == "tx")
            for m in raw_frames
            if m.get("ext")
        ]
    except (TypeError, ValueError) as exc:
        raise RecordingError(f"{path}: a /can/raw frame's data is not hex bytes ({exc})") from None
    if not frames:
        raise RecordingError(f"{path}: no raw CAN frames recorded (logged with raw frames off?)")
    recs = frames_to_recordings(
        frames,
        base_meta["motor_model"],
        scale=scale,
        source=str(path),
        sha256=digest,
        meta={**base_meta, "decoded_from": "raw"},
    )
    if not recs:
        raise RecordingError(f"{path}: no command/feedback pairs in the raw CAN frames")
    return recs


def _motor_recording(
    raw: dict[str, Any], topic: str, base_meta: dict[str, Any], path: Path, digest: str
) -> Recording | None:
    """The recording of the motor whose state replies are on ``topic`` (None when no reply has its command):
    each reply paired with the command (and, for a servo, the goal) of the same seq, in receive order."""
    motor = topic.split("/")[2]
    states = _checked(raw["messages"][topic], "ballbot.MotorState", topic, path)
    cmd_topic = f"/motor/{motor}/command"
    commands = _checked(raw["messages"].get(cmd_topic, []), "ballbot.MotorCommand", cmd_topic, path)
    cmds = {c["seq"]: c["tau"] for c in commands}
    states = [s for s in states if s["seq"] in cmds]
    servo_topic = f"/motor/{motor}/servo"
    servo = None
    if input_kind(base_meta, str(path)) == "servo":
        if servo_topic not in raw["messages"]:
            raise RecordingError(f"{path}: input: servo but no {servo_topic} channel (goal positions)")
        checked = _checked(raw["messages"][servo_topic], "ballbot.ServoCommand", servo_topic, path)
        servo = {m["seq"]: m for m in checked}
        states = [s for s in states if s["seq"] in servo]
    if not states:
        return None
    states.sort(key=lambda s: s["t_host"])
    col = {k: np.array([s[k] for s in states], dtype=float) for k in ("t_host", "q", "qd", "tau", "temp_c")}
    t_dev = [s.get("t_device") for s in states]
    meta = dict(base_meta)
    meta["motor_id"] = int(motor)
    meta["faults_seen"] = int(np.bitwise_or.reduce(np.array([s["faults"] for s in states], dtype=np.int64)))
    tau_cmd, tau_meas, extras = np.array([cmds[s["seq"]] for s in states], dtype=float), col["tau"], {}
    if servo is not None:  # tau_cmd rebuilt from the goal; a servo reports no torque
        rows = [servo[s["seq"]] for s in states]
        supplies = [r.get("supply_v") for r in rows]
        extras = servo_columns(
            col["t_host"],
            col["q"],
            col["qd"],
            np.array([r["goal_position"] for r in rows], dtype=float),
            np.array([r["torque_enable"] for r in rows], dtype=float),
            None if any(v is None for v in supplies) else np.array(supplies, dtype=float),
            meta,
            f"{path} (motor {motor})",
            lambda k: f"sample {k}",
        )
        tau_cmd, tau_meas = extras.pop("tau_cmd"), None
    return Recording(
        t=col["t_host"],
        tau_cmd=tau_cmd,
        q=col["q"],
        qd=col["qd"],
        tau_meas=tau_meas,
        temp_c=col["temp_c"],
        t_device=None if any(v is None for v in t_dev) else np.array(t_dev, dtype=float),
        motor=motor,
        meta=meta,
        source=str(path),
        sha256=digest,
        **extras,
    )


def write_recording_mcap(path: str | Path, rec: Recording, start_unix_ns: int = 0) -> Path:
    """Write one recording (with its servo columns, if any) in the ``ballbot log`` layout, without raw frames.

    Sample k is command and state ``seq = k`` at ``t_host = t[k]`` (also the device time); a recording
    without ``tau_meas`` / ``temp_c`` gets 0 N m / 25 degC in the state messages. For ``input: servo``
    the command's ``tau`` is the rebuilt voltage [V] (the reader rebuilds it again from the servo channel).
    """
    motor = int(rec.motor) if str(rec.motor).isdigit() else 1
    meta = {k: v for k, v in rec.meta.items() if k not in ("truncated", "truncated_reason", "run_end", "events")}
    servo = rec.goal_position is not None
    recorder = McapRecorder(path, [motor], meta, raw_frames=False, start_unix_ns=start_unix_ns, servo=servo)
    try:
        for k in range(rec.n):
            t = float(rec.t[k])
            recorder.command(motor, k, t, float(rec.tau_cmd[k]), float(rec.tau_cmd[k]))
            if servo:
                supply = None if rec.supply_v is None else float(rec.supply_v[k])
                recorder.servo(motor, k, t, float(rec.goal_position[k]), bool(rec.torque_enable[k] > 0.5), supply)
            wrapped = (float(rec.q[k]) + 4 * np.pi) % (8 * np.pi) - 4 * np.pi
            tau = 0.0 if rec.tau_meas is None else float(rec.tau_meas[k])
            temp = 25.0 if rec.temp_c is None else float(rec.temp_c[k])
            recorder.state(motor, k, t, t, float(rec.q[k]), wrapped, float(rec.qd[k]), tau, temp, 2, 0)
    finally:
        recorder.close({"reason": "completed", "samples": rec.n})
    return Path(path)
