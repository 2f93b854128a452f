"""Trajectory optimisation of the recovery on the MuJoCo model (scripts/_trajopt.py, the research module
of scripts/recovery_trajopt.py, imported from the scripts folder as that script does): the chained
derivatives predict one control period, the output Jacobian predicts the benchmark's signals, and iLQR
lowers the cost of a rolling trial within the torque limit with a plan the benchmark's trial loop replays."""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest

from model_gen.index import RobotIndex
from rl.benchmark.evaluate import teacher_factory
from rl.benchmark.metrics import tracking_errors
from rl.benchmark.trials import make_trials, reset_trial, run_trial, trial_model

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
import _trajopt as trajopt  # noqa: E402

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

HORIZON = 30  # control periods (0.3 s)
# relative error of A dx for a torso velocity change, by the dof's offset in the torso's free joint: 4x the
# error measured on the same case (2026-12-25; was 0.05 for all, 5.0x for the first)
STATE_DERIVATIVE_TOL = {0: 0.04, 3: 0.0076, 5: 0.007}  # measured 0.0100, 0.0019, 0.00175
# the box QP against L-BFGS-B (ftol 1e-15): the reference's own convergence error, 0 to 9.5e-11 for seeds 1-7
# (round-off: 1e-9) and 2.9e-9 for seed 0 (4x; was 1e-6 for all), measured 2026-12-25
BOX_QP_TOL = {0: 1.2e-8}
LIMIT = 2.2  # N m


@pytest.fixture(scope="module")
def rolling(robot_xml):
    """A level-1 velocity trial (ball rolling at its reset velocity), its model and initial MjData."""
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    spec = make_trials("velocity", 1, 3, 0, m)[0]
    mt = trial_model(m, spec)
    idx = RobotIndex.from_model(mt)
    return m, spec, mt, idx, reset_trial(mt, spec, idx)


def test_period_derivatives_predict_one_control_period(rolling, record_property):
    """B times a torque change, and A times a torso velocity change, match the simulated period to within
    0.12 % and 0.7-4 % of the change (chained mjd_transitionFD over the substeps against a direct rollout)."""
    _, _, mt, idx, d0 = rolling
    period = trajopt.ControlPeriod(mt, d0, idx)
    s, u = period.x0, np.array([0.3, -0.2, 0.1])
    A, B = period.linearize(s, u)
    assert A.shape == (2 * mt.nv, 2 * mt.nv) and B.shape == (2 * mt.nv, 3)
    ref = period.step(s, u)
    du = np.array([0.05, -0.05, 0.02])
    moved = period.tangent(period.step(s, u + du), ref)
    predicted = B @ du
    b_error = float(np.linalg.norm(moved - predicted) / np.linalg.norm(moved))
    record_property("torque_derivative_rel_error", b_error)
    print(f"B du relative error {b_error:.3g}")
    assert b_error < 1.2e-3  # measured 3.1e-4 (2026-12-25); 4x (was 0.01)
    for dof in (idx.torso_dadr, idx.torso_dadr + 3, idx.torso_dadr + 5):
        period.set_state(s)
        period.d.qvel[dof] += 0.01
        moved = period.tangent(period.step(period.get_state(period.d), u), ref)
        dx = np.zeros(2 * mt.nv)
        dx[mt.nv + dof] = 0.01
        a_error = float(np.linalg.norm(moved - A @ dx) / np.linalg.norm(moved))
        record_property(f"state_derivative_rel_error_dof{dof}", a_error)
        print(f"A dx relative error (dof {dof}) {a_error:.3g}")
        assert a_error < STATE_DERIVATIVE_TOL[dof - idx.torso_dadr]
    # the rolling ball's state changes too: B is not zero on the ball's velocity
    assert np.abs(B[mt.nv + idx.ball_dadr : mt.nv + idx.ball_dadr + 3]).max() > 1e-4


def test_output_jacobian_predicts_the_signals(rolling, record_property):
    """J dx predicts the change of (vx, vy, wz, wx, wy, roll, pitch) for a torso perturbation, and a
    perturbation of the ball alone (not the torso) leaves them unchanged (why J has torso columns only)."""
    _, _, mt, idx, d0 = rolling
    period = trajopt.ControlPeriod(mt, d0, idx)
    s = period.x0
    J = period.output_jacobian(s)
    y0 = period.outputs(s)
    period.set_state(s)
    dq = np.zeros(mt.nv)
    dq[idx.torso_dadr + 3 : idx.torso_dadr + 6] = [1e-3, -2e-3, 5e-4]
    dv = np.zeros(mt.nv)
    dv[idx.torso_dadr : idx.torso_dadr + 6] = [0.01, -0.02, 0.0, 0.03, 0.0, -0.01]
    qpos = period.d.qpos.copy()
    mujoco.mj_integratePos(mt, qpos, dq, 1.0)
    period.d.qpos[:] = qpos
    period.d.qvel[:] += dv
    y1 = period.outputs(period.get_state(period.d))
    j_error = float(np.abs(y1 - y0 - J @ np.concatenate([dq, dv])).max())
    record_property("output_jacobian_error", j_error)
    print(f"output Jacobian error {j_error:.3g}")
    assert j_error < 3.7e-5  # measured 9.2e-6 (2026-12-25); 4x (was 2e-4)
    period.set_state(s)
    period.d.qvel[idx.ball_dadr : idx.ball_dadr + 3] += [0.05, -0.05, 0.0]  # the ball alone rolls faster
    np.testing.assert_allclose(period.outputs(period.get_state(period.d)), y0, atol=1e-12)


@pytest.fixture(scope="module")
def recovery(rolling):
    m, spec, mt, idx, d0 = rolling
    fac = teacher_factory(m, "velocity")
    teacher = run_trial(m, spec, fac(m))
    cost = trajopt.RecoveryCost(command=spec.command)
    plan = trajopt.optimize_recovery(mt, d0, cost, teacher.torque[:HORIZON], LIMIT, iterations=3)
    return m, spec, fac, teacher, cost, plan


def test_ilqr_lowers_the_cost_within_the_limit(recovery):
    *_, plan = recovery
    assert plan.torques.shape == (HORIZON, 3)
    assert np.abs(plan.torques).max() <= LIMIT
    assert plan.iterations >= 1 and len(plan.cost_history) >= 2
    assert all(b < a for a, b in zip(plan.cost_history, plan.cost_history[1:]))
    assert plan.cost_history[-1] < 0.97 * plan.cost_history[0]


def test_the_trial_loop_replays_the_plan(recovery, record_property):
    """Through rl.benchmark.trials.run_trial the plan's torques are sent as planned and the recorded
    velocities are the planned ones (the loop records the velocimeter one substep earlier)."""
    m, spec, fac, _, _, plan = recovery
    replay = run_trial(m, spec, trajopt.PlannedRecovery(plan.torques, fac(m)))
    np.testing.assert_allclose(replay.torque[:HORIZON], plan.torques, atol=1e-12)
    e_replay = tracking_errors(replay.v_body, replay.wz_body, spec.command)[:HORIZON, :2]
    e_plan = 100.0 * (plan.outputs[1:, :2] - np.asarray(spec.command[:2]))
    step_error = float(np.abs(e_replay - e_plan).max())
    square_error = float(abs((e_replay**2).sum() / (e_plan**2).sum() - 1.0))
    record_property("replay_velocity_error_cm_s", step_error)
    record_property("replay_square_error_rel", square_error)
    print(f"replay velocity error {step_error:.3g} cm/s, squared-error ratio off by {square_error:.3g}")
    assert step_error < 6.3  # cm/s, one substep of the recovery's acceleration: measured 2.09; was 5.0 (2.4x), now 3x
    assert square_error < 0.025  # measured 0.0062 (2026-12-25); 4x (was 0.05)
    assert replay.success


@pytest.mark.parametrize("seed", range(8))
def test_box_qp_is_the_bounded_minimum(seed, record_property):
    """The control-limited step: the box QP's answer matches L-BFGS-B's bounded minimum, and the
    components it reports free are the ones off their bounds."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(seed)
    M = rng.normal(size=(3, 3))
    H = M @ M.T + 0.1 * np.eye(3)
    g = rng.normal(scale=3.0, size=3)
    u = rng.uniform(-LIMIT, LIMIT, size=3)
    lo, hi = -LIMIT - u, LIMIT - u
    x, free = trajopt.box_qp(H, g, lo, hi)
    ref = minimize(
        lambda z: 0.5 * z @ H @ z + g @ z,
        np.zeros(3),
        jac=lambda z: H @ z + g,
        bounds=list(zip(lo, hi)),
        method="L-BFGS-B",
        options={"ftol": 1e-15, "gtol": 1e-12},
    )
    qp_error = float(np.abs(x - ref.x).max())
    record_property("box_qp_error", qp_error)
    print(f"seed {seed}: box QP against L-BFGS-B {qp_error:.3g}")
    assert qp_error < BOX_QP_TOL.get(seed, 1e-9)
    on_bound = np.isclose(x, lo, atol=1e-9) | np.isclose(x, hi, atol=1e-9)
    assert np.array_equal(free, ~on_bound)


def test_a_step_that_worsens_what_follows_is_rejected(rolling):
    """With a tail cost that is infinite for every final state but the initial guess's, no step is accepted:
    the plan stays the guess (the hand-over cost gates the steps even where the window's cost falls)."""
    m, spec, mt, idx, d0 = rolling
    guess = np.zeros((10, 3))
    period = trajopt.ControlPeriod(mt, d0, idx)
    first_final = trajopt.rollout(period, guess, LIMIT)[0][-1]
    tail = lambda s: 0.0 if np.array_equal(s, first_final) else np.inf  # noqa: E731
    plan = trajopt.optimize_recovery(mt, d0, trajopt.RecoveryCost(command=spec.command), guess, LIMIT, 2, tail=tail)
    np.testing.assert_array_equal(plan.torques, guess)
    assert plan.cost_history == plan.cost_history[:1]
    free = trajopt.optimize_recovery(mt, d0, trajopt.RecoveryCost(command=spec.command), guess, LIMIT, 2)
    assert free.cost_history[-1] < free.cost_history[0]
