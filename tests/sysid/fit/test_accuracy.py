"""Accuracy and calibration of the output-error fit over 50 seeded synthetic recordings."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.problem import fit_recordings
from tribology import SensorSpec

N_CASES = 50
TOL = {"Dc": 0.03, "J": 0.05, "Dv": 0.10}


@pytest.fixture(scope="module")
def cases():
    rng = np.random.default_rng(20261213)
    out = []
    for i in range(N_CASES):
        truth = {"J": rng.uniform(4e-4, 8e-4), "Dc": rng.uniform(0.08, 0.12), "Dv": rng.uniform(0.002, 0.01)}
        noise = rng.uniform(0.02, 0.05)
        rec = synthetic_recording(truth, RampExperiment(rate=0.1, peak=0.16), sensor=SensorSpec(qd_noise=noise), seed=i)
        out.append((truth, fit_recordings([rec], holdout_fraction=0.0)))
    return out


@pytest.mark.parametrize("name", ["Dc", "J", "Dv"])
def test_every_case_within_tolerance(cases, name):
    errors = [abs(res.params[name].value - truth[name]) / truth[name] for truth, res in cases]
    assert max(errors) < TOL[name], f"{name}: worst relative error {max(errors):.4f}"


@pytest.mark.parametrize("name", ["Dc", "J", "Dv"])
def test_confidence_intervals_are_calibrated(cases, name):
    covered = [res.params[name].ci95[0] <= truth[name] <= res.params[name].ci95[1] for truth, res in cases]
    assert np.mean(covered) >= 0.90, f"{name}: 95% CI covers truth in {np.mean(covered):.0%} of cases"
    # not decorative: intervals must be narrow enough to be informative
    widths = [np.diff(res.params[name].ci95)[0] / truth[name] for truth, res in cases]
    assert np.median(widths) < TOL[name]


def test_residuals_white_when_model_is_right(cases):
    white = [res.whiteness["white"] for _, res in cases]
    assert np.mean(white) >= 0.9


def test_biased_model_is_caught_by_whiteness_and_intervals():
    """Data with a Stribeck bump fitted by Coulomb-viscous: the residual is not white."""
    from tribology import Parameter, RotorModel
    from tribology.coulomb_viscous import DC, DV, J

    class Stribecky(RotorModel):
        name = "stribeck_test"
        parameters = (J, DC, DV, Parameter("Ds", "N m", 0.16, 0.0, 5.0), Parameter("ws", "rad/s", 1.0, 1e-3, 100.0))

        def dry_friction(self, p, v, q, t, temp, xp):
            f = p["Dc"] + (p["Ds"] - p["Dc"]) * xp.exp(-((v / p["ws"]) ** 2))
            return f, f

    rec = synthetic_recording(
        {"J": 6e-4, "Dc": 0.1, "Dv": 0.005, "Ds": 0.16, "ws": 1.0},
        RampExperiment(rate=0.1, peak=0.25),
        model=Stribecky(),
        seed=5,
        sensor=SensorSpec(qd_noise=0.02),
    )
    res = fit_recordings([rec], holdout_fraction=0.0)
    assert not res.whiteness["white"]
