"""Duty-driven geared DC wheels (``wheel_motor.input = "duty"``): native dcmotor actuators whose command is the PWM
duty, free-running speed supply*duty/(kt*gear), stall torque kt*gear*supply*duty/R, back-EMF damping at the wheel,
the duty limit; torque-commanded robots unchanged."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from model_gen import RobotParams, build_robot_spec
from model_gen import names as N
from model_gen.params import ModelGenError
from model_gen.robot_config import robot_params_from_dict

# a 70:1 brushed gear motor on a 12 V PWM driver (Pololu-37D-like: 2.4 N m stall, 27 rad/s free at the wheel)
KT, R, SUPPLY, GEAR, ROTOR = 0.0063, 2.2, 12.0, 70.0, 1.0e-7
DUTY = {"input": "duty", "kt": KT, "R": R, "supply": SUPPLY, "gear": GEAR, "rotor_inertia": ROTOR}


def _wheels_in_the_air(extra: dict | None = None) -> tuple[mujoco.MjModel, list[int]]:
    """The duty robot with contacts and gravity off: the wheels spin free against their own motors only."""
    p = robot_params_from_dict({"head_and_arms": False, "wheel_motor": {**DUTY, **(extra or {})}})
    m = build_robot_spec(p).compile()
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_GRAVITY
    return m, [int(m.joint(j).dofadr[0]) for j in N.WHEEL_JOINTS]


def _run(m: mujoco.MjModel, duty: float, seconds: float) -> mujoco.MjData:
    d = mujoco.MjData(m)
    d.ctrl[: N.N_WHEELS] = duty
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
    return d


def test_duty_wheels_are_native_dcmotors_carrying_kt_r_and_the_supply():
    p = robot_params_from_dict({"wheel_motor": DUTY})
    m = build_robot_spec(p).compile()
    for name in N.WHEEL_ACTUATORS:
        a = m.actuator(name)
        assert a.gaintype[0] == mujoco.mjtGain.mjGAIN_DCMOTOR
        assert a.gear[0] == GEAR and list(a.ctrlrange) == [-1.0, 1.0] and a.ctrllimited[0]
    nid = m.numeric(N.WHEEL_DC_MOTOR).id
    adr = m.numeric_adr[nid]
    assert list(m.numeric_data[adr : adr + 5]) == [KT, R, SUPPLY, GEAR, ROTOR]
    assert m.dof_armature[m.joint(N.wheel_joint(0)).dofadr[0]] == pytest.approx(GEAR**2 * ROTOR)
    assert p.wheel_motor.torque_limit == pytest.approx(KT * GEAR * SUPPLY / R)  # recorded: the stall torque


@pytest.mark.parametrize("duty", [0.5, -0.8])
def test_free_running_speed_and_stall_torque_follow_from_kt_r_supply_and_gear(duty, record_property):
    m, dofs = _wheels_in_the_air()
    d = mujoco.MjData(m)
    d.ctrl[: N.N_WHEELS] = duty
    mujoco.mj_forward(m, d)
    stall = KT * GEAR * SUPPLY * duty / R
    # at rest: the stall torque on the wheel joint and in its torque sensor (measured relative error 0)
    assert np.allclose(d.qfrc_actuator[dofs], stall, rtol=1e-9)
    assert d.sensor(N.joint_sensors(N.wheel_joint(0))[2]).data[0] == pytest.approx(stall, rel=1e-9)
    # spun up for 6 s (many time constants J R/(gear kt)^2): the free-running speed
    d = _run(m, duty, 6.0)
    free = SUPPLY * duty / (KT * GEAR)
    record_property("free_speed_rel_error", float(np.abs(d.qvel[dofs] / free - 1.0).max()))
    # measured rel 4.19e-9 (duty 0.5), 4.40e-9 (duty -0.8) (2026-12-25); tolerance 3.6-3.8x
    assert np.allclose(d.qvel[dofs], free, rtol=1.6e-8, atol=0.0)


def test_torque_falls_with_back_emf_and_duty_saturates_at_the_limit(record_property):
    m, dofs = _wheels_in_the_air({"damping": 0.01})
    d = _run(m, 0.6, 0.05)  # on the way up: the torque is gear kt/R (supply duty - kt gear qd)
    mujoco.mj_forward(m, d)
    w = d.qvel[dofs]
    assert np.allclose(d.qfrc_actuator[dofs], GEAR * KT / R * (SUPPLY * 0.6 - KT * GEAR * w), rtol=1e-9)
    assert 0.2 < w[0] / (SUPPLY * 0.6 / (KT * GEAR)) < 0.9
    # with viscous friction Dv the wheel settles where the motor torque meets it: the back-EMF adds (gear kt)^2/R
    b = (GEAR * KT) ** 2 / R
    # measured rel 3.81e-9 (duty 0.6), 3.98e-9 (duty 1.7 clipped to 1) (2026-12-25); tolerance 3.8-3.9x
    for duty, applied in ((0.6, 0.6), (1.7, 1.0)):  # 1.7: the driver's voltage limit, duty clipped to 1
        d = _run(m, duty, 6.0)
        settled = GEAR * KT / R * SUPPLY * applied / (b + 0.01)
        record_property(f"settled_speed_rel_error_duty_{duty}", float(np.abs(d.qvel[dofs] / settled - 1.0).max()))
        assert np.allclose(d.qvel[dofs], settled, rtol=1.5e-8, atol=0.0)


def test_torque_robots_unchanged_and_duty_keys_checked():
    plain = build_robot_spec(RobotParams()).to_xml()
    assert (
        build_robot_spec(robot_params_from_dict({"wheel_motor": {"input": "torque", "type": "rs05"}})).to_xml() == plain
    )
    assert "wheel_drive" not in RobotParams().to_json()
    for table, words in (
        ({"input": "duty", "kt": KT, "R": R}, "wheel_motor.supply"),
        ({**DUTY, "torque_limit": 2.0}, "follow from kt, R, supply and gear"),
        ({**DUTY, "input": "pwm"}, "not a wheel input"),
        ({**DUTY, "kt": 6.3}, "stall torque"),  # 6.3 N m/A: in mN m/A?
        ({**DUTY, "gear": 0.5}, "wheel_motor.gear"),
    ):
        with pytest.raises(ModelGenError, match=words):
            robot_params_from_dict({"wheel_motor": table}, source="robot config r.toml")


def test_fit_on_a_duty_robot_is_refused_in_one_line(tmp_path, capsys):
    """A fit report's dc_motor row would write output-shaft kt behind the drive's gear: the keys go into the file."""
    import json

    from ballbot.cli import main
    from tests.conftest import FIT_REPORT

    fit = tmp_path / "fit.json"
    fit.write_text(json.dumps(FIT_REPORT))
    cfg = tmp_path / "duty.toml"
    cfg.write_text('[wheel_motor]\ninput = "duty"\nkt = 0.0063\nR = 2.2\nsupply = 12.0\ngear = 70\n')
    rc = main(["gen", "--robot-config", str(cfg), "--fit", str(fit), "--out", str(tmp_path / "m.xml")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "wheel_motor keys" in err[0]
    assert not (tmp_path / "m.xml").exists()
