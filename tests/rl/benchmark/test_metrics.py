"""Metrics on hand-computed trajectories."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from rl.benchmark.metrics import station_metrics, tracking_errors, velocity_metrics, xy_range


def _vt(v, wz, cmd, success=True):
    return SimpleNamespace(
        v_body=np.asarray(v, float),
        wz_body=np.asarray(wz, float),
        success=success,
        spec=SimpleNamespace(command=cmd, goal=(0.0, 0.0, 0.0)),
    )


def test_tracking_errors_units():
    e = tracking_errors([[0.11, -0.02]], [0.35], (0.1, 0.0, 0.3))
    assert e == pytest.approx(np.array([[1.0, -2.0, 5.0]]))  # cm/s, cm/s, 1e-2 rad/s


def test_velocity_mae_std_pooled_over_successful_trials():
    a = _vt([[0.1, 0.0], [0.3, 0.0]], [0.0, 0.0], (0.2, 0.0, 0.0))  # errors vx -10, +10 cm/s
    b = _vt([[0.2, 0.05], [0.2, 0.05]], [0.01, 0.03], (0.2, 0.0, 0.0))  # vx 0, vy +5, wz 1 and 3
    fell = _vt([[5.0, 5.0]], [9.0], (0.0, 0.0, 0.0), success=False)
    out = velocity_metrics([a, b, fell])
    assert out["success_rate"] == pytest.approx(100 * 2 / 3)
    assert out["samples"] == 4
    # vx errors [-10, 10, 0, 0]: MAE 5, STD sqrt(50); vy [0, 0, 5, 5]: MAE 2.5, STD 2.5; wz [0, 0, 1, 3]
    assert out["mae"] == pytest.approx([5.0, 2.5, 1.0])
    assert out["std"] == pytest.approx([np.sqrt(50.0), 2.5, np.std([0, 0, 1, 3])])
    assert out["mean"] == pytest.approx([0.0, 2.5, 1.0])  # signed: STD^2 + mean^2 = mean square (vy: 6.25 + 6.25)


def test_settled_metrics_drop_the_first_second():
    # 1 s of a 1 m/s transient (100 steps at 100 Hz), then 1 s at +-1 cm/s
    v = [[1.0, 0.0]] * 100 + [[0.01, 0.0], [-0.01, 0.0]] * 50
    out = velocity_metrics([_vt(v, [0.0] * 200, (0.0, 0.0, 0.0))])
    assert out["mae"][0] == pytest.approx(50.5) and out["std"][0] > 49.0
    assert out["settled_from_s"] == 1.0
    assert out["mae_settled"] == pytest.approx([1.0, 0.0, 0.0]) and out["std_settled"] == pytest.approx([1.0, 0.0, 0.0])
    # trials shorter than the settling time leave no settled samples
    assert velocity_metrics([_vt([[0.1, 0.0]] * 50, [0.0] * 50, (0, 0, 0))])["mae_settled"] is None


def test_velocity_metrics_all_failed():
    out = velocity_metrics([_vt([[1.0, 0.0]], [0.0], (0, 0, 0), success=False)])
    assert out["success_rate"] == 0.0 and out["mae"] is None and out["mean"] is None
    assert out["mae_settled"] is None and out["std_settled"] is None  # same keys as with successes


def test_xy_range_is_the_diameter():
    square = np.array([[0, 0], [0.03, 0], [0.03, 0.04], [0, 0.04], [0.01, 0.02]])
    assert xy_range(square) == pytest.approx(0.05)
    assert xy_range(np.array([[0.0, 0.0], [0.0, 0.1], [0.0, 0.05]])) == pytest.approx(0.1)  # collinear


def test_station_range_and_speed_in_window(record_property):
    t = np.arange(2000) * 0.01
    pos = np.zeros((2000, 2))
    pos[:1000, 0] = 0.5  # far away in the first half: outside the window
    pos[1000:, 0] = 0.02 * np.sin(2 * np.pi * 0.5 * t[1000:])  # +-2 cm at 0.5 Hz in the window
    vel = np.zeros((2000, 2))
    vel[1000:, 0] = 0.03  # 3 cm/s
    vel[1000:, 1] = 0.04  # 4 cm/s -> speed 5 cm/s
    ok = SimpleNamespace(success=True, pos=pos, vel=vel, spec=SimpleNamespace(goal=(0.0, 0.0, 0.0)))
    fell = SimpleNamespace(success=False, pos=pos[:10] + 3, vel=vel[:10] + 3, spec=ok.spec)
    out = station_metrics([ok, fell], window_s=10.0, dt=0.01)
    assert out["success_rate"] == 50.0
    range_error = abs(out["range_cm"] - 4.0)
    record_property("range_error_cm", range_error)
    print(f"range error {range_error:.3g} cm")
    assert range_error < 1e-9  # measured 0 (2026-12-25): the peaks are samples, an identity (was 0.01)
    assert out["speed_cm_s"] == pytest.approx(5.0)
