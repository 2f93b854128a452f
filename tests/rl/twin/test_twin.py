"""The emulated robot twin (rl.twin): concealed model changes, closed loop, sensors, files and command line.

Two short runs are shared by the tests (module fixtures): the nominal twin through a 12 s script, written
to MCAP as it runs, and a 6 s run with latency, IMU tilt, gyro bias, a periodic disturbance and a jittered
control loop, watched after every physics step by a probe.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ballbot.cli import main
from model_gen import names as N
from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from model_gen.rotations import mat_from_quat
from rl.twin import (
    BalanceScript,
    ConcealedEffects,
    ScriptError,
    SensorNoise,
    TwinEffectError,
    TwinError,
    TwinFallError,
    TwinRunOptions,
    check_run_args,
    nominal_setup,
    parse_effects,
    run_twin,
    twin_model,
    wheel_ball_pairs,
)
from robot_sysid.recording import read_robot_mcap
from sysid.can.protocol import ANGLE_RANGE, scale_for

U16 = 65535


@pytest.fixture(scope="module")
def setup():
    return nominal_setup()


@pytest.fixture(scope="module")
def nominal(setup, tmp_path_factory):
    path = tmp_path_factory.mktemp("twin") / "nominal.mcap"
    rec = run_twin(script=BalanceScript(seed=3, duration=12.0), setup=setup, out=path)
    return rec, path


class Probe:
    """After every physics step: time, applied wheel force, torso orientation and body rates, external torque."""

    def __init__(self):
        self.t, self.force, self.quat, self.w, self.xfrc = [], [], [], [], []

    def __call__(self, m, d):
        torso = m.body(N.TORSO).id
        adr = m.jnt_dofadr[m.joint(N.TORSO_JOINT).id]
        wa = [m.actuator(a).id for a in N.WHEEL_ACTUATORS]
        self.t.append(float(d.time))
        self.force.append(d.actuator_force[wa].copy())
        self.quat.append(d.xquat[torso].copy())
        self.w.append(d.qvel[adr + 3 : adr + 6].copy())
        self.xfrc.append(d.xfrc_applied[torso].copy())


CONCEALED = ConcealedEffects(
    latency=0.015,
    imu_tilt=(math.radians(0.5), math.radians(1.5)),
    gyro_bias=(0.01, -0.02, 0.005),
    disturbance_amplitude=0.8,
    disturbance_frequency=1.3,
    disturbance_axis=0.4,
)
JITTER = 0.002  # s

# Accuracy tolerances: each 3-5x the error measured on the same seeded case (2026-12-25), the measured value
# next to it. The queued latency is exact (round-off); the statistical ones hold for these seeds.
LAG_TOL = 1e-9  # s; measured 1.2e-15: the queue delays by whole physics steps, exactly
IMU_TOL = {
    "imu_tilt_angle_error_rad": 0.0096,  # measured 0.0032 (noise max over 600 samples); was 6e-3 (1.9x), now 3x
    "imu_frame_error_rad": 0.0126,  # measured 0.0042; was 6e-3 (1.4x), now 3x; the tilt itself is 0.028 rad
    "gyro_bias_error_rad_s": 8.5e-4,  # measured 2.8e-4 (sampling sigma 1.2e-4); was 4.9e-4 (1.7x), now 3x
    "gyro_std_rel_error": 0.1,  # measured 0.026; 3.8x
}
PERIOD_MEAN_TOL = 4e-5  # s; measured 1.0e-5; 4x (was 5e-4)
PERIOD_STD_TOL = 0.12  # relative; measured 0.029; 4x (was 0.25)
DIST_VERTICAL_TOL = 0.082  # of the amplitude; measured 0.027; was 0.05 (1.8x), now 3x
DIST_PEAK_TOL = 1e-9  # relative; measured 0 (the sample at 2.5 s is a peak of |sin|): an identity
# realised noise std against the set one, relative, per signal: 4x the measured (sampling sigma ~2 %)
NOISE_STD_TOL = {
    "quat": 0.13,  # measured 0.0325
    "gyro": 0.0056,  # measured 0.00141
    "qd": 0.024,  # measured 0.00591
    "acc": 0.055,  # measured 0.0136
    "xy": 0.026,  # measured 0.00646
    "vxy": 5.3e-4,  # measured 0.000133
    "v_B": 0.018,  # measured 0.00452
    "p_iphone": 0.11,  # measured 0.0282
}


@pytest.fixture(scope="module")
def concealed(setup):
    probe = Probe()
    rec = run_twin(
        effects=CONCEALED,
        script=BalanceScript(seed=5, duration=6.0),
        options=TwinRunOptions(jitter=JITTER),
        setup=setup,
        probe=probe,
    )
    return rec, {k: np.asarray(v) for k, v in vars(probe).items()}


def angle_between(Ra: np.ndarray, Rb: np.ndarray) -> float:
    c = (np.trace(Ra.T @ Rb) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


# -- the closed loop ---------------------------------------------------------------------------------------
def test_nominal_twin_balances_through_the_script(nominal):
    rec, _ = nominal
    assert rec.n == 1201 and rec.t[0] == 0.0 and rec.t[-1] == pytest.approx(12.0)
    rpy = rec.rpy()
    tilt = np.degrees(np.abs(rpy[:, :2] - rpy[0, :2]))
    assert tilt.max() < 5.0, tilt.max()
    assert rec.meta["run_end"]["status"] == "complete" and "fallen" not in rec.meta
    assert rec.meta["truth"]["effects"] == []
    # it followed the script: the ball moved during the velocity steps and came to rest
    moves = [s for s in rec.meta["script"]["segments"] if s["kind"] in ("vx", "vy")]
    assert moves
    assert np.linalg.norm(rec.vxy, axis=1).max() > 0.15
    assert np.linalg.norm(rec.vxy[-20:], axis=1).mean() < 0.05
    assert rec.cmd_vel.shape == (rec.n, 3) and np.abs(rec.cmd_vel).max() >= 0.2
    assert set(rec.arms) == set(N.ARM_JOINTS)
    assert rec.meta["physics_timestep_s"] == 0.001 and rec.meta["controller"]["design_timestep_s"] == 0.002


def test_latency_delays_the_applied_torque(concealed, record_property):
    rec, p = concealed
    dt = 0.001
    start = p["t"] - dt  # the force of a physics step acts from its start
    lags = []
    for k in range(5, rec.n - 5, 7):
        u = rec.tau_cmd[k]
        if any(np.array_equal(u, v) for v in rec.tau_cmd[k - 3 : k]):
            continue  # the same command as one still in flight
        first = np.flatnonzero(np.all(p["force"] == u, axis=1) & (start >= rec.t[k] - 1e-9))[0]
        lags.append(start[first] - rec.t[k])
    assert len(lags) > 50
    lag_error = float(np.abs(np.asarray(lags) - CONCEALED.latency).max())
    record_property("latency_lag_error_s", lag_error)
    print(f"latency lag error {lag_error:.3g} s")
    assert lag_error < LAG_TOL
    assert rec.meta["truth"]["latency_physics_steps"] == 15


def test_imu_reports_the_tilted_frame_with_bias(concealed, record_property):
    rec, p = concealed
    R_tilt = CONCEALED.imu_rotation
    tilt = angle_between(np.eye(3), R_tilt)
    at = np.searchsorted(np.round(p["t"], 9), np.round(rec.t, 9))  # the state at each sample time
    ok = (at < len(p["t"])) & (np.abs(p["t"][np.minimum(at, len(p["t"]) - 1)] - rec.t) < 1e-9)
    assert ok[1:].all()
    idx = at[1:]
    err_imu, err_torso, gyro_err = [], [], []
    for k, i in zip(range(1, rec.n), idx):
        R_rec, R_torso = mat_from_quat(rec.quat[k]), mat_from_quat(p["quat"][i])
        err_torso.append(angle_between(R_torso, R_rec))
        err_imu.append(angle_between(R_torso @ R_tilt, R_rec))
        gyro_err.append(rec.gyro[k] - R_tilt.T @ p["w"][i])  # the imu site turns with the torso (same axes)
    g = np.asarray(gyro_err)
    errors = {
        "imu_tilt_angle_error_rad": float(np.abs(np.asarray(err_torso) - tilt).max()),
        "imu_frame_error_rad": float(np.max(err_imu)),
        "gyro_bias_error_rad_s": float(np.abs(g.mean(axis=0) - CONCEALED.gyro_bias).max()),
        "gyro_std_rel_error": float(np.abs(g.std(axis=0) / 3e-3 - 1.0).max()),
    }
    for name, value in errors.items():
        record_property(name, value)
        print(f"{name} {value:.3g}")
    for name, tol in IMU_TOL.items():
        assert errors[name] < tol, (name, errors[name], tol)
    assert rec.meta["truth"]["imu_tilt_deg"] == pytest.approx([0.5, 1.5])


def test_jittered_periods_are_realised_in_physics_steps_and_recorded(concealed, record_property):
    rec, _ = concealed
    periods = np.diff(rec.t)
    steps = periods / 0.001
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert len(np.unique(np.round(steps))) > 5
    mean_error, std_rel_error = abs(periods.mean() - 0.01), abs(periods.std() / JITTER - 1.0)
    record_property("period_mean_error_s", mean_error)
    record_property("period_std_rel_error", std_rel_error)
    print(f"period mean error {mean_error:.3g} s, period std relative error {std_rel_error:.3g}")
    assert mean_error < PERIOD_MEAN_TOL
    assert std_rel_error < PERIOD_STD_TOL
    assert rec.meta["control"]["jitter_s"] == JITTER and rec.meta["control"]["rate_hz"] == 100.0
    measured = rec.meta["run_end"]["measured"]
    assert measured["period_std_s"] == pytest.approx(periods.std())
    assert sum(measured["physics_steps_per_period"].values()) == rec.n


def test_periodic_disturbance_is_an_external_torque_on_the_torso(concealed, record_property):
    _, p = concealed
    tau = p["xfrc"][:, 3:6]
    vertical = float(np.abs(tau[:, 2]).max() / CONCEALED.disturbance_amplitude)
    amp = np.linalg.norm(tau, axis=1)
    peak_error = float(abs(amp.max() / CONCEALED.disturbance_amplitude - 1.0))
    record_property("disturbance_vertical_fraction", vertical)
    record_property("disturbance_peak_rel_error", peak_error)
    print(f"disturbance vertical fraction {vertical:.3g}, peak relative error {peak_error:.3g}")
    assert vertical < DIST_VERTICAL_TOL  # about a horizontal axis
    assert peak_error < DIST_PEAK_TOL
    t = p["t"] - 0.001  # set before the step that starts there
    expect = CONCEALED.disturbance_amplitude * np.abs(np.sin(2 * math.pi * CONCEALED.disturbance_frequency * t))
    np.testing.assert_allclose(amp, expect, atol=1e-9)
    truth = CONCEALED.truth()
    assert truth["in_vocabulary"]["disturbance_amplitude"] is False


# -- sensors -----------------------------------------------------------------------------------------------
def test_sensors_are_quantised_like_robstride_frames(nominal, record_property):
    rec, _ = nominal
    s = scale_for("rs05")
    step_q, step_qd, step_tau = 2 * ANGLE_RANGE / U16, 2 * s.velocity_max / U16, 2 * s.torque_max / U16
    wrapped = np.mod(rec.q + ANGLE_RANGE, 2 * ANGLE_RANGE)
    for x, step in ((wrapped, step_q), (rec.qd + s.velocity_max, step_qd), (rec.tau_cmd + s.torque_max, step_tau)):
        units = x / step
        np.testing.assert_allclose(units, np.round(units), atol=1e-6)
    assert np.abs(np.diff(rec.q, axis=0)).max() < 1.0  # unwrapped
    q = rec.meta["sensors"]["quantisation_step"]
    assert q["q"] == pytest.approx(step_q) and q["qd"] == pytest.approx(step_qd)
    realised = rec.meta["run_end"]["measured"]["noise_std"]
    for name, std in SensorNoise().to_json().items():
        rel_error = abs(realised[name] / std - 1.0)
        record_property(f"noise_std_rel_error_{name}", rel_error)
        print(f"noise std {name}: relative error {rel_error:.3g}")
        assert rel_error < NOISE_STD_TOL[name], (name, rel_error)
    assert np.abs(np.linalg.norm(rec.quat, axis=1) - 1).max() < 1e-12


def test_recording_round_trips_through_the_streaming_mcap(nominal):
    rec, path = nominal
    back = read_robot_mcap(path)
    assert back.warnings == []
    for name in ("t", "tau_cmd", "q", "qd", "gyro", "quat", "acc", "xy", "vxy", "cmd_vel"):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name), err_msg=name)
    for joint, a in rec.arms.items():
        np.testing.assert_array_equal(back.arms[joint], a)
    assert back.meta["truth"] == json.loads(json.dumps(rec.meta["truth"]))
    assert back.meta["run_end"]["status"] == "complete"
    assert back.meta["run_end"]["measured"]["noise_std"] == pytest.approx(rec.meta["run_end"]["measured"]["noise_std"])


def test_a_fallen_twin_raises_and_closes_its_file_aborted(setup, tmp_path):
    path = tmp_path / "fell.mcap"
    weak = ConcealedEffects(wheel_torque_scale=(0.02, 0.02, 0.02))
    with pytest.raises(TwinFallError, match="fell at t = .* not useful") as info:
        run_twin(effects=weak, script=BalanceScript(seed=0, duration=10.0), setup=setup, out=path)
    fallen = info.value.recording.meta["fallen"]
    assert abs(fallen["roll_rad"]) > math.radians(20) or abs(fallen["pitch_rad"]) > math.radians(20)
    back = read_robot_mcap(path)
    assert back.meta["run_end"]["status"] == "aborted" and "fallen" in back.meta["run_end"]
    assert any("aborted" in w for w in back.warnings)


# -- the concealed model changes ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def base_model():
    return twin_model()


def _floor(m):
    return m.pair(N.BALL_FLOOR_PAIR).id


@pytest.mark.parametrize(
    ("effects", "check"),
    [
        (
            ConcealedEffects(com_offset=(0.02, -0.01, 0.005)),
            lambda m, b: (
                np.allclose(m.body_ipos[m.body(N.TORSO).id] - b.body_ipos[b.body(N.TORSO).id], [0.02, -0.01, 0.005])
                and m.body_subtreemass[0] == pytest.approx(b.body_subtreemass[0])
            ),
        ),
        (
            ConcealedEffects(torso_mass_scale=1.1),
            lambda m, b: m.body_mass[m.body(N.TORSO).id] == pytest.approx(1.1 * b.body_mass[b.body(N.TORSO).id]),
        ),
        (
            ConcealedEffects(torsion_scale=5.0),
            lambda m, b: (
                m.pair_friction[_floor(m), 2] == pytest.approx(5 * b.pair_friction[_floor(b), 2])
                and np.array_equal(m.pair_friction[_floor(m), [0, 1, 3, 4]], b.pair_friction[_floor(b), [0, 1, 3, 4]])
            ),
        ),
        (ConcealedEffects(slide_friction=0.6), lambda m, b: np.allclose(m.pair_friction[_floor(m), 0:2], 0.6)),
        (ConcealedEffects(rolling_friction=3e-4), lambda m, b: np.allclose(m.pair_friction[_floor(m), 3:5], 3e-4)),
        (
            ConcealedEffects(wheel_torque_scale=(1.0, 0.8, 1.0)),
            lambda m, b: np.allclose([m.actuator_gear[m.actuator(a).id, 0] for a in N.WHEEL_ACTUATORS], [1, 0.8, 1]),
        ),
        (
            ConcealedEffects(wheel_coulomb_scale=(2.0, 0.5, 1.0)),
            lambda m, b: np.allclose(_frictionloss(m), np.array([2.0, 0.5, 1.0]) * _frictionloss(b)),
        ),
        (
            ConcealedEffects(wheel_coulomb=(0.2, 0.15, 0.1)),
            lambda m, b: np.allclose(_frictionloss(m), [0.2, 0.15, 0.1]),
        ),
        (
            ConcealedEffects(wheel_contact_timeconst=0.04, wheel_contact_width=0.006),
            lambda m, b: (
                all(
                    m.pair_solref[m.pair(n).id, 0] == 0.04 and m.pair_solimp[m.pair(n).id, 2] == 0.006
                    for n in wheel_ball_pairs(m)
                )
                and m.pair_solref[_floor(m), 0] == b.pair_solref[_floor(b), 0]
            ),
        ),
        (
            ConcealedEffects(wheel_ball_friction=0.4),
            lambda m, b: (
                all(np.allclose(m.pair_friction[m.pair(n).id, 0:2], 0.4) for n in wheel_ball_pairs(m))
                and np.array_equal(m.pair_friction[_floor(m)], b.pair_friction[_floor(b)])
            ),
        ),
    ],
    ids=["com", "mass", "torsion", "slide", "rolling", "gear", "coulomb_scale", "coulomb", "contact", "traction"],
)
def test_each_model_effect_changes_its_field_and_truth_states_it(effects, check, base_model):
    m = twin_model(effects=effects)
    assert check(m, base_model)
    truth = effects.truth(m)
    assert truth["effects"] and all(truth["in_vocabulary"].values())
    json.dumps(truth)  # JSON-safe
    for name in truth["effects"]:
        nominal = getattr(ConcealedEffects(), name)
        assert truth["values"][name] != (list(nominal) if isinstance(nominal, tuple) else nominal)


def _frictionloss(m):
    return np.array([m.dof_frictionloss[m.jnt_dofadr[m.joint(j).id]] for j in N.WHEEL_JOINTS])


def test_the_twin_is_integrated_at_its_own_step_and_the_loop_effects_leave_the_model_nominal(base_model):
    nominal = build_robot_spec(RobotParams()).compile()
    assert base_model.opt.timestep == 0.001 and nominal.opt.timestep == 0.002
    loop_only = ConcealedEffects(imu_tilt=(0.02, 0.03), gyro_bias=(0.01, 0, 0), latency=0.02, disturbance_amplitude=1)
    m = twin_model(effects=loop_only)
    imu = m.site(N.SITE_IMU).id
    assert np.array_equal(m.site_quat[imu], nominal.site_quat[nominal.site(N.SITE_IMU).id])
    assert m.nhistory == 0 and not m.actuator_delay.any()  # latency is the twin's own queue
    assert set(loop_only.active()) == {"imu_tilt", "gyro_bias", "latency", "disturbance_amplitude"}


def test_parse_effects_names_and_errors():
    e = parse_effects(
        ["com_offset_x=0.02", "latency=0.015", "torsion_scale=5", "imu_pitch_deg=1.5", "wheel_torque_scale_1=0.8"]
    )
    assert e.com_offset == (0.02, 0.0, 0.0) and e.latency == 0.015 and e.torsion_scale == 5.0
    assert e.imu_tilt == pytest.approx((0.0, math.radians(1.5))) and e.wheel_torque_scale == (1.0, 0.8, 1.0)
    assert parse_effects(["wheel_coulomb_scale=2"]).wheel_coulomb_scale == (2.0, 2.0, 2.0)
    assert parse_effects(["latency_ms=20"]).latency == pytest.approx(0.02)
    for bad, msg in (
        ("nope=1", "unknown --twin-effect 'nope'"),
        ("latency", "expected NAME=VALUE"),
        ("latency=fast", "not a number"),
        ("latency=nan", "finite"),
        ("latency=20", "is it in ms"),
        ("wheel_torque_scale_0=0", "positive"),
        ("wheel_coulomb_1=0.2", "all three wheels"),
        ("wheel_ball_friction=-0.1", "must not be negative"),
    ):
        with pytest.raises(TwinEffectError, match=msg):
            parse_effects([bad])
    with pytest.raises(TwinEffectError, match="not both"):
        ConcealedEffects(wheel_coulomb=(0.1, 0.1, 0.1), wheel_coulomb_scale=(2, 2, 2))
    with pytest.raises(TwinError, match="jitter"):
        check_run_args(100.0, jitter=0.01)


def test_script_is_seeded_and_covers_every_block():
    a, b = BalanceScript(seed=1), BalanceScript(seed=1)
    assert a.to_json() == b.to_json() != BalanceScript(seed=2).to_json()
    segs = a.segments()
    assert segs[0].kind == "station" and segs[0].t0 == 0.0 and segs[-1].t1 == 60.0
    assert all(s.t1 == n.t0 for s, n in zip(segs, segs[1:]))
    assert {"vx", "vy", "turn", "push", "rest"} <= {s.kind for s in segs}
    for s in segs:
        if s.kind in ("vx", "vy"):
            assert 0.2 <= np.abs(s.cmd).max() <= 0.4
        if s.kind == "turn":
            assert 0.5 <= abs(s.cmd[2]) <= 1.0 and 3.0 <= s.t1 - s.t0 <= 5.0
        if s.kind == "push":
            assert 20.0 <= np.linalg.norm(s.force) <= 40.0 and 0.1 <= s.t1 - s.t0 <= 0.2
    assert a.command(segs[1].t0 + 1e-6).tolist() == list(segs[1].cmd)


# -- the command line ------------------------------------------------------------------------------------------
def test_ballbot_log_balance_writes_a_readable_recording(tmp_path, capsys):
    out = tmp_path / "X.mcap"
    rc = main(["log", "--experiment", "balance", "--duration", "5", "--twin-effect", "latency=0.01", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    rec = read_robot_mcap(out)
    assert rec.n == 501 and rec.warnings == []
    assert rec.meta["truth"]["effects"] == ["latency"] and rec.meta["experiment"] == "balance"
    assert "recorded balance twin" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv",
    [
        ["--twin-effect", "com_offset_q=0.02"],
        ["--twin-effect", "latency=abc"],
        ["--interface", "socketcan"],
        ["--peak", "0.2"],
        ["--rate", "2"],
        ["--script", "spun"],
    ],
    ids=["unknown-effect", "bad-value", "real-robot", "motor-option", "rate", "unknown-script"],
)
def test_ballbot_log_balance_bad_options_are_one_line_exit_2(argv, tmp_path, capsys):
    out = tmp_path / "bad.mcap"
    rc = main(["log", "--experiment", "balance", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and err.startswith("ballbot log: error:"), err
    assert not out.exists()


def test_a_stop_request_closes_the_file_interrupted(setup, tmp_path):
    path = tmp_path / "stopped.mcap"
    calls = []
    rec = run_twin(
        script=BalanceScript(duration=60.0), setup=setup, out=path, stop=lambda: len(calls.append(0) or calls) > 250
    )
    assert rec.n == 250 and rec.meta["run_end"]["status"] == "interrupted"
    back = read_robot_mcap(path)
    assert back.n == 250 and back.meta["run_end"]["status"] == "interrupted"


@pytest.mark.parametrize("yaw_accel", [0.0, -5.0, float("nan")])
def test_a_script_refuses_a_yaw_ramp_that_is_not_positive(yaw_accel):
    with pytest.raises(ScriptError, match="yaw_accel must be positive"):
        BalanceScript(yaw_accel=yaw_accel)


def test_the_spin_script_sets_the_controller_yaw_ramp_and_only_turns():
    script = BalanceScript.named("spin", seed=3, duration=20.0)
    assert script.yaw_accel == 20.0 and script.to_json()["yaw_accel"] == 20.0
    assert {s.kind for s in script.segments()} <= {"station", "turn", "rest"}
    with pytest.raises(ScriptError, match="unknown script"):
        BalanceScript.named("spun")
