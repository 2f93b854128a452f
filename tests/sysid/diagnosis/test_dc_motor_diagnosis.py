"""Diagnosis of PWM-driven DC motors: the voltage command becomes kt/R*V, effects keep their meaning."""

from __future__ import annotations

import numpy as np
import pytest

from sysid.diagnosis.selection import diagnose
from sysid.experiment.profiles import ChirpExperiment, RampExperiment
from sysid.recording.base import Recording
from tribology import BenchSimulator, ComposedModel, DCMotor, Deadzone, SensorSpec

TRUTH = {"J": 2e-3, "Dc": 0.03, "Dv": 0.002, "kt": 0.3, "R": 3.0}  # torque per volt 0.1 N m/V
SUPPLY = 12.0  # [V]
EFFECTS = ("deadzone", "latency", "stribeck", "coulomb_asymmetry")


def _duty(rate_hz: float = 500.0) -> np.ndarray:
    ramp = RampExperiment(rate=0.02, peak=0.06, cycles=1).profile(rate_hz)
    chirp = ChirpExperiment(amplitude=0.12, offset=0.02, f0=0.3, f1=3.0, duration=14.0).profile(rate_hz)
    return np.concatenate([ramp, chirp])


def _recording(seed: int, width_volts: float = 0.0) -> Recording:
    effects = ([Deadzone()] if width_volts else []) + [DCMotor()]
    params = {**TRUTH, **({"width": width_volts} if width_volts else {})}
    sim = BenchSimulator(ComposedModel(effects), params, sensor=SensorSpec(qd_noise=0.01))
    duty = _duty()
    trace = sim.simulate(duty * SUPPLY, np.random.default_rng(seed))
    meta = {"input": "duty", "supply_voltage": SUPPLY, "torque_constant": TRUTH["kt"], "resistance": TRUTH["R"]}
    return Recording(
        t=trace.t, tau_cmd=trace.tau_cmd, q=trace.q, qd=trace.qd, duty=duty, meta=meta, source=f"<duty {seed}>"
    )


@pytest.mark.parametrize("seed", [pytest.param(1, marks=pytest.mark.slow), 2])
def test_clean_dc_motor_reads_no_missing_physics_and_splits_the_damping(seed, record_property):
    r = diagnose([_recording(seed)], effects=EFFECTS).report
    assert r["verdict"] == "no_missing_physics" and r["findings"] == []
    el = r["electrical"]
    # kt and R come from the metadata: the conversion is exact (the R fit is tested on independent data,
    # tests/sysid/diagnosis/test_independent_effects.py)
    assert el["fixed_from_metadata"] == {"kt": TRUTH["kt"], "R": TRUTH["R"]}
    assert el["torque_per_volt"] == pytest.approx(TRUTH["kt"] / TRUTH["R"], rel=1e-12)
    assert el["back_emf_damping"] == pytest.approx(TRUTH["kt"] ** 2 / TRUTH["R"], rel=1e-12)
    record_property("error_Dv_friction", abs(el["Dv_friction"] - TRUTH["Dv"]))
    record_property("error_Dc", abs(r["baseline"]["params"]["Dc"] - TRUTH["Dc"]))
    assert el["Dv_friction"] == pytest.approx(TRUTH["Dv"], abs=2e-5)  # measured 4.6e-6, 4.8e-6 N m s/rad (seeds 1, 2)
    assert r["baseline"]["params"]["Dc"] == pytest.approx(TRUTH["Dc"], rel=1.7e-3)  # measured rel 4.1e-4, 4.4e-4


@pytest.mark.slow
def test_dead_band_on_the_duty_is_found_in_newton_metres(record_property):
    width_volts = 0.4  # 0.033 duty, 0.04 N m at the shaft
    r = diagnose([_recording(3, width_volts)], effects=EFFECTS).report
    assert [f["effect"] for f in r["findings"]] == ["deadzone"], (r["verdict"], r["partial"])
    record_property("error_width", abs(r["findings"][0]["params"]["width"] - 0.1 * width_volts))
    assert r["findings"][0]["params"]["width"] == pytest.approx(0.1 * width_volts, abs=4e-4)  # measured 1.0e-4 N m
