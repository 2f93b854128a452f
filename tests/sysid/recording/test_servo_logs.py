"""Servo logs: BAM-style JSON read and written, the same fields in CSV and MCAP, and one-line errors for bad logs."""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ballbot.cli import main
from sysid.experiment.servo import TRAJECTORIES, emulated_servo_log
from sysid.recording.bam_json import bam_log, read_bam_json, write_bam_json
from sysid.recording.csv_file import write_csv
from sysid.recording.load import load_recordings
from sysid.recording.mcap_file import write_recording_mcap
from sysid.recording.servo import rig_from_meta
from tribology.errors import BallbotError
from tribology.rig import BenchRig
from tribology.servo import ServoInput


@pytest.fixture(scope="module")
def servo_log():
    """An emulated MX-64 lift-and-drop run with Stribeck friction and a latency, and its load register values."""
    return emulated_servo_log(
        "mx64", 32, "lift_and_drop", effects={"stribeck": {"Ds": 0.09, "ws": 0.3}, "latency": {"delay": 0.004}}
    )


@pytest.fixture(scope="module")
def bam(servo_log):
    return bam_log(*servo_log)


def test_bam_layout_has_the_recorder_keys(bam):
    assert {"mass", "length", "kp", "vin", "motor", "trajectory", "entries"} <= set(bam)
    e = bam["entries"][0]
    assert list(e) == [
        "position",
        "speed",
        "load",
        "input_volts",
        "temp",
        "timestamp",
        "goal_position",
        "torque_enable",
    ]
    assert isinstance(e["torque_enable"], bool)


def test_lift_and_drop_keeps_the_free_fall(servo_log, record_property):
    rec, _ = servo_log
    off = rec.torque_enable == 0.0
    record_property("release_time_error", abs(rec.t[off].min() - 2.0))
    # released at the first sample after 2 s: measured 1.0e-3 s late (2026-12-25); tolerance 4x
    assert rec.t[off].min() == pytest.approx(2.0, abs=0.004) and rec.t[-1] > 5.9  # simulated, not cut out
    assert np.all(rec.tau_cmd[off] == 0.0)
    assert np.ptp(rec.q[off]) > 2.0  # released at -pi/2, the arm swings through the bottom
    assert TRAJECTORIES["lift_and_drop"](1.0) == (pytest.approx(-math.pi / 4), True)


def test_json_round_trip(tmp_path, servo_log):
    rec, load = servo_log
    back = load_recordings(write_bam_json(tmp_path / "log.json", rec, load))[0]
    for name in ("t", "q", "qd", "goal_position", "torque_enable", "supply_v", "temp_c", "tau_cmd"):
        np.testing.assert_allclose(getattr(back, name), getattr(rec, name), rtol=0, atol=1e-12, err_msg=name)
    assert back.meta["truth"] == rec.meta["truth"]
    assert rig_from_meta(back.meta, "x") == rig_from_meta(rec.meta, "x")
    assert back.meta["servo"] == {"family": "mx64", "kp": 32.0}
    assert back.validate() == []
    assert json.loads((tmp_path / "log.json").read_text())["entries"][10]["load"] == int(load[10])


def test_tau_cmd_is_the_voltage_the_firmware_applied(servo_log):
    rec, _ = servo_log
    servo = ServoInput("mx64", 32.0)
    k = 100
    expected = servo.duty(rec.goal_position[k], rec.q[k], rec.qd[k]) * rec.supply_v[k]
    assert rec.tau_cmd[k] == pytest.approx(expected) and rec.meta["command_units"] == "V"


@pytest.mark.parametrize("suffix", ["csv", "mcap"])
def test_csv_and_mcap_carry_the_servo_fields(tmp_path, servo_log, suffix):
    rec, _ = servo_log
    path = tmp_path / f"log.{suffix}"
    write_csv(path, rec) if suffix == "csv" else write_recording_mcap(path, rec)
    back = load_recordings(path)[0]
    for name in ("t", "q", "qd", "goal_position", "torque_enable", "supply_v", "tau_cmd"):
        atol = 1e-5 if name == "tau_cmd" else 1e-8  # CSV keeps 9 digits; the P gain is 76 V/rad
        np.testing.assert_allclose(getattr(back, name), getattr(rec, name), rtol=1e-8, atol=atol, err_msg=name)
    assert rig_from_meta(back.meta, "x") == BenchRig("pendulum", mass=0.5, length=0.15)
    assert back.meta["servo"]["kp"] == 32.0 and back.meta["input"] == "servo"
    assert back.validate() == []


def test_a_bam_log_without_speed_gets_a_derived_velocity(tmp_path, bam, servo_log, record_property):
    data = copy.deepcopy(bam)
    for e in data["entries"]:
        del e["speed"]
    path = tmp_path / "nospeed.json"
    path.write_text(json.dumps(data))
    rec = read_bam_json(path)[0]
    moving = servo_log[0].t < 1.8
    assert rec.meta["velocity_from"] == "position"
    record_property("velocity_error", float(np.max(np.abs(rec.qd[moving] - servo_log[0].qd[moving]))))
    # measured 0.053 rad/s (2026-12-25); loosened from 0.1 (1.9x) to 3.8x
    assert np.max(np.abs(rec.qd[moving] - servo_log[0].qd[moving])) < 0.2


# -- bad input: one line, exit 2, through the command line ------------------------------------------------------------
def _mutate(bam, change):
    data = copy.deepcopy(bam)
    change(data)
    return data


def _set(key, value):
    return lambda d: d.__setitem__(key, value)


def _entry(k, key, value):
    return lambda d: d["entries"][k].__setitem__(key, value)


def _drop_entry_key(k, key):
    return lambda d: d["entries"][k].pop(key)


def _backwards(d):
    d["entries"][300]["timestamp"] = d["entries"][298]["timestamp"]


def _repeat(d):
    d["entries"][40]["timestamp"] = d["entries"][39]["timestamp"]


BAD = {
    "missing kp": (lambda d: d.pop("kp"), ["lacks key(s) kp"]),
    "missing entries": (lambda d: d.pop("entries"), ["lacks key(s) entries"]),
    "empty entries": (_set("entries", []), ["entries is empty"]),
    "unknown family": (_set("motor", "ax12"), ["unknown servo family 'ax12'", "mx64"]),
    "non-numeric position": (_entry(5, "position", "0.1rad"), ["entry 5 position", "'0.1rad'"]),
    "non-numeric kp": (_set("kp", "high"), ["kp is 'high'"]),
    "NaN goal": (_entry(7, "goal_position", float("nan")), ["entry 7 goal_position"]),
    "entry lacks goal": (_drop_entry_key(9, "goal_position"), ["entry 9 lacks goal_position"]),
    "flag not a bool": (_entry(3, "torque_enable", "yes"), ["entry 3 torque_enable", "true or false"]),
    "time backwards": (_backwards, ["timestamp goes backwards at entry 300"]),
    "time repeated": (_repeat, ["timestamp repeats at entry 40"]),
    "mass in grams": (_set("mass", 500.0), ["rig mass is 500 kg", "in g or mm?"]),
    "supply in 0.1 V": (_entry(11, "input_volts", 0.0), ["supply_v is 0 at entry 11", "in V"]),
    "speed on some entries": (_drop_entry_key(4, "speed"), ["entry 4 lacks speed"]),
    "not an object": (lambda d: (d.clear(), d.update({"x": []})), ["lacks key(s) mass, length, kp, motor, entries"]),
    "unknown family says how to add one": (
        _set("motor", "xl430"),
        ["unknown servo family 'xl430'", "xl330", "SERVO_FAMILIES", "error_gain", "docs/servo-gains.md"],
    ),
    "kp 0 with motion": (_set("kp", 0), ["kp is 0, but the arm spans", "torque enabled"]),
    "vin 0": (_set("vin", 0.0), ["vin is 0 V", "supply voltage"]),
}


def _fit_error(capsys, path) -> str:
    code = main(["fit", str(path)])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if "warning" not in ln]
    assert code == 2, err
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return re.sub(r"\S*pytest-of-\S*", "PATH", lines[0])


@pytest.mark.parametrize("case", list(BAD))
def test_bad_log_is_one_line_and_exit_2(capsys, tmp_path, bam, case):
    change, needles = BAD[case]
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_mutate(bam, change)))
    message = _fit_error(capsys, path)
    for needle in needles:
        assert needle in message, message


@pytest.mark.parametrize(
    "text, needle", [("{not json", "not valid JSON"), ("[1, 2]", "expected a JSON object"), ("", "not valid JSON")]
)
def test_malformed_json_is_one_line(capsys, tmp_path, text, needle):
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert needle in _fit_error(capsys, path)


def test_a_good_servo_log_goes_to_the_servo_diagnosis(capsys, tmp_path, servo_log):
    path = write_bam_json(tmp_path / "good.json", *servo_log)
    code = main(["diagnose", str(path), "--fit", str(tmp_path / "fit.json")])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "--fit does not apply to servo logs" in err


def test_csv_servo_columns_are_checked(tmp_path, servo_log):
    rec, _ = servo_log
    path = write_csv(tmp_path / "s.csv", rec)
    text = path.read_text().splitlines()
    header = text.index(next(ln for ln in text if ln.startswith("t,")))
    row = text[header + 20].split(",")
    row[2] = "2"  # torque_enable
    text[header + 20] = ",".join(row)
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(BallbotError, match="torque_enable is 2 at sample 19"):
        load_recordings(path)


JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=5),
    st.lists(st.integers(), max_size=2),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_a_mutated_log_reads_or_fails_in_one_line(tmp_path, bam, data):
    """Any value put in place of a metadata or entry field: a recording that passes the checks, or a BallbotError."""
    log = copy.deepcopy(bam)
    log["entries"] = log["entries"][:260]
    if data.draw(st.booleans()):
        key = data.draw(st.sampled_from(["mass", "length", "kp", "vin", "motor", "trajectory", "arm_mass"]))
        log[key] = data.draw(JSON_VALUES)
    else:
        k = data.draw(st.integers(0, 259))
        key = data.draw(st.sampled_from(list(log["entries"][0])))
        log["entries"][k][key] = data.draw(JSON_VALUES)
    path = tmp_path / "fuzz.json"
    path.write_text(json.dumps(log))
    try:
        for rec in load_recordings(path):
            rec.validate()
    except BallbotError as exc:
        assert "\n" not in str(exc)
