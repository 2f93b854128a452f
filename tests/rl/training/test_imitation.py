"""Warm start (rl.imitation): the static LQR is memoryless, DAgger labels are the teacher's
torques, the fitted actor reproduces its data, and PPO receives it unchanged."""

from __future__ import annotations

import dataclasses
import json

import mujoco
import numpy as np
import pytest

from model_gen.index import RobotIndex, com_in_torso
from rl.benchmark.evaluate import run_trials, teacher_factory
from rl.benchmark.trials import calibrate, make_trials, observe, reset_trial
from rl.control.lqr import balance_tilt
from rl.policy.loading import load_policy
from rl.training.config import (
    WARM_START,
    DAggerConfig,
    EnvOptions,
    ModelSource,
    PPOSettings,
    SessionOptions,
    TrainConfig,
    WarmStartConfig,
)
from rl.training.imitation import DAggerFactory, dagger, fit_actor, load_into_ppo
from rl.training.ppo import train

TAU = 5.5
IN_PROCESS = SessionOptions(n_envs=1, progress=False, subproc=False)  # one env, no progress bar, no workers


@pytest.fixture(scope="module")
def teacher(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    return m, teacher_factory(m, "station")


def test_static_lqr_is_a_function_of_the_current_sensors(teacher):
    m, fac = teacher
    for task in ("velocity", "station"):
        spec = make_trials(task, 1, 1, 3, m)[0]
        d = reset_trial(m, spec)
        idx = RobotIndex.from_model(m)
        cal = calibrate(m, d, idx)
        obs = observe(m, d, idx, spec, np.random.default_rng(0), np.zeros(3))
        other = dataclasses.replace(obs, v_B=obs.v_B + 0.3, gyro=obs.gyro - 0.2, p_iphone=obs.p_iphone + 0.1)
        static, ramped = fac(m), dataclasses.replace(fac, options=())(m)
        for c in (static, ramped):
            c.reset(spec, cal)
        first = static.act(obs)
        for _ in range(20):  # history that would move references and integrals
            static.act(other)
        np.testing.assert_allclose(static.act(obs), first, atol=1e-12)
        r1 = ramped.act(obs)
        for _ in range(20):
            ramped.act(other)
        assert np.abs(ramped.act(obs) - r1).max() > 1e-6  # the benchmark LQR has memory


def test_balance_tilt_from_com_is_the_linearization_equilibrium(teacher, record_property):
    m, fac = teacher
    spec = dataclasses.replace(make_trials("velocity", 1, 1, 0, m)[0], yaw=0.0, roll=0.0, pitch=0.0)
    d = reset_trial(m, spec)
    roll, pitch = balance_tilt(com_in_torso(m, d, RobotIndex.from_model(m)))
    error = float(max(abs(roll - fac.tilt_ref[0]), abs(pitch - fac.tilt_ref[1])))
    record_property("balance_tilt_error_rad", error)
    print(f"balance tilt error {error:.3g} rad")
    assert error < 3.4e-6  # measured 8.6e-7 rad (2026-12-25); 4x (was 2e-4)
    assert abs(fac.tilt_ref[1]) > 1e-3  # the nominal CoM is off the axis, so this is not 0 == 0
    # a CoM 1 cm forward of the axis at 0.5 m height needs the torso pitched back by ~1.15 deg
    assert balance_tilt(np.array([0.01, 0.0, 0.5]))[1] == pytest.approx(-np.arctan(0.02), rel=1e-9)


def test_dagger_labels_are_the_teachers_torques(teacher, robot_xml, record_property):
    m, fac = teacher
    specs = [dataclasses.replace(s, horizon=40) for s in make_trials("velocity", 1, 2, 11, m)]
    res = run_trials(robot_xml, specs, DAggerFactory(fac, "velocity", TAU, None, 1.0), workers=1, progress=False)
    for r in res:
        assert r.extra["teacher_drives"]
        assert r.extra["obs"].shape == (r.steps, 16) and r.extra["action"].shape == (r.steps, 3)
        error = float(np.abs(r.extra["action"] * TAU - r.torque).max())  # teacher drove: applied = label
        record_property(f"dagger_label_error_Nm_{r.spec.trial}", error)
        print(f"dagger label error {error:.3g} N m")
        assert error < 2.5e-7  # float32 labels: measured 6.2e-8 N m (2026-12-25); 4x (was 1e-5)


@pytest.mark.slow
def test_fit_actor_reproduces_a_smooth_map(record_property):
    rng = np.random.default_rng(0)
    X = rng.normal(size=(4000, 6)) * [1, 2, 0.5, 3, 1, 1] + [0, 1, 0, -2, 0, 0]
    Wt = rng.normal(size=(3, 6)) * 0.2
    Y = np.tanh(((X - [0, 1, 0, -2, 0, 0]) / [1, 2, 0.5, 3, 1, 1]) @ Wt.T)
    layers, mean, var, mse = fit_actor(X, Y, epochs=60, seed=0)
    rel_mse = mse / float(np.var(Y))
    record_property("fit_actor_rel_mse", rel_mse)
    print(f"fit actor mse / target variance {rel_mse:.3g}")
    assert rel_mse < 0.02, mse  # within 2 % of the target variance: measured 0.0047 (2026-12-25); 4.3x
    np.testing.assert_allclose(mean, X.mean(0))
    assert len(layers) == 3 and layers[0][0].shape == (64, 6) and layers[-1][0].shape == (3, 64)


def test_dagger_student_imitates_the_teacher(teacher, robot_xml):
    m, fac = teacher
    schedule = DAggerConfig(iterations=2, trials_per_level=2, levels=(1,), horizon=150, epochs=60)
    ws = dagger("station", robot_xml, fac, TAU, schedule, workers=1)
    h = ws.history
    assert [r["beta"] for r in h] == [1.0, 0.0] and h[0]["teacher_success"] == 1.0
    assert ws.samples == ws.env_steps == sum(r["new_samples"] for r in h)
    # the teacher's own data is fitted closely; in iteration 1 the student drives into states the
    # teacher never visited, and refitting on the aggregated labels removes most of that error
    assert h[0]["fit_mse"] < 0.01, h[0]
    assert h[1]["student_success"] is not None and h[1]["label_mse_before_refit"] is not None
    assert h[1]["fit_mse"] < 0.2 * h[1]["label_mse_before_refit"], h[1]


def test_transient_trials_add_the_first_steps_of_more_initial_states(teacher, robot_xml):
    m, fac = teacher
    schedule = DAggerConfig(
        iterations=1,
        trials_per_level=1,
        levels=(1, 3),
        horizon=40,
        epochs=1,
        transient_trials_per_level=2,
        transient_horizon=15,
    )
    ws = dagger("station", robot_xml, fac, TAU, schedule, workers=1)
    # per level: one trial of 40 steps and two of 15 (the teacher survives all of them)
    assert ws.history[0]["trials"] == 6 and ws.env_steps == ws.samples == 2 * (40 + 2 * 15)
    assert ws.history[0]["transient_trials"] == 4
    with pytest.raises(ValueError, match="horizon >= 1"):
        schedule = DAggerConfig(
            iterations=1, trials_per_level=1, levels=(1,), transient_trials_per_level=1, transient_horizon=0
        )
        dagger("station", robot_xml, fac, TAU, schedule, workers=1)


def test_warm_started_training_keeps_the_actor_during_critic_warmup(tmp_path, robot_xml):
    out = tmp_path / "run"
    easy = dict(horizon=100, tilt_deg=0.0, random_arms=False, settle_steps=10)
    schedule = dataclasses.replace(
        WARM_START.dagger, iterations=1, trials_per_level=1, levels=(1,), horizon=60, transient_trials_per_level=0
    )
    cfg = train(
        TrainConfig(
            "velocity",
            out,
            steps=256,
            seed=0,
            models=ModelSource(model=str(robot_xml)),
            env=EnvOptions(overrides=easy),
            ppo=PPOSettings(n_steps=128, batch_size=64, n_epochs=2, log_std_init=-2.0),
            warm_start=WarmStartConfig(dagger=schedule, critic_warmup_rollouts=1),
            session=SessionOptions(n_envs=2, progress=False, subproc=False),
        )
    )
    w = cfg["warm_start"]
    assert cfg["train_model_kind"] == "virtual joint"
    assert w["teacher"] == "lqr-static" and w["env_steps"] == 60 and cfg["env_steps_total"] == cfg["steps_done"] + 60
    saved = json.loads((out / "config.json").read_text())
    assert saved["warm_start"]["history"][0]["new_samples"] == 60
    before, after = load_policy(out / "warm_start", "velocity"), load_policy(out, "velocity")
    # the observation statistics the actor was fitted on stay fixed while PPO collects data
    np.testing.assert_array_equal(before.obs_mean, after.obs_mean)
    np.testing.assert_array_equal(before.obs_var, after.obs_var)
    # one rollout = the whole run, and it was the critic's: the actor is the imitation one
    for (W0, b0), (W1, b1) in zip(before.layers, after.layers):
        np.testing.assert_array_equal(W0, W1)
        np.testing.assert_array_equal(b0, b1)


def test_load_into_ppo_matches_the_numpy_student(tmp_path, robot_xml, teacher, record_property):
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from rl.envs.config import EnvConfig
    from rl.envs.env import BallbotEnv

    m, fac = teacher
    schedule = DAggerConfig(iterations=1, trials_per_level=1, levels=(1,), horizon=50, epochs=5)
    ws = dagger("velocity", robot_xml, fac, TAU, schedule, workers=1)
    venv = VecNormalize(DummyVecEnv([lambda: BallbotEnv("velocity", EnvConfig(settle_steps=5))]))
    agent = PPO(
        "MlpPolicy",
        venv,
        n_steps=64,
        batch_size=64,
        device="cpu",
        policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=torch.nn.Tanh),
    )
    load_into_ppo(agent, ws, venv, log_std=-1.5)
    student = ws.as_policy("velocity", TAU)
    rng = np.random.default_rng(1)
    errors = []
    for _ in range(5):
        x = (ws.obs_mean + np.sqrt(ws.obs_var) * rng.normal(size=16)).astype(np.float32)
        a_sb3, _ = agent.predict(venv.normalize_obs(x[None]), deterministic=True)
        errors.append(float(np.abs(np.clip(a_sb3[0], -1, 1) - student.action(x)).max()))
    record_property("sb3_vs_numpy_action_error", max(errors))
    print(f"sb3 vs numpy action error {max(errors):.3g}")
    assert max(errors) < 1.6e-7  # float32 torch vs numpy: measured 3.9e-8 (2026-12-25); 4x (was 1e-5)
    assert float(agent.policy.log_std.detach().mean()) == pytest.approx(-1.5)


def test_friction_feedforward_uses_the_wheel_rates_of_the_measured_motion(teacher, record_property):
    m, fac = teacher
    from rl.control.lqr import friction_feedforward

    ff = friction_feedforward(m)
    J = np.asarray(ff.rate_map)
    idx = RobotIndex.from_model(m)
    dofs = list(idx.wheel_dofs)
    np.testing.assert_allclose(ff.coulomb, m.dof_frictionloss[dofs])
    # three wheels at 120 deg: a pure yaw turns them equally, a translation not at all on average
    yaw_spread = float(np.ptp(J[:, 4]) / np.abs(J[:, 4]).max())
    translation_sum = float(max(abs(J[:, i].sum()) / np.abs(J[:, i]).max() for i in (0, 1)))
    record_property("yaw_rate_map_spread", yaw_spread)
    record_property("translation_rate_map_sum", translation_sum)
    print(f"yaw rate-map spread {yaw_spread:.3g}, translation rate-map sum {translation_sum:.3g}")
    assert yaw_spread < 1.2e-6 and np.abs(J[:, 4]).min() > 0.5  # measured 3.0e-7 (2026-12-25); 4x (was 1e-3)
    assert translation_sum < 1.3e-5  # measured 3.2e-6; 4x (was 1e-3)
    spec = dataclasses.replace(
        make_trials("velocity", 1, 1, 5, m)[0],
        yaw=0.4,
        roll=0.0,
        pitch=0.0,
        v=(0.3, -0.2),
        w=(0.0, 0.0, 0.5),
        gyro_noise=0.0,
    )
    d = reset_trial(m, spec)
    ctrl = fac(m)
    ctrl.reset(spec, calibrate(m, d, idx))
    obs = observe(m, d, idx, spec, np.random.default_rng(0), np.zeros(3))
    rate = d.qvel[dofs]  # the simulator's wheel rates for this rolling, turning state
    dc, dv = np.asarray(ff.coulomb), np.asarray(ff.viscous)
    want = dc * np.tanh(rate / ctrl.ff_eps) + dv * rate
    ff_error = float(np.abs(ctrl.wheel_friction(obs) - want).max() / dc.max())
    record_property("friction_ff_rel_error", ff_error)
    print(f"friction feed-forward error {ff_error:.3g} of the largest Coulomb level")
    assert ff_error < 1e-9  # measured 8e-15 (2026-12-25): the same law, an identity (was 0.01)


def test_turn_lean_tilts_into_the_centripetal_acceleration(teacher):
    m, fac = teacher
    idx = RobotIndex.from_model(m)
    spec = dataclasses.replace(make_trials("velocity", 1, 1, 2, m)[0], command=(0.4, 0.0, 0.5), gyro_noise=0.0)
    d = reset_trial(m, spec)
    cal = calibrate(m, d, idx)
    obs = observe(m, d, idx, spec, np.random.default_rng(0), np.zeros(3))
    plain, lean = fac(m), dataclasses.replace(fac, options=fac.options + (("turn_lean", True),))(m)
    for c in (plain, lean):
        c.reset(spec, cal)
    dz = lean.state(obs) - plain.state(obs)
    # vx 0.4 m/s held while turning at 0.5 rad/s: a_y = 0.2 m/s^2 -> lean 0.2 / 9.81 rad towards +y (roll < 0)
    np.testing.assert_allclose(dz[2:4], [0.2 / 9.81, 0.0], atol=1e-12)
    assert np.abs(np.delete(dz, [2, 3])).max() == 0.0


def test_actor_is_released_after_the_critic_warmup_and_arm_obs_reaches_the_imitation(tmp_path, robot_xml):
    out = tmp_path / "run"
    easy = dict(horizon=100, tilt_deg=0.0, random_arms=False, settle_steps=10, arm_obs=True)
    schedule = dataclasses.replace(
        WARM_START.dagger, iterations=1, trials_per_level=1, levels=(4,), horizon=60, transient_trials_per_level=0
    )
    cfg = train(
        TrainConfig(
            "station",
            out,
            steps=512,
            seed=0,
            models=ModelSource(model=str(robot_xml)),
            env=EnvOptions(overrides=easy),
            ppo=PPOSettings(n_steps=128, batch_size=64, n_epochs=2, log_std_init=-2.0, target_kl=0.02, gamma=0.995),
            warm_start=WarmStartConfig(dagger=schedule, critic_warmup_rollouts=1),
            session=SessionOptions(n_envs=2, progress=False, subproc=False),
        )
    )
    assert cfg["obs_dim"] == 24 and cfg["steps_done"] >= 512  # two rollouts: one critic-only, one PPO
    from stable_baselines3 import PPO

    agent = PPO.load(str(out / "policy.zip"), device="cpu")
    assert agent.target_kl == 0.02 and agent.gamma == 0.995  # --target-kl / --gamma reach SB3
    before, after = load_policy(out / "warm_start", "station"), load_policy(out, "station")
    assert before.layers[0][0].shape == (64, 24)
    assert max(np.abs(W1 - W0).max() for (W0, _), (W1, _) in zip(before.layers, after.layers)) > 0.0


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--warm-start-iterations", "2"], "--warm-start-iterations needs --warm-start lqr"),
        (["--warm-start", "lqr", "--resume"], "cannot be combined with --resume"),
        (["--warm-start", "lqr", "--warm-start-iterations", "0"], "--warm-start-iterations must be at least 1"),
        (["--learning-rate", "0"], "--learning-rate must be positive"),
        (["--target-kl", "-0.01"], "--target-kl must be positive"),
        (["--critic-warmup-rollouts", "5"], "--critic-warmup-rollouts needs --warm-start lqr"),
        (["--warm-start", "lqr", "--critic-warmup-rollouts", "-1"], "--critic-warmup-rollouts must be 0 or more"),
        (["--gamma", "1.5"], "--gamma must be in (0, 1]"),
        (["--gamma", "0"], "--gamma must be in (0, 1]"),
        (["--target-kl", "0"], "--target-kl must be positive"),
        (["--resume", "--target-kl", "0.01", "--learning-rate", "1e-4"], "drop --learning-rate, --target-kl"),
        (["--resume", "--free-ball"], "--resume keeps the run's own"),
        (["--warm-start-trials", "4"], "--warm-start-trials needs --warm-start lqr"),
        (["--warm-start-transient-trials", "4"], "--warm-start-transient-trials needs --warm-start lqr"),
        (["--warm-start-epochs", "10"], "--warm-start-epochs needs --warm-start lqr"),
        (["--warm-start", "lqr", "--warm-start-trials", "0"], "--warm-start-trials must be at least 1"),
        (
            ["--warm-start", "lqr", "--warm-start-transient-trials", "-1"],
            "--warm-start-transient-trials must be at least 0",
        ),
        (["--warm-start", "lqr", "--warm-start-epochs", "0"], "--warm-start-epochs must be at least 1"),
        (["--torque-limit", "0"], "--torque-limit must be positive"),
    ],
)
def test_cli_refuses_bad_warm_start_and_ppo_options(tmp_path, capsys, extra, message):
    from ballbot.cli import main

    rc = main(["train", "--task", "velocity", "--fit", "x.json", "--out", str(tmp_path / "r"), *extra])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()  # refused before anything was written


def test_free_ball_training_steps_the_evaluation_model(tmp_path, robot_xml):
    out = tmp_path / "run"
    easy = dict(horizon=50, tilt_deg=0.0, random_arms=False, settle_steps=10)
    cfg = train(
        TrainConfig(
            "station",
            out,
            steps=64,
            seed=0,
            models=ModelSource(model=str(robot_xml), free_ball=True),
            env=EnvOptions(overrides=easy),
            ppo=PPOSettings(n_steps=64, batch_size=32, n_epochs=1),
            session=IN_PROCESS,
        )
    )
    assert cfg["train_model_kind"] == "free ball (evaluation model)"
    assert cfg["env"]["model_path"] == cfg["provenance"]["eval_model"]["path"]
    m_path = cfg["env"]["model_path"]
    m = mujoco.MjModel.from_xml_path(m_path)
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "virtual_ball_joint") < 0
    assert cfg["steps_done"] >= 64
    # a resumed run keeps its own training model
    from rl.training.ppo import TrainError

    with pytest.raises(TrainError, match="--resume keeps the run's own"):
        free_ball = ModelSource(free_ball=True)
        train(TrainConfig("station", out, steps=128, resume=True, models=free_ball, session=IN_PROCESS))
    cfg2 = train(TrainConfig("station", out, steps=128, resume=True, session=IN_PROCESS))
    assert cfg2["train_model_kind"] == "free ball (evaluation model)" and cfg2["env"]["model_path"] == m_path


def test_teacher_yaw_weight_is_per_task(robot_xml):
    from rl.control.lqr import teacher_q

    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    kv, ks = np.array(teacher_factory(m, "velocity").K), np.array(teacher_factory(m, "station").K)
    assert (teacher_q("velocity"), teacher_q("station")) == ("wz=400", "wz=150")
    assert np.abs(kv[:, 9]).sum() > 1.3 * np.abs(ks[:, 9]).sum()  # stiffer yaw-rate loop for tracking
    assert np.abs(kv[:, :9] - ks[:, :9]).max() < 0.05 * np.abs(ks[:, :9]).max()  # the rest nearly as is


def test_resume_refuses_a_new_torque_limit(tmp_path):
    from rl.training.ppo import TrainError

    run = tmp_path / "run"
    run.mkdir()
    for f in ("policy.zip", "vecnormalize.pkl"):
        (run / f).write_bytes(b"")
    (run / "config.json").write_text(
        json.dumps(
            {
                "schema": "ballbot-sysid/rl-policy/1",
                "task": "velocity",
                "env": {"task": "velocity", "torque_limit": None},
            }
        )
    )
    with pytest.raises(TrainError, match="keeps the run's action scale"):
        train(TrainConfig("velocity", run, steps=10, resume=True, env=EnvOptions(overrides={"torque_limit": 2.2})))


def test_randomized_dagger_trials_draw_their_own_friction_and_run_on_it(teacher, robot_xml):
    """Each randomized DAgger trial carries its own draw (reproducible from its seed, inside the ranges,
    different between trials), and the trial's model has exactly those values."""
    from rl.benchmark.trials import trial_model
    from rl.randomization import DomainRandomization
    from rl.training.imitation import dagger_trials

    m, _ = teacher
    dr = DomainRandomization(floor_slide=None, wheel_coulomb=(0.02, 0.04), torsion=(0.01, 0.02))
    a = dagger_trials("velocity", m, 3, (1, 3), 2, 40, 1, 15, randomization=dr)
    b = dagger_trials("velocity", m, 3, (1, 3), 2, 40, 1, 15, randomization=dr)
    plain = dagger_trials("velocity", m, 3, (1, 3), 2, 40, 1, 15)
    assert [s.randomization for s in a] == [s.randomization for s in b]
    assert all(s.randomization is None for s in plain)
    assert [dataclasses.replace(s, randomization=None) for s in a] == plain  # only the physics differs
    coulomb = np.array([s.randomization["wheel_coulomb"] for s in a])
    assert coulomb.shape == (6, 3) and np.all((coulomb >= 0.02) & (coulomb <= 0.04))
    assert len({tuple(c) for c in coulomb}) == 6 and all("floor_slide" not in s.randomization for s in a)
    idx = RobotIndex.from_model(m)
    mt = trial_model(m, a[0])
    np.testing.assert_allclose(mt.dof_frictionloss[list(idx.wheel_dofs)], coulomb[0])
    assert np.array_equal(m.dof_frictionloss, mujoco.MjModel.from_xml_path(str(robot_xml)).dof_frictionloss)


def test_ranges_from_a_robot_report_take_the_findings_ci95_and_keep_the_prior_elsewhere(tmp_path):
    from rl.randomization import DomainRandomization, RandomizationError, ranges_from_robot_report

    report = {
        "kind": "robot",
        "findings": [
            {"effect": "wheel_coulomb_friction", "params": {"Dc": 0.05}, "ci95": {"Dc": [0.049, 0.051]}},
            {"effect": "ball_floor_torsional_friction", "params": {"mu_torsion": 0.002},
             "ci95": {"mu_torsion": [0.0005, 0.0045]}},
            {"effect": "torso_com_offset", "params": {"dx": 0.01}, "ci95": {"dx": [0.009, 0.011]}},
        ],
    }  # fmt: skip
    path = tmp_path / "robot.json"
    path.write_text(json.dumps(report))
    prior = DomainRandomization(floor_slide=(0.6, 1.2), wheel_coulomb=(0.08, 0.12), torsion=None)
    dr = ranges_from_robot_report(path, prior)
    assert dr.wheel_coulomb == pytest.approx((0.04, 0.06))  # a ci95 of +-0.001 widened to +-20 %
    assert dr.torsion == pytest.approx((0.0005, 0.0045))  # wider than +-20 %: the ci95 itself
    assert dr.floor_slide == (0.6, 1.2) and "floor_slide prior" in dr.source and "sha256" in dr.source
    path.write_text(json.dumps({"kind": "motor", "findings": []}))
    with pytest.raises(RandomizationError, match="not a robot diagnosis report"):
        ranges_from_robot_report(path)
    path.write_text("{")
    with pytest.raises(RandomizationError, match="not a readable JSON report"):
        ranges_from_robot_report(path)


def test_training_randomized_from_a_robot_report_records_its_ranges(tmp_path, robot_xml):
    from rl.training.ppo import TrainError

    report = tmp_path / "robot.json"
    finding = {"effect": "wheel_coulomb_friction", "params": {"Dc": 0.05}, "ci95": {"Dc": [0.049, 0.051]}}
    report.write_text(json.dumps({"kind": "robot", "findings": [finding]}))
    out = tmp_path / "run"
    easy = dict(horizon=60, tilt_deg=0.0, random_arms=False, settle_steps=10)
    schedule = dataclasses.replace(
        WARM_START.dagger, iterations=1, trials_per_level=1, levels=(1,), horizon=30, transient_trials_per_level=0
    )
    ws = WarmStartConfig(dagger=schedule, critic_warmup_rollouts=1)
    base = TrainConfig(
        "velocity", out, steps=64, seed=0, models=ModelSource(model=str(robot_xml)), session=IN_PROCESS
    )  # fmt: skip
    randomized = EnvOptions(overrides=easy, randomize_from=report)
    ppo = PPOSettings(n_steps=64, batch_size=32, n_epochs=1)
    cfg = train(dataclasses.replace(base, ppo=ppo, warm_start=ws, env=randomized))
    assert cfg["warm_start"]["randomized"] is True
    assert "robot diagnosis robot.json" in cfg["friction_randomization"]
    assert cfg["env"]["friction"]["wheel_coulomb"] == pytest.approx([0.04, 0.06])
    with pytest.raises(TrainError, match="no such file"):
        missing = EnvOptions(overrides=easy, randomize_from=tmp_path / "missing.json")
        train(dataclasses.replace(base, out=tmp_path / "other", env=missing))
    with pytest.raises(TrainError, match="--resume keeps the run's own"):
        session = SessionOptions(n_envs=1, progress=False)
        env = EnvOptions(randomize_from=report)
        train(TrainConfig("velocity", out, steps=128, resume=True, env=env, session=session))
    late = {"effect": "actuation_latency", "params": {"delay": 0.02}, "ci95": {"delay": [0.019, 0.021]}}
    report.write_text(json.dumps({"kind": "robot", "findings": [late]}))  # the model has no delay buffer
    with pytest.raises(TrainError, match="delay buffers hold 0.0 ms"):
        train(dataclasses.replace(base, out=tmp_path / "late", env=randomized))
