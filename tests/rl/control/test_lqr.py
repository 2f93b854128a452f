"""LQR: balance from a 3 deg tilt, linearization vs nonlinear rollout, one-line errors."""

from __future__ import annotations

import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from model_gen.index import ModelInterfaceError, RobotIndex
from rl.benchmark.trials import make_trials, run_trial
from rl.control.linearize import UncontrollableError, balance_tilt, linearize, reduced_state, upright_data
from rl.control.lqr import LQRController, design, design_model, parse_weights


@pytest.fixture(scope="module")
def robot(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    return m, design(m)


def test_design_is_controllable_and_stable(robot):
    _, d = robot
    assert d.controllable
    assert np.abs(d.eig_closed).max() < 1.0
    assert np.abs(d.eig_open).max() > 1.0  # the upright ballbot is open-loop unstable
    assert d.K.shape == (3, 10)


def test_lqr_keeps_robot_upright_10s_from_3deg_tilt(robot):
    m, d = robot
    spec = make_trials("station", 1, 1, 0, m)[0]
    spec = dataclasses.replace(
        spec, xy=(0.0, 0.0), v=(0.0, 0.0), w=(0.0, 0.0, 0.0), yaw=0.0, roll=math.radians(3.0), pitch=0.0, horizon=1000
    )  # 10 s at 100 Hz, gyro noise on
    r = run_trial(m, spec, LQRController.from_design(d))
    assert r.success and r.steps == 1000
    tilt = np.degrees(np.abs(r.tilt - np.array(d.z_eq[2:4])).max(axis=1))
    assert tilt[-200:].max() < 1.5  # settled within 1.5 deg of the balance tilt over the last 2 s
    assert np.linalg.norm(r.pos[-1]) < 0.3


# Relative error of the linear prediction after each 10 ms period against the nonlinear rollout, per case
# and period: 3-5x the error measured on the same case (2026-12-25), the measured value in the comment.
# Where the old uniform bound (0.1 for the first period, 0.25 after) was under 3x, it is now 3x.
LINEAR_TOL = {
    "tilt": [0.13, 0.25, 0.25, 0.25, 0.25],  # measured 0.043 0.060 0.067 0.069 0.067
    "velocity": [0.064, 0.039, 0.15, 0.27, 0.44],  # measured 0.016 0.0097 0.038 0.087 0.146
    "torque": [0.25, 0.28, 0.41, 0.49, 0.53],  # measured 0.083 0.092 0.136 0.163 0.176
}


def test_linearization_matches_nonlinear_rollout(robot_xml, record_property):
    m0 = mujoco.MjModel.from_xml_path(str(robot_xml))
    m = design_model(m0)
    idx = RobotIndex.from_model(m)
    d0 = upright_data(m, idx, tilt=balance_tilt(m, idx))
    lin = linearize(m, d0)
    z_eq = reduced_state(m, d0, idx)
    cases = {
        "tilt": (np.r_[0, 0, 0.0087, -0.0052, 0, 0, 0, 0, 0, 0], np.zeros(3)),
        "velocity": (np.r_[0, 0, 0, 0, 0, 0.02, -0.01, 0, 0, 0.02], np.zeros(3)),
        "torque": (np.zeros(10), np.array([0.2, -0.1, 0.05])),
    }
    for name, (z0, u) in cases.items():
        d = mujoco.MjData(m)
        mujoco.mj_copyData(d, m, d0)
        dx = lin.L @ z0
        mujoco.mj_integratePos(m, d.qpos, dx[: m.nv], 1.0)
        d.qvel[:] += dx[m.nv : 2 * m.nv]
        d.ctrl[list(idx.wheel_actuators)] = u
        zl = z0.copy()
        for k in range(5):  # 50 ms
            for _ in range(lin.n_substeps):
                mujoco.mj_step(m, d)
            zl = lin.A @ zl + lin.B @ u
            mujoco.mj_forward(m, d)
            zn = reduced_state(m, d, idx) - z_eq
            err = float(np.linalg.norm(zn - zl) / np.linalg.norm(zn))
            record_property(f"linearization_rel_error_{name}_{k + 1}", err)
            print(f"{name}: step {k + 1} relative error {err:.3g}")
            assert err < LINEAR_TOL[name][k], f"{name}: step {k + 1} relative error {err:.3g}"


def test_missing_names_one_line_error(standin_no_motors_xml, capsys):
    m = mujoco.MjModel.from_xml_path(str(standin_no_motors_xml))
    with pytest.raises(ModelInterfaceError) as exc:
        RobotIndex.from_model(m)
    msg = str(exc.value)
    assert "\n" not in msg and "actuator 'wheel_0_motor'" in msg and "actuator 'wheel_2_motor'" in msg
    assert main(["lqr", "--model", str(standin_no_motors_xml)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "wheel_1_motor" in err


def test_uncontrollable_one_line_error(robot_xml):
    m = mujoco.MjModel.from_xml_path(str(robot_xml))
    idx = RobotIndex.from_model(m)
    m.actuator_gear[list(idx.wheel_actuators), 0] = 0.0  # motors disconnected: B = 0
    with pytest.raises(UncontrollableError) as exc:
        linearize(design_model(m))
    msg = str(exc.value)
    assert "\n" not in msg and "uncontrollable" in msg and "B is zero" in msg


def test_weights_parsing():
    w = parse_weights("px=5,roll=7", ("px", "roll"), {"px": 1.0, "roll": 0.5})
    assert w == pytest.approx([5.0, 7.0])
    assert parse_weights(None, ("a", "b"), 0.5) == pytest.approx([4.0, 4.0])
    from tribology.errors import BallbotError

    with pytest.raises(BallbotError, match="unknown weight"):
        parse_weights("zz=1", ("px",), 1.0)


def test_cli_lqr_json(robot_xml, tmp_path, capsys):
    out = tmp_path / "lqr.json"
    assert main(["lqr", "--model", str(robot_xml), "--r", "3", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "controllable: yes" in text and "closed-loop eigenvalues" in text
    j = json.loads(out.read_text())
    assert np.array(j["K"]).shape == (3, 10) and j["spectral_radius_closed"] < 1.0 and j["controllable"]


def test_balance_first_saturation_keeps_the_balancing_torques():
    from rl.control.lqr import saturate_balance_first

    lim = 2.2
    # within the limit: untouched
    u = np.array([0.5, -1.0, 0.3])
    assert np.allclose(saturate_balance_first(u, lim), u)
    # differential part fits, common (yaw) part does not: the differential part is kept exactly and
    # the common part is cut to what the most loaded wheel allows
    u = np.array([1.5, -0.5, 3.0])  # mean 1.333, differential (0.167, -1.833, 1.667)
    out = saturate_balance_first(u, lim)
    assert np.abs(out).max() <= lim + 1e-12
    assert np.allclose(out - out.mean(), u - u.mean())
    assert math.isclose(out.max(), lim)  # as much yaw torque as the limit leaves
    # per-wheel clipping would have changed the balancing direction
    clipped = np.clip(u, -lim, lim)
    assert not np.allclose(clipped - clipped.mean(), u - u.mean())
    # differential part alone over the limit: scaled as a whole (same direction); the common part
    # gets the headroom left on the other side
    u = np.array([-6.0, 3.0, 4.0]) + 0.5
    out = saturate_balance_first(u, lim)
    d = u - u.mean()
    assert np.abs(out).max() <= lim + 1e-12
    assert np.allclose(np.cross(out - out.mean(), d), 0.0, atol=1e-9) and float((out - out.mean()) @ d) > 0
    assert math.isclose(np.abs(out - out.mean()).max(), lim)
    assert 0.0 < out.mean() <= u.mean() + 1e-12  # the requested common torque, as far as the headroom allows
    big = saturate_balance_first(np.array([-6.0, 3.0, 4.0]) + 5.0, lim)  # too much common torque: cut, not dropped
    assert np.abs(big).max() <= lim + 1e-12 and math.isclose(big.max(), lim) and big.mean() > 0
    # continuous where the differential peak crosses the limit
    base = np.array([lim, -lim / 2, -lim / 2]) - 1.0
    outs = [saturate_balance_first(base * (1 + e), lim) for e in (-1e-6, 0.0, 1e-6)]
    assert max(np.abs(a - b).max() for a, b in zip(outs, outs[1:])) < 1e-5


def test_unknown_saturation_or_bad_torque_limit_is_refused():
    from rl.control.lqr import LQRController, LQRError

    with pytest.raises(LQRError, match="saturation"):
        LQRController(K=np.zeros((3, 10)), saturation="balance-first")
    with pytest.raises(LQRError, match="torque_limit"):
        LQRController(K=np.zeros((3, 10)), torque_limit=0.0)


def test_balance_first_saturation_recovers_tilts_that_per_wheel_clipping_loses(robot):
    """Closed loop, a memoryless friction-compensated LQR at 2.5 N m per wheel (options pinned here,
    not the tuned teacher's): on 12 level-3 trials (initial tilt up to 5 deg, 0.5 m/s) every robot
    stays up for 3 s when the yaw share is given up first; with each wheel clipped the cut-off
    balance torque turns into a spin and several fall (4 of 12 when this test was written)."""
    from rl.benchmark.evaluate import lqr_factory
    from rl.control.lqr import friction_feedforward

    m, _ = robot
    opts = {
        "static": True,
        "com_tilt": True,
        "turn_lean": True,
        "vel_clamp": 0.45,
        "torque_limit": 2.5,
        "friction_ff": friction_feedforward(m),
    }
    fac = lqr_factory(m, "wz=150")
    first = dataclasses.replace(fac, options=tuple({**opts, "saturation": "balance_first"}.items()))
    clip = dataclasses.replace(fac, options=tuple({**opts, "saturation": "clip"}.items()))
    up_first = up_clip = 0
    for spec in make_trials("velocity", 3, 12, 0, m):
        spec = dataclasses.replace(spec, horizon=300)
        up_first += run_trial(m, spec, first(m)).success
        up_clip += run_trial(m, spec, clip(m)).success
    assert up_first == 12
    assert up_clip <= 10
