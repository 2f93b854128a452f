"""Import foreign python-can logs (.asc, .blf, .log, .trc) holding RobStride frames.

python-can's :class:`can.LogReader` picks the reader by suffix; this module only
decodes the RobStride frames and pairs them as the runner does: a type 2
feedback frame from motor m answers the latest type 1 command sent to m since
m's previous reply, and becomes one sample (t = the frame's timestamp,
tau_cmd = that command's torque, q unwrapped from the +-4*pi field). Replies to
enable/stop/parameter frames carry no command and are skipped.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import can
import numpy as np

from sysid.can import protocol as P
from sysid.provenance import sha256_file
from sysid.recording.base import Recording
from tribology.errors import RecordingError

# (host time [s], device time [s] or None, arbitration id, payload)
Frame = tuple[float, "float | None", int, bytes]


def frames_to_recordings(
    frames: Iterable[tuple],
    motor_model: str = "rs05",
    scale: P.ScaleTable | None = None,
    source: str = "<frames>",
    sha256: str = "",
    meta: Mapping[str, Any] | None = None,
) -> list[Recording]:
    """Pair type 1 commands with type 2 replies, one :class:`Recording` per motor (sorted by id).

    ``frames`` yields ``(t_host, t_device, arbitration_id, data, ...)`` tuples
    (extra fields ignored) in time order. ``scale`` overrides the table of
    ``motor_model``.
    """
    scale = scale or P.scale_for(motor_model)
    pending: dict[int, float] = {}
    cols: dict[int, dict[str, list]] = {}
    unwrap: dict[int, P.AngleUnwrapper] = {}
    for fr in frames:
        t_host, t_dev, arb, data = fr[0], fr[1], fr[2], fr[3]
        if len(data) != 8:
            continue
        comm, data_area, target = P.split_id(arb)
        if comm == P.CommType.OPERATION_CONTROL:
            pending[target] = P.u16_to_float(data_area, -scale.torque_max, scale.torque_max)
        elif comm == P.CommType.FEEDBACK:
            msg = can.Message(arbitration_id=arb, data=data, is_extended_id=True)
            fb = P.decode_feedback(msg, scale)
            tau_cmd = pending.pop(fb.motor_id, None)
            if tau_cmd is None:
                continue
            c = cols.setdefault(
                fb.motor_id, {k: [] for k in ("t", "td", "tau_cmd", "q", "qd", "tau", "temp", "faults")}
            )
            uw = unwrap.setdefault(fb.motor_id, P.AngleUnwrapper(scale.angle_max))
            c["t"].append(float(t_host))
            c["td"].append(t_dev)
            c["tau_cmd"].append(tau_cmd)
            c["q"].append(uw(fb.angle))
            c["qd"].append(fb.velocity)
            c["tau"].append(fb.torque)
            c["temp"].append(fb.temp_c)
            c["faults"].append(fb.faults)
    out = []
    for motor in sorted(cols):
        c = cols[motor]
        m = dict(meta or {})
        m.update(
            {
                "motor_model": scale.model,
                "motor_id": motor,
                "scaling": scale.to_json(),
                "faults_seen": int(np.bitwise_or.reduce(np.array(c["faults"], dtype=np.int64))),
            }
        )
        out.append(
            Recording(
                t=np.array(c["t"]),
                tau_cmd=np.array(c["tau_cmd"]),
                q=np.array(c["q"]),
                qd=np.array(c["qd"]),
                tau_meas=np.array(c["tau"]),
                temp_c=np.array(c["temp"]),
                t_device=None if any(v is None for v in c["td"]) else np.array(c["td"], dtype=float),
                motor=str(motor),
                meta=m,
                source=source,
                sha256=sha256,
            )
        )
    return out


def import_can_log(path: str | Path, motor_model: str = "rs05") -> list[Recording]:
    """Read a python-can log file and return one Recording per RobStride motor in it.

    The log's timestamps are used as ``t`` [s]. Foreign logs do not say which
    motor model they hold; ``motor_model`` (default rs05) selects the scaling.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"{path}: no such file")
    try:
        scale = P.scale_for(motor_model)
    except ValueError as exc:
        raise RecordingError(str(exc)) from None
    frames = []
    try:
        with can.LogReader(str(path)) as reader:
            for msg in reader:
                if msg.is_extended_id and not msg.is_error_frame and not msg.is_remote_frame:
                    frames.append((msg.timestamp, None, msg.arbitration_id, bytes(msg.data)))
    except RecordingError:
        raise
    except Exception as exc:  # each python-can reader raises its own types on a bad file
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise RecordingError(f"{path}: cannot read CAN log ({first})") from None
    if not frames:
        raise RecordingError(f"{path}: no 29-bit CAN frames in the log (not a RobStride capture?)")
    frames.sort(key=lambda f: f[0])
    recs = frames_to_recordings(
        frames,
        motor_model,
        scale=scale,
        source=str(path),
        sha256=sha256_file(path),
        meta={"imported_from": path.suffix.lower().lstrip(".")},
    )
    if not recs:
        raise RecordingError(f"{path}: {len(frames)} extended frames but no RobStride command/feedback pairs")
    return recs
