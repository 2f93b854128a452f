"""The robot diagnosis names a weak wheel motor with its torque scale, and the same recording with a dead yaw gyro
column is never a confident wrong answer (twins: conftest.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_gen.rotations import euler_zyx_from_quats
from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot
from robot_sysid.diagnosis.diagnose import MIN_PHYSICAL_GAIN, PHYSICAL_GROUPS

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

TWINS = ("scale",)
DEAD_GYRO_STRIDE = 0.8  # s between restarts (about 37 over the 30 s script): the verdict is what is checked


def test_a_weak_wheel_is_named_with_its_torque_scale(reports, record_property):
    r = reports["scale"]
    assert r["verdict"] == "explained"
    first = r["findings"][0]
    assert first["effect"] == "wheel_torque_scale"
    s = first["params"]
    truth = {"scale_0": 1.0, "scale_1": 0.8, "scale_2": 1.0}
    errors = {k: abs(s[k] - v) for k, v in truth.items()}
    for k, v in errors.items():
        record_property(f"{k}_error", round(v, 5))
    print(f"weak wheel: torque scale errors {errors}")
    # 5x the errors measured on this case (seed 13, 30 s, stride 0.3; commit 44662ea, mujoco 4.2.0)
    assert errors["scale_1"] < 1e-3  # measured 0.0002
    assert errors["scale_0"] < 0.07  # measured 0.0140
    assert errors["scale_2"] < 0.055  # measured 0.0115 (4.8x)
    assert first["one_sided"] == {}
    assert first["at_bound"] is False


def test_untestable_effects_are_listed_with_the_excitation_they_need(reports, untestable_listed):
    for r in reports.values():
        untestable_listed(r)


@pytest.fixture(scope="module")
def dead_yaw_gyro(recordings, model):
    """The weak-wheel recording with its gyro_z column a constant zero while the robot turns (a log without a yaw
    gyro, the column map filling the gap). A fit can bring that column's error down (a robot that turns less),
    all of it at the column's scale floor, while tilt and wheel rates get worse."""
    rec = recordings["scale"]
    gyro = np.array(rec.gyro, float, copy=True)
    gyro[:, 2] = 0.0
    rec = dataclasses.replace(rec, gyro=gyro)
    return rec, diagnose_robot(rec, model, RobotDiagnosisOptions(stride_s=DEAD_GYRO_STRIDE))[0]


def test_a_dead_yaw_gyro_is_never_explained(dead_yaw_gyro, record_property):
    rec, r = dead_yaw_gyro
    record_property("verdict", r["verdict"])
    record_property("excess", [r["baseline"]["excess"], r["improved"]["excess"]])
    print(
        f"dead yaw gyro: {r['verdict']} ({r['verdict_reason']}), effects {r['improved']['effects']}, rejected "
        f"{[(x['effect'], round(x['physical_gain'], 3)) for x in r['rejected']]}"
    )
    assert np.degrees(np.ptp(np.unwrap(euler_zyx_from_quats(rec.quat)[:, 2]))) > 30.0  # the robot turns
    assert r["verdict"] != "explained" and r["findings"] == []
    assert r["baseline"]["excess"] > 1.6  # the wrong data shows as a mismatch


def test_every_finding_predicts_its_own_signal_groups_better(dead_yaw_gyro):
    """Not only the dead column: a finding lowers the held-out error of the groups that carry its physics (a
    torque scale: tilt and wheel rates). Measured on this case (stride 0.8 s, 2026-12-25): wheel_contact_softness,
    wheel_coulomb_friction and wheel_torque_scale fitted and all three rejected, their own groups' held-out error
    worse (physical gains -0.76, -0.35, -1.9); at 0.5 s the rejected three were 4.6x, 6.0x and 4.9x worse."""
    _, r = dead_yaw_gyro
    for f in r["partial_findings"] + r["findings"]:
        groups = PHYSICAL_GROUPS[f["effect"]]
        before, after = f["heldout_nrmse_before"], f["heldout_nrmse_after"]
        assert sum(after[g] ** 2 for g in groups) < sum(before[g] ** 2 for g in groups), f["effect"]
        assert f["evidence"]["physical_gain"] >= MIN_PHYSICAL_GAIN
    for row in r["rejected"]:
        assert row["physical_gain"] < MIN_PHYSICAL_GAIN or row["worsened_group"] is not None
