"""Shared fixtures."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from tribology import SensorSpec

TRUTH = {"J": 6.0e-4, "Dc": 0.10, "Dv": 0.005}


@pytest.fixture(scope="session")
def ramp_recording():
    """A clean 2-cycle synthetic ramp recording with known parameters."""
    return synthetic_recording(
        TRUTH, RampExperiment(rate=0.1, peak=0.2, cycles=2), sensor=SensorSpec(qd_noise=0.03), seed=3
    )


@pytest.fixture()
def rng():
    return np.random.default_rng(0)
