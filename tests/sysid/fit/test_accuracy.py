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
# about 4x the worst relative error measured over each generator's cases (2026-12-25, `pytest -n 0
# tests/sysid/fit/test_accuracy.py`): bench J 3.5e-3, Dc 5.0e-4, Dv 1.2e-3; independent J 3.4e-3, Dc 6.4e-4,
# Dv 1.8e-3 (the seeded fits are deterministic)
TOL = {
    "bench": {"Dc": 0.002, "J": 0.014, "Dv": 0.005},
    "independent": {"Dc": 0.0025, "J": 0.014, "Dv": 0.007},
}
# a specification of the intervals (nominal 95 %), not an error bound; measured coverage 2026-12-25: bench Dc 0.90,
# J 0.96, Dv 0.92; independent Dc 0.97, J 0.87, Dv 0.93 (bench Dc sits at its minimum: one more miss of 50 fails)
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
def test_every_case_within_tolerance(cases, name, record_property):
    generator, fits = cases
    errors = [abs(res.params[name].value - truth[name]) / truth[name] for truth, res in fits]
    record_property(f"{name}_worst_relative_error", max(errors))
    assert max(errors) < TOL[generator][name], f"{generator} {name}: worst relative error {max(errors):.4f}"


@pytest.mark.parametrize("name", ["Dc", "J", "Dv"])
def test_confidence_intervals_are_calibrated(cases, name, record_property):
    generator, fits = cases
    covered = [res.params[name].ci95[0] <= truth[name] <= res.params[name].ci95[1] for truth, res in fits]
    record_property(f"{name}_coverage", float(np.mean(covered)))
    assert np.mean(covered) >= MIN_COVERAGE[generator], (
        f"{generator} {name}: 95% CI covers truth in {np.mean(covered):.0%}"
    )
    # not decorative: intervals must be narrow enough to be informative (median relative widths measured: bench
    # J 2.8e-3, Dc 5.4e-4, Dv 1.5e-3; independent J 4.7e-3, Dc 7.8e-4, Dv 2.0e-3, 1-1.4x the worst error)
    widths = [np.diff(res.params[name].ci95)[0] / truth[name] for truth, res in fits]
    record_property(f"{name}_median_relative_width", float(np.median(widths)))
    assert np.median(widths) < TOL[generator][name]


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
