"""A robot recording checked against the model it is diagnosed with, before any work: the wheel count (one line
naming both counts, exit 2) and the torque magnitude against the wheel actuators' limits (a unit mix-up refused
naming the likely unit); a cut-off MCAP is diagnosed up to its last chunk and the report says ``partial``."""

from __future__ import annotations

import pytest

from ballbot.cli import main
from robot_sysid.diagnosis.effects import RobotDiagnosisError
from robot_sysid.diagnosis.model import check_recording_model, load_spec, split_delays
from robot_sysid.diagnosis.run import diagnose_robot_recording
from robot_sysid.recording import write_robot_csv, write_robot_mcap
from tests.robot_sysid.recording.test_robot_recording import make_robot


@pytest.fixture(scope="module")
def model():
    """The generated asRoBallet robot without delays (3 wheels, 5.5 N m wheel torque limit)."""
    return split_delays(load_spec()[0])[0]


def _one_line_exit_2(capsys, argv: list[str], *needles: str) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err


@pytest.mark.parametrize("wheels", [2, 4])
@pytest.mark.parametrize("write", [write_robot_csv, write_robot_mcap], ids=["csv", "mcap"])
def test_a_wheel_count_other_than_the_models_is_one_line(tmp_path, capsys, wheels, write):
    suffix = ".csv" if write is write_robot_csv else ".mcap"
    path = write(make_robot(80 + wheels, n=600, wheels=wheels, optional=False), tmp_path / f"w{wheels}{suffix}")
    _one_line_exit_2(capsys, ["diagnose", str(path)], f"the recording has {wheels} wheel(s)", "the model 3", "error: ")


def test_torques_in_a_smaller_unit_are_refused_naming_it(tmp_path, capsys, model):
    rec = make_robot(90, n=600, optional=False)  # |tau_cmd| up to ~1.3 N m: within the 5.5 N m limit
    assert check_recording_model(rec, model) == []
    rec.tau_cmd *= 1000.0  # mN m
    with pytest.raises(RobotDiagnosisError, match=r"tau_cmd reaches .*x the model's wheel torque limit 5.5 N m: "
                       r"torques in mN m \(scale 0.001\)\?"):  # fmt: skip
        check_recording_model(rec, model)
    path = write_robot_csv(rec, tmp_path / "milli.csv")
    _one_line_exit_2(capsys, ["diagnose", str(path)], "torques in mN m (scale 0.001)?")
    rec.tau_cmd /= 10.0  # N cm of a robot near its limit, or mN m of one far inside it
    with pytest.raises(RobotDiagnosisError, match=r"N cm \(scale 0.01\) or mN m"):
        check_recording_model(rec, model)


def test_torques_somewhat_beyond_the_limit_are_a_warning(model):
    rec = make_robot(91, n=600, optional=False)
    rec.tau_cmd *= 8.0  # up to ~10 N m: clipped by the model, not a unit
    notes = check_recording_model(rec, model)
    assert len(notes) == 1 and "exceeds the model's wheel torque limit 5.5 N m" in notes[0]


def test_a_cut_off_mcap_is_diagnosed_and_reported_partial(tmp_path):
    from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin

    rec = run_twin(
        None, parse_effects([]), BalanceScript(seed=3, duration=12.0), TwinRunOptions(seed=3),
        setup=nominal_setup(None, 100.0),
    )  # fmt: skip
    data = write_robot_mcap(rec, tmp_path / "whole.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.7)])
    notes: list[str] = []
    run = diagnose_robot_recording(str(cut), stride_s=0.6, note=notes.append)
    recording = run.report["recording"]
    assert recording["partial"] is True and "cut off" in recording["partial_reason"]
    assert recording["duration_s"] < 0.75 * 12.0
    assert any("truncated recording" in n for n in notes) and any("truncated" in w for w in run.report["warnings"])
