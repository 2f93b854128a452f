"""Column maps beyond a column per field: derived fields (the gyro from the orientation, a wheel rate from its angle),
constants, the separator of a text log (``.txt``), Euler angles in degrees, and the messages for missing columns."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robot_sysid.recording.columns import ColumnMap
from robot_sysid.recording.csv_file import read_robot_csv, write_robot_csv
from robot_sysid.recording.derive import HOW_GYRO, body_rates, centred_average, smooth_samples
from robot_sysid.recording.load import is_robot_recording, load_robot_recording
from robot_sysid.recording.recording import RobotRecording, columns_of
from tests.robot_sysid.recording.test_robot_recording import _motion, make_robot
from tribology.errors import RecordingError

DEG = 180.0 / np.pi
GYRO_DERIVED = {f: {"derive": "orientation"} for f in ("gyro_x", "gyro_y", "gyro_z")}


def _write_text(path, cols: dict[str, np.ndarray], sep: str = ",") -> None:
    names = list(cols)
    rows = np.stack([np.asarray(cols[c], float) for c in names], axis=1)
    with open(path, "w") as f:
        f.write(sep.join(names) + "\n")
        f.writelines(sep.join(repr(float(v)) for v in row) + "\n" for row in rows)


def _no_gyro_log(tmp_path, seed=3, rate=100.0, n=800, deg=False, sep=","):
    """A log with roll/pitch/yaw (radians, or degrees) and no gyro columns; returns (path, the true body rates)."""
    rec = make_robot(seed, n=n, optional=False, rate=rate)
    cols = {k: v for k, v in columns_of(rec).items() if not k.startswith(("gyro_", "quat_"))}
    rpy = rec.rpy()
    for k, name in enumerate(("roll", "pitch", "yaw")):
        cols[name] = rpy[:, k] * (DEG if deg else 1.0)
    path = tmp_path / ("log.txt" if sep != "," else "log.csv")
    _write_text(path, cols, sep)
    return path, rec


def test_body_rates_of_a_known_rotation_are_exact_inside():
    """A constant rate about a fixed body axis: the central difference of the orientation gives it exactly."""
    t = np.arange(300) * 0.01
    w = np.array([0.3, -0.2, 0.8])
    angle = np.linalg.norm(w) * t
    axis = w / np.linalg.norm(w)
    quat = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis])
    np.testing.assert_allclose(body_rates(t, quat), np.tile(w, (300, 1)), atol=1e-12)


def test_smoothing_window_and_attenuation(record_property):
    assert smooth_samples(np.arange(10) * 0.01) == 5  # 0.04 s at 100 Hz
    assert smooth_samples(np.arange(10) * 0.002) == 21  # 20 samples -> the odd 21 at 500 Hz
    assert smooth_samples(np.arange(10) * 0.05) == 1
    t = np.arange(2000) * 0.01
    x = np.sin(2 * np.pi * 3.0 * t)
    y = centred_average(x, 5)
    gain = np.std(y[10:-10]) / np.std(x[10:-10])
    expected = np.sin(5 * np.pi * 0.03) / (5 * np.sin(np.pi * 0.03))  # 0.9645 at 3 Hz
    record_property("gain_rel_error", abs(gain / expected - 1.0))
    assert gain == pytest.approx(expected, rel=1e-12)  # measured rel 2.2e-16 (2026-12-25): whole periods, exact
    assert np.argmax(np.correlate(y, x, "full")) == x.size - 1  # centred: no lag


def test_a_log_without_gyro_derives_it_from_the_orientation(tmp_path, record_property):
    path, rec = _no_gyro_log(tmp_path)
    with pytest.raises(RecordingError, match=r"no gyro: .*derive.*orientation.*the file has t, tau_cmd_0"):
        read_robot_csv(path)
    back = read_robot_csv(path, {"fields": GYRO_DERIVED})
    assert back.derived == {f: HOW_GYRO for f in GYRO_DERIVED}
    err = np.abs(back.gyro - rec.gyro)[5:-5]  # the truth's rates (with 1e-3 rad/s noise) at 100 Hz, 0.3-0.6 rad/s yaw
    record_property("gyro_median_error", float(np.median(err)))
    record_property("gyro_max_error", float(err.max()))
    # measured 9.6e-4 and 5.1e-3 rad/s (2026-12-25); tolerances 3.1x, 4.0x
    assert np.median(err) < 3e-3 and err.max() < 0.02
    # the derivation survives a round trip through the native file
    again = read_robot_csv(write_robot_csv(back, tmp_path / "native.csv"))
    assert again.derived == back.derived
    np.testing.assert_array_equal(again.gyro, back.gyro)


def test_euler_degrees_in_a_whitespace_txt_log(tmp_path, record_property):
    path, rec = _no_gyro_log(tmp_path, seed=4, deg=True, sep="  ")
    deg = {name: {"column": name, "scale": np.pi / 180} for name in ("roll", "pitch", "yaw")}
    back = load_robot_recording(path, {"sep": "whitespace", "fields": {**deg, **GYRO_DERIVED}})
    np.testing.assert_allclose(back.rpy()[:, :2], rec.rpy()[:, :2], atol=1e-12)
    record_property("gyro_median_error", float(np.median(np.abs(back.gyro - rec.gyro))))
    assert np.median(np.abs(back.gyro - rec.gyro)) < 5e-3  # measured 1.35e-3 rad/s (2026-12-25); tolerance 3.7x
    assert back.meta["column_map"]["sep"] == "whitespace"
    # read with the default comma, the header is one column: the error names the separator and the file's column
    with pytest.raises(RecordingError) as info:
        load_robot_recording(path, {"fields": {**deg, **GYRO_DERIVED}})
    msg = str(info.value)
    assert "field roll maps to column roll, which the file does not have" in msg
    assert "the file looks whitespace-separated" in msg and '"sep": "whitespace"' in msg and "\n" not in msg
    with pytest.raises(RecordingError, match="the file looks whitespace-separated"):
        load_robot_recording(path)  # no map: the missing required columns, with the same hint


@pytest.mark.parametrize("sep, name", [(";", "semicolon"), ("\t", "tab")])
def test_other_separators(tmp_path, sep, name):
    rec = make_robot(5, n=300, optional=False)
    path = tmp_path / "log.txt"
    _write_text(path, columns_of(rec), sep)
    back = load_robot_recording(path, {"sep": name, "fields": {}})
    np.testing.assert_array_equal(back.qd, rec.qd)
    assert is_robot_recording(path) == (name == "tab")  # a .txt header split by whitespace or commas only
    with pytest.raises(RecordingError, match=f"the file looks {name}-separated"):
        load_robot_recording(path)


def test_a_constant_is_recorded_as_not_measured(tmp_path):
    rec = make_robot(6, n=400, optional=False)
    cols = columns_of(rec)
    del cols["gyro_z"]
    path = tmp_path / "log.csv"
    _write_text(path, cols)
    with pytest.raises(RecordingError, match="missing column.*gyro_z"):
        read_robot_csv(path)
    back = read_robot_csv(path, {"fields": {"gyro_z": {"constant": 0}}})
    assert np.all(back.gyro[:, 2] == 0.0) and back.derived == {"gyro_z": "constant 0 (column map)"}
    np.testing.assert_array_equal(back.gyro[:, :2], rec.gyro[:, :2])


def test_a_wheel_rate_derived_from_its_angle(tmp_path, record_property):
    rec = make_robot(7, n=600, optional=False)
    cols = columns_of(rec)
    del cols["qd_1"]
    path = tmp_path / "log.csv"
    _write_text(path, cols)
    back = read_robot_csv(path, {"fields": {"qd_1": {"derive": "q_1"}}})
    assert "derivative of q_1" in back.derived["qd_1"]
    error = np.median(np.abs(back.qd[:, 1] - rec.qd[:, 1]))
    record_property("qd_median_error_rel_std", float(error / np.std(rec.qd[:, 1])))
    # measured 2.54e-3 of the rate's std (2026-12-25); tolerance 3.9x
    assert np.median(np.abs(back.qd[:, 1] - rec.qd[:, 1])) < 0.01 * np.std(rec.qd[:, 1])


def test_reordered_and_negated_fields(tmp_path):
    """The map a wiring check suggests: wheels swapped, one negated by a scale of -1 (or sign -1)."""
    rec = make_robot(8, n=300, optional=False)
    path = write_robot_csv(rec, tmp_path / "r.csv")
    swap = {}
    for g in ("tau_cmd", "q", "qd"):
        swap[f"{g}_0"] = {"column": f"{g}_1", "scale": -1}
        swap[f"{g}_1"] = {"column": f"{g}_0", "sign": -1}
    back = read_robot_csv(path, {"fields": swap})
    for g in ("tau_cmd", "q", "qd"):
        a, b = getattr(back, g), getattr(rec, g)
        np.testing.assert_array_equal(a[:, 0], -b[:, 1])
        np.testing.assert_array_equal(a[:, 1], -b[:, 0])
        np.testing.assert_array_equal(a[:, 2], b[:, 2])


@pytest.mark.parametrize(
    "fields, expect",
    [
        ({"gyro_x": {"column": "a", "constant": 0}}, "gives column and constant"),
        ({"gyro_x": {"constant": "0"}}, "constant is '0'"),
        ({"gyro_x": {"constant": 0, "scale": 2}}, "scale applies to a column, not to constant"),
        ({"q_0": {"derive": "orientation"}}, "derive applies to gyro_x..gyro_z"),
        ({"gyro_x": {"derive": "q_0"}}, "derive is 'q_0'; expected 'orientation'"),
        ({"qd_0": {"derive": "q_1"}}, "derive is 'q_1'; expected 'q_0'"),
        ({"qd_0": {"derive": "q_0"}, "q_0": {"constant": 1.0}}, "derived from q_0, which has no column"),
        ({"t": {"constant": 0.0}}, "field t must be read from a column"),
    ],
)
def test_bad_sources_are_one_line_errors(fields, expect):
    with pytest.raises(RecordingError) as info:
        ColumnMap.from_dict({"fields": fields})
    assert expect in str(info.value) and "\n" not in str(info.value)


def test_a_bad_separator_is_named():
    with pytest.raises(RecordingError, match="sep is 'space'; expected whitespace"):
        ColumnMap.from_dict({"fields": {}, "sep": "space"})
    assert json.dumps(ColumnMap.from_dict({"fields": {}, "sep": "\t"}).to_json())  # named tab, JSON-safe
    assert ColumnMap.from_dict({"fields": {}, "sep": "\t"}).sep == "tab"


def test_quaternion_log_without_gyro(tmp_path, record_property):
    """Quaternion columns and no gyro: the body rates of the quaternion (the order check falls back to upright)."""
    rng, t, rpy, gyro, q, qd = _motion(9, 600, rate=100.0)
    rec = make_robot(9, n=600, optional=False, rate=100.0)
    cols = {k: v for k, v in columns_of(rec).items() if not k.startswith("gyro_")}
    path = tmp_path / "q.csv"
    _write_text(path, cols)
    back = read_robot_csv(path, {"fields": GYRO_DERIVED})
    record_property("gyro_median_error", float(np.median(np.abs(back.gyro - gyro))))
    assert np.median(np.abs(back.gyro - gyro)) < 4e-3  # measured 1.10e-3 rad/s (2026-12-25); tolerance 3.6x


def test_derived_survives_mcap_and_slice(tmp_path):
    from robot_sysid.recording.mcap_file import read_robot_mcap, write_robot_mcap

    rec = make_robot(10, n=300, optional=False)
    rec.derived = {"gyro_z": "constant 0 (column map)"}
    back = read_robot_mcap(write_robot_mcap(rec, tmp_path / "r.mcap"))
    assert back.derived == rec.derived and "derived" not in back.meta
    assert back.slice(10, 250).derived == rec.derived
    with pytest.raises(RecordingError, match="derived is not a dict"):
        RobotRecording(**_fields(rec), derived={"gyro_z": 0})


def _fields(rec):
    return {k: getattr(rec, k) for k in ("t", "tau_cmd", "q", "qd", "gyro", "quat")}
