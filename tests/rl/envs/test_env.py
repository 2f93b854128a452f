"""RL environments: registration, shapes, the paper's reward formulas, resets, randomization, obs map."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest

from model_gen.index import RobotIndex
from rl.envs.config import REWARD_WEIGHTS, EnvConfig
from rl.envs.env import ENV_IDS, BallbotEnv, reset_state
from rl.envs.observation import OBS_DIM
from rl.envs.reward import reward_terms
from rl.randomization import DomainRandomization, domain_randomize, ranges_from_fit


@pytest.fixture(scope="module")
def vj_xml(tmp_path_factory):
    import model_gen

    p, _ = model_gen.generate(
        None, kind="robot", virtual_joint=True, out=tmp_path_factory.mktemp("vj") / "vj.xml", speed_seconds=0.0
    )
    return str(p)


@pytest.mark.parametrize("task", ["velocity", "station"])
def test_registered_env_resets_and_steps(task, vj_xml):
    env = gym.make(ENV_IDS[task], config=EnvConfig(task=task, model_path=vj_xml))
    assert env.spec.max_episode_steps == {"velocity": 1000, "station": 2000}[task]
    obs, info = env.reset(seed=1)
    assert obs.shape == (OBS_DIM[task],) == env.observation_space.shape and obs.dtype == np.float32
    assert np.isfinite(obs).all()
    u = env.unwrapped
    assert u.frame_skip == 5 and u.dt == pytest.approx(0.01) and u.tau_max == pytest.approx(5.5)
    for _ in range(30):
        obs, r, term, trunc, info = env.step(env.action_space.sample())
        assert obs.shape == (OBS_DIM[task],) and np.isfinite(obs).all() and np.isfinite(r)
        assert set(info["reward_terms"]) == set(REWARD_WEIGHTS[task])
        assert r == pytest.approx(sum(info["reward_terms"].values()))
        if term or trunc:
            obs, _ = env.reset()
    env.close()


def test_arm_obs_ablation_shape(vj_xml, record_property):
    env = BallbotEnv("station", EnvConfig(task="station", model_path=vj_xml, arm_obs=True))
    obs, _ = env.reset(seed=0)
    assert obs.shape == (24,)
    error = float(np.abs(obs[8:18] - env.data.qpos[list(env.n.arm_qadr)]).max())  # joints replace x_COM
    record_property("arm_obs_error_rad", error)
    print(f"arm obs error {error:.3g} rad")
    assert error < 2.5e-7  # float32 rounding: measured 5.7e-8 rad (2026-12-25); 4x (was 1e-5)


def test_velocity_reward_terms_match_paper():
    s = dict(
        v_xy=[0.1, 0.0],
        cmd=[0.2, -0.1, 0.3],
        w=[0.5, -0.2, 0.25],
        roll=0.0,
        pitch=0.0,
        pos_err=[0, 0],
        yaw_err=0.0,
        a=[0.5, 0.5, -0.5],
        a_prev=[0.0, 0.0, 0.5],
        healthy=True,
    )
    t = reward_terms("velocity", EnvConfig(task="velocity"), s)
    assert t["lin_vel"] == pytest.approx(math.exp(-(0.1**2 + 0.1**2) / 0.07**2))
    assert t["yaw_vel"] == pytest.approx(math.exp(-(0.05**2) / 0.07**2))
    assert t["ang_vel"] == pytest.approx(0.25 + 0.04)
    assert t["torque"] == pytest.approx(0.75)
    assert t["action_rate"] == pytest.approx(0.25 + 0.25 + 1.0)
    assert t["alive"] == 1.0
    assert REWARD_WEIGHTS["velocity"] == {
        "lin_vel": 0.5,
        "yaw_vel": 0.5,
        "ang_vel": -0.1,
        "torque": -0.1,
        "action_rate": -0.1,
        "alive": 1.0,
    }
    tanh = reward_terms("velocity", EnvConfig(task="velocity", kernel="tanh", sigma=0.1), {**s, "healthy": False})
    assert tanh["lin_vel"] == pytest.approx(1 - math.tanh(math.sqrt(0.02) / 0.1)) and tanh["alive"] == 0.0


def test_station_reward_terms_match_paper():
    s = dict(
        v_xy=[0, 0],
        cmd=[0, 0, 0],
        w=[0.1, 0.2, -0.2],
        roll=0.1,
        pitch=-0.2,
        pos_err=[0.3, -0.4],
        yaw_err=0.5,
        a=[1.0, 0.0, 0.0],
        a_prev=[0.0, 0.0, 0.0],
        healthy=True,
    )
    t = reward_terms("station", EnvConfig(task="station"), s)
    assert t["pos_heading"] == pytest.approx(1 - math.tanh(math.sqrt(0.09 + 0.16 + 0.25)))
    assert t["ang_vel"] == pytest.approx(0.09) and t["tilt"] == pytest.approx(0.05)
    assert t["torque"] == pytest.approx(1.0) and t["action_rate"] == pytest.approx(1.0)
    assert REWARD_WEIGHTS["station"] == {
        "pos_heading": 1.0,
        "ang_vel": -0.001,
        "tilt": -0.001,
        "torque": -0.01,
        "action_rate": -0.01,
        "alive": 1.0,
    }


def test_termination_beyond_20_degrees(vj_xml):
    env = BallbotEnv("velocity", EnvConfig(task="velocity", model_path=vj_xml))
    env.reset(seed=0)
    env.data = reset_state(
        env.model,
        env.n,
        np.zeros(10),
        np.zeros(2),
        (math.radians(21), 0.0, 0.0),
        np.zeros(2),
        np.zeros(3),
        settle_steps=20,
    )
    _, r, term, trunc, info = env.step(np.zeros(3))
    assert term and not trunc and info["reward_terms"]["alive"] == 0.0


def test_reset_distribution_and_masked_commands(vj_xml):
    env = BallbotEnv("velocity", EnvConfig(task="velocity", model_path=vj_xml, settle_steps=5))
    env.reset(seed=3)
    prev = env.command.copy()
    kinds = set()
    for _ in range(12):
        env.reset()
        for old, new in zip(prev, env.command):
            if new == old:
                kinds.add("hold")
            elif new == 0.0:
                kinds.add("zero")
            else:
                assert -0.5 <= new <= 0.5
                kinds.add("replace")
        prev = env.command.copy()
        from model_gen.rotations import euler_zyx

        roll, pitch, _ = euler_zyx(env.data.xmat[env.n.torso].reshape(3, 3))
        assert abs(roll) <= math.radians(5) + 1e-9 and abs(pitch) <= math.radians(5) + 1e-9
        qa = env.data.qpos[list(env.n.arm_qadr)]
        assert np.all(qa >= env.n.arm_ranges[:, 0] - 0.05) and np.all(qa <= env.n.arm_ranges[:, 1] + 0.05)
    assert kinds == {"hold", "zero", "replace"}


def test_reset_velocity_rolls_without_slip(vj_xml, record_property):
    env = BallbotEnv("station", EnvConfig(task="station", model_path=vj_xml))
    m = env.model
    d = reset_state(m, env.n, np.zeros(10), np.array([0.2, -0.1]), (0.0, 0.0, 0.3), np.array([0.3, -0.2]), np.zeros(3))
    v6 = np.zeros(6)
    mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, env.n.ball, v6, 0)
    v_error = float(np.abs(v6[3:5] - [0.3, -0.2]).max())
    xy_error = float(np.abs(d.xpos[env.n.ball][:2] - [0.2, -0.1]).max())
    record_property("reset_ball_velocity_error_m_s", v_error)
    record_property("reset_ball_xy_error_m", xy_error)
    print(f"reset ball velocity error {v_error:.3g} m/s, position error {xy_error:.3g} m")
    assert v_error < 1e-9  # measured 5.6e-17 m/s (2026-12-25): an identity (was 1e-6)
    assert xy_error < 1e-9  # measured 0 m: an identity (was 1e-6)


def test_domain_randomize_is_pure_and_in_range(vj_xml):
    m = mujoco.MjModel.from_xml_path(vj_xml)
    before = (m.pair_friction.copy(), m.dof_frictionloss.copy())
    fr = DomainRandomization(floor_slide=(0.6, 1.2), wheel_coulomb=(0.08, 0.12), torsion=(0.01, 0.5))
    a = domain_randomize(m, np.random.default_rng(5), fr)
    b = domain_randomize(m, np.random.default_rng(5), fr)
    assert np.array_equal(m.pair_friction, before[0]) and np.array_equal(m.dof_frictionloss, before[1])
    assert np.array_equal(a.pair_friction, b.pair_friction) and np.array_equal(a.dof_frictionloss, b.dof_frictionloss)
    n = RobotIndex.from_model(a)
    wc = a.dof_frictionloss[list(n.wheel_dofs)]
    assert np.all((wc >= 0.08) & (wc <= 0.12)) and len(set(wc)) == 3
    changed = np.flatnonzero((a.pair_friction != m.pair_friction).any(axis=1))
    assert len(changed) >= 1
    for p in changed:
        assert 0.6 <= a.pair_friction[p, 0] <= 1.2 and 0.01 <= a.pair_friction[p, 2] <= 0.5
        assert {m.geom_bodyid[a.pair_geom1[p]], m.geom_bodyid[a.pair_geom2[p]]} == {0, n.ball}
    off = domain_randomize(m, np.random.default_rng(5), None)
    assert np.array_equal(off.dof_frictionloss, m.dof_frictionloss)


def test_friction_range_from_fit_report(record_property):
    from pathlib import Path

    rep = Path(__file__).resolve().parents[3] / "data" / "policies" / "velocity" / "fit_report.json"
    if not rep.exists():
        pytest.skip("no shipped fit report")
    fr = ranges_from_fit(rep)
    lo, hi = fr.wheel_coulomb
    assert lo < 0.1 < hi  # ci95 is tiny: widened to +-20 %
    width_error = abs((hi - lo) / 0.04 - 1.0)
    record_property("widened_range_rel_error", width_error)
    print(f"widened range relative error {width_error:.3g}")
    assert width_error < 5.4e-5  # the fitted Dc's distance from 0.1: measured 1.34e-5 (2026-12-25); 4x (was 0.05)
    assert "widened" in fr.source and "sha256" in fr.source
    strict = ranges_from_fit(rep, floor_frac=0.0)
    width = strict.wheel_coulomb[1] - strict.wheel_coulomb[0]
    record_property("strict_ci95_width", width)
    assert width < 5.7e-5 and "widened" not in strict.source  # measured 1.42e-5; 4x (was 1e-4)


# the env's observation against the PolicyController's, largest abs difference (normalised units), per task:
# velocity measured 0 (an identity), station 2.2e-4 (2026-12-25); 4.6x
OBS_MAP_TOL = {"velocity": 1e-9, "station": 1e-3}


def test_observation_map_matches_benchmark_sensors(robot_xml, record_property):
    """The env's observation and the PolicyController's (built from the benchmark's sensors) agree."""
    from model_gen.index import RobotIndex
    from rl.benchmark.trials import calibrate, make_trials, observe, reset_trial
    from rl.policy.loading import LoadedPolicy, PolicyController

    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    idx = RobotIndex.from_model(m)
    for task in ("velocity", "station"):
        spec = dataclasses.replace(make_trials(task, 4, 1, 3, m)[0], gyro_noise=0.0)
        d = reset_trial(m, spec, idx)
        calib = calibrate(m, d, idx)
        for _ in range(20):
            mujoco.mj_step(m, d)
        prev = np.array([0.5, -1.0, 2.0])
        o = observe(m, d, idx, spec, np.random.default_rng(0), prev)
        pc = PolicyController(
            LoadedPolicy({"task": task, "torque_limit": 5.5, "env": {}}, [], np.zeros(1), np.ones(1), 10.0, 1e-8)
        )
        pc.reset(spec, calib)
        env = BallbotEnv(task, EnvConfig(task=task, model_path=str(robot_xml), gyro_noise=0.0))
        env.data, env.command, env.prev_a = d, np.asarray(spec.command), prev / 5.5
        expect = env._obs(env._state(np.zeros(3)))
        error = float(np.abs(pc.observation(o) - expect).max())
        record_property(f"observation_map_error_{task}", error)
        print(f"{task}: observation map error {error:.3g}")
        assert error < OBS_MAP_TOL[task]


def test_torque_limit_scales_actions_and_is_bounded_by_the_motors(vj_xml):
    from rl.envs.config import EnvError

    env = BallbotEnv("velocity", EnvConfig(task="velocity", model_path=vj_xml, torque_limit=2.2, settle_steps=5))
    env.reset(seed=0)
    env.step(np.array([1.0, -0.5, 0.25]))
    assert env.tau_max == 2.2
    assert env.data.ctrl[list(env.n.wheel_actuators)] == pytest.approx([2.2, -1.1, 0.55])
    assert BallbotEnv("velocity", EnvConfig(task="velocity", model_path=vj_xml)).tau_max == 5.5  # RobStride 05
    with pytest.raises(EnvError, match=r"torque limit 9.0 N m must be in \(0, 5.5\]"):
        BallbotEnv("velocity", EnvConfig(task="velocity", model_path=vj_xml, torque_limit=9.0))
