"""RobStride codec: round trips, boundaries, every fault bit, identifiers, parameters."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from sysid.can import protocol as P

RS05, RS01 = P.SCALES["rs05"], P.SCALES["rs01"]


def test_scale_tables_follow_the_manual():
    assert (RS05.velocity_max, RS05.torque_max, RS05.kp_max, RS05.kd_max, RS05.iq_max) == (50.0, 5.5, 500.0, 5.0, 11.0)
    assert (RS01.velocity_max, RS01.torque_max, RS01.kp_max, RS01.kd_max, RS01.iq_max) == (44.0, 17.0, 500.0, 5.0, 23.0)
    assert RS05.angle_max == RS01.angle_max == pytest.approx(4 * math.pi)
    with pytest.raises(ValueError, match="unknown motor model"):
        P.scale_for("rs99")


@pytest.mark.parametrize("lo,hi", [(-5.5, 5.5), (-50.0, 50.0), (0.0, 500.0), (-4 * math.pi, 4 * math.pi)])
def test_u16_boundaries_and_round_trip(lo, hi):
    assert P.float_to_u16(lo, lo, hi) == 0
    assert P.float_to_u16(hi, lo, hi) == 0xFFFF
    assert P.float_to_u16(lo - 10 * (hi - lo), lo, hi) == 0  # clipped, not wrapped
    assert P.float_to_u16(hi + 10 * (hi - lo), lo, hi) == 0xFFFF
    assert P.u16_to_float(0, lo, hi) == lo and P.u16_to_float(0xFFFF, lo, hi) == pytest.approx(hi)
    step = (hi - lo) / 0xFFFF
    for x in np.random.default_rng(1).uniform(lo, hi, 200):
        u = P.float_to_u16(float(x), lo, hi)
        assert abs(P.u16_to_float(u, lo, hi) - x) <= 0.5 * step + 1e-12
        assert P.float_to_u16(P.u16_to_float(u, lo, hi), lo, hi) == u  # the grid is a fixed point
    with pytest.raises(ValueError):
        P.float_to_u16(float("nan"), lo, hi)


def test_identifier_fields():
    arb = P.make_id(18, 0xABCD, 0x7F)
    assert arb == (18 << 24) | (0xABCD << 8) | 0x7F and arb < (1 << 29)
    assert P.split_id(arb) == (18, 0xABCD, 0x7F)
    with pytest.raises(ValueError):
        P.make_id(32, 0, 1)
    with pytest.raises(ValueError):
        P.encode_enable(0)


@pytest.mark.parametrize("scale", [RS05, RS01])
def test_operation_control_is_a_pure_torque_command(scale):
    msg = P.encode_operation_control(3, scale, 0.25)
    assert msg.is_extended_id and len(msg.data) == 8
    comm, data_area, target = P.split_id(msg.arbitration_id)
    assert (comm, target) == (1, 3)
    assert data_area == P.float_to_u16(0.25, -scale.torque_max, scale.torque_max)
    angle, vel, kp, kd = struct.unpack(">HHHH", bytes(msg.data))
    assert (kp, kd) == (0, 0)  # Kp = Kd = 0
    cmd = P.decode_operation_control(msg, scale)
    assert cmd.torque == pytest.approx(0.25, abs=scale.torque_max / 65535)
    assert cmd.kp == cmd.kd == 0.0
    full = P.decode_operation_control(P.encode_operation_control(3, scale, -1.0, 1.5, -2.0, 10.0, 0.5), scale)
    assert (full.angle, full.velocity, full.kp, full.kd) == pytest.approx((1.5, -2.0, 10.0, 0.5), abs=0.5 * 500 / 65535)
    sat = P.decode_operation_control(P.encode_operation_control(3, scale, 1e3), scale)
    assert sat.torque == pytest.approx(scale.torque_max)


@pytest.mark.parametrize("bit", list(P.Fault))
def test_each_fault_bit_round_trips_at_its_identifier_position(bit):
    msg = P.encode_feedback(5, RS05, 0.0, 0.0, 0.0, 30.0, faults=int(bit))
    expected_id_bit = {
        P.Fault.UNDERVOLTAGE: 16,
        P.Fault.OVERCURRENT: 17,
        P.Fault.OVERTEMPERATURE: 18,
        P.Fault.ENCODER: 19,
        P.Fault.STALL: 20,
        P.Fault.UNCALIBRATED: 21,
    }[bit]
    assert msg.arbitration_id & (0x3F << 16) == 1 << expected_id_bit
    fb = P.decode_feedback(msg, RS05)
    assert fb.faults == int(bit)
    assert fb.fault_names == [bit.name.lower()]


def test_all_faults_mode_and_ids():
    msg = P.encode_feedback(0x21, RS01, 1.0, -2.0, 3.0, 41.7, mode=P.Mode.RUN, faults=0x3F, host_id=0xFD)
    assert P.split_id(msg.arbitration_id)[0] == 2
    assert (msg.arbitration_id >> 22) & 0x3 == 2  # mode bits 23-22
    assert (msg.arbitration_id >> 8) & 0xFF == 0x21  # motor id bits 15-8
    assert msg.arbitration_id & 0xFF == 0xFD  # host id
    fb = P.decode_feedback(msg, RS01)
    assert (fb.motor_id, fb.host_id, fb.mode, fb.faults) == (0x21, 0xFD, 2, 0x3F)
    assert len(fb.fault_names) == 6 and fb.mode_name == "run"
    assert fb.velocity == pytest.approx(-2.0, abs=88 / 65535) and fb.torque == pytest.approx(3.0, abs=34 / 65535)
    assert fb.temp_c == pytest.approx(41.7)
    for mode in P.Mode:
        assert P.decode_feedback(P.encode_feedback(1, RS05, 0, 0, 0, 25, mode=mode), RS05).mode == mode
    with pytest.raises(ValueError):
        P.encode_feedback(1, RS05, 0, 0, 0, 25, faults=0x40)
    with pytest.raises(ValueError):
        P.decode_feedback(P.encode_enable(1), RS05)


def test_feedback_boundaries_saturate():
    fb = P.decode_feedback(P.encode_feedback(1, RS05, 0.0, 99.0, -99.0, 25.0), RS05)
    assert fb.velocity == pytest.approx(50.0) and fb.torque == pytest.approx(-5.5)


def test_angle_wraps_and_unwraps_over_many_turns():
    step = 8 * math.pi / 65535
    q_true = np.linspace(0.0, 60.0, 3000)  # ~2.4 field spans, 0.02 rad per sample
    uw = P.AngleUnwrapper()
    out = []
    for q in np.concatenate([q_true, q_true[::-1]]):
        fb = P.decode_feedback(P.encode_feedback(1, RS05, float(q), 0, 0, 25), RS05)
        assert -4 * math.pi <= fb.angle <= 4 * math.pi
        out.append(uw(fb.angle))
    assert np.max(np.abs(np.array(out) - np.concatenate([q_true, q_true[::-1]]))) <= step
    assert P.wrap_angle(4 * math.pi + 0.1) == pytest.approx(-4 * math.pi + 0.1)


def test_enable_stop_zero_frames():
    en = P.encode_enable(7, host_id=0xFD)
    assert P.split_id(en.arbitration_id) == (3, 0xFD, 7) and bytes(en.data) == bytes(8)
    stop = P.encode_stop(7)
    clear = P.encode_stop(7, clear_faults=True)
    assert P.split_id(stop.arbitration_id)[0] == 4 and stop.data[0] == 0 and clear.data[0] == 1
    zero = P.encode_set_zero(7)
    assert P.split_id(zero.arbitration_id)[0] == 6 and zero.data[0] == 1
    sid = P.encode_set_id(7, 9)
    assert P.split_id(sid.arbitration_id) == (7, (9 << 8) | 0xFD, 7)
    assert P.host_of(en) == 0xFD


def test_parameter_frames():
    w = P.encode_param_write(2, "limit_torque", 1.25)
    assert P.split_id(w.arbitration_id)[:1] == (18,)
    assert bytes(w.data[:2]) == b"\x0b\x70"  # 0x700B little-endian
    assert struct.unpack("<f", bytes(w.data[4:8]))[0] == 1.25
    dec = P.decode_param(w, from_motor=False)
    assert (dec.motor_id, dec.name, dec.value) == (2, "limit_torque", 1.25)
    mode = P.encode_param_write(2, "run_mode", 0)
    assert bytes(mode.data) == b"\x05\x70\x00\x00\x00\x00\x00\x00"
    with pytest.raises(ValueError):
        P.encode_param_write(2, "run_mode", 1.5)
    r = P.encode_param_read(2, "VBUS")
    assert P.split_id(r.arbitration_id)[0] == 17 and bytes(r.data[:2]) == b"\x1c\x70"
    reply = P.decode_param(P.encode_param_reply(2, "VBUS", 24.5), from_motor=True)
    assert (reply.motor_id, reply.name, reply.ok) == (2, "VBUS", True) and reply.value == pytest.approx(24.5)
    assert {p.index for p in P.PARAMS.values()} >= {0x7005, 0x7006, 0x700B, 0x7017, 0x7018, 0x7019, 0x701B, 0x701C}
    with pytest.raises(ValueError, match="unknown RobStride parameter"):
        P.encode_param_write(2, "nonsense", 1.0)


def test_fault_frame():
    fr = P.decode_fault_frame(P.encode_fault_frame(4, 0x00010002, 0x5))
    assert (fr.motor_id, fr.fault_word, fr.warning_word) == (4, 0x00010002, 5)
