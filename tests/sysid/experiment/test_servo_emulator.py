"""The emulated servo + pendulum: trajectories, concealed effects, and the script that writes a family of BAM logs."""

from __future__ import annotations

import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sysid.experiment.servo import TRAJECTORIES, emulated_servo_log
from sysid.recording.load import load_recordings

ROOT = Path(__file__).resolve().parents[3]


@pytest.mark.parametrize("name", list(TRAJECTORIES))
def test_trajectories_last_six_seconds_and_say_when_torque_is_off(name):
    goal, enabled = TRAJECTORIES[name](5.9)
    assert np.isfinite(goal)
    assert enabled == (name not in ("lift_and_drop", "nothing"))
    assert TRAJECTORIES[name](0.0)[0] == pytest.approx(0.0)


def test_concealed_effects_change_the_log_and_are_in_its_truth():
    plain, _ = emulated_servo_log("mx64", 16, "sin_sin", seed=4)
    hidden, _ = emulated_servo_log(
        "mx64", 16, "sin_sin", seed=4, effects={"latency": {"delay": 0.005}, "load_dependent_friction": {"Kl": 0.2}}
    )
    assert hidden.meta["truth"]["delay"] == 0.005 and hidden.meta["truth"]["Kl"] == 0.2
    assert hidden.meta["effects"] == ["latency", "load_dependent_friction"]
    assert np.max(np.abs(hidden.q - plain.q)) > 0.01  # a visible difference, not noise
    assert np.corrcoef(hidden.q, plain.q)[0, 1] > 0.99  # on the same trajectory


def test_direction_asymmetric_friction_lands_in_the_free_fall():
    """Less friction in one direction (0.01 N m instead of the default 0.05): the released arm swings longer."""
    sym, _ = emulated_servo_log("mx64", 32, "lift_and_drop", seed=1)
    asym, _ = emulated_servo_log(
        "mx64", 32, "lift_and_drop", seed=1, effects={"coulomb_asymmetry": {"Dc_pos": 0.01, "Dc_neg": 0.05}}
    )
    late = sym.t > 4.0
    assert np.ptp(asym.q[late]) > np.ptp(sym.q[late]) + 0.05


def test_script_writes_a_family_of_logs(tmp_path):
    out = tmp_path / "logs"
    argv = ["servo_logs.py", "--out", str(out), "--kps", "8,32", "--trajectories", "lift_and_drop,up_and_down"]
    argv += ["--seeds", "0", "--effect", "stribeck:Ds=0.08,ws=0.3"]
    old = sys.argv
    try:
        sys.argv = argv
        runpy.run_path(str(ROOT / "scripts" / "servo_logs.py"), run_name="__main__")
    finally:
        sys.argv = old
    files = sorted(out.glob("*.json"))
    assert [f.name for f in files] == [
        "mx64_lift_and_drop_kp32_s0.json",
        "mx64_lift_and_drop_kp8_s0.json",
        "mx64_up_and_down_kp32_s0.json",
        "mx64_up_and_down_kp8_s0.json",
    ]
    recs = load_recordings(files)
    assert {r.meta["servo"]["kp"] for r in recs} == {8.0, 32.0}
    assert all(r.meta["truth"]["Ds"] == 0.08 and r.validate() == [] for r in recs)


def test_script_refuses_an_unknown_trajectory(tmp_path):
    run = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "servo_logs.py"), "--out", str(tmp_path), "--trajectories", "zigzag"],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 2 and "unknown trajectory 'zigzag'" in run.stderr
