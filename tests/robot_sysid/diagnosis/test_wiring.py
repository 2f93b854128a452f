"""The wiring check: a twin's balance log read as recorded is consistent with the model; the same log with two
wheel columns swapped and a motor's sign flipped (in the CSV, as a user's logger would write it) is reported with
the mapping that undoes it, as a column map that reads the log back to the original arrays."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from robot_sysid.diagnosis.wiring import WheelMapping, mapping_from_json, suggested_columns, wiring_check
from robot_sysid.recording.csv_file import read_robot_csv, write_robot_csv
from tests.robot_sysid.recording.test_robot_recording import make_robot

WHEEL = ("tau_cmd", "q", "qd")
RESTARTS = 12  # of the default 20: the suite's time (scripts/robot_wiring_cases.py runs the default)


def _rewire(src, dst, order, torque_sign, state_sign) -> None:
    """Write ``src`` (a native robot CSV) to ``dst`` with logged wheel k holding the original wheel order[k], its
    torque times torque_sign[k], its angle and rate times state_sign[k]: a mis-wired logger's file."""
    with open(src) as f:
        lines = [ln for ln in f if not ln.startswith("#")]
    rows = list(csv.reader(lines))
    head, body = rows[0], np.array(rows[1:], dtype=float)
    col = {c: i for i, c in enumerate(head)}
    out = body.copy()
    for g in WHEEL:
        for k, j in enumerate(order):
            sign = torque_sign[k] if g == "tau_cmd" else state_sign[k]
            out[:, col[f"{g}_{k}"]] = sign * body[:, col[f"{g}_{j}"]]
    with open(dst, "w") as f:
        f.write(",".join(head) + "\n")
        f.writelines(",".join(repr(float(v)) for v in row) + "\n" for row in out)


def test_mapping_inverse_and_suggested_columns_read_back(tmp_path):
    """No simulation: the suggested map of a mapping reads the file as the mapping applied in memory, also on top
    of a foreign log's own map (scales, signs, offsets composed)."""
    rec = make_robot(40, n=300, optional=False)
    path = write_robot_csv(rec, tmp_path / "r.csv")
    c = WheelMapping((2, 0, 1), (1, -1, 1), (-1, -1, 1))
    inv = c.inverse()
    back = inv.apply(c.apply(rec))
    for g in WHEEL:
        np.testing.assert_array_equal(getattr(back, g), getattr(rec, g))
    mapped = read_robot_csv(path, suggested_columns(rec, c))
    expect = c.apply(rec)
    for g in WHEEL:
        np.testing.assert_array_equal(getattr(mapped, g), getattr(expect, g))
    # a log read through its own map (torque from duty x 0.8 with an offset, encoders in counts, negated):
    foreign = {"fields": {"tau_cmd_1": {"column": "tau_cmd_1", "scale": 0.5, "offset": 0.01}}}
    once = read_robot_csv(path, foreign)
    twice = read_robot_csv(path, suggested_columns(once, c))
    for g in WHEEL:
        np.testing.assert_allclose(getattr(twice, g), getattr(c.apply(once), g), rtol=0, atol=1e-15)
    assert mapping_from_json(c.to_json()) == c


@pytest.fixture(scope="module")
def balance(tmp_path_factory):
    """A 20 s twin balance log (the nominal robot, the LQR at 100 Hz) as a native CSV."""
    from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin

    rec = run_twin(
        None, parse_effects([]), BalanceScript(seed=21, duration=20.0), TwinRunOptions(seed=21), setup=nominal_setup()
    )
    return rec, write_robot_csv(rec, tmp_path_factory.mktemp("wiring") / "balance.csv")


@pytest.fixture(scope="module")
def model():
    from model_gen.robot import build_robot_spec

    return build_robot_spec().compile()


@pytest.mark.slow
def test_the_recorded_wiring_is_consistent(balance, model):
    rec, path = balance
    report = wiring_check(read_robot_csv(path), model, max_restarts=RESTARTS)
    assert report["consistent"] and report["suggested_columns"] is None
    assert mapping_from_json(report["best"]).is_identity and report["best"]["score"] == 1.0
    assert report["runner_up"]["score"] > 2.0  # the next best mapping predicts clearly worse
    assert report["message"].startswith("wiring consistent with the model")


@pytest.mark.slow
@pytest.mark.parametrize(
    "order, torque_sign, state_sign",
    [((1, 0, 2), (1, 1, -1), (1, 1, -1))],  # two motors swapped, the third mounted mirrored
)
def test_a_wrong_wiring_is_found_and_undone(balance, model, tmp_path, order, torque_sign, state_sign):
    rec, path = balance
    wrong = tmp_path / "rewired.csv"
    _rewire(path, wrong, order, torque_sign, state_sign)
    report = wiring_check(read_robot_csv(wrong), model, max_restarts=RESTARTS)
    undo = WheelMapping(order, torque_sign, state_sign).inverse()
    assert not report["consistent"]
    assert mapping_from_json(report["best"]) == undo
    assert report["gain"] > 2.0
    assert report["message"].startswith("wiring contradicts the model") and "--columns" in report["message"]
    wrong_rms = sum(w["wheel_rate_rms_as_recorded"] for w in report["per_wheel"])
    assert wrong_rms > 1.5 * sum(w["wheel_rate_rms_best"] for w in report["per_wheel"])
    fixed = read_robot_csv(wrong, report["suggested_columns"])
    for g in WHEEL:
        np.testing.assert_array_equal(getattr(fixed, g), getattr(rec, g))


def test_a_log_held_still_throughout_is_not_checked(model):
    """Nothing moves outside the left-out spans: no restarts to score, said so, never a suggestion."""
    rec = make_robot(41, n=400, optional=False)
    rec.q[:] = rec.q[0]
    rec.quat[:] = rec.quat[0]
    report = wiring_check(rec, model)
    assert report["consistent"] and report["suggested_columns"] is None and report["candidates"] == 0
    assert report["message"].startswith("wiring not checked: 0 restart(s)")


@pytest.mark.slow
def test_a_wrong_wheel_placement_is_a_wheel_order(model):
    """The twin's wheels at azimuth 240 deg, the model's at 0 deg: the robot's wheel 1 sits where the model's wheel 0
    does; the check names that order (and the message the placement), not missing physics."""
    import dataclasses
    import math

    from model_gen.params import RobotParams
    from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin

    p0 = RobotParams()
    p = dataclasses.replace(p0, wheel=dataclasses.replace(p0.wheel, azimuth0=math.radians(240.0)))
    rec = run_twin(
        p, parse_effects([]), BalanceScript(seed=21, duration=20.0), TwinRunOptions(seed=21), setup=nominal_setup(p)
    )
    report = wiring_check(rec, model, max_restarts=RESTARTS)
    assert not report["consistent"]
    assert mapping_from_json(report["best"]) == WheelMapping((1, 2, 0), (1, 1, 1), (1, 1, 1))
    assert report["gain"] > 1.8  # 2.5 (mujoco 4.2.0)
    assert "check the model's wheel placement" in report["message"]


@pytest.mark.slow
def test_ballbot_diagnose_refuses_a_wrong_wiring_with_the_map_that_fits(balance, tmp_path, capsys):
    """Through the command line: a log with two motors swapped is one line, exit 2, before any fit; the map it
    prints reads the log back as recorded."""
    import json

    from ballbot.cli import main

    rec, path = balance
    wrong = tmp_path / "rewired.csv"
    _rewire(path, wrong, (1, 0, 2), (1, 1, 1), (1, 1, 1))
    code = main(["diagnose", str(wrong), "--robot", "--json", str(tmp_path / "report.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "wiring contradicts the model" in err[0], err
    assert not (tmp_path / "report.json").exists()
    suggested = json.loads(err[0].split("the column map that fits: ", 1)[1])
    fixed = read_robot_csv(wrong, suggested)
    for g in WHEEL:
        np.testing.assert_array_equal(getattr(fixed, g), getattr(rec, g))
