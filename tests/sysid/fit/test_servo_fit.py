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
# The MAE of n uniform quantisation errors scatters by 0.577/sqrt(n) of the floor: 2 % for one 4 s log (800 samples).
# A position MAE's tolerance is the floor plus 4x its measured excess over the floor, or plus 4x that scatter where the
# excess is within it. The logs are seeded and the emulator reads no clock (host jitter comes from the seed), so each
# case was measured once (2026-12-25, `python3 -m pytest -q -n 0 tests/sysid/fit/test_servo_fit.py`).
FLOOR_SCATTER_MRAD = 0.02 * QUANT_MAE_MRAD
AT_FLOOR_MRAD = QUANT_MAE_MRAD + 4.0 * FLOOR_SCATTER_MRAD  # 0.414 mrad
# relative errors of the fitted values on the Coulomb + viscous family (measured 5.5e-4, 9.8e-4, 5.0e-4, 1.4e-4,
# 4.2e-4, 5.6e-4); tolerance about 4x each
CV_TOLERANCE = {"J": 0.0022, "Dc": 0.004, "Dv": 0.002, "kt": 0.0006, "R": 0.0017, "kt/R": 0.0022}
# The 95 % intervals (sysid.fit.servo_covariance: the encoder's quantisation by dwell plus a delete-one-recording
# jackknife) on 40 seeds of this family (`python3 scripts/servo_ci_coverage.py 40`, 2026-12-25) hold the truth for J,
# Dc, Dv, kt, R in 88, 100, 95, 98, 100 % of the fits; the RMS relative errors there are 6.3e-4, 1.1e-3, 9.0e-4,
# 2.1e-4, 3.5e-4. On this case the truth lies 0.79, 0.60, 0.35, 0.14, 0.43 half-widths away (inside), and each
# half-width is 1.1 to 4.7 times the family's RMS error (a 95 % half-width is about 2x it): bounded at 6x.
CV_RMS_ERROR = {"J": 6.3e-4, "Dc": 1.1e-3, "Dv": 9.0e-4, "kt": 2.1e-4, "R": 3.5e-4}
CI_WIDTH_OVER_RMS_ERROR = 6.0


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


def test_simulation_at_the_truth_reproduces_the_bench_to_the_quantisation(stribeck_logs, record_property):
    model = ComposedModel([effect_by_name("stribeck")])
    runs = [servo_run(r) for r in stribeck_logs]
    truth = stribeck_logs[0].meta["truth"]
    mae = [1000.0 * np.mean(np.abs(q_sim - run.q)) for run, q_sim in zip(runs, simulate_batch(model, runs, [truth])[0])]
    record_property("max_mae_mrad", max(mae))
    record_property("all_mae_mrad", [round(float(m), 4) for m in mae])
    # measured: sin_sin 0.388-0.401 mrad (excess 0.018 at most): floor + 0.07; lift_and_drop 0.497-0.632 (excess 0.249
    # at most, the free swing after the torque goes off): floor + 0.75 (3x; it was floor + 0.383, 1.5x)
    excess = {"sin_sin": 0.07, "lift_and_drop": 0.75}
    for run, m in zip(runs, mae):
        assert m < QUANT_MAE_MRAD + excess[run.trajectory], (run.label, m)


# s: 1.5 and 3.75 firmware ticks at 500 Hz; the delayed model's MAE bound [mrad]: measured 0.382 (at the floor, within
# its scatter) and 0.403 (excess 0.0195, bound 4x); the undelayed model's 0.59 and 1.35 mrad (a separation, >= 1.5x)
@pytest.mark.parametrize(
    "delay, bound",
    [pytest.param(0.003, AT_FLOOR_MRAD, id="0.003"), pytest.param(0.0075, QUANT_MAE_MRAD + 0.08, id="0.0075")],
)
def test_a_delayed_drive_at_the_truth_reproduces_the_bench_and_the_undelayed_model_does_not(
    delay, bound, record_property
):
    logs = _family({"latency": {"delay": delay}}, kps=(32.0,), trajectories=("sin_sin",), seeds=(3,))
    runs = [servo_run(r) for r in logs]
    truth = logs[0].meta["truth"]
    delayed, undelayed = ComposedModel([effect_by_name("latency")]), ComposedModel([])
    sims = [simulate_batch(model, runs, [truth])[0][0] for model in (delayed, undelayed)]
    mae = [1000.0 * np.mean(np.abs(q - runs[0].q)) for q in sims]
    record_property("delayed_mae_mrad", mae[0])
    record_property("undelayed_mae_mrad", mae[1])
    assert mae[0] < bound and mae[1] > 1.4 * mae[0], mae


def test_coulomb_viscous_truth_recovered_with_held_out_mae_at_the_noise(cv_logs, record_property):
    result, setup = fit_servo_recordings(cv_logs, holdout_by="kp")
    values = result.values()
    truth = {**FRICTION, **MOTOR, "kt/R": MOTOR["kt"] / MOTOR["R"]}
    values["kt/R"] = values["kt"] / values["R"]
    errors = {name: abs(values[name] / truth[name] - 1.0) for name in truth}
    for name, error in errors.items():
        record_property(f"{name}_relative_error", error)
    for name in ("J", "Dc", "Dv", "kt", "R"):
        lo, hi = result.params[name].ci95
        record_property(f"{name}_ci95", [lo, hi])
        record_property(f"{name}_ci95_half_width_relative", (hi - lo) / 2 / truth[name])
        record_property(f"{name}_ci95_miss_half_widths", abs(values[name] - truth[name]) / ((hi - lo) / 2))
    record_property("heldout_mae_mrad", result.heldout["mae_mrad"])
    record_property("heldout_nrmse", result.heldout["nrmse"])
    record_property("mae_mrad", result.metrics["mae_mrad"])
    for name, error in errors.items():
        assert error < CV_TOLERANCE[name], (name, error)
    for name in ("J", "Dc", "Dv", "kt", "R"):
        lo, hi = result.params[name].ci95
        half = (hi - lo) / 2.0
        assert 0.0 < half < CI_WIDTH_OVER_RMS_ERROR * CV_RMS_ERROR[name] * truth[name], (name, lo, hi)
        assert lo < truth[name] < hi, (name, lo, hi, truth[name])  # the truth inside the 95 % interval
    ho = result.heldout
    assert ho["by"] == "kp" and ho["value"] == "32"
    assert len(ho["recordings"]) == 4 and all("kp=32" in r for r in ho["recordings"])
    # measured held-out 0.390 mrad (excess 0.007, within the scatter), all-data 0.381, NRMSE 5.0e-4 (bound 4x)
    assert ho["mae_mrad"] < AT_FLOOR_MRAD, ho
    assert ho["nrmse"] < 0.002 and result.metrics["mae_mrad"] < AT_FLOOR_MRAD
    assert setup.free == ["J", "Dc", "Dv", "kt", "R"]


@pytest.mark.slow
def test_concealed_stribeck_makes_the_baseline_clearly_worse_held_out(stribeck_logs, record_property):
    base, _ = fit_servo_recordings(stribeck_logs, holdout_by="kp")
    truth_structured, _ = fit_servo_recordings(stribeck_logs, effects=("stribeck",), holdout_by="kp")
    v = truth_structured.values()
    errors = {"Ds": abs(v["Ds"] / 0.2 - 1.0), "Dc": abs(v["Dc"] / FRICTION["Dc"] - 1.0)}
    record_property("heldout_mae_mrad", truth_structured.heldout["mae_mrad"])
    record_property("baseline_heldout_mae_mrad", base.heldout["mae_mrad"])
    record_property("Ds_relative_error", errors["Ds"])
    record_property("Dc_relative_error", errors["Dc"])
    assert truth_structured.model == "coulomb_viscous+dc_motor+stribeck"
    # measured held-out 0.409 mrad (excess 0.026): floor + 0.1; baseline 1.79 mrad (a separation, 4.4x)
    assert truth_structured.heldout["mae_mrad"] < QUANT_MAE_MRAD + 0.1
    ratio = base.heldout["mae_mrad"] / truth_structured.heldout["mae_mrad"]
    assert ratio > 2.0, (base.heldout, truth_structured.heldout)
    assert errors["Ds"] < 0.07 and errors["Dc"] < 0.004, errors  # measured 1.8e-2 and 9.7e-4; tolerance 4x


def test_concealed_load_dependent_friction_is_recovered_and_biases_the_baseline(record_property):
    logs = _family({"load_dependent_friction": {"Kl": 0.2}})
    base, _ = fit_servo_recordings(logs, holdout_by="kp")
    truth_structured, _ = fit_servo_recordings(logs, effects=("load_dependent_friction",), holdout_by="kp")
    v, b = truth_structured.values(), base.values()
    record_property("Kl_relative_error", abs(v["Kl"] / 0.2 - 1.0))
    record_property("kt/R_relative_error", abs(v["kt"] / v["R"] / (MOTOR["kt"] / MOTOR["R"]) - 1.0))
    record_property("baseline_kt/R_relative_error", abs(b["kt"] / b["R"] / (MOTOR["kt"] / MOTOR["R"]) - 1.0))
    record_property("heldout_mae_mrad", truth_structured.heldout["mae_mrad"])
    record_property("baseline_heldout_mae_mrad", base.heldout["mae_mrad"])
    assert v["Kl"] == pytest.approx(0.2, rel=0.006)  # measured 1.6e-3; tolerance 3.8x
    assert v["kt"] / v["R"] == pytest.approx(MOTOR["kt"] / MOTOR["R"], rel=0.0025)  # measured 6.3e-4; 4x
    assert abs(b["kt"] / b["R"] / (MOTOR["kt"] / MOTOR["R"]) - 1.0) > 0.10  # the baseline puts the load term in kt/R
    assert truth_structured.heldout["mae_mrad"] < AT_FLOOR_MRAD  # measured 0.385 mrad (within the floor's scatter)
    assert base.heldout["mae_mrad"] > 1.3 * truth_structured.heldout["mae_mrad"], (
        base.heldout,
        truth_structured.heldout,
    )


def test_without_holdout_by_the_last_fraction_of_each_recording_is_held_out(cv_logs, record_property):
    result, _ = fit_servo_recordings(cv_logs[::2], holdout_fraction=0.3)  # seed 0 only
    ho = result.heldout
    record_property("heldout_fraction_error", abs(ho["n_samples"] / result.metrics["n_samples"] - 0.3))
    record_property("heldout_mae_mrad", ho["mae_mrad"])
    assert ho["by"] == "time" and ho["fraction"] == 0.3 and len(ho["recordings"]) == 4
    assert abs(ho["n_samples"] / result.metrics["n_samples"] - 0.3) < 0.0045  # measured 1.1e-3; tolerance 4x
    assert ho["mae_mrad"] < 2.0 * QUANT_MAE_MRAD, ho  # measured 0.471 mrad (excess 0.088); floor + 4.4x the excess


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


def test_ballbot_fit_holdout_by_trajectory_writes_the_held_out_mae(tmp_path, capsys, log_files, record_property):
    out = tmp_path / "fit.json"
    assert main(["fit", *log_files, "--holdout-by", "trajectory", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "held-out (trajectory sin_sin: 2 recording(s)): MAE" in text
    report = json.loads(out.read_text())
    ho = report["metrics"]["heldout"]
    record_property("heldout_mae_mrad", ho["mae_mrad"])
    assert ho["by"] == "trajectory" and sorted(ho["recordings"]) == sorted(f"{p} (motor 1)" for p in log_files[1::2])
    # measured 0.410 mrad (excess 0.026): floor + 0.1, 3.8x
    assert ho["mae_mrad"] < QUANT_MAE_MRAD + 0.1 and "nrmse" in ho and "fit_percent" in ho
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
def test_the_held_out_refit_never_sees_the_held_out_samples(cv_logs, record_property):
    """``fit --holdout-by``: the held-out logs' measured angles move the all-data fit but not the held-out refit
    (started from the training logs alone), so its training values are the same to the last bit."""
    logs = [r for r in cv_logs[::2] if r.meta["trajectory"] == "sin_sin"]  # kp 8 and kp 32, seed 0
    shifted = [dataclasses.replace(r, q=r.q + 0.02) if r.meta["servo"]["kp"] == 8.0 else r for r in logs]
    a, _ = fit_servo_recordings(logs, holdout_by="kp", holdout_value="8")
    b, _ = fit_servo_recordings(shifted, holdout_by="kp", holdout_value="8")
    assert a.values() != b.values()  # the all-data fit sees the held-out logs
    assert a.heldout["train_params"] == b.heldout["train_params"]
    increase = b.heldout["mae_mrad"] - a.heldout["mae_mrad"]  # scored against the angles shifted by 20 mrad
    record_property("heldout_mae_increase_mrad", increase)
    assert abs(increase - 20.0) < 3.0  # measured 19.24 mrad (0.76 short of the shift); tolerance 3.9x
