"""Rules that keep a hobby robot's log from a wrong answer: a derived gyro is no evidence, a duty-driven wheel's
command limit is its duty range (fast; the families are scripts/hobby_ballbot_families.py)."""

from __future__ import annotations

import dataclasses

import numpy as np

from model_gen import build_robot_spec
from model_gen.robot_config import robot_params_from_dict
from robot_sysid.diagnosis.diagnose import derived_groups
from robot_sysid.diagnosis.model import wheel_torque_limits
from robot_sysid.recording.sanity import robot_log_warnings
from tests.robot_sysid.recording.test_robot_recording import make_robot

DUTY = {"input": "duty", "kt": 0.0063, "R": 2.2, "supply": 12.0, "gear": 70.0, "rotor_inertia": 1.0e-7}


def test_a_derived_or_constant_gyro_is_no_evidence():
    rec = make_robot(3)
    assert derived_groups(rec) == set()
    derived = dataclasses.replace(rec, derived={"gyro_x": "derivative of the orientation"})
    assert derived_groups(derived) == {"gyro"}
    constant = dataclasses.replace(rec, derived={"gyro_z": "constant 0 (column map)"})
    assert derived_groups(constant) == {"gyro"}
    assert derived_groups(dataclasses.replace(rec, derived={"qd_0": "derivative of q_0"})) == set()


def test_a_duty_driven_wheel_is_limited_at_full_duty_and_saturation_is_warned():
    torque_model = build_robot_spec().compile()
    limits = wheel_torque_limits(torque_model)
    assert limits is not None and min(limits) > 1.0  # N m: ctrlrange x gear on the torque robot
    duty_model = build_robot_spec(robot_params_from_dict({"head_and_arms": False, "wheel_motor": DUTY})).compile()
    assert wheel_torque_limits(duty_model) == [1.0, 1.0, 1.0]  # the duty, not 70 x the duty
    rec = make_robot(4)
    duty = np.clip(rec.tau_cmd / np.percentile(np.abs(rec.tau_cmd), 80, axis=0), -1.0, 1.0)  # 20 % at +-1
    lines = robot_log_warnings(dataclasses.replace(rec, tau_cmd=duty), wheel_torque_limits(duty_model))
    assert any("saturated commands" in w for w in lines), lines
