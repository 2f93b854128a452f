"""Robot recordings that are almost surely wrong: refused in one line (exit code 2) naming the column, the sample
and the fix, or read with a warning where the data can be used. Column maps that cannot be right are refused;
a robot recording handed to the motor readers says what it is; a cut-off MCAP is read up to its last chunk.

The recordings are those of test_robot_recording (a balancing robot's IMU and wheels made with numpy).
"""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from robot_sysid.recording.columns import ColumnMap
from robot_sysid.recording.csv_file import read_robot_csv, write_robot_csv
from robot_sysid.recording.load import load_robot_recording
from robot_sysid.recording.mcap_file import read_robot_mcap, write_robot_mcap
from sysid.recording.load import load_recordings
from tests.robot_sysid.recording.test_robot_recording import DEG, _cols, _write_columns, make_robot
from tribology.errors import BallbotError, RecordingError

QUAT = ("quat_w", "quat_x", "quat_y", "quat_z")


def _refused(path, expect: str, columns=None) -> str:
    """The one-line RecordingError of reading ``path``, with no numpy warning on the way."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an overflow or invalid-value warning is a failure
        with pytest.raises(RecordingError) as info:
            load_robot_recording(path, columns=columns)
    msg = str(info.value)
    assert expect in msg, msg
    assert "\n" not in msg and isinstance(info.value, BallbotError) and info.value.exit_code == 2
    return msg


@pytest.mark.parametrize("seed", [60, 61, 62])
def test_quaternion_columns_in_xyzw_order_are_refused(tmp_path, seed):
    cols = _cols(make_robot(seed, n=600, optional=False))
    xyzw = dict(cols)
    xyzw["quat_w"], xyzw["quat_x"], xyzw["quat_y"], xyzw["quat_z"] = (
        cols[c] for c in ("quat_x", "quat_y", "quat_z", "quat_w")
    )
    path = _write_columns(tmp_path / "xyzw.csv", xyzw)
    _refused(path, "quaternion columns look like x, y, z, w order (read as w, x, y, z they turn about other axes")
    assert read_robot_csv(_write_columns(tmp_path / "wxyz.csv", cols)).warnings == []  # the right order reads


def test_xyzw_order_of_a_still_robot_is_told_by_its_tilt(tmp_path):
    """Nothing turns (the gyro cannot tell): read as w, x, y, z the robot lies on its side."""
    rec = make_robot(63, n=400, optional=False)
    rec.gyro[:] = np.random.default_rng(0).normal(0, 1e-4, rec.gyro.shape)
    rec.quat[:] = [np.cos(0.6), 0.0, 0.0, np.sin(0.6)]  # upright, heading 1.2 rad
    cols = _cols(rec)
    xyzw = dict(cols, quat_w=cols["quat_x"], quat_x=cols["quat_y"], quat_y=cols["quat_z"], quat_z=cols["quat_w"])
    _refused(_write_columns(tmp_path / "still.csv", xyzw), "read as w, x, y, z the robot is upright in 0% of the")
    assert read_robot_csv(_write_columns(tmp_path / "ok.csv", cols)).n == 400


@pytest.mark.parametrize("low, high", [(1.03, 2.04), (1.3, 1.5), (0.55, 0.7)])
def test_quaternions_far_from_unit_norm_are_refused(tmp_path, low, high):
    """Components that look like degrees or a scaled quaternion: refused, not normalised (norm within 0.25 of 1
    is still normalised with a warning: test_robot_recording)."""
    rec = make_robot(64, n=400, optional=False)
    cols = _cols(rec)
    scale = np.linspace(low, high, rec.n)
    for name in QUAT:
        cols[name] = list(np.asarray(cols[name]) * scale)
    msg = _refused(_write_columns(tmp_path / "norm.csv", cols), "quaternion norm is")
    assert "not a unit quaternion w, x, y, z" in msg and "roll, pitch, yaw in rad instead" in msg


def _constant(value: float):
    def change(cols):
        for name in cols:
            if name != "t" and not name.startswith("quat_"):
                cols[name] = [value] * len(cols[name])

    return change


@pytest.mark.parametrize(
    "change, expect",
    [(_constant(0.0), "every signal is zero (tau_cmd, q, qd and gyro in all 400 samples)"),
     (_constant(0.25), "every signal is constant")],
)  # fmt: skip
def test_a_recording_in_which_nothing_moves_is_refused(tmp_path, change, expect):
    cols = _cols(make_robot(65, n=400, optional=False))
    for name in QUAT:
        cols[name] = [1.0 if name == "quat_w" else 0.0] * 400
    change(cols)
    _refused(_write_columns(tmp_path / "zero.csv", cols), expect)


def test_zero_torques_or_gyro_are_read_with_a_warning(tmp_path):
    cols = _cols(make_robot(66, n=400, optional=False))
    for name in ("tau_cmd_0", "tau_cmd_1", "tau_cmd_2"):
        cols[name] = [0.0] * 400
    back = read_robot_csv(_write_columns(tmp_path / "no_torque.csv", cols))
    assert any("the wheel torque commands are zero in every sample" in w for w in back.warnings), back.warnings


@pytest.mark.parametrize(
    "column, k, value",
    [("gyro_y", 17, "1e308"), ("gyro_x", 3, "-1e300"), ("qd_1", 250, "5e7"), ("tau_cmd_2", 399, "1e9"),
     ("t", 100, "1e300"), ("q_0", 10, "1e200")],
)  # fmt: skip
def test_an_absurd_sample_is_refused_naming_column_and_row(tmp_path, column, k, value):
    cols = _cols(make_robot(67, n=400, optional=False))
    cols[column][k] = value
    path = _write_columns(tmp_path / "absurd.csv", cols)
    msg = _refused(path, f"column {column} is {float(value):.6g} at sample {k} (file line {k + 2})")
    assert "absurd for a robot in SI units" in msg


def test_absurd_mcap_sample_is_refused(tmp_path):
    rec = make_robot(68, n=400, optional=False)
    rec.gyro[42, 2] = 1e308
    path = write_robot_mcap(rec, tmp_path / "absurd.mcap")
    _refused(path, "column gyro_z is 1e+308 at sample 42")


def test_two_fields_from_one_column_are_refused(tmp_path):
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"fields": {"q_0": "enc", "q_1": {"column": "enc", "sign": -1}}}))
    with pytest.raises(RecordingError, match=r"map.json: columns map: fields q_0, q_1 all map to column enc; each"):
        ColumnMap.from_file(path)
    rec_path = write_robot_csv(make_robot(69, n=300, optional=False), tmp_path / "r.csv")  # q_1 read as itself too
    _refused(rec_path, "field q_0 maps to column q_1, which is also read as field q_1", {"fields": {"q_0": "q_1"}})
    swap = {"fields": {"q_0": "q_1", "q_1": "q_0", "qd_0": "qd_1", "qd_1": "qd_0"}}  # a swap is fine
    assert load_robot_recording(rec_path, columns=swap).n == 300


@pytest.mark.parametrize("scale", [1e12, -1e7, 1e-12, 1e-11])
def test_an_implausible_map_scale_is_refused_naming_the_field(tmp_path, scale):
    path = tmp_path / "map.json"
    path.write_text(json.dumps({"fields": {"gyro_x": {"column": "gx", "scale": scale}}}))
    with pytest.raises(RecordingError) as info:
        ColumnMap.from_file(path)
    assert f"field gyro_x: scale is {scale:g}, outside the plausible 1e-10..1e+06" in str(info.value)
    for ok in (1e-9, 0.001, DEG, 1e6):  # ns -> s, mN m -> N m, deg -> rad: accepted
        ColumnMap.from_dict({"fields": {"t": {"column": "time", "scale": ok}}})


def test_a_robot_recording_given_to_the_motor_readers_says_what_to_run(tmp_path):
    rec = make_robot(70, n=300, optional=False)
    for path in (write_robot_csv(rec, tmp_path / "REC.csv"), write_robot_mcap(rec, tmp_path / "REC.mcap")):
        with pytest.raises(RecordingError) as info:
            load_recordings([path])
        msg = str(info.value)
        assert msg.startswith(f"{path} is a robot recording") and msg.endswith(f"ballbot diagnose {path}"), msg


def test_a_cut_off_mcap_is_read_up_to_its_last_chunk_with_a_warning(tmp_path):
    rec = make_robot(71, n=1200, optional=False)
    data = write_robot_mcap(rec, tmp_path / "whole.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])
    back = read_robot_mcap(cut)
    assert 200 <= back.n < rec.n and back.meta["truncated"]
    np.testing.assert_array_equal(back.q, rec.q[: back.n])
    assert any("truncated recording" in w for w in back.warnings)


def test_a_row_longer_than_the_header_is_refused_naming_its_line(tmp_path):
    """pandas would drop the cells past the header's (index_col=False) with only a warning."""
    cols = _cols(make_robot(72, n=300, optional=False))
    path = _write_columns(tmp_path / "long.csv", cols)
    lines = path.read_text().splitlines()
    lines[1] += ",0.5"  # the first data row, file line 2
    path.write_text("\n".join(lines) + "\n")
    _refused(path, f"file line 2 has {len(cols) + 1} cells, the header {len(cols)}; a row longer than the header")
    lines[1] = lines[1][: -len("0.5")]  # an empty trailing cell is no data: read as before
    path.write_text("\n".join(lines) + "\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert read_robot_csv(path).n == 300
