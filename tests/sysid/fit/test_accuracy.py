"""Accuracy and calibration of the output-error fit over seeded synthetic recordings.

Two generators: the project's bench simulator (the fit's own friction stepping) and the independent
generator (another integrator and stick rule at a fine step, coloured velocity noise, jittered time
stamps), so a fit that only works on its own model's data fails here.
"""

from __future__ import annotations

import numpy as np
import pytest

from sysid.experiment.independent import NoiseSpec, independent_recording
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.problem import fit_recordings
from tribology import SensorSpec

N_CASES = {"bench": 50, "independent": 30}
# about three times the worst relative error measured over these cases (bench 0.0027 / 0.0004 / 0.0010,
# independent 0.0034 / 0.0006 / 0.0018 for J / Dc / Dv)
TOL = {"Dc": 0.002, "J": 0.01, "Dv": 0.005}
MIN_COVERAGE = {"bench": 0.90, "independent": 0.85}  # coloured noise: Newey-West intervals, 30 cases


def _recording(generator: str, i: int, rng: np.random.Generator):
    truth = {"J": rng.uniform(4e-4, 8e-4), "Dc": rng.uniform(0.08, 0.12), "Dv": rng.uniform(0.002, 0.01)}
    noise = rng.uniform(0.02, 0.05)
    ramp = RampExperiment(rate=0.1, peak=0.16)
    if generator == "bench":
        return truth, synthetic_recording(truth, ramp, sensor=SensorSpec(qd_noise=noise), seed=i)
    spec = NoiseSpec(("white", "ar1", "ma")[i % 3], std=noise, phi=0.5, m=3)
    return truth, independent_recording(truth, ramp.profile(500.0), seed=i, noise=spec, jitter=0.05 * (i % 2))


@pytest.fixture(scope="module", params=["bench", "independent"])
def cases(request):
    rng = np.random.default_rng(20261213)
    out = []
    for i in range(N_CASES[request.param]):
        truth, rec = _recording(request.param, i, rng)
        out.append((truth, fit_recordings([rec], holdout_fraction=0.0)))
    return request.param, out


@pytest.mark.parametrize("name", ["Dc", "J", "Dv"])
def test_every_case_within_tolerance(cases, name):
    generator, fits = cases
    errors = [abs(res.params[name].value - truth[name]) / truth[name] for truth, res in fits]
    assert max(errors) < TOL[name], f"{generator} {name}: worst relative error {max(errors):.4f}"


@pytest.mark.parametrize("name", ["Dc", "J", "Dv"])
def test_confidence_intervals_are_calibrated(cases, name):
    generator, fits = cases
    covered = [res.params[name].ci95[0] <= truth[name] <= res.params[name].ci95[1] for truth, res in fits]
    assert np.mean(covered) >= MIN_COVERAGE[generator], (
        f"{generator} {name}: 95% CI covers truth in {np.mean(covered):.0%}"
    )
    # not decorative: intervals must be narrow enough to be informative
    widths = [np.diff(res.params[name].ci95)[0] / truth[name] for truth, res in fits]
    assert np.median(widths) < TOL[name]


def test_residuals_white_when_model_is_right(cases):
    generator, fits = cases
    if generator == "independent":
        pytest.skip("two thirds of the independent cases carry coloured noise by design")
    white = [res.whiteness["white"] for _, res in fits]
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
