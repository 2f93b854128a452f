"""Servo fit and servo diagnosis plots: PNGs written, and the errors they show are the report's.

The logs are short emulated mx64 + pendulum runs (sysid.experiment.servo) at a 250 Hz firmware
rate and 3 s each, so the file stays within about 15 s.
"""

from __future__ import annotations

import dataclasses
import struct

import numpy as np
import pytest

from sysid.diagnosis.servo import diagnose_servo
from sysid.experiment.servo import emulated_servo_log
from sysid.fit.servo import fit_servo_recordings
from sysid.fit.servo_plots import (
    final_effects,
    pooled_mae_mrad,
    servo_diagnosis_plots,
    servo_diagnosis_traces,
    servo_fit_plots,
    torque_off_spans,
)
from tribology.errors import FitError

FRICTION = {"J": 0.004, "Dc": 0.08, "Dv": 0.02}  # kg m^2, N m, N m s/rad
MOTOR = {"kt": 1.3, "R": 2.4}  # N m/A, ohm
LATENCY = {"latency": {"delay": 0.006}}  # s, 1.5 firmware ticks at 250 Hz
DPI, WIDTH_IN = 110, 10  # the plots' resolution [dots/inch] and width [inch]


def _logs(trajectory="lift_and_drop", effects=None, kps=((8.0, 0), (32.0, 1))):
    return [
        emulated_servo_log(
            "mx64",
            kp,
            trajectory,
            friction=FRICTION,
            motor=MOTOR,
            effects=effects,
            seed=seed,
            firmware_hz=250.0,
            duration=3.0,
        )[0]
        for kp, seed in kps
    ]


def png_size(path) -> tuple[int, int]:
    """(width, height) [px] of a PNG file; fails unless it is a PNG with its header chunk."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", path
    assert data[-8:-4] == b"IEND", path  # written to the end
    return struct.unpack(">II", data[16:24])


def _drawn(path) -> float:
    """Fraction of the image's pixels that are not white (a blank figure is 0)."""
    import matplotlib.image

    img = matplotlib.image.imread(path)[..., :3]
    return float(np.mean(np.any(img < 0.99, axis=-1)))


def test_torque_off_spans_run_from_the_first_off_sample_to_the_next_on_sample():
    t = np.arange(10) * 0.1
    enable = np.array([1, 1, 0, 0, 1, 1, 1, 0, 0, 0])
    np.testing.assert_allclose(torque_off_spans(t, enable), [(0.2, 0.4), (0.7, 0.9)])
    assert torque_off_spans(t, np.ones(10)) == [] and torque_off_spans(t, None) == []
    np.testing.assert_allclose(torque_off_spans(t, np.zeros(10)), [(0.0, 0.9)])


def test_final_effects_are_the_model_name_after_the_baseline():
    assert final_effects("coulomb_viscous+dc_motor") == ()
    assert final_effects("coulomb_viscous+dc_motor+latency") == ("latency",)
    assert final_effects("coulomb_viscous+dc_motor+stribeck+latency") == ("stribeck", "latency")
    with pytest.raises(FitError, match="does not start with"):
        final_effects("lugre+dc_motor")


@pytest.fixture(scope="module")
def servo_fit():
    logs = _logs()
    return fit_servo_recordings(logs, holdout_fraction=0.3)[0], logs


def test_servo_fit_plots_draw_every_recording_with_its_torque_off_span(servo_fit, tmp_path, record_property):
    result, logs = servo_fit
    for i, tr in enumerate(result.traces):  # lift_and_drop: torque off from 2 s, the arm swings freely
        (start, end), *rest = torque_off_spans(tr["t"], tr["recording"].torque_enable)
        record_property(f"torque_off_start_error_s_{i}", start - 2.0)
        # the first torque-off sample is at 2 s exactly (measured 0.0 on both logs, 2026-12-25): round-off only
        assert not rest and start == pytest.approx(2.0, abs=1e-9) and end == pytest.approx(tr["t"][-1])
    paths = servo_fit_plots(result, tmp_path / "plots", prefix="fit_motor1")
    assert [p.name for p in paths] == ["fit_motor1_position.png", "fit_motor1_position_error.png"]
    for path, row_in in zip(paths, (3.2, 2.6)):  # one row per recording
        assert png_size(path) == (WIDTH_IN * DPI, round(len(logs) * row_in * DPI))
        assert path.stat().st_size > 10_000 and _drawn(path) > 0.02, path


def test_servo_fit_plots_refuse_a_velocity_fit(servo_fit, tmp_path):
    velocity_fit = dataclasses.replace(servo_fit[0], metrics={**servo_fit[0].metrics, "output": "qd"})
    with pytest.raises(FitError, match="need a servo fit"):
        servo_fit_plots(velocity_fit, tmp_path)
    assert not list(tmp_path.iterdir())


@pytest.fixture(scope="module")
def latency_diagnosis():
    """A concealed 6 ms drive delay, held out by kp (kp 8), screened for the latency alone (fast)."""
    logs = _logs("sin_sin", LATENCY)
    return diagnose_servo(logs, effects=("latency",)), logs


def test_diagnosis_traces_reproduce_the_reports_held_out_errors(latency_diagnosis, record_property):
    report, logs = latency_diagnosis
    assert report["holdout"]["by"] == "kp" and report["final_model"]["model"] == "coulomb_viscous+dc_motor+latency"
    traces = servo_diagnosis_traces(report, logs)
    assert [tr["recording"].label for tr in traces] == report["holdout"]["recordings"] == [logs[0].label]
    assert all(tr["heldout"].all() for tr in traces)  # a condition hold-out scores whole recordings
    base, final = pooled_mae_mrad(traces, "baseline"), pooled_mae_mrad(traces, "final")
    record_property("baseline_mae_relative_difference", abs(base / report["baseline"]["heldout_mae_mrad"] - 1.0))
    record_property("final_mae_relative_difference", abs(final / report["final_model"]["heldout_mae_mrad"] - 1.0))
    # the same simulation as the report's: measured 0.0 difference (2026-12-25), an identity at round-off
    assert base == pytest.approx(report["baseline"]["heldout_mae_mrad"], rel=1e-9)
    assert final == pytest.approx(report["final_model"]["heldout_mae_mrad"], rel=1e-9)
    record_property("final_over_baseline", final / base)
    assert final < 0.7 * base  # the delay explains the baseline's error (measured 0.39 against 0.76 mrad)


def test_diagnosis_plots_are_written(latency_diagnosis, tmp_path):
    report, logs = latency_diagnosis
    paths = servo_diagnosis_plots(report, logs, tmp_path / "plots")
    assert [p.name for p in paths] == ["servo_diagnosis_position.png", "servo_diagnosis_position_error.png"]
    n = len(report["holdout"]["recordings"])
    for path, row_in in zip(paths, (3.2, 2.6)):
        assert png_size(path) == (WIDTH_IN * DPI, round(n * row_in * DPI))
        assert path.stat().st_size > 10_000 and _drawn(path) > 0.02, path


def test_a_time_hold_out_scores_the_tails_as_the_report_does(tmp_path, record_property):
    logs = _logs("sin_sin", kps=((32.0, 0),))  # one kp, one trajectory: the last 30 % of the recording held out
    report = diagnose_servo(logs, effects=())
    assert report["holdout"]["by"] == "time" and report["final_model"]["model"] == "coulomb_viscous+dc_motor"
    (tr,) = servo_diagnosis_traces(report, logs)
    record_property("heldout_fraction_error", tr["heldout"].mean() - report["holdout"]["fraction"])
    # measured 1.8e-3 (2026-12-25, a seeded log: one run); tolerance 4x
    assert tr["heldout"].mean() == pytest.approx(report["holdout"]["fraction"], abs=0.007)
    assert not tr["heldout"][: tr["t"].size // 2].any() and tr["heldout"][-1]
    pooled = pooled_mae_mrad([tr], "baseline")
    record_property("baseline_mae_relative_difference", abs(pooled / report["baseline"]["heldout_mae_mrad"] - 1.0))
    assert pooled == pytest.approx(report["baseline"]["heldout_mae_mrad"], rel=1e-9)
    whole = 1000.0 * float(np.mean(np.abs(tr["q_baseline"] - tr["q"])))
    tail = 1000.0 * float(np.mean(np.abs(tr["q_baseline"] - tr["q"])[tr["heldout"]]))
    assert tr["mae_baseline_mrad"] == pytest.approx(tail, rel=1e-9)
    assert whole != pytest.approx(tail, rel=1e-3)  # the tail is not the whole recording (0.390 against 0.392 mrad)
    paths = servo_diagnosis_plots(report, logs, tmp_path)
    assert all(png_size(p) == (WIDTH_IN * DPI, round(row_in * DPI)) for p, row_in in zip(paths, (3.2, 2.6)))


def test_a_held_out_label_missing_from_the_recordings_is_a_fit_error(latency_diagnosis, tmp_path):
    report, logs = latency_diagnosis
    with pytest.raises(FitError, match="is not among the diagnosed recordings"):
        servo_diagnosis_plots(report, logs[1:], tmp_path)
