"""The robot diagnosis names a weak wheel motor with its torque scale (twins: conftest.py)."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

TWINS = ("scale",)


def test_a_weak_wheel_is_named_with_its_torque_scale(reports, record_property):
    r = reports["scale"]
    assert r["verdict"] == "explained"
    first = r["findings"][0]
    assert first["effect"] == "wheel_torque_scale"
    s = first["params"]
    truth = {"scale_0": 1.0, "scale_1": 0.8, "scale_2": 1.0}
    errors = {k: abs(s[k] - v) for k, v in truth.items()}
    for k, v in errors.items():
        record_property(f"{k}_error", round(v, 5))
    print(f"weak wheel: torque scale errors {errors}")
    # 5x the errors measured on this case (seed 13, 30 s, stride 0.3; commit 44662ea, mujoco 4.2.0)
    assert errors["scale_1"] < 1e-3  # measured 0.0002
    assert errors["scale_0"] < 0.07  # measured 0.0140
    assert errors["scale_2"] < 0.06  # measured 0.0115
    assert first["one_sided"] == {}
    assert first["at_bound"] is False


def test_untestable_effects_are_listed_with_the_excitation_they_need(reports, untestable_listed):
    for r in reports.values():
        untestable_listed(r)
