"""The servo diagnosis on logs it shares no physics code with: the independent servo + pendulum generator.

The logs come from :mod:`sysid.experiment.independent_servo` (its own RK4 integrator, firmware law and stick
rule), written as BAM JSON and read by the project's reader as a real log is. Two gains (kp 8, 32) x two
trajectories (lift_and_drop, sin_sin), 3 s at a 250 Hz firmware rate, held out by kp (8). The wider family
(several seeds, with and without a concealed effect) is ``scripts/servo_independent_families.py``
(docs/diagnosis.md, "Independent servo evidence").
"""

from __future__ import annotations

import pytest

from sysid.diagnosis.servo import diagnose_servo
from sysid.experiment.independent_servo import write_independent_servo_log
from sysid.recording.load import load_recordings

TRUTH = {"kt": 1.4, "R": 2.4, "J": 0.004, "Dc": 0.06, "Dv": 0.015}  # N m/A, ohm, kg m^2, N m, N m s/rad
STRIBECK = {"Ds": 0.13, "ws": 0.35}  # N m, rad/s
# relative, 4.2x and 4.0x the errors measured: 0.60 % (Ds), 1.26 % (ws) (again on 2026-12-25, a seeded family: one run)
DS_TOLERANCE, WS_TOLERANCE = 0.025, 0.05


def _family(tmp_path, truth: dict) -> list:
    paths = [
        write_independent_servo_log(
            tmp_path / f"{tr}_kp{kp:g}.json", truth, kp=kp, trajectory=tr, duration=3.0, firmware_hz=250.0, seed=i
        )
        for i, (kp, tr) in enumerate((kp, tr) for kp in (8.0, 32.0) for tr in ("lift_and_drop", "sin_sin"))
    ]
    return [r for p in paths for r in load_recordings(p)]


@pytest.mark.slow
def test_stribeck_friction_of_independent_physics_is_named_with_its_values(tmp_path, record_property):
    report = diagnose_servo(
        _family(tmp_path, {**TRUTH, **STRIBECK}), effects=("stribeck", "load_dependent_friction", "coulomb_asymmetry")
    )
    assert report["holdout"]["by"] == "kp" and report["holdout"]["value"] == "8"
    assert report["verdict"] == "explained", report["candidates"]
    first = report["findings"][0]
    assert first["effect"] == "stribeck"
    ds_error = abs(first["params"]["Ds"] / STRIBECK["Ds"] - 1.0)
    ws_error = abs(first["params"]["ws"] / STRIBECK["ws"] - 1.0)
    record_property("Ds_relative_error", ds_error)
    record_property("ws_relative_error", ws_error)
    assert ds_error < DS_TOLERANCE and ws_error < WS_TOLERANCE
    assert report["baseline"]["heldout_mae_mrad"] > 1.5 * report["floor"]["mae_mrad"]  # the effect shows held out
