"""A robot without head and arms (one line of a description file), and ``ballbot gen --check``: it settles, the
contact forces carry the weight, the LQR is controllable and balances; a robot that cannot balance exits 2."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ballbot.cli import main
from model_gen import RobotParams, build_robot_spec
from model_gen import names as N
from model_gen.params import ModelGenError
from model_gen.robot_config import load_robot_config, robot_params_from_dict
from rl.benchmark.robot_check import check_robot

GRAVITY = 9.81


def _bare(tmp_path: Path) -> Path:
    path = tmp_path / "bare.toml"
    path.write_text("head_and_arms = false\n")
    return path


def test_one_line_gives_a_robot_without_head_and_arms(tmp_path):
    p = load_robot_config(_bare(tmp_path))
    assert p.body.head == () and p.body.arm == ()
    assert robot_params_from_dict({"body": {"head": [], "arm": []}}) == p  # the same robot, part by part
    m = build_robot_spec(p).compile()
    m0 = build_robot_spec(RobotParams()).compile()
    assert m.nu == N.N_WHEELS  # wheel motors only, no servos
    joints = {m.joint(i).name for i in range(m.njnt)}
    assert not joints & set(N.ARM_JOINTS)
    assert sum(m.body_mass) == pytest.approx(RobotParams().body.total_mass)
    # the LQR-relevant model is the default robot's: ball, wheels and rollers the same, the torso their remainder
    for body in (N.BALL, *N.WHEEL_JOINTS, N.roller(0, 0)):
        assert m.body(body).mass == pytest.approx(m0.body(body).mass)
        assert np.allclose(m.body(body).pos, m0.body(body).pos)
    links = sum(m0.body(b).mass[0] for b in N.ARM_JOINTS)
    assert m.body(N.TORSO).mass[0] == pytest.approx(m0.body(N.TORSO).mass[0] + links)


def test_head_and_arms_false_with_links_is_one_line(tmp_path):
    with pytest.raises(ModelGenError, match="head_and_arms = false and body.head"):
        robot_params_from_dict({"head_and_arms": False, "body": {"head": [{"mass": 0.2}, {"mass": 0.2}]}})
    with pytest.raises(ModelGenError, match="head_and_arms must be true or false"):
        robot_params_from_dict({"head_and_arms": 0})


def test_robot_without_head_and_arms_passes_the_check(tmp_path):
    p = load_robot_config(_bare(tmp_path))
    m = build_robot_spec(p).compile()
    items = {it.name: it for it in check_robot(m)}
    assert list(items) == ["settle", "wheel_ball_force", "ball_floor_force", "lqr_controllable", "lqr_balance"]
    assert all(it.ok for it in items.values()), [it.detail for it in items.values()]
    # the numbers behind them: the floor carries the whole weight
    assert f"{16.4 * GRAVITY:.1f} N" in items["ball_floor_force"].detail


@pytest.mark.slow
def test_cli_check_passes_and_a_weak_robot_exits_2_naming_the_balance(tmp_path, capsys):
    rc = main(["gen", "--robot-config", str(_bare(tmp_path)), "--check"])
    out = capsys.readouterr()
    assert rc == 0, out
    lines = out.out.strip().splitlines()
    assert lines[-1] == "check: all passed" and len(lines) == 6
    assert not list(tmp_path.glob("*.xml"))  # nothing written without --out
    rc = main(["gen", "--check", "--set", "wheel_motor.torque_limit=0.05"])
    out = capsys.readouterr()
    assert rc == 2
    assert out.err.strip() == "check: failed: lqr_balance"
    assert "check FAIL lqr_balance" in out.out and "check ok   settle" in out.out


def test_cli_without_out_or_check_is_one_line(capsys):
    assert main(["gen", "--speed-seconds", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--out" in err[0] and "--check" in err[0]
