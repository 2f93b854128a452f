"""Closed-loop fit of emulated servo + pendulum logs: truth recovered, hold-out by condition, bad input refused.

The logs come from sysid.experiment.servo (the servo bench, BAM's trajectories) at a 500 Hz
firmware rate and 4 s per run, so the whole file stays within a few tens of seconds.
"""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from ballbot.cli import main
from sysid.experiment.servo import emulated_servo_log
from sysid.fit.report import read_report
from sysid.fit.servo import fit_servo_recordings, holdout_split
from sysid.fit.servo_sim import servo_run, simulate_batch
from sysid.recording.bam_json import write_bam_json
from tribology import ComposedModel, effect_by_name
from tribology.errors import FitError

FRICTION = {"J": 0.004, "Dc": 0.08, "Dv": 0.02}  # kg m^2, N m, N m s/rad: away from the family's starting values
MOTOR = {"kt": 1.3, "R": 2.4}  # N m/A, ohm
STRIBECK = {"stribeck": {"Ds": 0.2, "ws": 0.3}}  # N m, rad/s
QUANT_MAE_MRAD = 1000.0 * 2.0 * math.pi / 4096 / 4.0  # MAE of the mx64's position quantisation (uniform error)


def _family(effects=None, kps=(8.0, 32.0), trajectories=("lift_and_drop", "sin_sin"), seeds=(0, 1)):
    return [
        emulated_servo_log(
            "mx64", kp, tr, friction=FRICTION, motor=MOTOR, effects=effects, seed=s, firmware_hz=500.0, duration=4.0
        )[0]
        for kp in kps
        for tr in trajectories
        for s in seeds
    ]


@pytest.fixture(scope="module")
def cv_logs():
    return _family()


@pytest.fixture(scope="module")
def stribeck_logs():
    return _family(STRIBECK)


def test_simulation_at_the_truth_reproduces_the_bench_to_the_quantisation(stribeck_logs):
    model = ComposedModel([effect_by_name("stribeck")])
    runs = [servo_run(r) for r in stribeck_logs]
    truth = stribeck_logs[0].meta["truth"]
    for run, q_sim in zip(runs, simulate_batch(model, runs, [truth])[0]):
        assert 1000.0 * np.mean(np.abs(q_sim - run.q)) < 2.0 * QUANT_MAE_MRAD, run.label


@pytest.mark.parametrize("delay", [0.003, 0.0075])  # s: 1.5 and 3.75 firmware ticks at 500 Hz
def test_a_delayed_drive_at_the_truth_reproduces_the_bench_and_the_undelayed_model_does_not(delay):
    logs = _family({"latency": {"delay": delay}}, kps=(32.0,), trajectories=("sin_sin",), seeds=(3,))
    runs = [servo_run(r) for r in logs]
    truth = logs[0].meta["truth"]
    delayed, undelayed = ComposedModel([effect_by_name("latency")]), ComposedModel([])
    sims = [simulate_batch(model, runs, [truth])[0][0] for model in (delayed, undelayed)]
    mae = [1000.0 * np.mean(np.abs(q - runs[0].q)) for q in sims]
    assert mae[0] < 1.2 * QUANT_MAE_MRAD and mae[1] > 1.4 * mae[0], mae  # measured 0.38 / 0.59, 0.40 / 1.35


def test_coulomb_viscous_truth_recovered_with_held_out_mae_at_the_noise(cv_logs):
    result, setup = fit_servo_recordings(cv_logs, holdout_by="kp")
    values = result.values()
    truth = {**FRICTION, **MOTOR}
    assert values["kt"] / values["R"] == pytest.approx(MOTOR["kt"] / MOTOR["R"], rel=0.10)
    for name in ("J", "Dc", "Dv", "kt", "R"):
        assert values[name] == pytest.approx(truth[name], rel=0.10), name
        lo, hi = result.params[name].ci95
        assert lo < values[name] < hi and result.params[name].std > 0.0, name
    ho = result.heldout
    assert ho["by"] == "kp" and ho["value"] == "32"
    assert len(ho["recordings"]) == 4 and all("kp=32" in r for r in ho["recordings"])
    assert ho["mae_mrad"] < 2.0 * QUANT_MAE_MRAD, ho
    assert ho["nrmse"] < 0.01 and result.metrics["mae_mrad"] < 2.0 * QUANT_MAE_MRAD
    assert setup.free == ["J", "Dc", "Dv", "kt", "R"]


@pytest.mark.slow
def test_concealed_stribeck_makes_the_baseline_clearly_worse_held_out(stribeck_logs):
    base, _ = fit_servo_recordings(stribeck_logs, holdout_by="kp")
    truth_structured, _ = fit_servo_recordings(stribeck_logs, effects=("stribeck",), holdout_by="kp")
    assert truth_structured.model == "coulomb_viscous+dc_motor+stribeck"
    assert truth_structured.heldout["mae_mrad"] < 2.0 * QUANT_MAE_MRAD
    ratio = base.heldout["mae_mrad"] / truth_structured.heldout["mae_mrad"]
    assert ratio > 2.0, (base.heldout, truth_structured.heldout)
    v = truth_structured.values()
    assert v["Ds"] == pytest.approx(0.2, rel=0.10) and v["Dc"] == pytest.approx(FRICTION["Dc"], rel=0.10)


def test_concealed_load_dependent_friction_is_recovered_and_biases_the_baseline():
    logs = _family({"load_dependent_friction": {"Kl": 0.2}})
    base, _ = fit_servo_recordings(logs, holdout_by="kp")
    truth_structured, _ = fit_servo_recordings(logs, effects=("load_dependent_friction",), holdout_by="kp")
    v, b = truth_structured.values(), base.values()
    assert v["Kl"] == pytest.approx(0.2, rel=0.10)
    assert v["kt"] / v["R"] == pytest.approx(MOTOR["kt"] / MOTOR["R"], rel=0.10)
    assert abs(b["kt"] / b["R"] / (MOTOR["kt"] / MOTOR["R"]) - 1.0) > 0.10  # the baseline puts the load term in kt/R
    assert truth_structured.heldout["mae_mrad"] < 2.0 * QUANT_MAE_MRAD
    assert base.heldout["mae_mrad"] > 1.3 * truth_structured.heldout["mae_mrad"], (
        base.heldout,
        truth_structured.heldout,
    )


def test_without_holdout_by_the_last_fraction_of_each_recording_is_held_out(cv_logs):
    result, _ = fit_servo_recordings(cv_logs[::2], holdout_fraction=0.3)  # seed 0 only
    ho = result.heldout
    assert ho["by"] == "time" and ho["fraction"] == 0.3 and len(ho["recordings"]) == 4
    assert 0.25 < ho["n_samples"] / result.metrics["n_samples"] < 0.35
    assert ho["mae_mrad"] < 2.0 * QUANT_MAE_MRAD, ho


def test_holdout_by_trajectory_and_kp_pick_whole_conditions(cv_logs):
    runs = [servo_run(r) for r in cv_logs]
    value, train, test = holdout_split(runs, "trajectory")
    assert value == "sin_sin" and all(runs[i].trajectory == "sin_sin" for i in test) and len(train) == 4
    value, train, test = holdout_split(runs, "kp", "8")
    assert value == "8" and {runs[i].kp for i in test} == {8.0} and {runs[i].kp for i in train} == {32.0}
    with pytest.raises(FitError, match="two or more kp values; all 2 share kp 8"):
        holdout_split(runs[:2], "kp")
    with pytest.raises(FitError, match="not among the recordings' trajectory values"):
        holdout_split(runs, "trajectory", "sin_time_square")


@pytest.fixture(scope="module")
def log_files(tmp_path_factory):
    out = tmp_path_factory.mktemp("servo_logs")
    paths = []
    for kp in (8.0, 32.0):
        for tr in ("lift_and_drop", "sin_sin"):
            rec, load = emulated_servo_log(
                "mx64", kp, tr, friction=FRICTION, motor=MOTOR, seed=0, firmware_hz=500.0, duration=4.0
            )
            paths.append(str(write_bam_json(out / f"mx64_{tr}_kp{kp:g}_s0.json", rec, load)))
    return paths


def test_ballbot_fit_holdout_by_trajectory_writes_the_held_out_mae(tmp_path, capsys, log_files):
    out = tmp_path / "fit.json"
    assert main(["fit", *log_files, "--holdout-by", "trajectory", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "held-out (trajectory sin_sin: 2 recording(s)): MAE" in text
    report = json.loads(out.read_text())
    ho = report["metrics"]["heldout"]
    assert ho["by"] == "trajectory" and sorted(ho["recordings"]) == sorted(f"{p} (motor 1)" for p in log_files[1::2])
    assert ho["mae_mrad"] < 2.0 * QUANT_MAE_MRAD and "nrmse" in ho and "fit_percent" in ho
    assert report["model"] == "coulomb_viscous+dc_motor" and report["servo"]["kp"] == [8.0, 32.0]
    assert report["provenance"]["parameters"]["holdout_by"] == "trajectory"
    assert report["electrical"]["input"] == "servo"
    read_report(out)  # the schema's checks (J, Dc, Dv in their units and bounds) pass


def test_bad_servo_fit_options_are_one_line_exit_2(one_line_error, log_files):
    same_kp = [p for p in log_files if "kp32" in p]
    cases = [
        (["fit", *same_kp, "--holdout-by", "kp"], "needs recordings at two or more kp values; all 2 share kp 32"),
        (["fit", *log_files, "--holdout-by", "kp", "--holdout-value", "16"], "--holdout-value 16 is not among"),
        (["fit", *log_files, "--holdout-value", "8"], "--holdout-value needs --holdout-by"),
        (["fit", *log_files, "--effects", "bristles"], "effect 'bristles' is not available in a servo fit"),
        (["fit", *log_files, "--effects", "lugre,stribeck"], "'lugre' has its own friction law and cannot be combined"),
        (["fit", "data/recordings/ramp_synthetic_a.csv", "--holdout-by", "kp"], "--holdout-by applies to servo"),
        (["fit", "data/recordings/ramp_synthetic_a.csv", "--effects", "stribeck"], "--effects applies to servo"),
        (["fit", log_files[0], "data/recordings/ramp_synthetic_a.csv"], "mix servo logs"),
    ]
    for argv, needle in cases:
        assert needle in one_line_error(argv), argv


@pytest.mark.slow
def test_the_held_out_refit_never_sees_the_held_out_samples(cv_logs):
    """``fit --holdout-by``: the held-out logs' measured angles move the all-data fit but not the held-out refit
    (started from the training logs alone), so its training values are the same to the last bit."""
    logs = [r for r in cv_logs[::2] if r.meta["trajectory"] == "sin_sin"]  # kp 8 and kp 32, seed 0
    shifted = [dataclasses.replace(r, q=r.q + 0.02) if r.meta["servo"]["kp"] == 8.0 else r for r in logs]
    a, _ = fit_servo_recordings(logs, holdout_by="kp", holdout_value="8")
    b, _ = fit_servo_recordings(shifted, holdout_by="kp", holdout_value="8")
    assert a.values() != b.values()  # the all-data fit sees the held-out logs
    assert a.heldout["train_params"] == b.heldout["train_params"]
    assert b.heldout["mae_mrad"] > a.heldout["mae_mrad"] + 15.0  # scored against the shifted angles (20 mrad)
