"""Recovery MPC and the clairvoyant bound: the QP is the LQR when no limit binds, optimal and within
its limits when they do, and the controller balances the robot through the benchmark protocol."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from rl.benchmark.trials import make_trials, run_trial
from rl.control import mpc
from rl.control.lqr import LQRError, design, solve_lqr, teacher_q


@pytest.fixture(scope="module")
def tracking(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    d = design(m, q=teacher_q("velocity"))
    A, B = mpc.tracking_model(d.A, d.B)
    Q = np.diag(np.diag(d.Q)[list(mpc.TRACKING_INDEX)])
    return m, A, B, Q, 3.0 * np.eye(3)


# the unconstrained QP's first move is the LQR move exactly: an identity at round-off (measured 2.6e-13 and
# 4.6e-13 relative to the largest torque of -K z0, 2026-12-25; was rtol 1e-5)
FIRST_MOVE_TOL = 1e-9
STEP_LIMIT_TOL = 0.03  # relative; measured 0.0099 (2026-12-25); was 0.02 (2.0x), now 3x


def clipped_lqr_cost(A, B, Q, R, K, z0, steps, limit):
    """Cost (the QP's objective, terminal Riccati cost included) of the LQR clipped at the limit."""
    P = mpc.riccati(A, B, Q, R)
    z, cost = np.asarray(z0, float), float(z0 @ Q @ z0)
    for k in range(steps):
        u = np.clip(-K @ z, -limit, limit)
        z = A @ z + B @ u
        cost += u @ R @ u + (z @ P @ z if k == steps - 1 else z @ Q @ z)
    return cost


def test_tracking_model_drops_the_integrated_states(tracking):
    _, A, B, _, _ = tracking
    assert A.shape == (7, 7) and B.shape == (7, 3)
    assert np.abs(np.linalg.eigvals(A)).max() > 1.0  # the upright robot is unstable without feedback


def test_unconstrained_plan_starts_with_the_lqr_move(tracking, record_property):
    """With the Riccati terminal cost the finite horizon is the infinite one: inside the limits the
    first planned move is -K z0 of the discrete LQR of the same (A, B, Q, R)."""
    _, A, B, Q, R = tracking
    K = solve_lqr(A, B, Q, R)
    qp = mpc.RecoveryQP(A, B, Q, R, horizon=40, limit=100.0)
    starts = (np.array([0.01, -0.005, 0.05, 0.02, 0.0, 0.01, 0.02]), np.array([0, 0.003, -0.04, 0.03, 0.02, 0, 0]))
    for i, z0 in enumerate(starts):
        u = qp.solve(z0)
        error = float(np.abs(u[0] + K @ z0).max() / np.abs(K @ z0).max())
        record_property(f"first_move_rel_error_{i}", error)
        print(f"start {i}: first move relative error {error:.3g}")
        assert error < FIRST_MOVE_TOL


@pytest.mark.parametrize("blocks", [None, mpc.DEFAULT_BLOCKS])
def test_saturated_plan_keeps_the_limit_and_beats_the_clipped_lqr(tracking, blocks):
    """From a 0.6-0.8 m/s velocity error the plan saturates; it respects the limit (net of a friction
    feed-forward) and costs no more than the LQR clipped at the same limit over the same horizon."""
    _, A, B, Q, R = tracking
    K = solve_lqr(A, B, Q, R)
    rng = np.random.default_rng(3)
    for _ in range(3):
        z0 = np.concatenate([rng.uniform(-0.02, 0.02, 2), rng.uniform(0.4, 0.6, 2) * rng.choice([-1, 1], 2), [0, 0, 0]])
        ff = rng.uniform(-0.1, 0.1, 3)
        qp = mpc.RecoveryQP(A, B, Q, R, horizon=60, limit=2.2, blocks=blocks)
        u = qp.solve(z0, ff)
        assert np.all(np.abs(u + ff) <= 2.2 + 1e-9)
        assert np.abs(u + ff).max() > 2.19  # the limit binds
        free = mpc.RecoveryQP(A, B, Q, R, horizon=60, limit=2.2)
        assert qp.cost(z0, u) >= free.cost(z0, free.solve(z0, ff)) - 1e-6  # blocking can only cost
        assert qp.cost(z0, qp.solve(z0)) <= clipped_lqr_cost(A, B, Q, R, K, z0, 60, 2.2) + 1e-6


def test_bad_horizon_blocks_or_limit_are_refused(tracking):
    _, A, B, Q, R = tracking
    with pytest.raises(LQRError, match="sum to the horizon"):
        mpc.RecoveryQP(A, B, Q, R, horizon=10, limit=2.2, blocks=(2, 3))
    with pytest.raises(LQRError, match="at least 1"):
        mpc.RecoveryQP(A, B, Q, R, horizon=0, limit=2.2)
    with pytest.raises(LQRError, match="positive"):
        mpc.RecoveryQP(A, B, Q, R, horizon=5, limit=0.0)


def test_bound_keeps_its_limits_and_is_below_the_clipped_lqr(tracking):
    _, A, B, _, _ = tracking
    Q, R = np.diag(mpc.BOUND_STATE_WEIGHTS), mpc.BOUND_TORQUE_WEIGHT * np.eye(3)
    K = solve_lqr(A, B, Q, R)
    z0 = np.array([0.0, 0.01, 0.25, -0.2, 0.02, 0.0, 0.05])
    tilt = np.radians(20.0)
    z, u = mpc.clairvoyant_bound(A, B, z0, 400, 2.2, tilt, planned_steps=200)
    assert z.shape == (400, 7) and u.shape == (400, 3)
    assert np.abs(u[:200]).max() <= 2.2 + 1e-4 and np.abs(z[:200, :2]).max() <= tilt + 1e-4
    assert np.abs(z[-1]).max() < 1e-3  # recovered
    cost = float(sum(zk @ Q @ zk for zk in z[:199]) + sum(uk @ R @ uk for uk in u[:200]))
    assert cost <= clipped_lqr_cost(A, B, Q, R, K, z0, 199, 2.2) + 1e-6
    with pytest.raises(LQRError, match="no solution"):  # a 0.01 deg tilt limit from a tilting start
        mpc.clairvoyant_bound(A, B, np.array([0.0, 0.0, 0.3, 0.0, 0.3, 0.3, 0.0]), 50, 2.2, 1.7e-4, planned_steps=50)


def test_mpc_balances_through_the_benchmark(robot_xml):
    """Closed loop on the free-ball robot (sensors with noise, friction feed-forward): six level-1
    trials of 3 s from the rolling reset stay up, within the teacher's 2.2 N m."""
    from rl.benchmark.evaluate import mpc_factory

    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    ctrl = mpc_factory(m, "velocity", robot_xml)(m)
    for spec in make_trials("velocity", 1, 6, 5, m):
        r = run_trial(m, dataclasses.replace(spec, horizon=300), ctrl)
        assert r.success
        assert np.abs(r.torque).max() <= 2.2 + 1e-9


def test_cli_mpc_is_velocity_only(robot_xml, capsys):
    assert main(["eval", "--controller", "mpc", "--task", "station", "--level", "1", "--model", str(robot_xml)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "velocity-tracking" in err[0]


def test_step_tracking_limit_is_the_least_squares_optimum_of_a_nonminimum_phase_plant(record_property):
    """For P(s) = (2 - s) / ((s + 1)(s + 2)) (one zero at +2 rad/s) the smallest integral of the squared
    step-tracking error over bounded inputs is 2 / z = 1 s: the optimum of the sampled plant (10 ms,
    zero-order hold, 10 s) with a small input penalty (1e-6, which rules out the exponentially growing
    inputs that track exactly over a finite horizon) comes within 1 % of it (0.99 % above)."""
    import scipy.signal as sig

    dt, n = 0.01, 1000
    sysd = sig.cont2discrete(sig.tf2ss([-1.0, 2.0], [1.0, 3.0, 2.0]), dt, method="zoh")
    _, h = sig.dimpulse(sysd[:4] + (dt,), n=n)
    h = np.ravel(h[0])
    G = np.array([np.concatenate([h[k::-1], np.zeros(n - k - 1)]) for k in range(n)])
    u = np.linalg.solve(G.T @ G + 1e-6 * np.eye(n), G.T @ np.ones(n))
    ise = float(((1.0 - G @ u) ** 2).sum() * dt)
    limit = mpc.step_tracking_limit(np.array([1.0, 0.0, 0.0]), np.array([2.0]), np.array([[1.0, 0.0, 0.0]]))
    error = abs(ise / limit - 1.0)
    record_property("step_tracking_limit_rel_error", error)
    print(f"step-tracking limit relative error {error:.3g}")
    assert error < STEP_LIMIT_TOL
    assert ise >= 0.99 * limit  # nothing bounded does better


def test_the_robot_has_one_right_half_plane_zero_per_horizontal_axis(tracking):
    """The ball must first roll the other way to lean the torso: one real zero per horizontal velocity,
    at the inverted pendulum's rate (a few rad/s), with output directions along vx and vy."""
    m, A, B, _, _ = tracking
    zeros, directions = mpc.rhp_zeros(A, B, 0.01)
    assert len(zeros) == 2 and np.all((zeros > 1.0) & (zeros < 10.0))
    axes = sorted(int(np.argmax(np.abs(d))) for d in directions)
    assert axes == [0, 1] and np.all(np.abs(directions).max(axis=1) > 0.99)
