"""Shared fixtures."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from tribology import SensorSpec

TRUTH = {"J": 6.0e-4, "Dc": 0.10, "Dv": 0.005}
FIT_REPORT = {  # a fit report (JSON) of TRUTH's values, without recordings
    "schema": "ballbot-sysid/fit/1",
    "motor": "1",
    "model": "coulomb_viscous",
    "params": {
        "J": {"value": 6e-4, "units": "kg m^2"},
        "Dc": {"value": 0.1, "units": "N m"},
        "Dv": {"value": 0.005, "units": "N m s/rad"},
    },
}
MAX_WORKERS = 4  # pytest-xdist workers at most (a many-core machine would run out of memory on the robot tests)


def pytest_xdist_auto_num_workers(config) -> int:
    """``-n auto``: one worker per core, at most :data:`MAX_WORKERS`."""
    return max(1, min(os.cpu_count() or 1, MAX_WORKERS))


def _plain(value):
    """``value`` as built-in Python types: numpy scalars and arrays, tuples and dicts within it included."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return value


@pytest.fixture()
def record_property(request):
    """pytest's ``record_property`` with the value made of built-in types: xdist sends the recorded properties
    from its workers and cannot serialise numpy types (an INTERNALERROR ends the whole run)."""

    def record(name: str, value) -> None:
        request.node.user_properties.append((name, _plain(value)))

    return record


@pytest.fixture(scope="session")
def ramp_recording():
    """A clean 2-cycle synthetic ramp recording with known parameters."""
    return synthetic_recording(
        TRUTH, RampExperiment(rate=0.1, peak=0.2, cycles=2), sensor=SensorSpec(qd_noise=0.03), seed=3
    )


@pytest.fixture()
def rng():
    return np.random.default_rng(0)


@pytest.fixture()
def one_line_error(capsys):
    """Run ``ballbot ARGV``; assert exit 2 with one stderr line, no traceback; return it (tmp paths as PATH)."""
    from ballbot.cli import main

    def run(argv) -> str:
        code = main(argv)
        err = capsys.readouterr().err
        lines = [ln for ln in err.strip().splitlines() if "warning" not in ln]
        assert code == 2, err
        assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
        return re.sub(r"\S*pytest-of-\S*", "PATH", lines[0])

    return run
