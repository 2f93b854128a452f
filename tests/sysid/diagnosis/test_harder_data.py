"""Diagnosis on recordings from the independent generator: latency, timing offsets, dead band, coloured noise.

The generator shares no code with the fit (its own integrator, stick rule, noise and sampling), the
excitation is slow ramps followed by a chirp (so the time split must show both to each part), and the
seeds are fixed per case, whatever order the tests run in.
"""

from __future__ import annotations

import numpy as np
import pytest

from sysid.diagnosis.selection import diagnose
from sysid.experiment.independent import NoiseSpec, independent_recording, ramp_chirp

NOM = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006}
DURATION = 25.0  # [s]
# the effects that could absorb a delay or a dead band; the full vocabulary runs in scripts/diagnosis_families.py
COMMAND_PATH = ("latency", "deadzone", "stribeck", "coulomb_asymmetry")


def _recording(seed: int, truth: dict | None = None, opposing: bool = False, **options):
    tau = ramp_chirp(500.0, opposing=opposing, duration=DURATION, rng=np.random.default_rng(seed))
    rec = independent_recording({**NOM, **(truth or {})}, tau, seed=seed, **options)
    rec.meta = {"motor_model": "rs05"}  # conceal the truth
    return rec


def _only(report: dict) -> dict:
    effects = [f["effect"] for f in report["findings"]]
    assert report["verdict"] == "explained" and len(effects) == 1, (report["verdict"], effects, report["partial"])
    return report["findings"][0]


# two delays of the 10-50 ms family in the suite (the others: scripts/diagnosis_families.py)
@pytest.mark.slow
# tolerance per case, 3.8x and 4.1x the measured 5.3e-6 s (seed 11) and 9.8e-6 s (seed 13)
@pytest.mark.parametrize(("delay", "seed", "tol"), [(0.010, 11, 2e-5), (0.035, 13, 4e-5)], ids=["0.01-11", "0.035-13"])
def test_latency_found_within_40_us(delay, seed, tol, record_property):
    r = diagnose([_recording(seed, {"delay": delay})], effects=COMMAND_PATH).report
    f = _only(r)
    assert f["effect"] == "latency"
    record_property("error_delay", abs(f["params"]["delay"] - delay))
    assert abs(f["params"]["delay"] - delay) < tol
    assert f["heldout_nrmse_after"] < 0.5 * f["heldout_nrmse_before"]


# tolerance per case, 3.75x and 4x the measured 8.0e-6 s (seed 21) and 4.0e-6 s (seed 22)
@pytest.mark.parametrize(
    ("seed", "tol"), [pytest.param(21, 3e-5, id="21"), pytest.param(22, 1.6e-5, marks=pytest.mark.slow, id="22")]
)
def test_states_one_sample_ahead_are_a_timing_offset_not_friction(seed, tol, record_property):
    r = diagnose([_recording(seed, sample_offset=1)], effects=COMMAND_PATH).report
    f = _only(r)
    assert f["effect"] == "timing_offset"
    record_property("error_delay", abs(f["params"]["delay"] + 0.002))
    assert f["params"]["delay"] == pytest.approx(-0.002, abs=tol)  # one 2 ms sample
    assert f["params"]["samples"] == -1.0  # rounded to 0.01 sample
    assert "pairs each command with the reply it caused" in f["fix"]


@pytest.mark.slow
# tolerances per case: width 3.8x the measured 2.6e-5 N m (seed 31), 3.8x 9.3e-5 N m (seed 33);
# Dc 3.9x the measured 3.1e-5 N m, 3.7x 1.07e-4 N m
@pytest.mark.parametrize(
    ("width", "seed", "tol_width", "tol_Dc"),
    [(0.03, 31, 1e-4, 1.2e-4), (0.05, 33, 3.5e-4, 4e-4)],
    ids=["0.03-31", "0.05-33"],
)
def test_dead_band_found_not_absorbed_into_coulomb(width, seed, tol_width, tol_Dc, record_property):
    r = diagnose([_recording(seed, {"width": width}, opposing=True)], effects=COMMAND_PATH).report
    f = _only(r)
    assert f["effect"] == "deadzone"
    record_property("error_width", abs(f["params"]["width"] - width))
    record_property("error_Dc", abs(f["nominal_params"]["Dc"] - NOM["Dc"]))
    assert abs(f["params"]["width"] - width) < tol_width
    assert f["nominal_params"]["Dc"] == pytest.approx(NOM["Dc"], abs=tol_Dc)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("noise", "seed", "tol"),
    [  # tolerance per case, 3.4-4.1x the measured rel 2.1e-3, 1.7e-5, 5.5e-3, 1.46e-2 of the noise std
        (NoiseSpec("ar1", std=0.02, phi=0.2), 41, 8e-3),
        (NoiseSpec("ar1", std=0.02, phi=0.8), 43, 7e-5),
        (NoiseSpec("ma", std=0.02, m=4), 44, 0.022),
        (NoiseSpec("lowpass", std=0.02, cutoff_hz=60.0, order=2), 45, 0.05),
    ],
    ids=["ar1-0.2", "ar1-0.8", "ma-4", "butterworth-60Hz"],
)
def test_clean_recording_with_coloured_noise_has_no_finding(noise, seed, tol, record_property):
    r = diagnose([_recording(seed, noise=noise)]).report
    assert r["verdict"] == "no_missing_physics", (r["excess_variance"], [t["effect"] for t in r["tested"]])
    assert r["findings"] == [] and r["partial"] == []
    record_property("error_noise_qd_rel", abs(r["noise_qd"] / noise.std - 1.0))
    assert r["noise_qd"] == pytest.approx(noise.std, rel=tol)
    assert r["noise_model"]["kind"] != "white"  # the colour is stated


# tolerances 3-5x the measured errors: Ds 1.3e-4 N m, delay 2.3e-5 s; width 2.4e-4 N m, Dc_rate 4.4e-8 N m/s
PAIRS = {
    "stribeck+latency": ({"Ds": 0.125, "ws": 0.6, "delay": 0.015}, False, {"Ds": 5e-4, "delay": 1e-4}),
    "deadband+drift": ({"width": 0.04, "Dc_rate": 0.0008}, True, {"width": 1e-3, "Dc_rate": 1.5e-7}),
}
PAIR_EFFECTS = {
    "stribeck+latency": ("stribeck", "latency"),
    "deadband+drift": ("deadzone", "friction_drift"),
}


@pytest.mark.slow
@pytest.mark.parametrize(("name", "seed"), [("stribeck+latency", 51), ("deadband+drift", 52)])
def test_two_effects_both_found_neither_absorbs_the_other(name, seed, record_property):
    """The forward selection fits every candidate jointly with the first effect, so a masked one still enters."""
    truth, opposing, tolerance = PAIRS[name]
    report = diagnose([_recording(seed, truth, opposing=opposing)], effects=(*COMMAND_PATH, "friction_drift")).report
    found = {f["effect"]: f["params"] for f in report["findings"]}
    assert report["verdict"] == "explained" and set(found) == set(PAIR_EFFECTS[name]), (found, report["partial"])
    params = {k: v for p in found.values() for k, v in p.items()}
    for key, tol in tolerance.items():
        record_property(f"error_{key}", abs(params[key] - truth[key]))
        assert abs(params[key] - truth[key]) < tol, (key, params[key])
    alone = [t["heldout_nrmse"] for t in report["tested"] if t["effect"] in PAIR_EFFECTS[name]]
    assert report["final_model"]["heldout_nrmse"] < min(alone)
