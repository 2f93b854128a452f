"""The geared-DC-wheel effects of the robot vocabulary on a twin: a drive with more viscous damping than the model
(a back-EMF the torque model leaves out) is named ``wheel_viscous_damping`` with its value."""

from __future__ import annotations

import dataclasses

import pytest

from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, run_twin
from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot

pytestmark = pytest.mark.slow  # a 30 s twin and a robot diagnosis: about a minute of CPU alone

TRUE_DV = 0.05  # N m s/rad on each wheel joint of the twin; the model has the RobStride 05's 0.007
SEED = 21
STRIDE = 0.5  # s between restarts (60 over the 30 s script; 0.3 gives 100, the error 0.8 % instead of 1.9 %)


def test_extra_wheel_damping_is_named_with_its_value(record_property):
    nominal = RobotParams()
    damped = dataclasses.replace(nominal, wheel_motor=dataclasses.replace(nominal.wheel_motor, damping=TRUE_DV))
    # the twin is built from the damped parameters; the LQR and calibration a user has are the nominal robot's
    rec = run_twin(
        damped, None, BalanceScript(seed=SEED, duration=30.0), TwinRunOptions(seed=SEED), setup=nominal_setup(None)
    )
    report, _ = diagnose_robot(rec, build_robot_spec(nominal).compile(), RobotDiagnosisOptions(stride_s=STRIDE))
    first = report["findings"][0]
    error = abs(first["params"]["Dv"] - TRUE_DV) / TRUE_DV
    record_property("Dv_relative_error", round(error, 4))
    print(f"wheel damping: verdict {report['verdict']}, found {first['effect']} {first['params']}")
    assert report["verdict"] == "explained"
    assert first["effect"] == "wheel_viscous_damping"
    assert error < 0.075  # 4x the measured 1.88 % on this case (seed 21, stride 0.5 s; 2026-12-25, mujoco 4.2.0)
