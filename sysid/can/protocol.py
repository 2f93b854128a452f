"""RobStride private CAN protocol (29-bit extended ids), encode and decode.

Facts from the RobStride user manuals (see ``docs/can-logging.md``):

- identifier bits 28-24: communication type, bits 23-8: data area, bits 7-0:
  target id (the motor for host->motor frames, the host for motor->host frames);
- type 1 operation control: data area = torque feed-forward (u16); payload =
  angle, velocity, Kp, Kd as big-endian u16. Used here as a pure torque command
  (Kp = Kd = 0). The motor answers with a type 2 frame;
- type 2 feedback: id bits 23-22 mode, bits 21-16 fault bits, bits 15-8 motor id;
  payload = angle, velocity, torque (big-endian u16) and temperature*10 (u16);
- type 3 enable, 4 stop (byte 0 = 1 clears faults), 6 set zero, 7 set id,
  17/18 parameter read/write (index little-endian in bytes 0-1, value in 4-7),
  21 fault frame, 22 save, 24 active report.

u16 fields map as ``x = u*(max - min)/65535 + min``. All quantities are SI:
radians, rad/s, N m, A, degC.
"""

from __future__ import annotations

import enum
import math
import struct
from dataclasses import asdict, dataclass
from typing import Any

import can

U16_MAX = 0xFFFF
DEFAULT_HOST_ID = 0xFD
ANGLE_RANGE = 4.0 * math.pi  # +-4*pi rad on every model


class CommType(enum.IntEnum):
    """Communication type, identifier bits 28-24."""

    GET_ID = 0
    OPERATION_CONTROL = 1
    FEEDBACK = 2
    ENABLE = 3
    STOP = 4
    SET_ZERO = 6
    SET_ID = 7
    PARAM_READ = 17
    PARAM_WRITE = 18
    FAULT = 21
    SAVE = 22
    ACTIVE_REPORT = 24


class Mode(enum.IntEnum):
    """Motor mode reported in type 2 identifier bits 23-22."""

    RESET = 0
    CALIBRATION = 1
    RUN = 2


class Fault(enum.IntFlag):
    """Fault bits of a type 2 frame (identifier bits 21-16, here shifted down by 16)."""

    UNDERVOLTAGE = 1 << 0  # id bit 16
    OVERCURRENT = 1 << 1  # id bit 17
    OVERTEMPERATURE = 1 << 2  # id bit 18
    ENCODER = 1 << 3  # id bit 19, magnetic encoder fault
    STALL = 1 << 4  # id bit 20, stall / overload
    UNCALIBRATED = 1 << 5  # id bit 21

    @classmethod
    def names(cls, bits: int) -> list[str]:
        """Lower-case names of the bits set in ``bits`` (e.g. ['overtemperature'])."""
        return [f.name.lower() for f in cls if bits & f.value]


FAULT_MASK = 0x3F


@dataclass(frozen=True)
class ScaleTable:
    """Full-scale ranges of the u16 fields of one motor model (SI units)."""

    model: str
    angle_max: float  # rad, symmetric
    velocity_max: float  # rad/s, symmetric
    torque_max: float  # N m, symmetric
    kp_max: float  # N m/rad, 0..kp_max
    kd_max: float  # N m s/rad, 0..kd_max
    iq_max: float  # A, symmetric

    def to_json(self) -> dict[str, Any]:
        return asdict(self)


# From the official manuals (some public libraries carry wrong RS05 tables).
SCALES: dict[str, ScaleTable] = {
    "rs05": ScaleTable("rs05", ANGLE_RANGE, 50.0, 5.5, 500.0, 5.0, 11.0),
    "rs01": ScaleTable("rs01", ANGLE_RANGE, 44.0, 17.0, 500.0, 5.0, 23.0),
}


def scale_for(model: str) -> ScaleTable:
    """Scaling table of a motor model ('rs05', 'rs01'); ValueError names the known ones."""
    try:
        return SCALES[model.lower()]
    except KeyError:
        raise ValueError(f"unknown motor model {model!r}; known: {', '.join(SCALES)}") from None


# -- u16 fields ------------------------------------------------------------------------
def float_to_u16(x: float, lo: float, hi: float) -> int:
    """Nearest u16 of ``x`` on the grid x = u*(hi - lo)/65535 + lo, clipped to [lo, hi]."""
    if not math.isfinite(x):
        raise ValueError(f"cannot encode non-finite value {x!r}")
    u = round((x - lo) * U16_MAX / (hi - lo))
    return 0 if u < 0 else U16_MAX if u > U16_MAX else int(u)


def u16_to_float(u: int, lo: float, hi: float) -> float:
    return u * (hi - lo) / U16_MAX + lo


def wrap_angle(q: float, angle_max: float = ANGLE_RANGE) -> float:
    """Map a cumulative angle [rad] into the [-angle_max, angle_max) field (wrapping, not clipping)."""
    span = 2.0 * angle_max
    return (q + angle_max) % span - angle_max


class AngleUnwrapper:
    """Turn successive wrapped angle readings into a cumulative angle [rad].

    Valid while the true motion between two readings is below ``angle_max``
    (4*pi rad: 2.5 s of silence at 50 rad/s).
    """

    def __init__(self, angle_max: float = ANGLE_RANGE):
        self.span = 2.0 * angle_max
        self.half = angle_max
        self.last: float | None = None
        self.turns = 0.0

    def __call__(self, wrapped: float) -> float:
        if self.last is not None:
            d = wrapped - self.last
            if d > self.half:
                self.turns -= self.span
            elif d < -self.half:
                self.turns += self.span
        self.last = wrapped
        return wrapped + self.turns


# -- identifiers -----------------------------------------------------------------------
def make_id(comm_type: int, data: int, target: int) -> int:
    """29-bit identifier from type (5 bits), data area (16 bits) and target id (8 bits)."""
    if not 0 <= comm_type <= 0x1F or not 0 <= data <= 0xFFFF or not 0 <= target <= 0xFF:
        raise ValueError(f"identifier field out of range: type={comm_type} data={data:#x} target={target}")
    return (comm_type << 24) | (data << 8) | target


def split_id(arbitration_id: int) -> tuple[int, int, int]:
    """(type, data area, target id) of a 29-bit identifier."""
    return (arbitration_id >> 24) & 0x1F, (arbitration_id >> 8) & 0xFFFF, arbitration_id & 0xFF


def _frame(
    comm_type: int, data_area: int, target: int, payload: bytes = bytes(8), timestamp: float = 0.0
) -> can.Message:
    return can.Message(
        arbitration_id=make_id(comm_type, data_area, target), data=payload, is_extended_id=True, timestamp=timestamp
    )


def _check_motor_id(motor_id: int) -> None:
    if not 1 <= motor_id <= 0xFE:
        raise ValueError(f"motor id {motor_id} out of range 1..254")


# -- type 1: operation control -----------------------------------------------------------
@dataclass(frozen=True)
class OperationCommand:
    """Decoded type 1 frame: t_ref = kd*(velocity - v) + kp*(angle - q) + torque."""

    motor_id: int
    torque: float  # N m, feed-forward
    angle: float  # rad
    velocity: float  # rad/s
    kp: float
    kd: float


def encode_operation_control(
    motor_id: int,
    scale: ScaleTable,
    torque: float,
    angle: float = 0.0,
    velocity: float = 0.0,
    kp: float = 0.0,
    kd: float = 0.0,
) -> can.Message:
    """Type 1 frame; with the defaults (Kp = Kd = 0) a pure torque command [N m]."""
    _check_motor_id(motor_id)
    t = float_to_u16(torque, -scale.torque_max, scale.torque_max)
    payload = struct.pack(
        ">HHHH",
        float_to_u16(angle, -scale.angle_max, scale.angle_max),
        float_to_u16(velocity, -scale.velocity_max, scale.velocity_max),
        float_to_u16(kp, 0.0, scale.kp_max),
        float_to_u16(kd, 0.0, scale.kd_max),
    )
    return _frame(CommType.OPERATION_CONTROL, t, motor_id, payload)


def decode_operation_control(msg: can.Message, scale: ScaleTable) -> OperationCommand:
    comm, data_area, target = split_id(msg.arbitration_id)
    if comm != CommType.OPERATION_CONTROL or len(msg.data) != 8:
        raise ValueError(f"not an operation-control frame: id={msg.arbitration_id:#010x} dlc={len(msg.data)}")
    a, v, kp, kd = struct.unpack(">HHHH", bytes(msg.data))
    return OperationCommand(
        motor_id=target,
        torque=u16_to_float(data_area, -scale.torque_max, scale.torque_max),
        angle=u16_to_float(a, -scale.angle_max, scale.angle_max),
        velocity=u16_to_float(v, -scale.velocity_max, scale.velocity_max),
        kp=u16_to_float(kp, 0.0, scale.kp_max),
        kd=u16_to_float(kd, 0.0, scale.kd_max),
    )


# -- type 2: feedback --------------------------------------------------------------------
@dataclass(frozen=True)
class Feedback:
    """Decoded type 2 frame. ``angle`` is the wrapped +-4*pi field [rad]."""

    motor_id: int
    host_id: int
    mode: int
    faults: int  # Fault bits (0..63)
    angle: float  # rad, wrapped
    velocity: float  # rad/s
    torque: float  # N m
    temp_c: float  # degC

    @property
    def fault_names(self) -> list[str]:
        return Fault.names(self.faults)

    @property
    def mode_name(self) -> str:
        try:
            return Mode(self.mode).name.lower()
        except ValueError:
            return f"mode{self.mode}"


def encode_feedback(
    motor_id: int,
    scale: ScaleTable,
    angle: float,
    velocity: float,
    torque: float,
    temp_c: float,
    mode: int = Mode.RUN,
    faults: int = 0,
    host_id: int = DEFAULT_HOST_ID,
    timestamp: float = 0.0,
) -> can.Message:
    """Type 2 frame as a motor sends it; ``angle`` [rad] is wrapped into the +-4*pi field."""
    _check_motor_id(motor_id)
    if not 0 <= mode <= 3 or not 0 <= faults <= FAULT_MASK:
        raise ValueError(f"mode {mode} or faults {faults:#x} out of range")
    data_area = (mode << 14) | (faults << 8) | motor_id
    temp10 = min(max(round(temp_c * 10.0), 0), U16_MAX)
    payload = struct.pack(
        ">HHHH",
        float_to_u16(wrap_angle(angle, scale.angle_max), -scale.angle_max, scale.angle_max),
        float_to_u16(velocity, -scale.velocity_max, scale.velocity_max),
        float_to_u16(torque, -scale.torque_max, scale.torque_max),
        temp10,
    )
    return _frame(CommType.FEEDBACK, data_area, host_id, payload, timestamp)


def decode_feedback(msg: can.Message, scale: ScaleTable) -> Feedback:
    comm, data_area, host = split_id(msg.arbitration_id)
    if comm != CommType.FEEDBACK or len(msg.data) != 8:
        raise ValueError(f"not a feedback frame: id={msg.arbitration_id:#010x} dlc={len(msg.data)}")
    a, v, t, temp10 = struct.unpack(">HHHH", bytes(msg.data))
    return Feedback(
        motor_id=data_area & 0xFF,
        host_id=host,
        mode=(data_area >> 14) & 0x3,
        faults=(data_area >> 8) & FAULT_MASK,
        angle=u16_to_float(a, -scale.angle_max, scale.angle_max),
        velocity=u16_to_float(v, -scale.velocity_max, scale.velocity_max),
        torque=u16_to_float(t, -scale.torque_max, scale.torque_max),
        temp_c=temp10 / 10.0,
    )


def feedback_motor_id(arbitration_id: int) -> int:
    """Motor id of a type 2 (or 17 reply) identifier: data-area bits 7-0 (id bits 15-8)."""
    return (arbitration_id >> 8) & 0xFF


# -- types 3, 4, 6, 7: enable, stop, set zero, set id -----------------------------------
def encode_enable(motor_id: int, host_id: int = DEFAULT_HOST_ID) -> can.Message:
    _check_motor_id(motor_id)
    return _frame(CommType.ENABLE, host_id, motor_id)


def encode_stop(motor_id: int, clear_faults: bool = False, host_id: int = DEFAULT_HOST_ID) -> can.Message:
    """Type 4: the motor stops driving; byte 0 = 1 also clears its faults."""
    _check_motor_id(motor_id)
    return _frame(CommType.STOP, host_id, motor_id, bytes([1 if clear_faults else 0]) + bytes(7))


def encode_set_zero(motor_id: int, host_id: int = DEFAULT_HOST_ID) -> can.Message:
    """Type 6: the current position becomes zero (byte 0 = 1)."""
    _check_motor_id(motor_id)
    return _frame(CommType.SET_ZERO, host_id, motor_id, bytes([1]) + bytes(7))


def encode_set_id(motor_id: int, new_id: int, host_id: int = DEFAULT_HOST_ID) -> can.Message:
    _check_motor_id(motor_id)
    _check_motor_id(new_id)
    return _frame(CommType.SET_ID, (new_id << 8) | host_id, motor_id)


def host_of(msg: can.Message) -> int:
    """Host id carried in data-area bits 7-0 of a host->motor frame (types 3, 4, 6, 17, 18)."""
    return split_id(msg.arbitration_id)[1] & 0xFF


# -- types 17, 18: parameters ------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    name: str
    index: int
    kind: str  # "u8" or "f32"
    units: str


PARAMS: dict[str, Param] = {
    p.name: p
    for p in (
        Param("run_mode", 0x7005, "u8", "0 operation control, 1 PP, 2 velocity, 3 current, 5 CSP"),
        Param("iq_ref", 0x7006, "f32", "A"),
        Param("limit_torque", 0x700B, "f32", "N m"),
        Param("limit_spd", 0x7017, "f32", "rad/s"),
        Param("limit_cur", 0x7018, "f32", "A"),
        Param("mechPos", 0x7019, "f32", "rad"),
        Param("mechVel", 0x701B, "f32", "rad/s"),
        Param("VBUS", 0x701C, "f32", "V"),
    )
}
PARAMS_BY_INDEX: dict[int, Param] = {p.index: p for p in PARAMS.values()}


class RunMode(enum.IntEnum):
    OPERATION_CONTROL = 0
    POSITION_PP = 1
    VELOCITY = 2
    CURRENT = 3
    POSITION_CSP = 5


def param(name_or_index: str | int) -> Param:
    try:
        if isinstance(name_or_index, int):
            return PARAMS_BY_INDEX[name_or_index]
        return PARAMS[name_or_index]
    except KeyError:
        raise ValueError(f"unknown RobStride parameter {name_or_index!r}; known: {', '.join(PARAMS)}") from None


def _pack_value(p: Param, value: float) -> bytes:
    if p.kind == "u8":
        v = int(value)
        if not 0 <= v <= 0xFF or v != value:
            raise ValueError(f"{p.name} needs an integer 0..255, got {value!r}")
        return bytes([v, 0, 0, 0])
    return struct.pack("<f", float(value))


def _unpack_value(p: Param, raw: bytes) -> float:
    return float(raw[0]) if p.kind == "u8" else struct.unpack("<f", raw)[0]


def encode_param_write(motor_id: int, name: str | int, value: float, host_id: int = DEFAULT_HOST_ID) -> can.Message:
    """Type 18: write one parameter (index little-endian in bytes 0-1, value in 4-7)."""
    _check_motor_id(motor_id)
    p = param(name)
    return _frame(CommType.PARAM_WRITE, host_id, motor_id, struct.pack("<HH", p.index, 0) + _pack_value(p, value))


def encode_param_read(motor_id: int, name: str | int, host_id: int = DEFAULT_HOST_ID) -> can.Message:
    """Type 17 request: bytes 0-1 index, the rest zero."""
    _check_motor_id(motor_id)
    p = param(name)
    return _frame(CommType.PARAM_READ, host_id, motor_id, struct.pack("<HH", p.index, 0) + bytes(4))


@dataclass(frozen=True)
class ParamValue:
    """A decoded type 17 reply or type 18 request."""

    motor_id: int
    name: str
    index: int
    value: float
    ok: bool = True


def encode_param_reply(
    motor_id: int,
    name: str | int,
    value: float,
    host_id: int = DEFAULT_HOST_ID,
    ok: bool = True,
    timestamp: float = 0.0,
) -> can.Message:
    """Type 17 reply as a motor sends it: id data area = status << 8 | motor id, target = host."""
    p = param(name)
    data_area = ((0 if ok else 1) << 8) | motor_id
    payload = struct.pack("<HH", p.index, 0) + _pack_value(p, value)
    return _frame(CommType.PARAM_READ, data_area, host_id, payload, timestamp)


def decode_param(msg: can.Message, from_motor: bool) -> ParamValue:
    """Decode a type 17 reply (``from_motor=True``) or a type 17/18 request."""
    comm, data_area, target = split_id(msg.arbitration_id)
    if comm not in (CommType.PARAM_READ, CommType.PARAM_WRITE) or len(msg.data) != 8:
        raise ValueError(f"not a parameter frame: id={msg.arbitration_id:#010x}")
    index = struct.unpack("<H", bytes(msg.data[0:2]))[0]
    p = param(index)
    value = _unpack_value(p, bytes(msg.data[4:8]))
    if from_motor:
        return ParamValue(data_area & 0xFF, p.name, index, value, ok=(data_area >> 8) == 0)
    return ParamValue(target, p.name, index, value)


# -- type 21: fault frame ------------------------------------------------------------------
@dataclass(frozen=True)
class FaultReport:
    motor_id: int
    fault_word: int  # bytes 0-3 little-endian
    warning_word: int  # bytes 4-7 little-endian


def encode_fault_frame(
    motor_id: int, fault_word: int, warning_word: int = 0, host_id: int = DEFAULT_HOST_ID
) -> can.Message:
    return _frame(CommType.FAULT, motor_id, host_id, struct.pack("<II", fault_word, warning_word))


def decode_fault_frame(msg: can.Message) -> FaultReport:
    comm, data_area, _ = split_id(msg.arbitration_id)
    if comm != CommType.FAULT or len(msg.data) != 8:
        raise ValueError(f"not a fault frame: id={msg.arbitration_id:#010x}")
    fault, warning = struct.unpack("<II", bytes(msg.data))
    return FaultReport(data_area & 0xFF, fault, warning)


def describe_frame(msg: can.Message) -> str:
    """Short human description of a frame (for logs and errors)."""
    comm, data_area, target = split_id(msg.arbitration_id)
    try:
        name = CommType(comm).name.lower()
    except ValueError:
        name = f"type{comm}"
    return f"{name} id={msg.arbitration_id:#010x} data={bytes(msg.data).hex()}"
