"""Pieces of the robot diagnosis page: the predictions from restarts drawn as one trace with gaps, the findings'
parameters with their units and intervals, the verdict line."""

from __future__ import annotations

import numpy as np

from robot_sysid.diagnosis.html import finding_param_rows, robot_verdict, segments


def test_restart_segments_break_between_restarts():
    t = np.arange(6.0).reshape(3, 2)
    ts, ys = segments(t, 10 * t, np.array([True, False, True]))
    assert np.array_equal(ts, [0, 1, np.nan, 4, 5, np.nan], equal_nan=True)
    assert np.array_equal(ys, [0, 10, np.nan, 40, 50, np.nan], equal_nan=True)


def test_finding_parameters_carry_units_intervals_and_pointers():
    f = {"effect": "latency", "params": {"delay": 0.015}, "units": {"delay": "s"}, "ci95": {"delay": [0.012, 0.018]}}
    [row] = finding_param_rows([f], "/findings")
    assert row[:2] == ["latency", "delay"] and row[3] == "s" and row[5] == "–"
    assert (row[2].path, row[2].value) == ("/findings/0/params/delay", 0.015)
    assert (row[4].path, row[4].value) == ("/findings/0/ci95/delay", [0.012, 0.018])


def test_the_verdict_line_names_the_effects_and_the_costs():
    report = {
        "verdict": "unexplained",
        "verdict_reason": "the improved model stays above the floor",
        "baseline": {"heldout_cost": 0.2},
        "improved": {"heldout_cost": 0.15, "effects": []},
    }
    line, tone = robot_verdict(report)
    assert tone == "bad" and line.startswith("verdict: unexplained; improved model: no effect")
    assert "0.2 (nominal) -> 0.15 (improved) (the improved model stays above the floor)" in line
