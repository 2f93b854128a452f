"""Diagnosis of concealed load-dependent friction F = Dc + Kl*|tau| (the recording's metadata is stripped)."""

from __future__ import annotations

import pytest

from sysid.diagnosis.selection import diagnose
from sysid.experiment.profiles import ChirpExperiment, RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from tribology import ComposedModel, CoulombViscous, LoadFriction, SensorSpec

NOM = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006}
# the torque swings through zero while the wheel still turns, so the command brakes the motion at
# up to about 0.3 N m; only braking tells Kl apart from J, Dc, Dv scaled by 1/(1 - Kl)
CHIRP = ChirpExperiment(amplitude=0.30, f0=0.4, f1=5.0, duration=20.0)
# holds at several torque levels, each pushing along the motion: the transmitted torque varies while
# sliding, yet the recording is exactly Coulomb + viscous with J, Dc, Dv / (1 - Kl)
RAMP_HOLDS = RampExperiment(rate=0.08, peak=0.25, hold=1.0, cycles=2)


def _recording(model, extra, experiment, seed):
    rec = synthetic_recording({**NOM, **extra}, experiment, model=model, sensor=SensorSpec(qd_noise=0.03), seed=seed)
    rec.meta = {"motor_model": "rs05"}  # conceal the truth
    return rec


@pytest.mark.slow
# tolerances per case: Kl rel 4.1x, 4.1x, 4.3x the measured 4.9e-3, 1.1e-5, 2.8e-3 (seeds 21-23);
# Dc rel 3.8x, 4.1x, 4.5x the measured 1.3e-3, 3.4e-5, 1.1e-3
@pytest.mark.parametrize(
    "seed, Kl, tol_Kl, tol_Dc",
    [(21, 0.22, 0.02, 5e-3), (22, 0.27, 4.5e-5, 1.4e-4), (23, 0.3, 1.2e-2, 5e-3)],
    ids=["21-0.22", "22-0.27", "23-0.3"],
)
def test_load_dependent_friction_is_found(seed, Kl, tol_Kl, tol_Dc, record_property):
    r = diagnose([_recording(ComposedModel([LoadFriction()]), {"Kl": Kl}, CHIRP, seed)]).report
    assert r["verdict"] == "explained"
    f = r["findings"][0]
    assert f["effect"] == "load_dependent_friction", [g["effect"] for g in r["findings"]]
    record_property("error_Kl", abs(f["params"]["Kl"] - Kl))
    record_property("error_Dc", abs(f["nominal_params"]["Dc"] - NOM["Dc"]))
    assert f["params"]["Kl"] == pytest.approx(Kl, rel=tol_Kl)
    assert f["heldout_nrmse_after"] < 0.5 * f["heldout_nrmse_before"]
    assert f["nominal_params"]["Dc"] == pytest.approx(NOM["Dc"], rel=tol_Dc)


@pytest.mark.slow
def test_clean_chirp_does_not_report_it():
    r = diagnose([_recording(CoulombViscous(), {}, CHIRP, 24)]).report
    assert r["verdict"] == "no_missing_physics"
    assert not any(f["effect"] == "load_dependent_friction" for f in r["findings"] + r["partial"])
    tested = [t for t in r["tested"] if t["effect"] == "load_dependent_friction"]
    assert tested and not tested[0]["accepted"]  # testable here, and rejected


def test_driving_only_recording_says_it_cannot_test_it():
    rec = _recording(ComposedModel([LoadFriction()]), {"Kl": 0.3}, RAMP_HOLDS, 25)
    r = diagnose([rec], effects=("load_dependent_friction",)).report
    assert r["coverage"]["opposing_command_samples"] < 50
    (entry,) = [n for n in r["not_tested"] if n["effect"] == "load_dependent_friction"]
    assert "never brakes" in entry["reason"]
    assert r["findings"] == []
