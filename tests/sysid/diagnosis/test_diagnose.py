"""Diagnosis on recordings with concealed effects (the tool is never told what was simulated)."""

from __future__ import annotations

import json
import math

import pytest

from ballbot.cli import main
from sysid.diagnosis.selection import diagnose
from sysid.experiment.profiles import ChirpExperiment, RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.recording.csv_file import write_csv
from tribology import (
    Cogging,
    ComposedModel,
    CoulombAsymmetry,
    CoulombViscous,
    Deadzone,
    FrictionDrift,
    Latency,
    LuGre,
    SensorSpec,
    Stribeck,
)

NOM = {"J": 5.2e-4, "Dc": 0.09, "Dv": 0.006}
RAMP = RampExperiment(rate=0.08, peak=0.18, cycles=2)
SLOW_RAMP = RampExperiment(rate=0.04, peak=0.14, cycles=2)
CHIRP = ChirpExperiment(amplitude=0.22, f0=0.4, f1=5.0, duration=18.0)


class TimeVibration(CoulombViscous):
    """Not a candidate: an external 7 Hz torque disturbance (in time, not in wheel angle)."""

    name = "vibration"

    def step(self, p, v, q, tau, h, t=0.0, temp=25.0, xp=None):
        return super().step(p, v, q, tau + 0.02 * math.sin(2 * math.pi * 7.0 * t), h, t, temp, xp)


class ArcFriction(ComposedModel):
    """Extra friction 0.03 N m on the arc q mod 2pi in [1.0, 1.6) rad (simulated directly, not via the candidate)."""

    def __init__(self):
        super().__init__([])

    def dry_friction(self, p, v, q, t, temp, xp=None):
        bump = 0.03 if 1.0 <= q % (2 * math.pi) < 1.6 else 0.0
        return p["Dc"] + bump, p["Dc"] + bump


def concealed(model, extra, experiment, seed, noise=0.03):
    params = {**NOM, **extra}
    params = {k: v for k, v in params.items() if k in model.parameter_names()}
    rec = synthetic_recording(params, experiment, model=model, sensor=SensorSpec(qd_noise=noise), seed=seed)
    rec.meta = {"motor_model": "rs05"}  # conceal the truth
    return rec


CASES = {
    "clean_ramp": (CoulombViscous(), {}, RAMP, 0.04),
    "clean_chirp": (CoulombViscous(), {}, CHIRP, 0.02),
    "stribeck": (ComposedModel([Stribeck()]), {"Ds": 0.125, "ws": 0.6}, RAMP, 0.03),
    "asymmetry": (ComposedModel([CoulombAsymmetry()]), {"Dc_pos": 0.115, "Dc_neg": 0.095}, RAMP, 0.04),
    "cogging": (ComposedModel([Cogging()]), {"amplitude": 0.015, "harmonic": 8, "phase": -1.0}, SLOW_RAMP, 0.03),
    "latency": (ComposedModel([Latency()]), {"delay": 0.008}, CHIRP, 0.03),
    "deadzone": (ComposedModel([Deadzone()]), {"width": 0.025}, CHIRP, 0.03),
    "drift": (
        ComposedModel([FrictionDrift()]),
        {"Dc_rate": 0.0012},
        RampExperiment(rate=0.1, peak=0.2, cycles=3),
        0.03,
    ),
    "lugre": (ComposedModel([LuGre()]), {"sigma0": 4.0, "Fs": 0.12, "vs": 0.8}, RAMP, 0.03),
    "arc": (ArcFriction(), {}, SLOW_RAMP, 0.03),
    "outside": (TimeVibration(), {}, RAMP, 0.03),
    "one_way": (CoulombViscous(), {}, RampExperiment(rate=0.1, peak=0.2, directions="pos", rest=0.6), 0.03),
}
SEEDS = {name: 100 + i for i, name in enumerate(CASES)}  # fixed per case, whatever order the tests run in
_cache: dict = {}


def run(name):
    if name not in _cache:
        model, extra, exp, noise = CASES[name]
        _cache[name] = diagnose([concealed(model, extra, exp, seed=SEEDS[name], noise=noise)]).report
    return _cache[name]


# the nominal parameters once the effect is in, relative tolerances per case, 3.8-4.1x the measured (2026-12-25)
FINAL_TOL = {
    "stribeck": {"J": 4.5e-3, "Dv": 8.5e-5, "Dc": 1.9e-4},  # measured 1.19e-3, 2.18e-5, 4.84e-5
    "coulomb_asymmetry": {"J": 2e-3, "Dv": 8e-4},  # measured 5.19e-4, 1.98e-4 (Dc_pos, Dc_neg: their own test)
    "cogging": {"J": 3e-4, "Dv": 3.2e-4, "Dc": 8e-5},  # measured 7.67e-5, 8.25e-5, 2.09e-5
    "latency": {"J": 7.5e-4, "Dv": 5.5e-5, "Dc": 2.5e-4},  # measured 1.93e-4, 1.41e-5, 6.42e-5
    "deadzone": {"J": 8.5e-4, "Dv": 6.5e-5, "Dc": 1.5e-3},  # measured 2.18e-4, 1.66e-5, 3.68e-4
    "friction_drift": {"J": 6.5e-4, "Dv": 2e-4, "Dc": 2.8e-4},  # measured 1.72e-4, 5.3e-5, 7.14e-5
    "lugre": {"J": 7e-3, "Dv": 1.2e-3, "Dc": 8.5e-4},  # measured 1.78e-3, 2.93e-4, 2.22e-4
}


def finding(report, effect, record_property=None):
    hits = [f for f in report["findings"] if f["effect"] == effect]
    assert hits, f"expected {effect}, got {[f['effect'] for f in report['findings']]} ({report['verdict']})"
    assert report["findings"][0]["effect"] == effect, "the concealed effect must rank first"
    f = hits[0]
    assert f["heldout_nrmse_after"] < f["heldout_nrmse_before"]
    final = report["final_model"]["params"]  # the nominal parameters are recovered once the effect is in
    # (not for position_dependent_friction: a 12-knot profile only approximates a sharp arc of friction)
    for key, tol in FINAL_TOL.get(effect, {}).items():
        error = abs(final[key] / NOM[key] - 1.0)
        if record_property is not None:
            record_property(f"error_final_{key}_rel", error)
        assert error < tol, (key, final[key])
    return f["params"]


@pytest.mark.parametrize("name", [pytest.param("clean_ramp", marks=pytest.mark.slow), "clean_chirp"])
def test_clean_recording_has_no_finding(name):
    r = run(name)
    assert r["verdict"] == "no_missing_physics"
    assert r["findings"] == [] and r["partial"] == []
    assert r["baseline"]["model"] == "coulomb_viscous"
    assert set(r["baseline"]["params"]) == {"J", "Dc", "Dv"}


@pytest.mark.slow
def test_stribeck(record_property):
    p = finding(run("stribeck"), "stribeck", record_property)
    record_property("error_Ds", abs(p["Ds"] - 0.125))
    record_property("error_ws", abs(p["ws"] - 0.6))
    assert p["Ds"] == pytest.approx(0.125, rel=0.007)  # measured 0.124773 (rel 1.8e-3)
    assert p["ws"] == pytest.approx(0.6, rel=0.08)  # measured 0.61187 (rel 0.020)


@pytest.mark.slow
def test_coulomb_asymmetry(record_property):
    p = finding(run("asymmetry"), "coulomb_asymmetry", record_property)
    record_property("error_Dc_pos", abs(p["Dc_pos"] - 0.115))
    record_property("error_Dc_neg", abs(p["Dc_neg"] - 0.095))
    assert p["Dc_pos"] == pytest.approx(0.115, rel=1.5e-4)  # measured 0.1150045 (rel 3.9e-5)
    assert p["Dc_neg"] == pytest.approx(0.095, rel=8e-5)  # measured 0.0949980 (rel 2.1e-5)
    assert any(m["kind"] == "direction" for m in run("asymmetry")["mismatch"])


@pytest.mark.slow
def test_cogging(record_property):
    r = run("cogging")
    p = finding(r, "cogging", record_property)
    assert p["harmonic"] == 8
    record_property("error_amplitude", abs(p["amplitude"] - 0.015))
    record_property("error_phase", abs(p["phase"] + 1.0))
    assert p["amplitude"] == pytest.approx(0.015, rel=1.3e-3)  # measured 0.0149948 (rel 3.4e-4)
    assert p["phase"] == pytest.approx(-1.0, abs=2.5e-3)  # measured -0.99936
    periodic = [m for m in r["mismatch"] if m["kind"] == "position_periodic"]
    assert periodic and periodic[0]["harmonic"] == 8 and periodic[0]["q_range"] == [0.0, 2 * math.pi]


@pytest.mark.slow
def test_latency(record_property):
    p = finding(run("latency"), "latency", record_property)
    record_property("error_delay", abs(p["delay"] - 0.008))
    assert abs(p["delay"] - 0.008) < 5e-5  # measured 0.0079861 (1.4e-5 s)


@pytest.mark.slow
def test_deadzone(record_property):
    p = finding(run("deadzone"), "deadzone", record_property)
    record_property("error_width", abs(p["width"] - 0.025))
    assert abs(p["width"] - 0.025) < 1.2e-4  # measured 0.0250323 (3.2e-5 N m)


@pytest.mark.slow
def test_friction_drift(record_property):
    p = finding(run("drift"), "friction_drift", record_property)
    record_property("error_Dc_rate", abs(p["Dc_rate"] - 0.0012))
    assert p["Dc_rate"] == pytest.approx(0.0012, rel=2.5e-4)  # measured 0.00120008 (rel 6.7e-5)


@pytest.mark.slow
def test_lugre(record_property):
    p = finding(run("lugre"), "lugre", record_property)
    for key, truth in (("Fs", 0.12), ("vs", 0.8), ("sigma0", 4.0)):
        record_property(f"error_{key}", abs(p[key] - truth))
    assert p["Fs"] == pytest.approx(0.12, rel=0.035)  # measured 0.11884 (rel 9.7e-3)
    assert p["vs"] == pytest.approx(0.8, rel=0.12)  # measured 0.8260 (rel 0.033)
    assert p["sigma0"] == pytest.approx(4.0, rel=0.6)  # measured 4.680 (rel 0.17): the bristle stiffness is the weakest


@pytest.mark.slow
def test_position_dependent_friction_localized():
    r = run("arc")
    finding(r, "position_dependent_friction")
    arcs = [m["q_range"] for m in r["mismatch"] if m["kind"] == "position_arc"]
    assert any(lo < 1.6 and hi > 1.0 for lo, hi in arcs), arcs


@pytest.mark.slow
def test_effect_outside_the_candidates_is_unexplained_and_located(record_property):
    r = run("outside")
    assert r["verdict"] == "unexplained"
    assert r["findings"] == []
    peaks = [m["freq_hz"] for m in r["mismatch"] if m["kind"] == "frequency"]
    record_property("error_freq_hz", min((abs(f - 7.0) for f in peaks), default=float("inf")))
    # measured 6.836 Hz (0.164 Hz; the Welch bin is 0.49 Hz; 2026-12-25); tolerance 3.7x
    assert any(abs(f - 7.0) < 0.6 for f in peaks), peaks


def test_recording_that_cannot_decide_says_what_it_could_not_test():
    r = run("one_way")
    untested = {n["effect"]: n["reason"] for n in r["not_tested"]}
    assert "coulomb_asymmetry" in untested and "one direction" in untested["coulomb_asymmetry"]
    assert "coulomb_asymmetry" not in {t["effect"] for t in r["tested"]}  # not reported as absent
    assert r["verdict"] == "no_missing_physics"


def test_ramp_cannot_test_a_dead_band_or_cogging_without_coverage():
    """A short one-way ramp over less than a revolution: position effects are untestable, and said so."""
    rec = concealed(CoulombViscous(), {}, RampExperiment(rate=0.2, peak=0.12, directions="pos", rest=0.4), seed=9)
    r = diagnose([rec]).report
    untested = {n["effect"]: n["reason"] for n in r["not_tested"]}
    assert "cogging" in untested and "position coverage" in untested["cogging"]
    assert "position_dependent_friction" in untested


@pytest.mark.slow
def test_cli_report_plots_and_mujoco_confirmation(tmp_path, capsys):
    rec = concealed(*CASES["cogging"][:3], seed=7)
    csv = write_csv(tmp_path / "rec.csv", rec)
    code = main(
        [
            "diagnose",
            str(csv),
            "--json",
            str(tmp_path / "d.json"),
            "--plots",
            str(tmp_path / "p"),
            "--write-model",
            str(tmp_path / "improved.xml"),
        ]
    )
    assert code == 0
    r = json.loads((tmp_path / "d.json").read_text())
    for key in ("baseline", "verdict", "mismatch", "findings"):
        assert key in r
    f = r["findings"][0]
    for key in ("effect", "params", "heldout_nrmse_before", "heldout_nrmse_after", "evidence", "mjcf"):
        assert key in f
    mj = r["mujoco"]
    assert mj["written_effects"] == ["cogging"] and mj["confirmed"] is True
    assert mj["heldout_nrmse_improved"] < 0.5 * mj["heldout_nrmse_nominal"]
    assert "cogging" in (tmp_path / "improved.xml").read_text()
    for name in ("diagnose_residuals.png", "diagnose_spectrum.png", "diagnose_overlay.png"):
        assert (tmp_path / "p" / name).stat().st_size > 10_000
    assert "verdict: explained" in capsys.readouterr().out


def test_cli_bad_inputs_are_one_line(tmp_path, capsys):
    assert main(["diagnose", str(tmp_path / "missing.csv")]) == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    rec = concealed(CoulombViscous(), {}, RAMP, seed=1)
    csv = write_csv(tmp_path / "r.csv", rec)
    assert main(["diagnose", str(csv), "--fit", str(bad)]) == 2
    assert main(["diagnose", str(csv.with_name("r.csv")), "--holdout", "0.9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all("error" in line for line in err)
    assert "Traceback" not in "\n".join(err)
