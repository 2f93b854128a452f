"""Encoder-count recordings: counts -> radians and a spike-free velocity on jittered time stamps, jitter reported."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sysid.recording.csv_file import read_csv, write_csv
from sysid.recording.encoder import counts_to_state, derive_velocity, timing_jitter
from tribology.errors import RecordingError

CPR, GEAR = 48, 30  # a 12-line quadrature encoder on a 30:1 gear motor: 1440 counts per output revolution
STEP = 2 * math.pi / (CPR * GEAR)  # 4.36 mrad per count
# Velocity error |qd - truth| [rad/s] for the motion below (|qd| up to 23.7 rad/s, |qdd| up to 150 rad/s^2), measured
# 2026-12-25 (`pytest -n 0 tests/sysid/recording/test_encoder.py --junitxml=F -o junit_family=legacy`): 0.125-0.169
# inside, 0.136-0.382 within half a window of the ends (the window is one-sided there), rms 0.045-0.062; a finite
# difference reaches 0.45-1.6 (checked below as the comparison that matters). Tolerances 3-5x the measured value.
MAX_ERROR = 0.5  # inside: 3.0-4.0x
# per (rate, jitter, seed): the error at the ends, and the relative errors of the reported jitter std, jitter max
# (signed, against sqrt(3)*jitter) and median period; the measured values are in the comments
CASE_TOL = {
    (100.0, 0.1, 0): (1.0, 0.09, 0.2, 0.04),  # 0.277, 0.0237, +0.0476, 0.0102
    (100.0, 0.1, 1): (1.4, 0.02, 0.05, 0.009),  # 0.358, 0.0056, +0.0135, 0.0022
    (100.0, 0.3, 0): (0.7, 0.2, 0.1, 0.1),  # 0.173, 0.0429, +0.027, 0.0305
    (100.0, 0.3, 1): (1.5, 0.04, 0.07, 0.03),  # 0.382, 0.0101, +0.0181, 0.0067
    (200.0, 0.1, 0): (0.5, 0.03, 0.02, 0.004),  # 0.136, 0.0083, +0.0055, 0.00095
    (200.0, 0.1, 1): (1.0, 0.02, 0.009, 0.002),  # 0.332, 0.0052, +0.0023, 0.0004
    (200.0, 0.3, 0): (0.8, 0.04, 0.03, 0.01),  # 0.206, 0.0102, +0.0074, 0.0029
    (200.0, 0.3, 1): (1.0, 0.02, 0.01, 0.005),  # 0.252, 0.0044, +0.0031, 0.0012
}


def jittered_times(rate: float, jitter: float, seconds: float, seed: int) -> np.ndarray:
    """Sample times of a software-timed loop: periods uniform around 1/rate with std ``jitter`` of the period."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate)
    periods = (1.0 + jitter * math.sqrt(3.0) * rng.uniform(-1.0, 1.0, n)) / rate
    return np.concatenate([[0.0], np.cumsum(periods)])[:n]


def angle(t):
    return 3.0 * np.sin(math.pi * t) + 1.5 * np.sin(2.6 * math.pi * t) + 2.0 * t


def velocity(t):
    return 3.0 * math.pi * np.cos(math.pi * t) + 3.9 * math.pi * np.cos(2.6 * math.pi * t) + 2.0


def counts(t):
    return np.floor(angle(t) / STEP)


def _sample(k: int) -> str:
    return f"sample {k}"


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("jitter", [0.1, 0.3])
@pytest.mark.parametrize("rate", [100.0, 200.0])
def test_velocity_from_counts_has_no_spikes_and_the_jitter_is_reported(rate, jitter, seed, record_property):
    t = jittered_times(rate, jitter, 10.0, seed)
    meta = {"counts_per_rev": CPR, "gear_ratio": GEAR}
    q, qd = counts_to_state(t, counts(t), meta, "rec", _sample)
    assert np.allclose(q, counts(t) * STEP)
    err = np.abs(qd - velocity(t))
    inside = (t > t[0] + 0.025) & (t < t[-1] - 0.025)
    naive = np.abs(np.diff(q) / np.diff(t) - velocity(0.5 * (t[1:] + t[:-1])))  # finite difference at mid-interval
    enc = meta["encoder"]
    record_property("velocity_error_inside", float(err[inside].max()))
    record_property("velocity_error_ends", float(err.max()))
    record_property("jitter_std_relative_error", abs(enc["jitter_std"] / jitter - 1.0))
    record_property("jitter_max_relative_error", abs(enc["jitter_max"] / (jitter * math.sqrt(3.0)) - 1.0))
    record_property("period_relative_error", abs(enc["period_median_s"] * rate - 1.0))
    record_property("window_relative_error", abs(enc["window_s"] / max(0.05, 6.0 / rate) - 1.0))
    ends, jitter_std, jitter_max, period = CASE_TOL[rate, jitter, seed]
    assert err[inside].max() < MAX_ERROR, f"max error {err[inside].max():.3f} rad/s"
    assert err.max() < ends, f"max error {err.max():.3f} rad/s at the ends"
    assert naive.max() > 2.5 * err[inside].max()  # the finite difference spikes where an interval is short (3.2-12x)
    assert enc["jitter_std"] == pytest.approx(jitter, rel=jitter_std)
    assert enc["jitter_max"] == pytest.approx(jitter * math.sqrt(3.0), rel=jitter_max)
    assert enc["period_median_s"] == pytest.approx(1.0 / rate, rel=period)
    # the window is 6 median periods, at least 50 ms: exact (the 100 Hz windows carry the median period's error)
    assert enc["window_s"] == pytest.approx(max(0.05, 6.0 * enc["period_median_s"]), rel=1e-9)
    assert meta["q_units"] == "rad"


def test_a_time_hole_separates_the_segments(record_property):
    t = jittered_times(150.0, 0.2, 6.0, 3)
    t[t.size // 2 :] += 2.0  # a 2 s pause: the window must not reach across it
    qd = derive_velocity(t, counts(t) * STEP, 0.05)
    record_property("velocity_error", float(np.abs(qd - velocity(t)).max()))
    assert np.abs(qd - velocity(t)).max() < 1.5  # measured 0.378 rad/s (2026-12-25), at a segment's end; 4.0x


def test_timing_jitter_of_a_regular_clock_is_zero():
    j = timing_jitter(np.arange(1000) * 0.005)
    assert j["jitter_std"] < 1e-9 and j["jitter_max"] < 1e-9 and j["period_median_s"] == pytest.approx(0.005)


def _write(path, t, columns: dict, meta: dict):
    with open(path, "w") as f:
        for k, v in meta.items():
            f.write(f"# {k}: {v}\n")
        f.write(",".join(["t", *columns]) + "\n")
        for k in range(t.size):
            f.write(",".join([f"{t[k]:.6f}", *(f"{c[k]:.10g}" for c in columns.values())]) + "\n")
    return path


@pytest.mark.parametrize("layout", ["counts_column", "q_in_counts"])
def test_csv_duty_and_counts_load_as_volts_and_radians(tmp_path, layout, record_property):
    t = jittered_times(120.0, 0.25, 5.0, 4)
    duty = np.clip(0.6 * np.sin(t), -1, 1)
    meta = {"input": "duty", "supply_voltage": 12, "counts_per_rev": CPR, "gear_ratio": GEAR}
    if layout == "q_in_counts":
        meta["q_units"] = "counts"
    column = "counts" if layout == "counts_column" else "q"
    path = _write(tmp_path / "enc.csv", t, {"duty": duty, column: counts(t)}, meta)
    (rec,) = read_csv(path)
    assert np.allclose(rec.duty, duty) and np.allclose(rec.tau_cmd, 12.0 * duty)
    assert np.allclose(rec.q, counts(t) * STEP)
    record_property("velocity_error", float(np.abs(rec.qd - velocity(t)).max()))
    assert np.abs(rec.qd - velocity(t)).max() < 0.5  # measured 0.135 rad/s (2026-12-25); 3.7x
    warnings = rec.validate()
    line = next(w for w in warnings if "encoder counts" in w)
    assert "jitter std 2" in line and "max" in line and "ms median" in line, line
    assert rec.meta["command_units"] == "V"
    # written back it holds radians and the duty: reading it again converts nothing twice
    (again,) = read_csv(write_csv(tmp_path / "back.csv", rec))
    assert np.allclose(again.q, rec.q) and np.allclose(again.qd, rec.qd, atol=1e-6)
    assert np.allclose(again.tau_cmd, rec.tau_cmd) and np.allclose(again.duty, rec.duty)


@pytest.mark.parametrize(
    "meta, columns, needle",
    [
        ({"gear_ratio": GEAR}, ("tau_cmd", "counts"), "counts_per_rev"),
        ({"counts_per_rev": CPR}, ("tau_cmd", "counts"), "gear_ratio"),
        ({"counts_per_rev": CPR, "gear_ratio": -2}, ("tau_cmd", "counts"), "gear_ratio"),
        ({"q_units": "deg"}, ("tau_cmd", "q"), "q_units"),
        ({}, ("tau_cmd", "q"), "missing column(s) qd"),
        ({"counts_per_rev": CPR, "gear_ratio": GEAR, "q_units": "counts"}, ("tau_cmd", "q"), "not an integer"),
    ],
)
def test_bad_encoder_metadata_is_one_line(tmp_path, meta, columns, needle):
    t = np.arange(400) * 0.005
    values = {"tau_cmd": np.zeros(t.size), columns[1]: counts(t) + (0.5 if "not an integer" in needle else 0.0)}
    path = _write(tmp_path / "bad.csv", t, values, meta)
    with pytest.raises(RecordingError) as exc:
        read_csv(path)
    message = str(exc.value)
    assert "\n" not in message and needle in message, message
