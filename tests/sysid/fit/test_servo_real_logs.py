"""The closed-loop servo fit on real data: BAM's XL330 pendulum logs, fitted on some gains, predicting another."""

from __future__ import annotations

from pathlib import Path

import pytest

from sysid.fit.servo import holdout_split, servo_heldout_fit
from sysid.fit.servo_sim import servo_run
from sysid.recording.load import load_recordings
from tribology.errors import FitError

DATA = Path(__file__).resolve().parents[3] / "data" / "recordings" / "bam_xl330"
# kp 100 and 200: lift_and_drop (its torque-off swing separates kt from R) and sin_time_square; kp 400 held out
LOGS = ("10h28m17", "10h28m32", "10h28m49", "10h29m04", "10h29m37")
HELDOUT_MAE_MRAD = 36.3  # measured: kp 400 sin_time_square predicted from the four kp 100/200 logs
HELDOUT_BOUND_MRAD = 110.0  # 3x the measured value, 36.34 again on 2026-12-25 (BAM's m1..m6 score 48-54 mrad)


@pytest.fixture(scope="module")
def recordings():
    return [load_recordings(DATA / f"2026-01-15_{name}.json.gz")[0] for name in LOGS]


def test_a_fit_on_two_gains_predicts_a_third_held_out(recordings, record_property):
    fit = servo_heldout_fit(recordings, (), holdout_by="kp", holdout_value="400")
    assert [r["recording"].split("/")[-1] for r in fit.heldout["per_recording"]] == [
        "2026-01-15_10h29m37.json.gz (motor 1)"
    ]
    record_property("heldout_mae_mrad", fit.heldout["mae_mrad"])
    assert fit.heldout["mae_mrad"] < HELDOUT_BOUND_MRAD
    p = fit.heldout["train_params"]  # physically sensible: near BAM's own XL330 fits (kt 0.32-0.39, R 2.8-4.8)
    assert 0.1 < p["kt"] < 1.0 and 1.0 < p["R"] < 10.0
    assert 1e-4 < p["J"] < 0.05 and p["Dc"] >= 0.0 and p["Dv"] >= 0.0


def test_several_gains_can_be_held_out_together(recordings):
    runs = [servo_run(r) for r in recordings]
    value, train, test = holdout_split(runs, "kp", "200,400")
    assert value == "200,400" and train == [0, 1] and test == [2, 3, 4]
    with pytest.raises(FitError, match="holds out every kp value"):
        holdout_split(runs, "kp", "100,200,400")
    with pytest.raises(FitError, match="--holdout-value 300 is not among"):
        holdout_split(runs, "kp", "100,300")
