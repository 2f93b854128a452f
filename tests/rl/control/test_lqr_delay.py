"""LQR on robots whose wheel motors carry MuJoCo's actuator ``delay`` (a latency finding of ``ballbot diagnose``).

The models are the generated robot with the delay written by the diagnosis' own writer
(``model_gen.mjcf_mapping.apply_latency``) on all three wheel motors.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.mjcf_mapping import Target, apply_latency
from rl.benchmark.evaluate import LQRFactory, lqr_factory, teacher_factory
from rl.benchmark.trials import make_trials, run_trial
from rl.control.linearize import (
    REDUCED_STATE,
    DelayModelError,
    balance_tilt,
    delay_free_model,
    linearize,
    reduced_state,
    upright_data,
    wheel_delay_steps,
)
from rl.control.lqr import (
    DEFAULT_Q_MAX,
    DEFAULT_R_MAX,
    LQRController,
    design,
    design_model,
    frictionless_copy,
    parse_weights,
    solve_lqr,
)

DELAYS_MS = (10, 15, 20, 30, 40)
# the augmented reduced model against MuJoCo's delayed plant, relative errors per delay [ms]: the drift
# before the torque arrives (fraction of the final response), the first responding period, the later ones.
# 3-5x the error measured on the same case (2026-12-25); the old bounds (0.05, 0.2, 0.25) were 1.3-2.2x the
# measured first/later errors and are now 3x.
AUGMENTED_TOL = {
    15: {"drift": 0.039, "first": 0.47, "later": 0.54},  # measured 0.0096 0.155 0.177
    20: {"drift": 0.046, "first": 0.28, "later": 0.53},  # measured 0.0116 0.091 0.176
    40: {"drift": 0.052, "first": 0.28, "later": 0.53},  # measured 0.0130 0.092 0.175
}
# The predictor form is the delay-free gain and its poles exactly: identities at round-off (measured 1.7e-12 and
# 3.5e-12 relative gain error, 6e-14 and 2e-13 pole error at 20 and 40 ms; 8e-11 on another machine)
ROUND_OFF = 1e-9


def write_delayed(robot_xml: Path, delay_ms: int, out_dir: Path) -> Path:
    """The robot with ``delay_ms`` on every wheel motor, as ``ballbot diagnose --write-model`` writes it."""
    spec = mujoco.MjSpec.from_file(str(robot_xml))
    for joint, actuator in zip(N.WHEEL_JOINTS, N.WHEEL_ACTUATORS):
        apply_latency(Target(spec, joint, actuator, spec.option.timestep), {"delay": delay_ms / 1000.0})
    spec.compile()
    path = out_dir / f"robot_delay_{delay_ms}ms.xml"
    path.write_text(spec.to_xml())
    return path


@pytest.fixture(scope="module")
def delayed(robot_xml, tmp_path_factory) -> dict[int, Path]:
    out = tmp_path_factory.mktemp("delayed")
    return {ms: write_delayed(robot_xml, ms, out) for ms in DELAYS_MS}


@functools.cache
def _model(path: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(path)


@functools.cache
def _design(path: str):
    return design(_model(path), model_path=path)


@functools.cache
def _trials(plant: str, gains: str, task: str, n: int, teacher: bool = False) -> tuple:
    """(success, tilt RMS [deg] about the balance tilt) of n level-1 trials (seed 0) of the LQR designed
    on the model ``gains`` run on the model ``plant``."""
    m = _model(plant)
    mg = _model(gains)
    fac = teacher_factory(mg, task, model_path=gains) if teacher else lqr_factory(mg, model_path=gains)
    tilt0 = np.array(_design(gains).z_eq[2:4])
    out = []
    for spec in make_trials(task, 1, n, 0, m):
        r = run_trial(m, spec, fac(m))
        out.append((r.success, float(np.sqrt(np.mean(np.degrees(r.tilt - tilt0) ** 2)))))
    return tuple(out)


def test_delay_steps_are_what_mujoco_applies(delayed):
    """The physics-step delay the design uses is the one MuJoCo applies from the start of a trial (reset clock)."""
    for ms, path in delayed.items():
        m = _model(str(path))
        idx = RobotIndex.from_model(m)
        steps = wheel_delay_steps(m, idx)
        assert list(steps) == [math.ceil(ms / 2 - 1e-9)] * 3  # 15 ms -> 8 steps of 2 ms (zoh rounds up)
        d = upright_data(m, idx)  # settles, then sets the clock back to 0 and restamps the delay buffers
        a = idx.wheel_actuators[1]
        first = None
        for k in range(40):
            d.ctrl[a] = 0.3
            mujoco.mj_step(m, d)
            if abs(d.actuator_force[a]) > 0.15:
                first = k
                break
        assert first == steps[1], f"{ms} ms: torque arrives after {first} physics steps, design assumes {steps[1]}"


def test_delay_free_model_is_the_same_model_without_the_delay(delayed, robot_xml):
    path = delayed[20]
    m = mujoco.MjModel.from_xml_path(str(path))
    m.dof_damping[RobotIndex.from_model(m).wheel_dofs[0]] = 0.0123  # changed after loading: must carry over
    free = delay_free_model(m, path)
    assert m.nhistory > 0 and free.nhistory == 0 and not free.actuator_delay.any()
    for name in ("body_mass", "body_inertia", "dof_damping", "dof_frictionloss", "dof_armature", "geom_friction"):
        assert np.array_equal(getattr(free, name), getattr(m, name)), name
    for name in ("actuator_gainprm", "actuator_biasprm", "actuator_ctrlrange", "actuator_gear"):
        assert np.array_equal(getattr(free, name), getattr(m, name)), name
    assert free.opt.timestep == m.opt.timestep and free.opt.noslip_iterations == m.opt.noslip_iterations
    m0 = mujoco.MjModel.from_xml_path(str(robot_xml))
    assert delay_free_model(m0) is m0  # nothing to remove: the model itself
    # no path: MuJoCo's copy of the XML loaded last (here: the one just loaded)
    m_last = mujoco.MjModel.from_xml_path(str(path))
    assert delay_free_model(m_last).nhistory == 0
    mujoco.MjModel.from_xml_string("<mujoco/>")  # another model loaded last: one-line error that asks for the path
    with pytest.raises(DelayModelError, match="pass the model path"):
        delay_free_model(m_last)


def test_augmented_model_predicts_the_delayed_plant(delayed, record_property):
    """Constant wheel torques from rest on the friction-free delayed robot (MuJoCo's own delay) against the
    augmented reduced model and against the delay-unaware one."""
    for ms in (15, 20, 40):
        path = str(delayed[ms])
        d = _design(path)
        mf = frictionless_copy(_model(path))  # keeps the delay
        idx = RobotIndex.from_model(mf)
        d0 = upright_data(mf, idx, tilt=balance_tilt(mf, idx))
        z_eq = reduced_state(mf, d0, idx)
        u = np.array([0.2, -0.1, 0.05])
        sim = mujoco.MjData(mf)
        mujoco.mj_copyData(sim, mf, d0)
        xa, zu = np.zeros(d.A_aug.shape[0]), np.zeros(10)
        p = d.delay.periods[0]
        zs, za, zus = [], [], []
        for _ in range(p + 5):
            sim.ctrl[list(idx.wheel_actuators)] = u
            for _ in range(5):
                mujoco.mj_step(mf, sim)
            mujoco.mj_forward(mf, sim)
            zs.append(reduced_state(mf, sim, idx) - z_eq)
            xa = d.A_aug @ xa + d.B_aug @ u
            zu = d.A @ zu + d.B @ u
            za.append(xa[:10].copy())
            zus.append(zu.copy())
        final = np.linalg.norm(zs[-1])
        assert all(np.linalg.norm(za[k]) == 0.0 for k in range(p))  # the torque has not arrived yet
        drift = max(float(np.linalg.norm(zs[k]) / final) for k in range(p))  # only the equilibrium drift
        first = p  # the first period with a response (a partial one for a sub-period delay)
        errs = [float(np.linalg.norm(zs[k] - za[k]) / np.linalg.norm(zs[k])) for k in range(first, len(zs))]
        measured = {"drift": drift, "first": errs[0], "later": max(errs[1:])}
        for key, value in measured.items():
            record_property(f"augmented_{key}_rel_error_{ms}ms", value)
        print(f"{ms} ms: {measured}")
        for key, tol in AUGMENTED_TOL[ms].items():
            assert measured[key] < tol, f"{ms} ms: {key} relative error {measured[key]:.3g}, tolerance {tol}"
        unaware = np.linalg.norm(zs[first] - zus[first]) / np.linalg.norm(zs[first])
        assert unaware > 0.5, f"{ms} ms: the delay-free model should be far off ({unaware:.2f})"  # 0.85-3.4


def test_whole_period_delay_is_the_delay_free_gain_on_the_predicted_state(delayed, robot_xml, record_property):
    m0 = mujoco.MjModel.from_xml_path(str(robot_xml))
    d0 = design(m0)
    for ms in (20, 40):
        d = _design(str(delayed[ms]))
        h = d.delay.history
        assert d.delay.steps == (ms // 2,) * 3 and h == ms // 10 and d.delay.sub == (0, 0, 0)
        assert d.K.shape == (3, 10) and d.K_history.shape == (3, 3 * h)
        # same linearization as the delay-free model, the gain on z is larger (it predicts)
        assert np.allclose(d.A, d0.A, atol=1e-9) and np.allclose(d.B, d0.B, atol=1e-9)
        assert np.abs(d.K - d0.K).max() > 1.0
        # predictor form: the delay-free LQR gain on the state predicted h periods ahead, nothing else
        gain_error = float(np.abs(d.K_pred - d0.K).max() / np.abs(d0.K).max())
        record_property(f"predictor_gain_rel_error_{ms}ms", gain_error)
        print(f"{ms} ms: predictor gain relative error {gain_error:.3g}")
        assert gain_error < ROUND_OFF
        assert np.abs(d.K_pred_history).max() < ROUND_OFF  # measured 4e-16
        # its closed loop: the delay-free loop's eigenvalues plus 3h at zero
        lam = np.sort_complex(d.eig_closed[np.abs(d.eig_closed) > 1e-3])
        pole_error = float(np.abs(lam - np.sort_complex(d0.eig_closed)).max())
        record_property(f"closed_loop_pole_error_{ms}ms", pole_error)
        print(f"{ms} ms: closed-loop pole error {pole_error:.3g}")
        assert pole_error < ROUND_OFF
        # the delay-unaware gain on the delayed linear plant: a poorly damped mode at the control Nyquist rate
        Ku = np.hstack([d0.K, np.zeros((3, 3 * h))])
        z = np.linalg.eigvals(d.A_aug - d.B_aug @ Ku)
        s = np.log(z[np.abs(z) > 1e-3].astype(complex)) / d.dt
        zeta = float((-s.real / np.abs(s)).min())
        assert zeta < (0.5 if ms == 20 else 0.3), f"{ms} ms: min damping ratio {zeta:.3f}"  # 0.36 / 0.20
    # sub-period part (15 ms = 1 period + 3 of 5 physics steps): predictor form still equals the augmented law
    d = _design(str(delayed[15]))
    assert d.delay.periods == (1,) * 3 and d.delay.sub == (3,) * 3 and d.delay.history == 2
    rng = np.random.default_rng(0)
    x = rng.normal(size=10 + 3 * d.delay.history)
    u_aug = np.hstack([d.K, d.K_history]) @ x
    u_pred = d.K_pred @ (d.predictor @ x) + d.K_pred_history @ x[10:]
    assert np.allclose(u_pred, u_aug, rtol=1e-9, atol=1e-9)
    assert np.abs(d.eig_closed).max() < 0.99


def test_without_delay_gains_and_actions_are_unchanged(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    d = design(m)
    lin = linearize(design_model(m))
    Q = np.diag(parse_weights(None, REDUCED_STATE, DEFAULT_Q_MAX))
    R = np.diag(parse_weights(None, N.WHEEL_JOINTS, DEFAULT_R_MAX))
    assert np.array_equal(d.K, solve_lqr(lin.A, lin.B, Q, R))
    assert d.delay is None and d.K_history is None and d.predictor is None
    assert d.to_json()["input_delay_s"] == [0.0, 0.0, 0.0] and d.to_json()["input_history_periods"] == 0
    c = LQRController.from_design(d)
    assert c.K_history is None and c.predictor is None
    fac = lqr_factory(m)
    assert fac == LQRFactory(K=tuple(map(tuple, d.K.tolist())), tilt_ref=(float(d.z_eq[2]), float(d.z_eq[3])))


@pytest.mark.parametrize("ms", (10, 20, 30, 40))
def test_cli_lqr_reports_the_delay(ms, delayed, robot_xml, tmp_path, capsys):
    out, out0 = tmp_path / "lqr.json", tmp_path / "lqr0.json"
    assert main(["lqr", "--model", str(delayed[ms]), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"input delay (wheel_0..2): {ms:.1f} ms, accounted as {ms // 2} physics steps" in text
    assert f"last {ms // 10} commands" in text and "controllable: yes" in text
    j = json.loads(out.read_text())
    assert main(["lqr", "--model", str(robot_xml), "--json", str(out0)]) == 0
    assert set(json.loads(out0.read_text())) <= set(j)  # every key of a delay-free model, same meaning
    assert j["input_delay_s"] == pytest.approx([ms / 1000] * 3)
    assert j["input_delay_physics_steps"] == [ms // 2] * 3 and j["input_history_periods"] == ms // 10
    assert np.array(j["K"]).shape == (3, 10) and np.array(j["K_history"]).shape == (3, 3 * (ms // 10))
    assert len(j["eig_closed"]) == 10 + 3 * (ms // 10) and j["spectral_radius_closed"] < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("ms", (10, 20, 30, 40))
def test_delay_aware_lqr_keeps_the_robot_up(ms, delayed):
    path = str(delayed[ms])
    for task, n in (("station", 3 if ms >= 30 else 2), ("velocity", 2)):
        res = _trials(path, path, task, n)
        ok = [s for s, _ in res]
        # seed 0 station trial 1 needs ~2 N m without delay; at 40 ms per-wheel clipping at 2.5 N m loses it
        assert sum(ok) >= (n - 1 if (ms, task) == (40, "station") else n), f"{ms} ms {task}: {res}"
        rms = [r for s, r in res if s]
        assert max(rms) < 1.5, f"{ms} ms {task}: tilt RMS {rms} deg"  # measured 0.18 ... 0.72 deg


@pytest.mark.slow
@pytest.mark.parametrize("ms", (30, 40))
def test_delay_aware_lqr_beats_the_delay_unaware_gain(ms, delayed, robot_xml):
    """Same delayed plant, the gain designed without the delay (today's LQR on the delay-free robot)."""
    path = str(delayed[ms])
    aware = unaware = 0
    for task, n in (("station", 3), ("velocity", 2)):
        aware += sum(s for s, _ in _trials(path, path, task, n))
        unaware += sum(s for s, _ in _trials(path, str(robot_xml), task, n))
    # of 5 trials; measured: 30 ms aware 5, unaware 3; 40 ms aware 4, unaware 0
    assert aware == 5 if ms == 30 else aware >= 4, f"{ms} ms: delay-aware {aware} of 5"
    assert unaware <= (4 if ms == 30 else 1), f"{ms} ms: delay-unaware {unaware} of 5"


@pytest.mark.slow
def test_teacher_with_delay(delayed, robot_xml):
    """The friction-compensated teacher (clamped errors, balance-first saturation) at 40 ms."""
    path = str(delayed[40])
    for task in ("station", "velocity"):
        aware = _trials(path, path, task, 2, teacher=True)
        unaware = _trials(path, str(robot_xml), task, 2, teacher=True)
        assert all(s for s, _ in aware) and max(r for _, r in aware) < 1.5, f"{task}: {aware}"  # 0.5-0.7 deg
        assert not any(s for s, _ in unaware), f"{task}: delay-unaware teacher {unaware}"
    c = teacher_factory(_model(path), "station", model_path=path)(_model(path))
    assert c.static and c.friction_ff is not None and c.predictor is not None and c.K_history.shape == (3, 12)


@pytest.mark.parametrize("controller", ("lqr", "lqr-teacher"))
def test_cli_eval_on_a_delayed_model(controller, delayed, tmp_path, capsys):
    out = tmp_path / "eval.json"
    argv = ["eval", "--controller", controller, "--task", "velocity", "--level", "1", "--trials", "1"]
    argv += ["--model", str(delayed[20]), "--workers", "1", "--no-progress", "--json", str(out)]
    assert main(argv) == 0, capsys.readouterr().err
    assert json.loads(out.read_text())["cells"]["velocity/1"]["success_rate"] == 100.0


def test_recovery_mpc_refuses_a_model_with_wheel_delays(delayed, capsys):
    """The MPC's plan has no input delay in it: a delayed model is refused in one line, not run wrongly."""
    from ballbot.cli import main

    path = delayed[DELAYS_MS[0]]
    assert main(["eval", "--controller", "mpc", "--task", "velocity", "--level", "1", "--model", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "delay" in err[0]
