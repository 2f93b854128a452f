"""Tracking kernels of the reward: the paper's two and the quadratic one, and how the config resolves them."""

from __future__ import annotations

import math

import pytest

from rl.envs.config import QUADRATIC_SIGMA, EnvConfig, EnvError
from rl.envs.reward import QUADRATIC_FLOOR, kernel_value, reward_terms
from rl.training.config import overrides_for


def velocity_state(vx: float, wz: float) -> dict:
    """State summary of reward_terms: moving at vx [m/s] and turning at wz [rad/s] against a zero command."""
    zeros = [0.0, 0.0, 0.0]
    return {"v_xy": [vx, 0.0], "cmd": zeros, "w": [0.0, 0.0, wz], "a": zeros, "a_prev": zeros, "healthy": True}


def test_kernels_at_zero_error_and_at_one_width():
    for kind in ("exp", "tanh", "quadratic"):
        assert kernel_value(0.0, 0.3, kind) == 1.0
    assert kernel_value(0.09, 0.3, "exp") == pytest.approx(math.exp(-1.0))
    assert kernel_value(0.09, 0.3, "tanh") == pytest.approx(1.0 - math.tanh(1.0))
    assert kernel_value(0.09, 0.3, "quadratic") == pytest.approx(0.0)
    with pytest.raises(EnvError, match="quadratic"):
        kernel_value(0.0, 0.3, "cubic")


def test_quadratic_kernel_keeps_its_slope_over_the_recovery_and_is_floored():
    """exp(-e^2/0.07^2) is flat beyond ~0.2 m/s, where the reset's recovery starts (up to ~1 m/s);
    the quadratic kernel still falls there, down to its floor at e = sqrt(2) sigma."""
    s = QUADRATIC_SIGMA
    assert kernel_value(0.3**2, 0.07, "exp") < 1e-7
    assert kernel_value(0.3**2, s, "quadratic") - kernel_value(0.4**2, s, "quadratic") == pytest.approx(0.28)
    assert kernel_value(2.0 * s**2, s, "quadratic") == pytest.approx(QUADRATIC_FLOOR)
    assert kernel_value(9.0, s, "quadratic") == QUADRATIC_FLOOR


def test_quadratic_reward_config_weighs_velocity_and_yaw_errors_alike():
    c = EnvConfig(task="velocity", **overrides_for("velocity", ["quadratic-reward"], None)).resolved()
    assert c.kernel == "quadratic" and c.sigma == QUADRATIC_SIGMA and c.sigma_w == QUADRATIC_SIGMA
    state = velocity_state(0.3, 0.3)
    t = reward_terms("velocity", c, state)
    assert t["lin_vel"] == pytest.approx(t["yaw_vel"]) == pytest.approx(1.0 - 0.09 / QUADRATIC_SIGMA**2)
    paper = EnvConfig(task="velocity").resolved()  # the paper's default is unchanged
    assert paper.kernel == "exp" and paper.sigma == 0.07 and paper.sigma_w == 0.07


def test_recovery_reward_adds_quadratic_terms_to_the_papers_sharp_ones():
    c = EnvConfig(task="velocity", **overrides_for("velocity", ["recovery-reward"], None)).resolved()
    assert c.kernel == "exp" and c.sigma == 0.07  # the paper's terms unchanged
    state = velocity_state(0.4, 0.0)
    t = reward_terms("velocity", c, state)
    assert t["lin_vel"] < 1e-9  # the sharp kernel is flat this far from the command
    assert t["lin_vel_recovery"] == pytest.approx(1.0 - 0.16 / QUADRATIC_SIGMA**2)
    assert t["yaw_vel_recovery"] == 1.0
    assert set(t) <= set(c.weights)  # every term is weighted (the env multiplies each by its weight)
    assert "lin_vel_recovery" not in reward_terms("velocity", EnvConfig(task="velocity").resolved(), state)


def test_recovery_reward_is_refused_for_station_keeping():
    from tribology.errors import BallbotError

    with pytest.raises(BallbotError, match="velocity"):
        overrides_for("station", ["recovery-reward"], None)


def test_cli_recovery_reward_for_station_is_one_line_and_writes_nothing(tmp_path, capsys):
    from pathlib import Path

    from ballbot.cli import main

    fit = Path(__file__).resolve().parents[3] / "data/policies/velocity/fit_report.json"
    out = tmp_path / "run"
    args = ["train", "--task", "station", "--ablation", "recovery-reward", "--fit", str(fit), "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "velocity" in err[0]
    assert not out.exists()
