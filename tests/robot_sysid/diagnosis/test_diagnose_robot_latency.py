"""The robot diagnosis names a concealed actuation latency through the command line, long by the documented
closed-loop bias and within 1.5 ms of it, and writes the improved model (twins: conftest.py)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

TWINS = ("latency",)
# the closed-loop bias docs/diagnosis.md (Limits, robot) states: the controller acts on the same noisy samples a
# restart is built from, so a fitted latency comes out 1-3 ms long on the twin; the middle of that range
CLOSED_LOOP_BIAS_S = 0.002
# 4x the fit's distance from applied + bias measured on this case: 17.277 ms fitted for 15 ms, 0.277 ms from 17 ms
# (seed 12, 20 s, the default stride 0.2 s: 100 restarts; 2026-12-25, mujoco 4.2.0)
LATENCY_TOL_S = 0.0011


def test_latency_is_named_first_long_by_the_closed_loop_bias_and_improves(reports, recordings, record_property):
    r = reports["latency"]
    assert r["verdict"] == "explained"
    first = r["findings"][0]
    assert first["effect"] == "actuation_latency"
    applied = recordings["latency"].meta["truth"]["latency_applied_s"]
    error = first["params"]["delay"] - applied
    record_property("delay_error_s", round(error, 6))
    print(f"latency: fitted {first['params']['delay'] * 1e3:.3f} ms for {applied * 1e3:.3f} ms")
    assert abs(error - CLOSED_LOOP_BIAS_S) < LATENCY_TOL_S  # long by the bias: 15.9-18.1 ms for 15 ms
    assert first["at_bound"] is False
    assert first["heldout_cost_after"] < 0.8 * first["heldout_cost_before"]
    lo, hi = first["ci95"]["delay"]
    record_property("delay_ci95_s", [round(lo, 6), round(hi, 6)])
    print(f"latency ci95: {lo * 1e3:.3f} .. {hi * 1e3:.3f} ms")
    # against the truth, not the estimate: the interval holds applied + bias (measured 16.471 .. 18.082 ms for
    # 17 ms, 2026-12-25) and is not wide (half-width measured 0.81 ms; bound 4x)
    assert lo <= applied + CLOSED_LOOP_BIAS_S <= hi
    assert (hi - lo) / 2.0 < 0.0032
    assert first["one_sided"] == {}  # a longer delay predicts worse: bounded on both sides


def test_report_states_horizon_restarts_and_per_signal_errors(reports):
    r = reports["latency"]
    p = r["prediction"]
    assert p["horizon_s"] == pytest.approx(0.25) and p["restarts_heldout"] > 10
    for key in ("tilt", "gyro", "wheel_rate", "yaw", "position"):
        assert np.isfinite(r["baseline"]["heldout_nrmse"][key])
        assert np.isfinite(r["improved"]["heldout_nrmse"][key])
    json.dumps(r)  # JSON-safe


def test_untestable_effects_are_listed_with_the_excitation_they_need(reports, untestable_listed):
    for r in reports.values():
        untestable_listed(r)


def test_ballbot_diagnose_robot_recording_writes_the_improved_model(cli_run):
    assert cli_run["rc"] == 0
    text = cli_run["stdout"]
    assert "verdict: explained" in text and "actuation_latency" in text
    report = json.loads(cli_run["json"].read_text())
    w = report["written_model"]
    assert w["heldout_cost_improved"] < 0.8 * w["heldout_cost_nominal"]
    assert 'delay="' in cli_run["xml"].read_text()
    assert report["provenance"]["inputs"][0]["sha256"] == hashlib.sha256(cli_run["rec_path"].read_bytes()).hexdigest()
