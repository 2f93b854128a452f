"""The robot diagnosis names a weak wheel motor with its torque scale (twins: conftest.py)."""

from __future__ import annotations

import pytest

pytestmark = pytest.mark.slow  # minutes of CPU: left out of the quick run (-m 'not slow')

TWINS = ("scale",)


def test_a_weak_wheel_is_named_with_its_torque_scale(reports):
    r = reports["scale"]
    assert r["verdict"] == "explained"
    first = r["findings"][0]
    assert first["effect"] == "wheel_torque_scale"
    s = first["params"]
    assert abs(s["scale_1"] - 0.8) < 0.16
    assert abs(s["scale_0"] - 1.0) < 0.1 and abs(s["scale_2"] - 1.0) < 0.1
    assert first["one_sided"] == {}


def test_untestable_effects_are_listed_with_the_excitation_they_need(reports, untestable_listed):
    for r in reports.values():
        untestable_listed(r)
