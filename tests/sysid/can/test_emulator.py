"""Emulated RobStride motors on python-can's virtual bus: protocol behaviour, physics, faults."""

from __future__ import annotations

import time
import uuid

import can
import numpy as np
import pytest

from sysid.can import protocol as P
from sysid.can.emulator import EmulatorConfig, FaultInjection, MotorEmulator
from tribology import ComposedModel, effect_by_name

RS05 = P.SCALES["rs05"]


def _channel() -> str:
    return f"test-emu-{uuid.uuid4().hex[:8]}"


def _ask(
    bus: can.BusABC, msg: can.Message, comm: int = P.CommType.FEEDBACK, timeout: float = 0.2
) -> can.Message | None:
    bus.send(msg)
    deadline = time.perf_counter() + timeout
    while time.perf_counter() < deadline:
        r = bus.recv(deadline - time.perf_counter())
        if r is not None and P.split_id(r.arbitration_id)[0] == comm:
            return r
    return None


@pytest.fixture()
def emulated():
    def make(config: EmulatorConfig | None = None, motors=(1,)):
        ch = _channel()
        emu = MotorEmulator(ch, motors, config or EmulatorConfig()).start()
        bus = can.Bus(interface="virtual", channel=ch)
        made.append((emu, bus))
        return emu, bus

    made: list = []
    yield make
    for emu, bus in made:
        bus.shutdown()
        emu.stop()


def _spin(bus, motor, tau, seconds, rate=500.0, scale=RS05):
    """Poll ``motor`` with a constant torque; return decoded feedback frames."""
    out = []
    for _ in range(int(seconds * rate)):
        r = _ask(bus, P.encode_operation_control(motor, scale, tau))
        assert r is not None
        out.append(P.decode_feedback(r, scale))
        time.sleep(1.0 / rate)
    return out


def test_state_machine_enable_params_and_disabled_torque(emulated, record_property):
    emu, bus = emulated(EmulatorConfig(params={"J": 6e-4, "Dc": 0.05, "Dv": 0.005}), motors=(1, 2))
    # before enable: reset mode, commands ignored (no motion)
    fb = P.decode_feedback(_ask(bus, P.encode_operation_control(1, RS05, 0.5)), RS05)
    assert fb.mode == P.Mode.RESET and fb.motor_id == 1
    time.sleep(0.05)
    assert abs(P.decode_feedback(_ask(bus, P.encode_operation_control(1, RS05, 0.5)), RS05).velocity) < 0.2
    # parameter write, then read back
    assert _ask(bus, P.encode_param_write(1, "limit_torque", 0.3)) is not None
    reply = P.decode_param(_ask(bus, P.encode_param_read(1, "limit_torque"), P.CommType.PARAM_READ), from_motor=True)
    assert reply.value == pytest.approx(0.3) and reply.motor_id == 1
    vbus = P.decode_param(_ask(bus, P.encode_param_read(2, "VBUS"), P.CommType.PARAM_READ), from_motor=True)
    assert vbus.value == pytest.approx(24.0) and vbus.motor_id == 2
    fb = P.decode_feedback(_ask(bus, P.encode_enable(1)), RS05)
    assert fb.mode == P.Mode.RUN and fb.faults == 0
    # a command to motor 3 (absent) gets no answer
    assert _ask(bus, P.encode_operation_control(3, RS05, 0.1), timeout=0.05) is None
    # the motor clamps to its limit_torque: 2 N m asked, 0.3 applied -> (0.3 - Dc)/Dv = 50 rad/s would be
    # reached only slowly; check the applied torque reported instead
    states = _spin(bus, 1, 2.0, 0.2)
    record_property("clamped_torque_error", abs(states[-1].torque - 0.3))
    # one reading with the emulator's 5 mN m torque noise: measured 3.8e-3 N m in 3 runs at load ~35 (2026-12-25);
    # 0.015 is 3.9x that and 3 sigma of the noise
    assert states[-1].torque == pytest.approx(0.3, abs=0.015)
    # stop: back to reset, torque off
    fb = P.decode_feedback(_ask(bus, P.encode_stop(1)), RS05)
    assert fb.mode == P.Mode.RESET
    assert emu.motors[1].sim._command_at(emu.motors[1].sim.t) == 0.0


def test_physics_breakaway_and_quantisation(emulated):
    emu, bus = emulated(EmulatorConfig(params={"J": 6e-4, "Dc": 0.1, "Dv": 0.005}, qd_noise=0.0, tau_noise=0.0))
    _ask(bus, P.encode_enable(1))
    stuck = _spin(bus, 1, 0.08, 0.2)  # below Dc: stays put
    # zero is not on the u16 grid (65535 steps over +-50): the nearest code is half a step away
    assert max(abs(s.velocity) for s in stuck) <= 0.5 * 100.0 / 65535 + 1e-12
    moving = _spin(bus, 1, 0.2, 0.6)  # above: accelerates towards (0.2 - 0.1)/0.005 = 20 rad/s
    v = np.array([s.velocity for s in moving])
    assert v[-1] > 5.0 and np.all(np.diff(v[5:]) >= -1e-9)
    # every reported value lies on the u16 grid of the RS05 table
    step = 100.0 / 65535
    assert np.allclose(np.round((v + 50.0) / step) * step - 50.0, v, atol=1e-9)
    assert emu.motors[1].sim.t > 0.7  # physics ran in wall-clock time


def test_set_zero_and_wrapped_angle(emulated):
    emu, bus = emulated(EmulatorConfig(params={"J": 6e-4, "Dc": 0.02, "Dv": 0.002}, qd_noise=0.0, tau_noise=0.0))
    _ask(bus, P.encode_enable(1))
    _spin(bus, 1, 0.3, 0.8)
    q_true = emu.motors[1].sim.q
    fb = P.decode_feedback(_ask(bus, P.encode_set_zero(1)), RS05)
    assert abs(fb.angle) < 0.5  # the reply already uses the new zero (motion since then only)
    assert q_true > 4 * np.pi  # spun beyond the field so the reading wrapped at least once
    r = P.decode_feedback(_ask(bus, P.encode_operation_control(1, RS05, 0.0)), RS05)
    assert -4 * np.pi <= r.angle <= 4 * np.pi


def test_any_rotor_model_works_unchanged(emulated):
    rotor = ComposedModel([effect_by_name("coulomb_asymmetry")])
    params = rotor.nominal()
    assert {"Dc_pos", "Dc_neg"} <= set(params) and "Dc" not in params  # asymmetry replaces the one Coulomb level
    emu, bus = emulated(EmulatorConfig(rotor=rotor, params=params, qd_noise=0.0))
    _ask(bus, P.encode_enable(1))
    _spin(bus, 1, 0.3, 0.2)
    assert emu.motors[1].sim.model is rotor and emu.motors[1].sim.qd > 0


@pytest.mark.parametrize("kind,bit", [("overtemp", P.Fault.OVERTEMPERATURE), ("encoder", P.Fault.ENCODER)])
def test_fault_bits_appear_after_onset_and_clear_with_stop(emulated, kind, bit):
    emu, bus = emulated(EmulatorConfig(faults=(FaultInjection(kind, 0.15),)))
    _ask(bus, P.encode_enable(1))
    states = _spin(bus, 1, 0.2, 0.3)
    first = next(i for i, s in enumerate(states) if s.faults)
    assert states[first].faults == int(bit) and states[first].mode == P.Mode.RESET
    assert all(s.faults == 0 and s.mode == P.Mode.RUN for s in states[:first])
    if kind == "overtemp":
        assert states[first].temp_c > 100.0
    cleared = P.decode_feedback(_ask(bus, P.encode_stop(1, clear_faults=True)), RS05)
    assert cleared.faults & int(bit)  # the condition is still present, so it latches again


def test_dropped_and_delayed_replies(emulated):
    emu, bus = emulated(EmulatorConfig(faults=(FaultInjection("drop", 0.1, 0.1), FaultInjection("latency", 0.3, 0.03))))
    t0 = emu.motors[1].last_wall  # the emulator's clock starts here (faults are timed from it), not at the first ask
    _ask(bus, P.encode_enable(1))
    got = []
    while time.perf_counter() - t0 < 0.28:
        sent = time.perf_counter()
        r = _ask(bus, P.encode_operation_control(1, RS05, 0.0), timeout=0.01)
        got.append((sent - t0, r is not None))
        time.sleep(0.002)
    answered = np.array([ok for _, ok in got])
    times = np.array([t for t, _ in got])
    assert answered[times < 0.08].all()
    assert not answered[(times > 0.12) & (times < 0.18)].any()  # dropped
    assert answered[(times > 0.22) & (times < 0.28)].all()  # back
    assert emu.motors[1].replies_dropped >= 5
    time.sleep(0.05)
    sent = time.perf_counter()
    assert _ask(bus, P.encode_operation_control(1, RS05, 0.0), timeout=0.2) is not None
    assert time.perf_counter() - sent >= 0.03  # added latency


def test_fault_spec_parsing():
    f = FaultInjection.parse("drop@2.5:0.5/3")
    assert (f.kind, f.at, f.value, f.motor) == ("drop", 2.5, 0.5, 3)
    assert FaultInjection.parse("overtemp@1").motor is None
    for bad in ("melt@1", "drop@x", "drop@-1", "latency@1:-2"):
        with pytest.raises(ValueError):
            FaultInjection.parse(bad)
