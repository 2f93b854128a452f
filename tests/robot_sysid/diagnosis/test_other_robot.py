"""The robot diagnosis on a second, smaller robot description (data/robots/small_ballbot.toml)."""

from __future__ import annotations

import pytest

from model_gen.robot import build_robot_spec
from rl.twin import BalanceScript, TwinRunOptions, parse_effects, run_twin
from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

STRIDE = 0.3  # s between restarts (64 restarts over the 20 s script)


def test_another_robot_description_with_a_stiffer_ball_rubber():
    """A smaller robot (data/robots/small_ballbot.toml: 0.07 m ball, 5.5 kg) whose ball rubber is 4x stiffer
    than modelled (contact time constant 0.005 s for 0.02 s): named with its time constant."""
    from pathlib import Path

    from model_gen.robot_config import load_robot_config

    params = load_robot_config(Path(__file__).resolve().parents[3] / "data" / "robots" / "small_ballbot.toml")
    script = BalanceScript(seed=15, duration=20.0, push_force=(5.0, 10.0), speed=(0.1, 0.25))  # 64 restarts
    rec = run_twin(params, parse_effects(["wheel_contact_timeconst=0.005"]), script, TwinRunOptions(seed=15))
    report, _ = diagnose_robot(rec, build_robot_spec(params).compile(), RobotDiagnosisOptions(stride_s=STRIDE))
    assert report["verdict"] == "explained"
    first = report["findings"][0]
    assert first["effect"] == "wheel_contact_softness"
    truth = rec.meta["truth"]["model"]["wheel_ball_solref"][0]
    assert abs(first["params"]["timeconst"] - truth) < 0.2 * truth
    assert first["nominal"]["timeconst"] > 3 * truth  # the model's rubber is the softer one
    assert first["heldout_cost_after"] < 0.5 * first["heldout_cost_before"]
