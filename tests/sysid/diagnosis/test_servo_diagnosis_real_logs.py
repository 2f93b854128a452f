"""The servo diagnosis on real data (BAM's XL330 pendulum logs): no named effect fails its held-out test."""

from __future__ import annotations

from pathlib import Path

import pytest

from sysid.diagnosis.servo import FLOOR_MARGIN, MIN_HELDOUT_GAIN, diagnose_servo
from sysid.recording.load import load_recordings

DATA = Path(__file__).resolve().parents[3] / "data" / "recordings" / "bam_xl330"
LOGS = ("10h28m17", "10h28m32", "10h28m49", "10h29m04", "10h29m37")  # kp 100/200 train, kp 400 held out


@pytest.mark.slow
def test_the_diagnosis_on_a_real_split_names_only_effects_that_pass_held_out():
    recs = [load_recordings(DATA / f"2026-01-15_{name}.json.gz")[0] for name in LOGS]
    report = diagnose_servo(recs, holdout_by="kp", holdout_value="400", effects=("stribeck", "load_dependent_friction"))
    assert report["holdout"]["value"] == "400" and report["servo"]["family"] == "xl330"
    assert report["verdict"] in ("explained", "unexplained", "no_missing_physics")
    floor = report["floor"]["mae_mrad"]
    for finding in report["findings"] + report["partial"]:
        before, after = finding["heldout_mae_mrad_before"], finding["heldout_mae_mrad_after"]
        assert after <= (1.0 - MIN_HELDOUT_GAIN) * before and before - after > FLOOR_MARGIN * floor, finding
    for row in report["candidates"]:
        if row["accepted"]:
            assert row["heldout_mae_mrad"] <= (1.0 - MIN_HELDOUT_GAIN) * row["baseline_heldout_mae_mrad"], row
    # the baseline is tests/sysid/fit/test_servo_real_logs.py's fit: 36.3 mrad measured; the bound about 4x that
    assert report["baseline"]["heldout_mae_mrad"] < 150.0
