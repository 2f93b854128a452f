"""Robot-log sanity warnings on synthetic recordings: each defect a real log shows, made on a clean recording,
gives its one line (and its span where the restarts must leave it out); the clean recording gives none."""

from __future__ import annotations

import math

import numpy as np
import pytest

from model_gen.rotations import quats_from_euler_zyx
from robot_sysid.recording.csv_file import read_robot_csv, write_robot_csv
from robot_sysid.recording.recording import RobotRecording
from robot_sysid.recording.sanity import (
    FALL_PAD_S,
    excluded_spans,
    fall_spans,
    orientation_jumps,
    robot_log_warnings,
    saturation_shares,
    still_spans,
)
from tests.robot_sysid.recording.test_robot_recording import _motion

RATE = 100.0
N = 1500  # 15 s


def _rec(seed=1, n=N, jitter=0.0, edit=None) -> RobotRecording:
    """A clean balancing-like recording (consistent gyro and orientation, moving wheels); ``edit(d)`` changes
    the arrays ``d`` (t, rpy, gyro, q, qd, tau) before the recording is built."""
    rng, t, rpy, gyro, q, qd = _motion(seed, n, RATE, jitter)
    d = {"t": t, "rpy": rpy, "gyro": gyro, "q": q, "qd": qd, "tau": rng.normal(0, 0.2, (n, 3))}
    if edit:
        edit(d)
    return RobotRecording(
        t=d["t"], tau_cmd=d["tau"], q=d["q"], qd=d["qd"], gyro=d["gyro"], quat=quats_from_euler_zyx(d["rpy"])
    )


def _only(lines: list[str], text: str) -> str:
    (line,) = lines
    assert text in line and "\n" not in line and line.startswith("the recording: ")
    return line


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_clean_recording_has_no_warnings(seed):
    rec = _rec(seed)
    assert robot_log_warnings(rec, torque_limits=1.0) == []
    assert excluded_spans(rec) == []
    rec.cmd_vel = np.zeros((rec.n, 3))  # station keeping: zero velocity commands are a script, not a stuck sensor
    assert robot_log_warnings(rec, torque_limits=1.0) == []


def test_constant_and_zero_columns():
    def edit(d):
        d["qd"][:, 1] = 0.0
        d["tau"][:, 2] = 0.25

    lines = robot_log_warnings(_rec(edit=edit))
    assert sorted(lines) == sorted(
        [
            "the recording: column qd_1 is zero in every sample: not logged, or a stuck sensor?",
            "the recording: column tau_cmd_2 is constant 0.25 in every sample: not logged, or a stuck sensor?",
        ]
    )


def test_saturated_commands_share_at_the_limit():
    def edit(d):
        d["tau"][:, 0] = np.clip(d["tau"][:, 0] * 5, -0.3, 0.3)  # std 1 clipped at 0.3: ~76 % at the limit

    rec = _rec(edit=edit)
    shares = saturation_shares(rec, [0.3, 1.0, 1.0])
    expected = np.mean(np.abs(rec.tau_cmd[:, 0]) >= 0.3 * (1 - 1e-3))
    assert shares[0] == pytest.approx(expected) and 0.6 < shares[0] < 0.9 and shares[1] < 0.05
    line = _only(robot_log_warnings(rec, torque_limits=[0.3, 1.0, 1.0]), "saturated commands")
    assert f"{shares[0]:.0%}" in line and "tau_cmd_0" in line and "command limit 0.3 (N m, or duty" in line
    assert robot_log_warnings(rec) == []  # without the model's limits, no saturation check


def test_a_fall_is_warned_and_left_out(record_property):
    def edit(d):  # at t0 + 6 s the robot tips over to 80 deg in 0.5 s, lies there 2 s, is stood up
        t = d["t"] - d["t"][0]
        ramp = np.clip((t - 6.0) / 0.5, 0, 1) * np.clip((8.5 - t) / 0.2, 0, 1)
        d["rpy"][:, 1] += math.radians(80) * ramp
        d["gyro"][:, 1] += np.gradient(math.radians(80) * ramp, d["t"])

    rec = _rec(edit=edit)
    (span,) = fall_spans(rec)
    t0 = rec.t[0]
    crossing_in = 6.0 + 0.5 * 20 / 80  # tilt passes 20 deg (plus the motion's few degrees)
    record_property("fall_start_error", abs(span[0] - t0 - (crossing_in - FALL_PAD_S)))
    record_property("fall_end_error", abs(span[1] - t0 - (8.5 - 0.2 * 20 / 80 + FALL_PAD_S)))
    # measured 5.0e-3 s (half a 10 ms sample), 1.4e-13 s (the crossing lands on a sample) (2026-12-25); 4x, exact
    assert span[0] - t0 == pytest.approx(crossing_in - FALL_PAD_S, abs=0.02)
    assert span[1] - t0 == pytest.approx(8.5 - 0.2 * 20 / 80 + FALL_PAD_S, abs=1e-9)
    line = _only(robot_log_warnings(rec), "1 fall(s) or abort(s): tilt past 20 deg")
    assert "left out of the restarts" in line
    assert excluded_spans(rec) == [span]


def test_an_imu_re_zero_is_a_jump(record_property):
    def edit(d):  # the IMU re-zeroes its yaw by 83 deg between two samples; the gyro sees nothing
        d["rpy"][900:, 2] -= math.radians(83)

    rec = _rec(edit=edit)
    ((t, angle),) = orientation_jumps(rec)
    record_property("jump_angle_error_deg", abs(math.degrees(angle) - 83))
    assert t == rec.t[900] and math.degrees(angle) == pytest.approx(83, abs=0.4)  # measured 0.097 deg; 4.1x
    line = _only(robot_log_warnings(rec), "the orientation jumps in one sample 1 time(s), the largest by 83 deg")
    assert f"t={rec.t[900]:.3f} s" in line
    assert excluded_spans(rec) == [(pytest.approx(t - FALL_PAD_S), pytest.approx(t + FALL_PAD_S))]


def test_held_still_stretches(record_property):
    def edit(d):  # held for 2.5 s from t0 + 4 s: the wheels and the orientation stop, then go on from there
        k0, k1 = 400, 650
        for name in ("q", "rpy", "qd", "gyro"):
            a = d[name]
            held = np.repeat(a[k0 : k0 + 1], k1 - k0, axis=0) * (name in ("q", "rpy"))
            d[name] = np.concatenate([a[:k0], held, a[k0 : a.shape[0] - (k1 - k0)]])

    rec = _rec(edit=edit)
    ((a, b),) = still_spans(rec)
    record_property("still_end_error", abs(b - rec.t[649]))
    # measured 0.010 s (one sample) (2026-12-25); tolerance 3x (was 2x)
    assert a == rec.t[400] and b == pytest.approx(rec.t[649], abs=0.03)
    line = _only(robot_log_warnings(rec), "held still for 2.5 s in 1 stretch(es)")
    assert "left out of the restarts" in line
    assert still_spans(_rec(edit=lambda d: d["q"].__setitem__(slice(400, 480), d["q"][400]))) == []  # 0.8 s: too short


@pytest.mark.parametrize(
    "change, expect",
    [
        (lambda g: g.__setitem__((slice(None), 2), 0.0), "column gyro_z constant while the orientation turns"),
        (lambda g: g.__setitem__((slice(None), 2), -g[:, 2]), "column gyro_z correlation -1.00"),
        (lambda g: g.__setitem__((slice(None), 2), 3.0 * g[:, 2]), "column gyro_z 3.00x the orientation's rate"),
        (lambda g: g.__setitem__((slice(None), 2), g[::-1, 2].copy()), "column gyro_z correlation"),
    ],
)
def test_a_gyro_that_disagrees_with_the_orientation(change, expect):
    rec = _rec(edit=lambda d: change(d["gyro"]))
    lines = robot_log_warnings(rec)
    line = lines[-1]
    assert "the gyro disagrees with the derivative of the orientation" in line and expect in line
    assert lines[:-1] in ([], ["the recording: column gyro_z is zero in every sample: not logged, or a stuck sensor?"])


def test_a_jump_does_not_make_the_gyro_disagree():
    """The derivative of the orientation across an IMU re-zero is a spike: the comparison leaves it out."""

    def edit(d):
        d["rpy"][900:, 2] -= math.radians(83)

    assert not any("gyro disagrees" in w for w in robot_log_warnings(_rec(edit=edit)))


def test_jitter_once_whether_read_or_built(tmp_path):
    rec = _rec(jitter=0.6)
    line = _only(robot_log_warnings(rec), "jittered time stamps")
    back = read_robot_csv(write_robot_csv(rec, tmp_path / "j.csv"))
    assert any("jittered time stamps" in w for w in back.warnings)  # the reader's warning ...
    assert robot_log_warnings(back) == []  # ... is not repeated
    assert "Hz median rate" in line


def test_a_log_without_gyro_says_so(tmp_path):
    rec = _rec()
    path = write_robot_csv(rec, tmp_path / "r.csv")
    fields = {"gyro_x": {"derive": "orientation"}, "gyro_y": {"derive": "orientation"}, "gyro_z": {"constant": 0}}
    back = read_robot_csv(path, {"fields": fields})
    lines = robot_log_warnings(back)
    assert lines[0] == (
        f"{path}: no gyro in the log (gyro_x, gyro_y: derivative of the orientation (central difference, centred "
        "moving average over 0.04 s); gyro_z: constant 0 (column map)): the gyro signal group carries nothing for a "
        "constant and repeats the orientation, no evidence of its own"
    )
    # the constant gyro_z against a turning orientation: the confident-wrong-answer setup is named too
    assert any("field gyro_z" in w or "gyro_z constant while the orientation turns" in w for w in lines)


def test_a_derived_wheel_rate_is_named(tmp_path):
    rec = _rec()
    path = write_robot_csv(rec, tmp_path / "r.csv")
    back = read_robot_csv(path, {"fields": {"qd_1": {"derive": "q_1"}}})
    (line,) = robot_log_warnings(back)
    assert line == (
        f"{path}: not measured: qd_1: derivative of q_1 (central difference, centred moving average over 0.04 s) "
        "(a derived wheel rate repeats its angle; a constant carries nothing)"
    )
