"""Robot recordings: CSV and MCAP round trips, Euler-only input, a column-mapped foreign log, jittered time,
one-line errors for bad input, telling robot from motor files, and a killed MCAP writer.

All data is made here with numpy: a balancing robot's IMU (small roll/pitch oscillations, a slow turn, the body
rates from the ZYX kinematics), wheels with analytic angle integrals, and the optional channels.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from model_gen.rotations import euler_zyx_from_quats, quats_from_euler_zyx
from robot_sysid.recording.columns import ColumnMap
from robot_sysid.recording.csv_file import read_robot_csv, write_robot_csv
from robot_sysid.recording.load import is_robot_recording, load_robot_recording
from robot_sysid.recording.mcap_file import ROBOT_SCHEMA, RobotMcapRecorder, read_robot_mcap, write_robot_mcap
from robot_sysid.recording.recording import RobotRecording, columns_of
from sysid.recording.base import Recording
from sysid.recording.csv_file import write_csv
from sysid.recording.mcap_file import McapRecorder
from sysid.recording.mcap_io import read_mcap_raw
from tribology.errors import BallbotError, RecordingError

DEG = 0.017453292519943295
COUNT = 0.0015339807878856412  # rad per count, 4096 counts/rev
RPM = 0.10471975511965977  # rad/s per rpm
G = 9.80665


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _motion(seed: int, n: int, rate: float = 200.0, jitter: float = 0.0, wheels: int = 3, roll0: float = 0.0):
    """Time, ZYX angles (unwrapped yaw), body rates, wheel angles and rates of a balancing robot."""
    rng = np.random.default_rng(seed)
    dt = (1.0 / rate) * (1.0 + jitter * rng.uniform(-1.0, 1.0, n - 1))
    t = 3.0 + np.concatenate([[0.0], np.cumsum(dt)])
    amp, freq, phase = rng.uniform(0.03, 0.08, 2), rng.uniform(0.5, 1.5, 2), rng.uniform(0, 2 * np.pi, 2)
    w = 2 * np.pi * freq
    roll = roll0 + amp[0] * np.sin(w[0] * t + phase[0])
    droll = amp[0] * w[0] * np.cos(w[0] * t + phase[0])
    pitch = amp[1] * np.sin(w[1] * t + phase[1])
    dpitch = amp[1] * w[1] * np.cos(w[1] * t + phase[1])
    wz = rng.uniform(0.2, 0.6)
    yaw = rng.uniform(-3, 3) + wz * t + 0.2 * np.sin(0.7 * t)
    dyaw = wz + 0.14 * np.cos(0.7 * t)
    gyro = np.stack(
        [
            droll - np.sin(pitch) * dyaw,
            np.cos(roll) * dpitch + np.sin(roll) * np.cos(pitch) * dyaw,
            -np.sin(roll) * dpitch + np.cos(roll) * np.cos(pitch) * dyaw,
        ],
        axis=1,
    ) + rng.normal(0, 1e-3, (n, 3))
    b, f, c, p = (
        rng.uniform(1, 6, wheels),
        rng.uniform(0.2, 1, wheels),
        rng.uniform(-3, 3, wheels),
        rng.uniform(0, 6, wheels),
    )
    wf = 2 * np.pi * f
    qd = b * np.sin(wf * t[:, None] + p) + c
    q = -b / wf * np.cos(wf * t[:, None] + p) + c * t[:, None]
    return rng, t, np.stack([roll, pitch, yaw], axis=1), gyro, q, qd


def make_robot(seed=0, n=600, wheels=3, jitter=0.0, optional=True, rate=200.0) -> RobotRecording:
    rng, t, rpy, gyro, q, qd = _motion(seed, n, rate, jitter, wheels)
    quat = quats_from_euler_zyx(rpy)
    extra = {}
    if optional:
        r = rpy
        gravity = np.stack(  # R^T (0, 0, g): the specific force at rest, IMU frame
            [-np.sin(r[:, 1]), np.sin(r[:, 0]) * np.cos(r[:, 1]), np.cos(r[:, 0]) * np.cos(r[:, 1])], axis=1
        )
        extra = {
            "acc": G * gravity + rng.normal(0, 0.05, (n, 3)),
            "tau_meas": rng.normal(0, 0.3, (n, wheels)),
            "xy": np.cumsum(rng.normal(0, 1e-3, (n, 2)), axis=0),
            "vxy": rng.normal(0, 0.1, (n, 2)),
            "cmd_vel": rng.normal(0, 0.2, (n, 3)),
            "arms": {"neck": 0.1 * np.sin(t), "left shoulder": 0.3 * np.cos(0.5 * t)},
        }
    return RobotRecording(
        t=t,
        tau_cmd=rng.normal(0, 0.5, (n, wheels)),
        q=q,
        qd=qd,
        gyro=gyro,
        quat=quat,
        meta={"robot": "unit test", "seed": seed, "wheel_radius": 0.05},
        **extra,
    )


def _write_columns(path: Path, cols: dict, meta_lines=()) -> Path:
    """A CSV from columns whose cells may be numbers or strings (to make broken files)."""
    names = list(cols)
    n = len(next(iter(cols.values())))
    with open(path, "w") as f:
        for line in meta_lines:
            f.write(line + "\n")
        f.write(",".join(names) + "\n")
        for k in range(n):
            f.write(",".join(c if isinstance(c := cols[name][k], str) else repr(float(c)) for name in names) + "\n")
    return path


def _cols(rec: RobotRecording, rpy: bool = False) -> dict[str, list]:
    cols = {k: list(v) for k, v in columns_of(rec).items()}
    if rpy:
        for name in ("quat_w", "quat_x", "quat_y", "quat_z"):
            del cols[name]
        for name, a in zip(("roll", "pitch", "yaw"), rec.rpy().T):
            cols[name] = list(a)
    return cols


def _same(a: RobotRecording, b: RobotRecording) -> None:
    for name in ("t", "tau_cmd", "q", "qd", "gyro", "quat", "acc", "tau_meas", "xy", "vxy", "cmd_vel"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x is None) == (y is None), name
        if x is not None:
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert (a.arms or {}).keys() == (b.arms or {}).keys()
    for joint in a.arms or {}:
        np.testing.assert_array_equal(a.arms[joint], b.arms[joint])


def _same_rotation(a: np.ndarray, b: np.ndarray) -> None:
    """q and -q are the same rotation."""
    np.testing.assert_allclose(np.abs(np.sum(a * b, axis=1)), 1.0, atol=1e-12)


# -- the in-memory type ----------------------------------------------------------------------------
def test_properties_rpy_and_slice():
    rec = make_robot(seed=4, n=400, wheels=3)
    assert rec.n == 400 and rec.n_wheels == 3
    assert rec.duration == pytest.approx(rec.t[-1] - rec.t[0])
    assert rec.rate_hz == pytest.approx(200.0)
    tm = rec.timing
    assert set(tm) == {"median_dt", "dt_std", "jitter", "jittered", "max_gap"} and not tm["jittered"]
    _, _, rpy, *_ = _motion(4, 400)
    np.testing.assert_allclose(_wrap(rec.rpy() - rpy), 0.0, atol=1e-12)
    _same_rotation(quats_from_euler_zyx(euler_zyx_from_quats(rec.quat)), rec.quat)
    part = rec.slice(100, 250)
    assert part.n == 150 and part.arms["neck"].shape == (150,) and part.meta == rec.meta
    np.testing.assert_array_equal(part.q, rec.q[100:250])
    part.q[0, 0] = 99.0
    assert rec.q[100, 0] != 99.0  # copied


@pytest.mark.parametrize(
    "change, expect",
    [
        ({"t": np.zeros((5, 2))}, "t has shape (5, 2), expected (n,)"),
        ({"tau_cmd": np.zeros(5)}, "tau_cmd has shape (5,), expected (n, W)"),
        ({"q": np.zeros((5, 2))}, "q has shape (5, 2), expected (5, 3)"),
        ({"qd": np.zeros((4, 3))}, "qd has shape (4, 3), expected (5, 3)"),
        ({"gyro": np.zeros((5, 2))}, "gyro has shape (5, 2), expected (5, 3)"),
        ({"quat": np.zeros((5, 3))}, "quat has shape (5, 3), expected (5, 4)"),
        ({"tau_meas": np.zeros((5, 2))}, "tau_meas has shape (5, 2), expected (5, 3)"),
        ({"xy": np.zeros((5, 3))}, "xy has shape (5, 3), expected (5, 2)"),
        ({"cmd_vel": np.zeros((5, 2))}, "cmd_vel has shape (5, 2), expected (5, 3)"),
        ({"arms": {"neck": np.zeros(4)}}, "arms['neck'] has shape (4,), expected (5,)"),
        ({"gyro": None}, "gyro is required"),
        ({"acc": [["a"] * 3] * 5}, "acc is not a numeric array"),
    ],
)
def test_shapes_are_checked_naming_the_field(change, expect):
    n = 5
    args = {"t": np.arange(n) * 0.01, "tau_cmd": np.zeros((n, 3)), "q": np.zeros((n, 3)), "qd": np.zeros((n, 3))}
    args.update(gyro=np.zeros((n, 3)), quat=np.tile([1.0, 0, 0, 0], (n, 1)))
    args.update(change)
    with pytest.raises(RecordingError) as info:
        RobotRecording(**args)
    assert expect in str(info.value) and "\n" not in str(info.value)


# -- round trips -----------------------------------------------------------------------------------
@pytest.mark.parametrize("seed, n, wheels, optional", [(0, 600, 3, True), (1, 1500, 4, True), (2, 250, 2, False)])
def test_csv_round_trip_is_exact(tmp_path, seed, n, wheels, optional):
    rec = make_robot(seed, n, wheels, optional=optional)
    path = write_robot_csv(rec, tmp_path / "robot.csv")
    back = load_robot_recording(path)
    _same(rec, back)
    assert back.n_wheels == wheels and back.meta["robot"] == "unit test" and back.meta["seed"] == seed
    assert back.meta["orientation_source"] == "quat" and back.warnings == []
    assert back.source == str(path) and len(back.sha256) == 64
    again = read_robot_csv(write_robot_csv(back, tmp_path / "again.csv"))  # derived metadata is not written back
    assert again.meta == back.meta


@pytest.mark.parametrize("seed, n, wheels, optional", [(3, 600, 3, True), (5, 2000, 3, False), (6, 300, 4, True)])
def test_mcap_round_trip_is_exact(tmp_path, seed, n, wheels, optional):
    rec = make_robot(seed, n, wheels, optional=optional)
    path = write_robot_mcap(rec, tmp_path / "robot.mcap")
    back = load_robot_recording(path)
    _same(rec, back)
    assert back.meta["robot"] == "unit test" and back.meta["format"] == "ballbot-robot/1"
    assert back.meta["run_end"]["status"] == "complete" and back.meta["run_end"]["steps"] == n
    assert not back.meta["truncated"] and back.warnings == []
    from mcap.reader import make_reader  # the seeking reader (summary, indexes) accepts the file

    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == n
    assert {s.name for s in summary.schemas.values()} == {ROBOT_SCHEMA}
    assert {c.topic for c in summary.channels.values()} == {"/robot/step"}
    csv_back = read_robot_csv(write_robot_csv(back, tmp_path / "from_mcap.csv"))
    _same(rec, csv_back)


def test_streaming_recorder_with_rpy_and_arms(tmp_path):
    rec = make_robot(seed=8, n=400, wheels=3)
    rpy = rec.rpy()
    path = tmp_path / "run.mcap"
    with RobotMcapRecorder(path, {"robot": "stream", "controller": {"kind": "lqr"}}, chunk_size=2048) as w:
        for k in range(rec.n):
            w.step(
                rec.t[k], rec.tau_cmd[k], rec.q[k], rec.qd[k], rec.gyro[k], rpy=rpy[k], acc=rec.acc[k],
                arms={j: a[k] for j, a in rec.arms.items()},
            )  # fmt: skip
    back = read_robot_mcap(path)
    assert back.meta["orientation_source"] == "rpy" and back.meta["controller"] == {"kind": "lqr"}
    _same_rotation(back.quat, rec.quat)
    np.testing.assert_array_equal(back.arms["left shoulder"], rec.arms["left shoulder"])
    assert back.tau_meas is None and back.xy is None


def test_rpy_only_input_is_filled_to_a_quaternion_and_back(tmp_path):
    for seed in (10, 11, 12):
        rec = make_robot(seed, n=500)
        _, _, rpy, *_ = _motion(seed, 500)
        cols = _cols(rec, rpy=True)
        cols["roll"], cols["pitch"], cols["yaw"] = (list(a) for a in rpy.T)  # yaw unwrapped, as a log may have it
        back = read_robot_csv(_write_columns(tmp_path / f"rpy{seed}.csv", cols))
        assert back.meta["orientation_source"] == "rpy"
        np.testing.assert_allclose(np.linalg.norm(back.quat, axis=1), 1.0, atol=1e-14)
        np.testing.assert_allclose(back.quat, rec.quat, atol=1e-14)
        np.testing.assert_allclose(_wrap(back.rpy() - rpy), 0.0, atol=1e-12)


def test_quaternion_and_euler_together_must_agree(tmp_path):
    rec = make_robot(13, n=400)
    cols = _cols(rec)
    cols.update(zip(("roll", "pitch", "yaw"), (list(a) for a in rec.rpy().T)))
    assert read_robot_csv(_write_columns(tmp_path / "both.csv", cols)).meta["orientation_source"] == "quat"
    xyzw = dict(cols)
    xyzw["quat_w"], xyzw["quat_x"], xyzw["quat_y"], xyzw["quat_z"] = (
        cols["quat_x"], cols["quat_y"], cols["quat_z"], cols["quat_w"]
    )  # fmt: skip
    with pytest.raises(RecordingError, match="disagree.*x, y, z, w order"):
        read_robot_csv(_write_columns(tmp_path / "xyzw.csv", xyzw))


def test_unnormalised_quaternions_are_normalised_with_a_warning(tmp_path):
    rec = make_robot(14, n=400)
    cols = _cols(rec)
    scale = np.random.default_rng(0).uniform(0.9, 1.1, rec.n)
    for name in ("quat_w", "quat_x", "quat_y", "quat_z"):
        cols[name] = list(np.asarray(cols[name]) * scale)
    back = read_robot_csv(_write_columns(tmp_path / "norm.csv", cols))
    np.testing.assert_allclose(back.quat, rec.quat, atol=1e-14)
    assert any("quaternions normalised" in w for w in back.warnings)


def test_upside_down_imu_is_not_called_degrees(tmp_path):
    """An IMU mounted upside down reads roll near +-pi; the gyro confirms radians."""
    _, t, rpy, gyro, q, qd = _motion(15, 600, roll0=np.pi)
    cols = {"t": t, **{f"tau_cmd_{k}": np.zeros(t.size) for k in range(3)}}
    cols.update({f"q_{k}": q[:, k] for k in range(3)} | {f"qd_{k}": qd[:, k] for k in range(3)})
    cols.update(roll=_wrap(rpy[:, 0]), pitch=rpy[:, 1], yaw=rpy[:, 2], gyro_x=gyro[:, 0], gyro_y=gyro[:, 1])
    cols["gyro_z"] = gyro[:, 2]
    back = read_robot_csv(_write_columns(tmp_path / "flipped.csv", cols))
    assert np.all(np.abs(back.rpy()[:, 0]) > 2.5)


# -- a foreign log through a column map ------------------------------------------------------------
def test_column_mapped_foreign_log_reads_to_the_native_arrays(tmp_path):
    """Time in ms, encoder counts, wheel rates in rpm, PWM duty with a user scale to N m, degrees, deg/s, acc in g,
    the wheels in another order with one mounted mirrored, position in mm with an offset."""
    for seed, n in ((20, 500), (21, 1200)):
        rng, t, rpy, gyro, q, qd = _motion(seed, n, rate=100.0, jitter=0.1)
        time_ms = np.round(t * 1000.0, 3)
        perm, sign = (2, 0, 1), (1, -1, 1)  # native wheel k is the log's motor perm[k] + 1, with sign[k]
        foreign = {"time_ms": time_ms}
        for k, m in enumerate(perm):
            foreign[f"m{m + 1}_duty"] = rng.uniform(-1, 1, n)
            foreign[f"enc{m + 1}"] = np.round(q[:, k] / COUNT) * sign[k]
            foreign[f"m{m + 1}_rpm"] = qd[:, k] / RPM * sign[k]
        foreign.update(imu_roll_deg=rpy[:, 0] / DEG, imu_pitch_deg=rpy[:, 1] / DEG, heading_deg=rpy[:, 2] / DEG)
        foreign.update({f"gyro_{a}_dps": gyro[:, i] / DEG for i, a in enumerate("xyz")})
        foreign.update({f"acc_{a}_g": rng.normal([0, 0, 1][i], 0.01, n) for i, a in enumerate("xyz")})
        foreign.update(pos_x_mm=rng.normal(0, 5, n), pos_y_mm=rng.normal(0, 5, n))
        fields = {"t": {"column": "time_ms", "scale": 0.001}}
        for k, m in enumerate(perm):
            s = {"sign": -1} if sign[k] < 0 else {}
            fields[f"tau_cmd_{k}"] = {"column": f"m{m + 1}_duty", "scale": 0.8, **s}
            fields[f"q_{k}"] = {"column": f"enc{m + 1}", "scale": COUNT, **s}
            fields[f"qd_{k}"] = {"column": f"m{m + 1}_rpm", "scale": RPM, **s}
        fields.update(
            roll={"column": "imu_roll_deg", "scale": DEG},
            pitch={"column": "imu_pitch_deg", "scale": DEG},
            yaw={"column": "heading_deg", "scale": DEG},
            x={"column": "pos_x_mm", "scale": 0.001, "offset": -1.5},
            y={"column": "pos_y_mm", "scale": 0.001, "offset": 2.0},
        )
        fields.update({f"gyro_{a}": {"column": f"gyro_{a}_dps", "scale": DEG} for a in "xyz"})
        fields.update({f"acc_{a}": {"column": f"acc_{a}_g", "scale": G} for a in "xyz"})
        map_path = tmp_path / f"map{seed}.json"
        map_path.write_text(json.dumps({"fields": fields, "meta": {"robot": "foreign", "imu": "bno055"}}))
        log = _write_columns(tmp_path / f"log{seed}.csv", foreign, ["# exported: 2026-01-02"])

        def si(column, f, foreign=foreign, fields=fields):  # the SI value the map gives: FieldSource.apply's sums
            spec = fields[f]
            return foreign[column] * (spec.get("sign", 1) * spec.get("scale", 1.0)) + spec.get("offset", 0.0)

        rpy_si = np.stack([si("imu_roll_deg", "roll"), si("imu_pitch_deg", "pitch"), si("heading_deg", "yaw")], 1)
        native = RobotRecording(
            t=si("time_ms", "t"),
            tau_cmd=np.stack([si(fields[f"tau_cmd_{k}"]["column"], f"tau_cmd_{k}") for k in range(3)], 1),
            q=np.stack([si(fields[f"q_{k}"]["column"], f"q_{k}") for k in range(3)], 1),
            qd=np.stack([si(fields[f"qd_{k}"]["column"], f"qd_{k}") for k in range(3)], 1),
            gyro=np.stack([si(f"gyro_{a}_dps", f"gyro_{a}") for a in "xyz"], 1),
            quat=quats_from_euler_zyx(rpy_si),
            acc=np.stack([si(f"acc_{a}_g", f"acc_{a}") for a in "xyz"], 1),
            xy=np.stack([si("pos_x_mm", "x"), si("pos_y_mm", "y")], 1),
        )
        native_path = write_robot_csv(native, tmp_path / f"native{seed}.csv")
        mapped = load_robot_recording(log, columns=map_path)
        _same(read_robot_csv(native_path), mapped)
        np.testing.assert_allclose(mapped.t, t, atol=1e-6)
        np.testing.assert_allclose(mapped.q[:, 1], q[:, 1], atol=COUNT)  # the mirrored wheel, back in its sign
        np.testing.assert_allclose(mapped.qd, qd, rtol=1e-12, atol=1e-12)
        assert mapped.meta["robot"] == "foreign" and mapped.meta["exported"] == "2026-01-02"
        assert mapped.meta["column_map"]["fields"]["q_1"] == {"column": "enc1", "scale": COUNT, "sign": -1}
        assert mapped.meta["column_map"]["source"] == str(map_path) and len(mapped.meta["column_map"]["sha256"]) == 64
        with pytest.raises(RecordingError, match="missing column"):  # without the map: not a robot recording
            read_robot_csv(log)


def test_column_map_applies_to_mcap_too(tmp_path):
    rec = make_robot(22, n=400)
    path = write_robot_mcap(rec, tmp_path / "r.mcap")
    swap = ColumnMap.from_dict({"fields": {"q_0": "q_1", "q_1": "q_0", "qd_0": "qd_1", "qd_1": "qd_0"}})
    back = read_robot_mcap(path, columns=swap)
    np.testing.assert_array_equal(back.q[:, [1, 0, 2]], rec.q)
    np.testing.assert_array_equal(back.qd[:, 0], rec.qd[:, 1])


@pytest.mark.parametrize(
    "content, expect",
    [
        ({"fields": {"wheel_0": {"column": "a"}}}, "unknown field 'wheel_0'"),
        ({"fields": {"q_0": {"column": "a", "scale": "0.01"}}}, "field q_0: scale is '0.01'; expected a finite number"),
        ({"fields": {"q_0": {"column": "a", "scale": 0}}}, "scale is 0"),
        ({"fields": {"q_0": {"column": "a", "sign": 2}}}, "field q_0: sign is 2; expected +1 or -1"),
        ({"fields": {"q_0": {"column": "a", "sign": True}}}, "sign is True"),
        ({"fields": {"q_0": {"column": "a", "offset": "x"}}}, "offset is 'x'"),
        ({"fields": {"q_0": {"scale": 2}}}, "field q_0: 'column' is None"),
        ({"fields": {"q_0": {"column": "a", "gain": 2}}}, "unknown key(s) 'gain'"),
        ({"fields": {"q_0": 3}}, "field q_0 is 3"),
        ({"fields": []}, "'fields' is missing or not an object"),
        ({"fields": {}, "units": {}}, "unknown key(s) 'units'"),
        ({"fields": {}, "meta": [1]}, "'meta' is a list"),
        ([1, 2], "columns map is a list"),
        ("{not json", "columns map is not JSON"),
    ],
)
def test_bad_column_maps_are_one_line_errors(tmp_path, content, expect):
    path = tmp_path / "map.json"
    path.write_text(content if isinstance(content, str) else json.dumps(content))
    with pytest.raises(RecordingError) as info:
        ColumnMap.from_file(path)
    msg = str(info.value)
    assert expect in msg and "\n" not in msg and msg.startswith(str(path))


def test_a_mapped_column_the_file_lacks_is_named(tmp_path):
    path = write_robot_csv(make_robot(23, n=300), tmp_path / "r.csv")
    with pytest.raises(RecordingError, match="field q_0 maps to column enc9, which the file does not have"):
        read_robot_csv(path, columns={"fields": {"q_0": {"column": "enc9"}}})
    with pytest.raises(RecordingError, match="no such columns map file"):
        read_robot_csv(path, columns=tmp_path / "absent.json")


# -- time base: jitter and gaps are warnings --------------------------------------------------------
@pytest.mark.parametrize("seed, rate, jitter", [(30, 100.0, 0.35), (31, 200.0, 0.3), (32, 150.0, 0.45)])
def test_jittered_time_is_accepted_and_reported(tmp_path, seed, rate, jitter, record_property):
    rec = make_robot(seed, n=800, rate=rate, jitter=jitter)
    back = read_robot_csv(write_robot_csv(rec, tmp_path / "j.csv"))
    _same(rec, back)
    tm = back.timing
    record_property("median_dt_rel_error", abs(tm["median_dt"] * rate - 1.0))
    record_property("rate_rel_error", abs(back.rate_hz / rate - 1.0))
    # measured rel 1.13e-2, 1.06e-2, 1.05e-2 (median dt), 1.12e-2, 1.05e-2, 1.07e-2 (rate) (2026-12-25); 4.4-4.8x
    assert tm["jittered"] and tm["jitter"] > 0.15 and tm["median_dt"] == pytest.approx(1 / rate, rel=0.05)
    assert back.rate_hz == pytest.approx(rate, rel=0.05)
    (warning,) = back.warnings
    assert (
        "jittered time stamps" in warning and f"{back.rate_hz:.4g} Hz" in warning and f"{tm['jitter']:.0%}" in warning
    )


def test_time_gaps_are_warnings(tmp_path, record_property):
    rec = make_robot(33, n=600)
    keep = np.ones(rec.n, bool)
    keep[300:320] = False  # 20 steps lost
    cols = {k: [v for v, kept in zip(a, keep) if kept] for k, a in _cols(rec).items()}
    back = read_robot_csv(_write_columns(tmp_path / "gap.csv", cols))
    record_property("max_gap_rel_error", abs(back.timing["max_gap"] / 0.105 - 1.0))
    assert back.n == 580 and back.timing["max_gap"] == pytest.approx(0.105, rel=1e-9)  # measured rel 2.1e-14
    assert any("1 time gap(s) longer than 5 median periods" in w for w in back.warnings)


# -- bad input: one line each, naming the problem ----------------------------------------------------
def _set(name, k, value):
    def change(cols):
        cols[name][k] = value

    return change


def _scale(names, factor):
    def change(cols):
        for name in names:
            cols[name] = [v * factor for v in cols[name]]

    return change


def _drop(*names):
    def change(cols):
        for name in names:
            del cols[name]

    return change


def _swap_times(cols):
    cols["t"][50], cols["t"][51] = cols["t"][51], cols["t"][50]


def _duplicate_time(cols):
    cols["t"][80] = cols["t"][79]


def _first(n):
    def change(cols):
        for name in cols:
            cols[name] = cols[name][:n]

    return change


def _zero_quaternion(cols):
    for name in ("quat_w", "quat_x", "quat_y", "quat_z"):
        cols[name][33] = 0.0


def _wrap_q(cols):
    t = np.asarray(cols["t"])
    cols["qd_2"], cols["q_2"] = [4.0] * t.size, list(_wrap(4.0 * t))  # a steady spin, logged wrapped to +-pi


def _acc_in_g(cols):
    for name in ("acc_x", "acc_y", "acc_z"):
        cols[name] = [v / G for v in cols[name]]


def _add_wheel_3(cols):
    cols["q_3"] = list(cols["q_0"])


BAD = [
    ("missing qd_1", False, _drop("qd_1"), "missing column(s) qd_1; a robot recording needs t and tau_cmd_k"),
    ("missing t", False, _drop("t"), "missing column(s) t;"),
    ("no wheels", False, _drop("tau_cmd_0", "tau_cmd_1", "tau_cmd_2"), "missing column(s) tau_cmd_0"),
    ("no gyro", False, _drop("gyro_x", "gyro_y", "gyro_z"), "no gyro: need columns gyro_x, gyro_y, gyro_z"),
    ("partial gyro", False, _drop("gyro_z"), "missing column(s) gyro_z (gyro_x, gyro_y present"),
    ("no orientation", False, _drop("quat_w", "quat_x", "quat_y", "quat_z"), "no orientation: need columns quat_w"),
    ("partial quat", False, _drop("quat_z"), "missing column(s) quat_z"),
    ("partial rpy", True, _drop("yaw"), "missing column(s) yaw (roll, pitch present"),
    ("partial acc", False, _drop("acc_y"), "missing column(s) acc_y"),
    ("partial tau_meas", False, _drop("tau_meas_2"), "missing column(s) tau_meas_2"),
    ("wheel gap", False, _add_wheel_3, "column q_3 is for wheel 3, but the wheel torques are tau_cmd_0..tau_cmd_2"),
    (
        "text cell",
        False,
        _set("gyro_y", 10, "abc"),
        "column gyro_y at sample 10 (file line 15) is not a number ('abc')",
    ),
    ("nan", False, _set("q_2", 37, "nan"), "column q_2 has 1 NaN/inf/missing value(s), first at sample 37 (file"),
    ("inf", False, _set("tau_cmd_0", 5, "inf"), "column tau_cmd_0 has 1 NaN/inf/missing value(s), first at sample 5"),
    ("empty last cell", False, _set("x", -1, ""), "(truncated file?)"),
    ("backwards", False, _swap_times, "time goes backwards at sample 51 (file line 56)"),
    ("duplicate", False, _duplicate_time, "duplicate time at sample 80 (file line 85)"),
    ("t in ms", False, _scale(["t"], 1000.0), "expected 0.5 ms..100 ms in seconds (is t in ms?)"),
    ("t too fine", False, _scale(["t"], 0.01), "(is t in a wrong unit?)"),
    ("few samples", False, _first(150), "only 150 samples; a robot recording needs at least 200"),
    ("zero quaternion", False, _zero_quaternion, "quaternion norm is 0 at sample 33 (file line 38)"),
    ("roll in degrees", True, _scale(["roll"], 1 / DEG), "roll looks like degrees: |roll| exceeds 1.6 rad in"),
    ("pitch in degrees", True, _scale(["pitch"], 1 / DEG), "pitch looks like degrees"),
    ("gyro in deg/s", False, _scale(["gyro_x", "gyro_y", "gyro_z"], 1 / DEG), "the gyro looks like deg/s"),
    ("gyro in deg/s, rpy", True, _scale(["gyro_x", "gyro_y", "gyro_z"], 1 / DEG), "gyro rates are 57x the rotation"),
    ("q in degrees", False, _scale(["q_1"], 1 / DEG), "column q_1 changes 57x faster than the integral of column qd_1"),
    ("qd in deg/s", False, _scale(["qd_0"], 1 / DEG), "qd looks like deg/s"),
    ("wrapped q", False, _wrap_q, "column q_2 jumps by"),
    ("acc in g", False, _acc_in_g, "acc looks like g, convert to m/s^2"),
]


@pytest.mark.parametrize("name, rpy, change, expect", BAD, ids=[b[0] for b in BAD])
@pytest.mark.parametrize("seed", [40, 41])
def test_bad_input_is_one_line_naming_the_problem(tmp_path, name, rpy, change, expect, seed):
    cols = _cols(make_robot(seed, n=500), rpy=rpy)
    change(cols)
    path = _write_columns(tmp_path / "bad.csv", cols, ["# robot: bad", "# note: two metadata lines", "#"])
    with pytest.raises(RecordingError) as info:
        load_robot_recording(path)
    msg = str(info.value)
    assert expect in msg, msg
    assert "\n" not in msg and msg.startswith(str(path)) and info.value.exit_code == 2
    assert isinstance(info.value, BallbotError)


@pytest.mark.parametrize(
    "text, expect",
    [
        ("", "empty file"),
        ("# only: metadata\n", "empty file"),
        ("t,tau_cmd_0,q_0,qd_0\n", "header only"),
        ("t,q_0,q_0\n0,1,2\n", "column(s) q_0 appear more than once"),
        (b"\xff\xfe\x00garbage", "not a UTF-8 text CSV file"),
        ("# m: 1\n\nt,q_0,qd_0\n1,2,3\n4,5,6,7\n", "Expected 3 fields in file line 5, saw 4"),
    ],
)
def test_broken_csv_files(tmp_path, text, expect):
    path = tmp_path / "broken.csv"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    with pytest.raises(RecordingError) as info:
        read_robot_csv(path)
    assert expect in str(info.value) and "\n" not in str(info.value)


def test_missing_files_and_unknown_suffixes(tmp_path):
    for path, expect in ((tmp_path / "none.csv", "no such file"), (tmp_path / "none.mcap", "no such file")):
        with pytest.raises(RecordingError, match=expect):
            load_robot_recording(path)
    other = tmp_path / "r.parquet"
    other.write_text("x")
    with pytest.raises(RecordingError, match="unknown robot recording type .parquet; expected .csv, .txt or .mcap"):
        load_robot_recording(other)


def test_bad_mcap_files(tmp_path):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not an mcap file at all")
    with pytest.raises(RecordingError, match="not an MCAP file"):
        read_robot_mcap(junk)
    motor = _motor_mcap(tmp_path / "motor.mcap")
    with pytest.raises(RecordingError, match="a motor recording .ballbot log., not a robot recording"):
        read_robot_mcap(motor)
    rec = make_robot(42, n=300)
    path = tmp_path / "nan.mcap"
    with RobotMcapRecorder(path, {}) as w:  # a NaN on the robot is written as null, the reader names it
        for k in range(rec.n):
            gyro = rec.gyro[k].copy()
            if k == 7:
                gyro[0] = np.nan
            w.step(rec.t[k], rec.tau_cmd[k], rec.q[k], rec.qd[k], gyro, quat=rec.quat[k])
    with pytest.raises(RecordingError, match="column gyro_x has 1 NaN/inf/missing value.s., first at sample 7$"):
        read_robot_mcap(path)
    with pytest.raises(ValueError, match="q has 2 values, expected 3"):
        with RobotMcapRecorder(tmp_path / "w.mcap", {}) as w:
            w.step(0.0, [0, 0, 0], [0, 0], [0, 0, 0], [0, 0, 0], quat=[1, 0, 0, 0])
    end = read_mcap_raw(tmp_path / "w.mcap")["metadata"]["ballbot.robot_run_end"]
    assert end["status"] == "aborted" and end["steps"] == 0 and "ValueError" in end["message"]
    with pytest.raises(RecordingError, match="no messages on /robot/step; nothing to read"):
        read_robot_mcap(tmp_path / "w.mcap")


# -- robot or motor --------------------------------------------------------------------------------
def _motor_mcap(path: Path) -> Path:
    rec = McapRecorder(path, [1], {"motor_model": "rs05"}, raw_frames=False)
    for k in range(50):
        rec.command(1, k, k * 0.002, 0.1, 0.1)
        rec.state(1, k, k * 0.002 + 1e-4, None, 0.0, 0.0, 0.0, 0.1, 25.0, 2, 0)
    rec.close({"reason": "completed"})
    return path


def test_is_robot_recording_tells_robot_from_motor_files(tmp_path):
    n = 300
    motor = Recording(t=np.arange(n) * 0.002, tau_cmd=np.zeros(n), q=np.zeros(n), qd=np.zeros(n))
    motor_csv = write_csv(tmp_path / "motor.csv", motor)
    motor_mcap = _motor_mcap(tmp_path / "motor.mcap")
    rec = make_robot(50, n=300)
    robot_csv = write_robot_csv(rec, tmp_path / "robot.csv")
    robot_mcap = write_robot_mcap(rec, tmp_path / "robot.mcap")
    assert is_robot_recording(robot_csv) and is_robot_recording(robot_mcap)
    assert is_robot_recording(str(robot_csv))
    assert not is_robot_recording(motor_csv) and not is_robot_recording(motor_mcap)
    with pytest.raises(RecordingError, match="a motor recording .tau_cmd, q, qd.. use ballbot fit$"):
        load_robot_recording(motor_csv)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(robot_mcap.read_bytes()[:1000])  # the metadata record is first: still recognised
    assert is_robot_recording(cut)
    (tmp_path / "junk.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\xff" * 100)
    (tmp_path / "junk.csv").write_bytes(b"\xff\xfe\xfa")
    (tmp_path / "empty.csv").write_text("")
    (tmp_path / "robot.txt").write_text(robot_csv.read_text())
    assert is_robot_recording(tmp_path / "robot.txt")  # a text log: read like a CSV
    (tmp_path / "robot.dat").write_text(robot_csv.read_text())
    for name in ("junk.mcap", "junk.csv", "empty.csv", "robot.dat", "absent.csv", "absent.mcap"):
        assert is_robot_recording(tmp_path / name) is False
    assert is_robot_recording(tmp_path) is False  # a directory


# -- a killed writer --------------------------------------------------------------------------------
def test_unclosed_and_cut_mcap_is_read_with_a_warning(tmp_path):
    rec = make_robot(60, n=3000, optional=False)
    path = tmp_path / "killed.mcap"
    w = RobotMcapRecorder(path, {"robot": "killed"}, chunk_size=4096, flush_interval=1e9)
    for k in range(rec.n):
        w.step(rec.t[k], rec.tau_cmd[k], rec.q[k], rec.qd[k], rec.gyro[k], quat=rec.quat[k])
        if k % 500 == 499:
            w.flush()
    # never closed, as after SIGKILL: no run-end record, no summary, no footer
    back = read_robot_mcap(path)
    assert 0 < back.n <= rec.n and back.meta["truncated"] and "run_end" not in back.meta
    _same(rec.slice(0, back.n), back)
    assert any("truncated recording" in m for m in back.warnings)
    assert any("no run-end record: the run did not close cleanly (killed?)" in m for m in back.warnings)
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) * 3 // 4 + 13, len(data) - 5):
        part = tmp_path / f"cut{cut}.mcap"
        part.write_bytes(data[:cut])
        piece = read_robot_mcap(part)
        assert piece.meta["truncated"] and 200 <= piece.n <= back.n
        np.testing.assert_array_equal(piece.q, rec.q[: piece.n])
    tiny = tmp_path / "tiny.mcap"
    tiny.write_bytes(data[:300])
    with pytest.raises(RecordingError, match="truncated") as info:
        read_robot_mcap(tiny)
    assert "\n" not in str(info.value)
    w.close({"status": "interrupted", "message": "test over"})
    assert "the run ended 'interrupted': test over" in read_robot_mcap(path).warnings[0]


KILLED_WRITER = """
import sys, time
import numpy as np
from model_gen.rotations import quats_from_euler_zyx
from robot_sysid.recording.mcap_file import RobotMcapRecorder
w = RobotMcapRecorder(sys.argv[1], {"robot": "subprocess"}, flush_interval=0.02)
k = 0
while True:
    t = k * 0.005
    quat = quats_from_euler_zyx([0.05 * np.sin(t), 0.04 * np.cos(1.3 * t), 0.3 * t])
    w.step(t, [0.1, 0.2, 0.3], [t, 2 * t, 3 * t], [1.0, 2.0, 3.0], [0.05 * np.cos(t), 0.0, 0.3], quat=quat)
    k += 1
    if k % 50 == 0:
        print(k, flush=True)
        time.sleep(0.01)
"""


def test_writer_killed_with_sigkill_leaves_a_readable_file(tmp_path):
    path = tmp_path / "sigkill.mcap"
    proc = subprocess.Popen([sys.executable, "-c", KILLED_WRITER, str(path)], stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line or int(line) >= 600:
                break
        time.sleep(0.05)  # past the flush interval
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    back = read_robot_mcap(path)
    assert back.n >= 200 and back.meta["robot"] == "subprocess" and back.meta["truncated"]
    assert any("killed?" in m for m in back.warnings)
    np.testing.assert_array_equal(back.q[:, 2], 3 * back.t)
    assert math.isclose(back.rate_hz, 200.0, rel_tol=1e-9)
