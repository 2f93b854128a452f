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
# Bounds on |qd - truth| [rad/s] for the motion below (|qd| up to 23.7 rad/s, |qdd| up to 150 rad/s^2); measured over
# 100/200 Hz x 10/30 % jitter x 4 seeds: at most 0.17 inside, 0.38 within half a window of the ends (the window is
# one-sided there), rms 0.045-0.061; a finite difference reaches 0.45-1.6.
MAX_ERROR = 0.2
MAX_ERROR_AT_ENDS = 0.45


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
def test_velocity_from_counts_has_no_spikes_and_the_jitter_is_reported(rate, jitter, seed):
    t = jittered_times(rate, jitter, 10.0, seed)
    meta = {"counts_per_rev": CPR, "gear_ratio": GEAR}
    q, qd = counts_to_state(t, counts(t), meta, "rec", _sample)
    assert np.allclose(q, counts(t) * STEP)
    err = np.abs(qd - velocity(t))
    inside = (t > t[0] + 0.025) & (t < t[-1] - 0.025)
    naive = np.abs(np.diff(q) / np.diff(t) - velocity(0.5 * (t[1:] + t[:-1])))  # finite difference at mid-interval
    assert err[inside].max() < MAX_ERROR, f"max error {err[inside].max():.3f} rad/s"
    assert err.max() < MAX_ERROR_AT_ENDS, f"max error {err.max():.3f} rad/s at the ends"
    assert naive.max() > 2.5 * err[inside].max()  # the finite difference spikes where an interval is short
    enc = meta["encoder"]
    assert enc["jitter_std"] == pytest.approx(jitter, rel=0.1)
    assert jitter * math.sqrt(3.0) * 0.9 < enc["jitter_max"] <= jitter * math.sqrt(3.0) * 1.05
    assert enc["period_median_s"] == pytest.approx(1.0 / rate, rel=0.05)
    assert enc["window_s"] == pytest.approx(max(0.05, 6.0 / rate), rel=0.05)
    assert meta["q_units"] == "rad"


def test_a_time_hole_separates_the_segments():
    t = jittered_times(150.0, 0.2, 6.0, 3)
    t[t.size // 2 :] += 2.0  # a 2 s pause: the window must not reach across it
    qd = derive_velocity(t, counts(t) * STEP, 0.05)
    assert np.abs(qd - velocity(t)).max() < MAX_ERROR_AT_ENDS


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
def test_csv_duty_and_counts_load_as_volts_and_radians(tmp_path, layout):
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
    assert np.abs(rec.qd - velocity(t)).max() < MAX_ERROR_AT_ENDS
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
