"""The robot diagnosis on a second, smaller robot description (data/robots/small_ballbot.toml)."""

from __future__ import annotations

import pytest

from model_gen.robot import build_robot_spec
from rl.twin import BalanceScript, TwinRunOptions, parse_effects, run_twin
from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

STRIDE = 0.4  # s between restarts (50 over the 20 s script; 0.3 gives 64 and a 3.4 % error, 0.5 gives 15 %)


def test_another_robot_description_with_a_stiffer_ball_rubber(record_property):
    """A smaller robot (data/robots/small_ballbot.toml: 0.07 m ball, 5.5 kg) whose ball rubber is 4x stiffer
    than modelled (contact time constant 0.005 s for 0.02 s): named with its time constant."""
    from pathlib import Path

    from model_gen.robot_config import load_robot_config

    params = load_robot_config(Path(__file__).resolve().parents[3] / "data" / "robots" / "small_ballbot.toml")
    script = BalanceScript(seed=15, duration=20.0, push_force=(5.0, 10.0), speed=(0.1, 0.25))
    rec = run_twin(params, parse_effects(["wheel_contact_timeconst=0.005"]), script, TwinRunOptions(seed=15))
    report, _ = diagnose_robot(rec, build_robot_spec(params).compile(), RobotDiagnosisOptions(stride_s=STRIDE))
    assert report["verdict"] == "explained"
    first = report["findings"][0]
    assert first["effect"] == "wheel_contact_softness"
    truth = rec.meta["truth"]["model"]["wheel_ball_solref"][0]
    error = abs(first["params"]["timeconst"] - truth) / truth
    record_property("timeconst_relative_error", round(error, 4))
    print(f"small robot, stiffer rubber: timeconst {first['params']['timeconst'] * 1e3:.3f} ms for {truth * 1e3:g} ms")
    assert error < 0.15  # 3.6x the measured 0.0419 (stride 0.4 s; 2026-12-25, mujoco 4.2.0)
    assert first["at_bound"] is False  # 5 ms is inside the parameter's 4-200 ms, not pinned at its bound
    assert first["nominal"]["timeconst"] > 3 * truth  # the model's rubber is the softer one
    assert first["heldout_cost_after"] < 0.5 * first["heldout_cost_before"]
