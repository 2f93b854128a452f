"""Benchmark protocol: commands, resets, levels, domain randomization, termination."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from model_gen.index import RobotIndex
from model_gen.rotations import euler_zyx
from rl.benchmark.trials import (
    command_sequence,
    make_trials,
    masked_command_update,
    reset_trial,
    run_trial,
)
from rl.randomization import DomainRandomization, ball_floor_geoms, domain_randomize
from rl.tasks import HORIZON, ScenarioError, TrialSpec

# Accuracy tolerances, 3-5x the error measured on the same seeded case (2026-12-25), the measured value next
# to each; those measured at round-off are identities checked at 1e-9.
ZERO_FRACTION_TOL = 0.05  # measured 0.0115 (4000 draws, seed 0); 4.3x
HELD_FRACTION_TOL = 0.04  # measured 0.0099 against 5/8; 4x (was only "> 0.5")
RESET_TOL = {"rpy": 1e-9, "xy": 1e-9}  # rad, m; measured 0 and 0: the reset sets them exactly (was 1e-6)
COM_SHIFT_TOL = 1e-9  # relative; measured 1e-15: the mass-weighted shift is exact (was 0.02)
OWN_COM_TOL = 5e-5  # m; measured 1.25e-5 (the MJCF's printed precision); 4x (was 2e-4)


class _Zero:
    name = "zero"

    def reset(self, spec, calib):
        pass

    def act(self, obs):
        return np.zeros(3)


def test_masked_update_rule_matches_formula():
    rng = np.random.default_rng(3)
    x = np.array([0.2, -0.3, 0.4])
    for _ in range(200):
        state = rng.bit_generator.state
        y = rng.uniform(-0.5, 0.5, size=3)
        z = rng.random(3) < 0.5
        w = rng.random(3) < 0.5
        rng.bit_generator.state = state
        nxt = masked_command_update(x, rng)
        expected = np.where(w, np.where(z, y, 0.0), x)  # hold, zero or replace
        assert nxt == pytest.approx(expected)
        x = nxt


def test_command_sequence_statistics(record_property):
    c = command_sequence(4000, np.random.default_rng(0))
    assert np.all(np.abs(c) <= 0.5)
    zero = np.mean(c == 0.0, axis=0)
    # held (w = 0) half of the time, plus zero -> zero: P(held) = 1/2 + 1/2 * 1/2 * P(zero) = 5/8
    held = np.mean(c[1:] == c[:-1], axis=0)
    zero_error, held_error = float(np.abs(zero - 0.5).max()), float(np.abs(held - 0.625).max())
    record_property("zero_fraction_error", zero_error)
    record_property("held_fraction_error", held_error)
    print(f"zero fraction error {zero_error:.3g}, held fraction error {held_error:.3g}")
    assert zero_error < ZERO_FRACTION_TOL  # stationary P(zero) = 1/2
    assert held_error < HELD_FRACTION_TOL


def test_trials_are_deterministic_and_within_ranges(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    for task in ("velocity", "station"):
        for level in (1, 2, 3, 4):
            a = make_trials(task, level, 12, 7, m)
            assert a == make_trials(task, level, 12, 7, m)
            assert a != make_trials(task, level, 12, 8, m)
            for s in a:
                assert s.horizon == HORIZON[task]
                assert all(abs(v) <= 0.5 for v in s.v) and all(abs(w) <= 0.1 for w in s.w)
                if task == "velocity":
                    assert abs(s.yaw) <= math.pi and s.xy == (0.0, 0.0)
                    assert all(abs(c) <= 0.5 for c in s.command)
                else:
                    assert abs(s.yaw) <= math.pi / 6 and all(abs(x) <= 0.5 for x in s.xy)
                    assert s.command == (0.0, 0.0, 0.0)
                tilt = math.radians(5) if level == 3 else 0.0
                assert abs(s.roll) <= tilt and abs(s.pitch) <= tilt
                assert (s.torsion is not None) == (level == 2)
                if level == 2:
                    assert 0.01 <= s.torsion <= 0.5
                assert (s.arm_targets is not None) == (level == 4)
    rng = RobotIndex.from_model(m).arm_ranges
    for s in make_trials("station", 4, 5, 0, m):
        assert np.all((np.array(s.arm_targets) >= rng[:, 0]) & (np.array(s.arm_targets) <= rng[:, 1]))
    with pytest.raises(ScenarioError, match="level"):
        make_trials("station", 5, 1, 0, m)


def test_domain_randomization_is_pure(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    idx = RobotIndex.from_model(m)
    pairs, _ = ball_floor_geoms(m, idx)
    before = (m.pair_friction.copy(), m.geom_friction.copy(), m.dof_frictionloss.copy())
    a = domain_randomize(m, np.random.default_rng(5))
    b = domain_randomize(m, np.random.default_rng(5))
    assert np.array_equal(m.pair_friction, before[0]) and np.array_equal(m.dof_frictionloss, before[2])
    assert np.array_equal(a.pair_friction, b.pair_friction) and np.array_equal(a.dof_frictionloss, b.dof_frictionloss)
    wd = list(idx.wheel_dofs)
    assert np.all((a.dof_frictionloss[wd] >= 0.08) & (a.dof_frictionloss[wd] <= 0.12))
    if pairs:
        assert 0.6 <= a.pair_friction[pairs[0], 0] <= 1.2
    c = domain_randomize(m, np.random.default_rng(6), DomainRandomization(floor_slide=None, torsion=(0.01, 0.5)))
    if pairs:
        assert 0.01 <= c.pair_friction[pairs[0], 2] <= 0.5


def test_reset_realizes_the_spec(robot_xml, record_property):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    idx = RobotIndex.from_model(m)
    s = TrialSpec(
        task="station",
        level=3,
        trial=0,
        seed=1,
        command=(0, 0, 0),
        goal=(0, 0, 0),
        yaw=0.4,
        roll=math.radians(3),
        pitch=math.radians(-2),
        xy=(0.2, -0.1),
        v=(0.3, -0.2),
        w=(0.0, 0.0, 0.05),
        arm_targets=None,
        torsion=None,
        horizon=10,
    )
    d = reset_trial(m, s, idx)
    rpy = np.array(euler_zyx(d.xmat[idx.torso].reshape(3, 3)))
    errors = {
        "rpy": float(np.abs(rpy - (s.roll, s.pitch, s.yaw)).max()),
        "xy": float(np.abs(d.xpos[idx.ball][:2] - s.xy).max()),
    }
    for name, value in errors.items():
        record_property(f"reset_{name}_error", value)
        print(f"reset {name} error {value:.3g}")
        assert value < RESET_TOL[name], (name, value)
    assert d.qvel[idx.ball_dadr : idx.ball_dadr + 2] == pytest.approx(s.v, abs=1e-9)
    assert d.ncon >= 4  # ball on the floor and on every wheel


def test_uncontrolled_robot_falls_and_trial_ends_at_20_deg(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    s = make_trials("station", 3, 1, 2, m)[0]
    r = run_trial(m, s, _Zero())
    assert not r.success and r.steps < s.horizon
    assert np.degrees(np.abs(r.tilt[-1]).max()) > 20.0
    assert np.degrees(np.abs(r.tilt[:-1]).max()) <= 20.0


@pytest.mark.parametrize("task,level", [("velocity", 2), ("velocity", 3), ("velocity", 4), ("station", 3)])
def test_velocity_resets_share_every_draw_but_the_velocities(robot_xml, task, level):
    import dataclasses

    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    rolling = make_trials(task, level, 4, 5, m)
    rest = make_trials(task, level, 4, 5, m, velocity_reset="rest")
    torso = make_trials(task, level, 4, 5, m, velocity_reset="torso")
    for a, b, c in zip(rolling, rest, torso):
        same = dict(v=a.v, w=a.w, velocity_reset="rolling")
        assert dataclasses.replace(b, **same) == a and dataclasses.replace(c, **same) == a
        assert b.v == (0.0, 0.0) and b.w == (0.0, 0.0, 0.0) and b.velocity_reset == "rest"
        assert (c.v, c.w) == (a.v, a.w) and c.velocity_reset == "torso" and a.velocity_reset == "rolling"
    assert any(abs(x) > 0.05 for s in rolling for x in s.v)
    with pytest.raises(ScenarioError, match="unknown velocity reset 'still'"):
        make_trials("velocity", 1, 1, 0, m, velocity_reset="still")


def test_torso_reset_moves_only_the_torso_and_rolling_rolls_the_ball(robot_xml):
    import dataclasses

    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    idx = RobotIndex.from_model(m)
    base = make_trials("velocity", 1, 1, 2, m)[0]
    spec = dataclasses.replace(base, v=(0.3, -0.2), w=(0.0, 0.05, 0.1))
    d = reset_trial(m, dataclasses.replace(spec, velocity_reset="torso"), idx)
    w_world = d.xmat[idx.torso].reshape(3, 3) @ np.array(spec.w)
    lin = d.qvel[idx.torso_dadr : idx.torso_dadr + 3] + np.cross(w_world, d.xpos[idx.ball] - d.xpos[idx.torso])
    assert lin[:2] == pytest.approx(spec.v, abs=1e-9) and lin[2] == pytest.approx(0.0, abs=1e-9)
    assert d.qvel[idx.torso_dadr + 3 : idx.torso_dadr + 6] == pytest.approx(spec.w, abs=1e-12)
    others = np.delete(d.qvel, np.arange(idx.torso_dadr, idx.torso_dadr + 6))
    assert np.abs(others).max() == 0.0  # ball, wheels, rollers and arms at rest
    d = reset_trial(m, spec, idx)  # rolling: the ball carries v and the wheels turn
    assert d.qvel[idx.ball_dadr : idx.ball_dadr + 2] == pytest.approx(spec.v, abs=1e-9)
    assert np.abs(d.qvel[list(idx.wheel_dofs)]).max() > 0.1


def test_known_com_is_the_controllers_model_not_the_simulated_twin(robot_xml, tmp_path, record_property):
    """On a twin with a concealed 3 cm torso CoM shift, the simulated x_COM moves the torso-frame x by
    m_torso / m_robot * 3 cm; the x_COM the controller gets from its own (nominal) model stays the
    nominal one at the same joint angles, to rounding."""
    from model_gen.index import com_in_torso
    from rl.benchmark.trials import KnownCom, observe
    from rl.twin import parse_effects, twin_benchmark_spec

    twin_path = tmp_path / "twin.xml"
    twin_path.write_text(twin_benchmark_spec(None, parse_effects(["com_offset_x=0.03"])).to_xml())
    twin, nominal = mujoco.MjModel.from_xml_path(str(twin_path)), mujoco.MjModel.from_xml_path(str(robot_xml))
    spec = make_trials("station", 3, 1, 5, twin)[0]
    idx = RobotIndex.from_model(twin)
    d_twin, d_nom = reset_trial(twin, spec), reset_trial(nominal, spec)
    known = KnownCom(nominal, twin)
    i_torso = idx.torso
    shift = 0.03 * twin.body_mass[i_torso] / twin.body_subtreemass[i_torso]
    true_com, own_com = com_in_torso(twin, d_twin, idx), known(d_twin)
    shift_error = float(abs((true_com[0] - own_com[0]) / shift - 1.0))
    own_error = float(np.abs(own_com - com_in_torso(nominal, d_nom, RobotIndex.from_model(nominal))).max())
    record_property("com_shift_rel_error", shift_error)
    record_property("own_com_error_m", own_error)
    print(f"CoM shift relative error {shift_error:.3g}, own x_COM error {own_error:.3g} m")
    assert shift_error < COM_SHIFT_TOL
    assert own_error < OWN_COM_TOL
    obs = observe(twin, d_twin, idx, spec, np.random.default_rng(0), np.zeros(3), known)
    np.testing.assert_array_equal(obs.com_B, own_com)


def test_known_com_refuses_a_model_with_other_joints(robot_xml):
    from rl.benchmark.trials import KnownCom

    robot = mujoco.MjModel.from_xml_path(str(robot_xml))
    spec = mujoco.MjSpec.from_file(str(robot_xml))
    spec.joints[-1].name = "renamed_joint"
    with pytest.raises(ScenarioError, match="does not have the simulated robot's joints: .*renamed_joint"):
        KnownCom(spec.compile(), robot)


def test_wheel_delay_randomization_sets_the_motors_delay_within_their_buffer(tmp_path):
    """A drawn wheel delay acts like a written one (a torque step reaches the joint that much later); a draw
    beyond the motors' buffer, or a model without one, is refused in one line."""
    from model_gen import names as N
    from rl.randomization import RandomizationError, apply_randomization, check_randomization
    from rl.twin import parse_effects, twin_benchmark_spec

    m = twin_benchmark_spec(None, parse_effects(["latency=0.03"])).compile()  # buffer: 16 samples of 2 ms
    idx = RobotIndex.from_model(m)
    check_randomization(m, DomainRandomization(wheel_delay=(0.01, 0.03)))
    apply_randomization(m, idx, {"wheel_delay": 0.012})
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, N.wheel_actuator(1))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    d.ctrl[aid] = 1.0
    acting = []
    for _ in range(12):
        mujoco.mj_step(m, d)
        acting.append(abs(d.actuator_force[aid]) > 1e-9)
    assert acting.index(True) == round(0.012 / m.opt.timestep)  # the 30 ms of the file no longer apply
    with pytest.raises(RandomizationError, match="beyond the motors' delay buffers"):
        apply_randomization(m, idx, {"wheel_delay": 0.05})
    plain = twin_benchmark_spec(None, parse_effects([])).compile()
    with pytest.raises(RandomizationError, match=r"delay buffers hold 0\.0 ms"):
        check_randomization(plain, DomainRandomization(wheel_delay=(0.01, 0.02)), "plain.xml")


def test_a_found_latency_is_written_with_room_for_a_randomized_delay(tmp_path):
    import json

    from model_gen.robot import build_robot_spec
    from rl.randomization import check_randomization, ranges_from_robot_report
    from robot_sysid.diagnosis.model import write_improved

    finding = {"effect": "actuation_latency", "params": {"delay": 0.02}, "ci95": {"delay": [0.019, 0.021]}}
    report = {"kind": "robot", "findings": [finding]}
    (tmp_path / "r.json").write_text(json.dumps(report))
    path, _ = write_improved(build_robot_spec(), report, tmp_path / "improved.xml", {})
    dr = ranges_from_robot_report(tmp_path / "r.json")
    assert dr.wheel_delay == pytest.approx((0.016, 0.024))  # the ci95 joined with +-20 %
    check_randomization(mujoco.MjModel.from_xml_path(str(path)), dr)  # fits the written buffer
