"""Restarts from measured states, the command path and the robot effects, against closed forms and the model itself."""

from __future__ import annotations

import math
import types

import mujoco
import numpy as np
import pytest

from model_gen import names as N
from model_gen.names import FREE_ANG, FREE_QUAT, at
from model_gen.robot import build_robot_spec
from model_gen.robot_config import robot_params_from_dict
from model_gen.rotations import mat_from_quat, quat_from_mat, rot_from_euler_zyx
from model_gen.state import lift_velocity, set_rigid_pose
from robot_sysid.diagnosis.effects import (
    DUTY_EFFECTS,
    EFFECT_BY_NAME,
    ROBOT_EFFECTS,
    apply_effects,
    effects_for_model,
    floor_pair,
    write_effects,
)
from robot_sysid.diagnosis.fit import Scales, cost
from robot_sysid.diagnosis.model import split_delays
from robot_sysid.diagnosis.predict import (
    CommandSensorPath,
    RestModel,
    Windows,
    command_controls,
    make_windows,
    predict,
    restart_state,
)


@pytest.fixture(scope="module")
def robot():
    spec = build_robot_spec()
    m = spec.compile()
    return spec, m, RestModel.build(m)


def _fake_recording(t, tau):
    n = len(t)
    return types.SimpleNamespace(
        t=t,
        tau_cmd=tau,
        q=np.zeros((n, 3)),
        qd=np.zeros((n, 3)),
        quat=np.tile([1.0, 0, 0, 0], (n, 1)),
        gyro=np.zeros((n, 3)),
        xy=None,
    )


# the error is the 400-sub-sample reference's where a command changes inside a step; per case, 3.4-4.0x the measured
# 3.85e-4, 8.96e-4, 1.68e-4, 2.69e-4 (seed 0), 3.5e-15, 3.4e-15, 2.52e-4, 1.92e-4 (seed 1) of the peak (2026-12-25)
COMMAND_TOL = {
    (0, 0.0): 1.5e-3,
    (0, 0.0037): 3.5e-3,
    (0, 0.0137): 6.5e-4,
    (0, 0.021): 1e-3,
    (1, 0.0): 1e-12,  # no command change inside the checked steps: exact
    (1, 0.0037): 1e-12,
    (1, 0.0137): 1e-3,
    (1, 0.021): 7.5e-4,
}


@pytest.mark.parametrize("latency", [0.0, 0.0037, 0.0137, 0.021])
@pytest.mark.parametrize("seed", [0, 1])
def test_commands_are_the_delayed_zero_order_hold_averaged_per_step(robot, latency, seed, record_property):
    _, m, rm = robot
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.006, 0.014, size=200))  # a jittered ~100 Hz loop
    tau = rng.normal(0.0, 1.0, size=(200, 3))
    rec = _fake_recording(t, tau)
    w = Windows(start=np.array([20, 77]), horizon=10, horizon_s=0.1)
    h = 0.002
    scale = (1.0, 0.8, 1.2)
    ctrl, nstep = command_controls(rm, rec, w, CommandSensorPath(latency=latency, torque_scale=scale), h)
    fine = 400  # sub-samples per physics step
    worst = 0.0
    for i, k in enumerate(w.start):
        for s in (0, 3, nstep - 1):
            ts = t[k] + h * (s + (np.arange(fine) + 0.5) / fine) - latency
            j = np.searchsorted(t, ts, side="right") - 1
            expect = np.where((j >= 0)[:, None], tau[np.clip(j, 0, None)], 0.0).mean(axis=0) * np.array(scale)
            got = ctrl[i, s, list(rm.idx.wheel_actuators)]
            worst = max(worst, float(np.abs(got - expect).max() / np.abs(tau).max()))
            assert np.allclose(got, expect, rtol=0.0, atol=COMMAND_TOL[seed, latency] * np.abs(tau).max())
    record_property("command_error_rel_peak", worst)


def _sensors(m, d, idx, S):
    """What the robot's sensors read in state ``d`` (noise-free)."""
    Rt = d.xmat[idx.torso].reshape(3, 3)
    return {
        "quat": quat_from_mat(Rt @ S),
        "gyro": S.T @ d.qvel[at(idx.torso_dadr, FREE_ANG)],
        "q": d.qpos[[m.jnt_qposadr[j] for j in idx.wheel_joints]].copy(),
        "qd": d.qvel[list(idx.wheel_dofs)].copy(),
        "xy": d.xpos[idx.ball][:2].copy(),
    }


@pytest.mark.parametrize(
    ("v", "w", "tilt"),
    [((0.3, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0)), ((-0.2, 0.25), (0.05, -0.04, 0.6), (0.03, -0.02))],
)
def test_restart_rebuilds_the_ball_and_torso_motion_from_sensors(robot, v, w, tilt, record_property):
    """A state the model reached is rebuilt from its own sensors: ball velocity and torso rate agree."""
    _, m, rm = robot
    idx = rm.idx
    d = mujoco.MjData(m)
    d.qpos[:] = set_rigid_pose(m, rm.rest_qpos, idx, np.zeros(3), rot_from_euler_zyx(tilt[0], tilt[1], 0.3))
    mujoco.mj_forward(m, d)
    d.qvel[:] = lift_velocity(m, d, idx, np.array([v[0], v[1], *w]))
    for _ in range(25):  # let contacts and rollers settle into a consistent rolling state
        mujoco.mj_step(m, d)
    s = _sensors(m, d, idx, rm.S_imu)
    rec = types.SimpleNamespace(
        t=np.array([0.0]),
        q=s["q"][None],
        qd=s["qd"][None],
        quat=s["quat"][None],
        gyro=s["gyro"][None],
        xy=s["xy"][None],
    )
    state = restart_state(rm, m, rec, 0, CommandSensorPath(), mujoco.MjData(m))
    qpos, qvel = state[1 : 1 + m.nq], state[1 + m.nq : 1 + m.nq + m.nv]
    ball = slice(idx.ball_dadr, idx.ball_dadr + 2)
    record_property("ball_velocity_error", float(np.abs(qvel[ball] - d.qvel[ball]).max()))
    assert np.allclose(qvel[at(idx.torso_dadr, FREE_ANG)], d.qvel[at(idx.torso_dadr, FREE_ANG)], atol=1e-9)
    # measured 6.5e-3, 6.1e-3 m/s (2026-12-25); tolerance 3.1x, 3.3x (was 1.6x)
    assert np.allclose(qvel[ball], d.qvel[ball], rtol=0.0, atol=0.02)
    Rt_true = d.xmat[idx.torso].reshape(3, 3)
    Rt = mat_from_quat(qpos[at(idx.torso_qadr, FREE_QUAT)])
    angle = np.degrees(np.arccos(np.clip((np.trace(Rt.T @ Rt_true) - 1) / 2, -1, 1)))
    record_property("torso_orientation_error_deg", float(angle))
    assert angle < 1e-4  # measured 0 (2026-12-25): the quaternion round trip, at round-off


def _self_recording(m, idx, rm, seconds=4.0, seed=0):
    """The diagnosis model driven by smooth random torques from rest (it starts to fall: keep ``seconds``
    short, under 5 deg of tilt), recorded noise-free at 100 Hz through the sensors."""
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(m)
    d.qpos[:] = rm.rest_qpos
    d.ctrl[:] = rm.rest_ctrl
    mujoco.mj_forward(m, d)
    cols = {k: [] for k in ("t", "tau", "quat", "gyro", "q", "qd", "xy")}
    nsub = 5
    phase = rng.uniform(0, 2 * np.pi, size=3)
    for k in range(int(seconds / 0.01)):
        s = _sensors(m, d, idx, rm.S_imu)
        tau = 0.3 * np.sin(2 * np.pi * 0.7 * k * 0.01 + phase)
        cols["t"].append(d.time)
        cols["tau"].append(tau)
        for key in ("quat", "gyro", "q", "qd", "xy"):
            cols[key].append(s[key])
        d.ctrl[list(idx.wheel_actuators)] = tau
        for _ in range(nsub):
            mujoco.mj_step(m, d)
    a = {k: np.asarray(v) for k, v in cols.items()}
    return types.SimpleNamespace(
        t=a["t"], tau_cmd=a["tau"], q=a["q"], qd=a["qd"], quat=a["quat"], gyro=a["gyro"], xy=a["xy"]
    )


def test_the_model_predicts_its_own_recording_and_a_changed_model_does_not(robot, record_property):
    """Prediction of the model's own (noise-free) recording is near exact; a 2 cm CoM shift is far off."""
    _, m, rm = robot
    rec = _self_recording(m, rm.idx, rm, seconds=0.65)
    w = make_windows(rec, 0.15, 0.1)
    p0 = predict(rm, [m], [CommandSensorPath()], rec, w)[0]
    tilt_err = np.sqrt(np.mean(p0.residual["tilt"] ** 2))
    record_property("tilt_rms_error", float(tilt_err))
    # rad over 0.15 s, what the rebuilt roller rates and contacts cost: measured 2.0e-4 (2026-12-25); 3.5x (was 1.5x)
    assert tilt_err < 7e-4
    sc = Scales.from_prediction(p0)
    changed, path = apply_effects(
        m, rm.idx, (EFFECT_BY_NAME["torso_com_offset"],), {"torso_com_offset": {"dx": 0.02, "dy": 0.0}}
    )
    p1 = predict(rm, [changed], [path], rec, w)[0]
    assert cost(p1, sc) > 20 * cost(p0, sc)


MODEL_FIELDS = (
    "body_ipos",
    "body_mass",
    "body_inertia",
    "body_subtreemass",
    "dof_invweight0",
    "pair_friction",
    "pair_solref",
    "dof_frictionloss",
    "dof_damping",
    "dof_armature",
)


@pytest.mark.parametrize("effect", [e.name for e in ROBOT_EFFECTS])
def test_each_effect_changes_the_model_or_path_and_writes_its_native_element(robot, effect):
    spec, m, rm = robot
    e = EFFECT_BY_NAME[effect]
    nom = e.nominal(m, rm.idx)
    values = {p.name: (nom[p.name] + 0.5 * p.scale) for p in e.params}
    changed, path = apply_effects(m, rm.idx, (e,), {e.name: values})
    if e.on_model:
        p = floor_pair(m, rm.idx)
        fields = MODEL_FIELDS
        assert any(not np.array_equal(getattr(changed, f), getattr(m, f)) for f in fields)
        assert np.array_equal(m.pair_friction[p], rm.m.pair_friction[p])  # the original is untouched
    if e.on_path:
        assert path != CommandSensorPath()
    if e.on_spec:
        s = spec.copy()
        notes = write_effects(s, (e,), {e.name: values})
        assert notes
        m2, path2 = split_delays(s)
        if effect == "actuation_latency":
            assert math.isclose(path2.latency, values["delay"])
        elif effect == "imu_mount_tilt":
            rm2 = RestModel.build(m2)
            R = rm.S_imu.T @ rm2.S_imu  # the written site rotation relative to the nominal one
            assert np.allclose(
                R, CommandSensorPath(imu_tilt=(values["roll"], values["pitch"])).imu_rotation(), atol=1e-9
            )
        elif effect == "wheel_torque_scale":
            gears = [m2.actuator_gear[m2.actuator(a).id, 0] for a in N.WHEEL_ACTUATORS]
            assert np.allclose(gears, [values[f"scale_{i}"] for i in range(3)])
        else:
            for f in MODEL_FIELDS:
                assert np.allclose(getattr(m2, f), getattr(changed, f))
    else:
        assert not e.native


DUTY_ROBOT = {
    "head_and_arms": False,
    "wheel_motor": {"input": "duty", "kt": 0.0063, "R": 2.2, "supply": 12.0, "gear": 70.0, "rotor_inertia": 1e-7},
}


@pytest.fixture(scope="module")
def duty_robot():
    spec = build_robot_spec(robot_params_from_dict(DUTY_ROBOT))
    m = spec.compile()
    return spec, m, RestModel.build(m)


def test_duty_effects_apply_to_duty_driven_robots_only(robot, duty_robot):
    names = lambda m, rm: {e.name for e in effects_for_model(m, rm.idx)}  # noqa: E731
    duty = {e.name for e in DUTY_EFFECTS}
    assert names(robot[1], robot[2]) == {e.name for e in ROBOT_EFFECTS}
    assert names(duty_robot[1], duty_robot[2]) == {e.name for e in ROBOT_EFFECTS} | duty
    reason = EFFECT_BY_NAME["driver_voltage_limit"].applies(robot[1], robot[2].idx)
    assert reason and "duty" in reason


def test_driver_voltage_limit_clips_the_duty_on_the_path_as_in_the_written_ctrlrange(duty_robot):
    """The limit on the command path predicts what the MJCF with the scaled ctrlrange simulates."""
    spec, m, rm = duty_robot
    t = np.arange(0.0, 0.5, 0.01)
    tau = np.tile(0.9 * np.sin(2 * np.pi * 2.0 * t)[:, None], (1, 3))
    rec = _fake_recording(t, tau)
    w = Windows(start=np.array([0]), horizon=40, horizon_s=0.4)
    e = EFFECT_BY_NAME["driver_voltage_limit"]
    _, path = apply_effects(m, rm.idx, (e,), {e.name: {"limit_scale": 0.5}})
    ctrl, _ = command_controls(rm, rec, w, path, float(m.opt.timestep))
    wheels = ctrl[0][:, list(rm.idx.wheel_actuators)]
    assert np.abs(wheels).max() == pytest.approx(0.5) and np.abs(tau).max() > 0.85
    s = spec.copy()
    write_effects(s, (e,), {e.name: {"limit_scale": 0.5}})
    m2 = s.compile()
    assert np.allclose(m2.actuator_ctrlrange[list(rm.idx.wheel_actuators)], [-0.5, 0.5])
    on_path = predict(rm, [m], [path], rec, w)[0].predicted["wheel_rate"]
    written = predict(RestModel.build(m2), [m2], [CommandSensorPath()], rec, w)[0].predicted["wheel_rate"]
    unclipped = predict(rm, [m], [CommandSensorPath()], rec, w)[0].predicted["wheel_rate"]
    assert np.abs(on_path - written).max() < 1e-9 * np.abs(written).max()  # measured 1.6e-12
    assert np.abs(unclipped - written).max() > 0.05 * np.abs(written).max()


def test_torque_scale_of_a_dcmotor_scales_its_command_not_its_back_emf(duty_robot):
    """Written into the MJCF (motorconst / s, resistance / s^2), a torque scale acts as the path's ctrl x s: the
    stall torque scales by s and the back-EMF damping (gear K)^2/R stays."""
    spec, m, rm = duty_robot
    s = spec.copy()
    write_effects(
        s,
        (EFFECT_BY_NAME["wheel_torque_scale"],),
        {"wheel_torque_scale": {"scale_0": 0.8, "scale_1": 1.0, "scale_2": 1.0}},
    )
    m2 = s.compile()
    a = rm.idx.wheel_actuators[0]
    (R0, K0), (R2, K2) = m.actuator_gainprm[a, :2], m2.actuator_gainprm[a, :2]
    assert K2 / R2 == pytest.approx(0.8 * K0 / R0) and K2**2 / R2 == pytest.approx(K0**2 / R0)


def _yaw_ramps(rm, seed, demand, n_turns=6, rate=100.0):
    """A jittered recording of turns that start and stop with yaw acceleration at ``demand`` of the model's
    spin limit, with gyro noise: (recording, the sample index of every ramp's start)."""
    from robot_sysid.diagnosis.diagnose import spin_demand

    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.7, 1.3, size=int(2.5 * n_turns * rate)) / rate)
    unit = spin_demand(rm, types.SimpleNamespace(t=t, gyro=np.c_[0 * t, 0 * t, t]))  # demand of 1 rad/s^2
    alpha = demand / float(np.median(unit))  # rad/s^2
    wz_top = rng.uniform(1.0, 2.0)
    wz, ramps = np.zeros_like(t), []
    t_edges = 1.0 + 2.5 * np.arange(n_turns)[:, None] + np.array([0.0, 1.2])[None, :]
    for t_on, t_off in t_edges:
        up = np.clip((t - t_on) * alpha, 0, wz_top)
        down = np.clip((t - t_off) * alpha, 0, wz_top)
        wz += up - down
        ramps += [int(np.searchsorted(t, t_on)), int(np.searchsorted(t, t_off))]
    gyro = np.c_[0 * t, 0 * t, wz + rng.normal(0.0, 0.01, len(t))]
    return types.SimpleNamespace(t=t, gyro=gyro), np.array(ramps)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_turn_onset_restarts_precede_every_hard_turn_start_and_stop(robot, seed):
    """Each ramp of the yaw rate past the spin limit gets one restart, just before the ramp starts."""
    from robot_sysid.diagnosis.diagnose import RobotDiagnosisOptions, restart_windows, spin_demand, turn_onsets

    _, _, rm = robot
    rec, ramps = _yaw_ramps(rm, seed, demand=1.2)
    onsets = turn_onsets(rec, spin_demand(rm, rec), horizon=25)
    assert len(onsets) == len(ramps)
    lag = rec.t[ramps] - rec.t[onsets]  # s from the restart to the ramp's start: ONSET_LEAD_S, less smoothing
    assert np.all(lag > 0.01) and np.all(lag < 0.07) and np.median(lag) > 0.025, lag
    w, added, _ = restart_windows(rm, rec, RobotDiagnosisOptions(horizon_s=0.25, stride_s=0.4))
    assert set(onsets) <= set(w.start.tolist()) and added == len(set(onsets) - set(make_windows(rec, 0.25, 0.4).start))


def test_turn_onsets_keep_the_strongest_and_leave_room_for_a_horizon(robot):
    """More hard ramps than MAX_ONSETS: the strongest are kept; a ramp too near the end gets no restart."""
    from robot_sysid.diagnosis.diagnose import MAX_ONSETS, spin_demand, turn_onsets

    _, _, rm = robot
    strong, _ = _yaw_ramps(rm, 0, demand=1.6, n_turns=MAX_ONSETS // 2)
    weak, _ = _yaw_ramps(rm, 1, demand=0.8, n_turns=MAX_ONSETS // 2)
    t = np.concatenate([strong.t, strong.t[-1] + weak.t])
    rec = types.SimpleNamespace(t=t, gyro=np.concatenate([strong.gyro, weak.gyro]))
    demand = spin_demand(rm, rec)
    onsets = turn_onsets(rec, demand, horizon=25)
    assert len(onsets) == MAX_ONSETS
    assert np.sum(onsets < len(strong.t)) == MAX_ONSETS  # every strong ramp; none of the weak ones
    late = np.where(np.arange(len(t)) > len(t) - 20, 1.0, 0.0)  # a demand rising 20 samples before the end
    assert len(turn_onsets(rec, late, horizon=25)) == 0


@pytest.mark.parametrize("seed", [0, 1])
def test_gentle_turns_get_no_turn_onset_restarts(robot, seed):
    """Turns at a quarter of the spin limit (the mixed script's) leave the restarts uniform."""
    from robot_sysid.diagnosis.diagnose import spin_demand, turn_onsets

    _, _, rm = robot
    rec, _ = _yaw_ramps(rm, seed, demand=0.25)
    assert len(turn_onsets(rec, spin_demand(rm, rec), horizon=25)) == 0
