"""The robot diagnosis on twins without a concealed effect and with physics outside its vocabulary, and the
command line's one-line errors on robot recordings (twins: conftest.py)."""

from __future__ import annotations

import json

import pytest

from ballbot.cli import main

TWINS = ("nominal", "outside")


def test_no_concealed_effect_gives_no_missing_physics(reports):
    r = reports["nominal"]
    assert r["verdict"] == "no_missing_physics"
    assert r["findings"] == [] and r["partial_findings"] == []
    assert r["baseline"]["excess"] < 1.6


def test_physics_outside_the_vocabulary_is_unexplained_and_located(reports):
    r = reports["outside"]
    assert r["verdict"] == "unexplained"
    assert r["findings"] == []
    assert r["baseline"]["excess"] > 1.6
    assert r["mismatch"]["t_ranges"]
    assert r["mismatch"]["signals"][0]["excess"] > 1.6


def test_untestable_effects_are_listed_with_the_excitation_they_need(reports, untestable_listed):
    for r in reports.values():
        untestable_listed(r)


@pytest.mark.parametrize(
    ("mapping", "needle"),
    [({"fields": {"gyro_x": {"column": "no_such_column"}}}, "no_such_column"), ({"fields": {"q_0": 3}}, "q_0")],
)
def test_ballbot_diagnose_bad_robot_input_is_one_line_exit_2(recordings, tmp_path, capsys, mapping, needle):
    from robot_sysid.recording import write_robot_csv

    rec_path = tmp_path / "robot.csv"
    write_robot_csv(recordings["nominal"].slice(0, 400), rec_path)
    cmap = tmp_path / "map.json"
    cmap.write_text(json.dumps(mapping))
    rc = main(["diagnose", str(rec_path), "--columns", str(cmap)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--stride", "0.01"], "--stride"),
        (["--horizon", "5"], "--horizon"),
        (["--model", "no_such_model.xml"], "no such file"),
        (["--model", "NOT_MJCF"], "not a loadable MJCF"),
        (["--model", "NOT_MJCF", "--robot-config", "data/robots/small_ballbot.toml"], "one of --model"),
        (["SECOND"], "one robot recording"),
    ],
)
def test_ballbot_diagnose_bad_robot_options_are_one_line_exit_2(recordings, tmp_path, capsys, extra, needle):
    from robot_sysid.recording import write_robot_csv

    rec_path = tmp_path / "robot.csv"
    write_robot_csv(recordings["nominal"].slice(0, 400), rec_path)
    bad_model = tmp_path / "bad.xml"
    bad_model.write_text("<mujoco><worldbody><body></mujoco>")
    args = [{"NOT_MJCF": str(bad_model), "SECOND": str(rec_path)}.get(a, a) for a in extra]
    rc = main(["diagnose", str(rec_path), *args, "--robot"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err


def test_strict_makes_a_recording_warning_a_one_line_error_before_the_diagnosis(recordings, model, tmp_path):
    import dataclasses

    import numpy as np

    from robot_sysid.diagnosis.model import wheel_torque_limits
    from robot_sysid.diagnosis.run import RobotWarningsError, diagnose_robot_recording
    from robot_sysid.recording import write_robot_csv
    from robot_sysid.recording.sanity import robot_log_warnings
    from tribology.errors import BallbotError

    clean = recordings["nominal"].slice(0, 400)
    limits = wheel_torque_limits(model)
    assert not [w for w in robot_log_warnings(clean, limits) if "gyro" in w]
    gyro = np.array(clean.gyro, float, copy=True)
    gyro[:, 2] = 0.0  # a dead yaw gyro column
    dead = dataclasses.replace(clean, gyro=gyro)
    assert [w for w in robot_log_warnings(dead, limits) if "gyro_z" in w]
    rec_path = tmp_path / "robot.csv"
    write_robot_csv(dead, rec_path)
    with pytest.raises(RobotWarningsError) as exc:
        diagnose_robot_recording(str(rec_path), strict=True)
    assert isinstance(exc.value, BallbotError)
    text = str(exc.value)
    assert len(text.splitlines()) == 1 and text.startswith("--strict: ") and "gyro_z" in text


def test_ballbot_diagnose_strict_refuses_a_dead_gyro_column_in_one_line(recordings, tmp_path, capsys):
    """``--strict`` through the command line: the sanity warning is the one stderr line, exit 2, no report."""
    import dataclasses

    import numpy as np

    from robot_sysid.recording import write_robot_csv

    clean = recordings["nominal"].slice(0, 400)
    gyro = np.array(clean.gyro, float, copy=True)
    gyro[:, 2] = 0.0
    rec_path = tmp_path / "robot.csv"
    write_robot_csv(dataclasses.replace(clean, gyro=gyro), rec_path)
    out_json = tmp_path / "report.json"
    rc = main(["diagnose", str(rec_path), "--robot", "--strict", "--json", str(out_json)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "error: --strict: " in err[0] and "gyro_z" in err[0], err
    assert not out_json.exists()
