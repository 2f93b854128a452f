"""Diagnosis of emulated servo + pendulum logs: the concealed friction law is named, nothing is invented.

Each family is two trajectories (lift_and_drop, sin_sin) at two firmware gains (kp 8 and 32, one
noise seed each, different seeds per family) on the default pendulum, at a 250 Hz firmware rate
and 3 s per run so the file stays within a few minutes; the emulator's friction and motor are
away from the family's starting values. The no-effect and Stribeck families are screened against every
candidate, the others against the laws they could be taken for. scripts/servo_diagnosis_families.py runs
a wider family against every candidate.
"""

from __future__ import annotations

import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from model_gen.servo_replay import mujoco_replay
from sysid.diagnosis.servo import coverage, diagnose_servo, effective_samples, time_holdout_gap, untestable_reason
from sysid.experiment.servo import emulated_servo_log
from sysid.fit.servo import KNOT_MIN_SAMPLES, SERVO_EFFECTS, cogging_harmonics, knot_samples
from sysid.fit.servo_sim import servo_run
from sysid.provenance import sha256_file
from sysid.recording.bam_json import write_bam_json
from tribology import PositionDependentFriction
from tribology.rig import BenchRig

FRICTION = {"J": 0.004, "Dc": 0.08, "Dv": 0.02}  # kg m^2, N m, N m s/rad
MOTOR = {"kt": 1.3, "R": 2.4}  # N m/A, ohm
CONCEALED = {
    "stribeck": {"Ds": 0.2, "ws": 0.3},  # N m, rad/s
    "load_dependent_friction": {"Kl": 0.2},  # 1
    "backdrive_asymmetry": {"Db": 0.1},  # N m
    "latency": {"delay": 0.006},  # s, 1.5 firmware ticks
}
# friction with a state, or varying with the angle or the time: each screened against the candidates it could be
# taken for (the whole vocabulary on wider families: scripts/servo_diagnosis_families.py)
PROFILE = {f"dDc_{i}": 0.05 * math.sin(2.0 * math.pi * 2 * i / 12 + 0.5) for i in range(12)}  # N m
MORE_CONCEALED = {
    "lugre": ({"sigma0": 60.0, "Fs": 0.18, "vs": 0.35}, ("stribeck", "lugre", "coulomb_asymmetry")),
    "cogging": ({"amplitude": 0.05, "harmonic": 9.0, "phase": 0.7}, ("cogging", "position_dependent_friction")),
    "friction_drift": ({"Dc_rate": 0.012}, ("friction_drift", "load_dependent_friction", "coulomb_asymmetry")),
    "position_dependent_friction": (PROFILE, ("position_dependent_friction", "cogging", "backdrive_asymmetry")),
}
SEEDS = {
    None: (0, 1),
    "stribeck": (2, 3),
    "load_dependent_friction": (4, 5),
    "backdrive_asymmetry": (6, 7),
    "latency": (8, 9),
    "lugre": (10, 11),
    "cogging": (12, 13),
    "friction_drift": (14, 15),
    "position_dependent_friction": (16, 17),
}
# name: tolerance on the relative error (absolute [rad] for the phase), with the measured error and |estimate - truth|
# in ci95 half-widths: the tolerance about 4x the error measured on its family here (2026-12-25, one run each: the
# logs are seeded and the emulator reads no clock; `python3 -m pytest -n 0 <this file> -m slow`, record_property).
# Each truth lies inside its 95 % interval (sysid.fit.servo_covariance: quantisation by dwell plus a jackknife over
# 1 s blocks for these four-recording families), checked as such; the half-widths are 1.15 to 7.4 times the error
# measured on these cases (a 95 % half-width is about 2x the typical error; one case scatters), bounded at
# CI_WIDTH_OVER_TOLERANCE times the tolerance (10x the measured error): not absurdly wide.
TRUTH_TOLERANCE = {
    "Ds": 0.042,  # measured 1.05e-2, 0.13 half-widths
    "ws": 0.065,  # 1.64e-2, 0.18
    "Kl": 0.052,  # 1.31e-2, 0.37
    "Db": 0.064,  # 1.59e-2, 0.37
    "delay": 0.078,  # 1.95e-2, 0.62
    "sigma0": 0.096,  # 2.39e-2, 0.39
    "Fs": 0.24,  # 5.93e-2, 0.53
    "vs": 0.17,  # 4.24e-2, 0.30
    "amplitude": 0.044,  # 1.11e-2, 0.28
    "phase": 0.065,  # 0.0164 rad, 0.42
    "Dc_rate": 0.14,  # 3.40e-2, 0.87
}
CI_WIDTH_OVER_TOLERANCE = 2.5
REPORT_KEYS = {"verdict", "baseline", "findings", "candidates", "not_tested", "provenance", "holdout", "floor"}


def _family(effect: str | None, rig: BenchRig | None = None, trajectories=("lift_and_drop", "sin_sin")):
    values = CONCEALED[effect] if effect in CONCEALED else MORE_CONCEALED[effect][0] if effect else None
    effects = {effect: values} if effect else None
    kw = {"rig": rig} if rig else {}
    return [
        emulated_servo_log(
            "mx64",
            kp,
            tr,
            friction=FRICTION,
            motor=MOTOR,
            effects=effects,
            seed=seed,
            firmware_hz=250.0,
            duration=3.0,
            **kw,
        )
        for kp, seed in zip((8.0, 32.0), SEEDS[effect])
        for tr in trajectories
    ]


def check_against_truth(name: str, found: float, truth: float, ci95, record_property) -> None:
    """The finding's value within its tolerance of the truth (TRUTH_TOLERANCE), the truth inside its ci95, and the
    ci95's half-width at most CI_WIDTH_OVER_TOLERANCE times that tolerance."""
    tolerance = TRUTH_TOLERANCE[name]
    if name == "phase":  # rad, modulo a turn
        error, scale = abs(math.remainder(found - truth, 2.0 * math.pi)), 1.0
    else:
        error, scale = abs(found / truth - 1.0), abs(truth)
    lo, hi = ci95
    half = (hi - lo) / 2.0
    record_property(f"{name}_error", error)
    record_property(f"{name}_ci95_miss_half_widths", error * scale / half if half > 0.0 else math.inf)
    record_property(f"{name}_ci95_half_width_over_error", half / (error * scale) if error > 0.0 else math.inf)
    assert error < tolerance, (name, found, truth)
    assert 0.0 < half <= CI_WIDTH_OVER_TOLERANCE * tolerance * scale, (name, ci95)  # not absurdly wide
    assert error * scale < half, (name, found, truth, ci95)  # the truth inside the 95 % interval


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """``ballbot diagnose`` on the family without a concealed effect, written as BAM JSON files."""
    out = tmp_path_factory.mktemp("servo_diag")
    paths = [
        str(write_bam_json(out / f"mx64_{rec.meta['trajectory']}_kp{rec.meta['servo']['kp']:g}.json", rec, load))
        for rec, load in _family(None)
    ]
    report, model = out / "report.json", out / "rig.xml"
    code = main(["diagnose", *paths, "--json", str(report), "--write-model", str(model)])
    return code, paths, json.loads(report.read_text()), model


@pytest.fixture(scope="module")
def families():
    return {name: [rec for rec, _ in _family(name)] for name in CONCEALED}


# the stribeck family is screened against every candidate (LuGre shares its sliding curve); the others against
# the friction laws and command-path effects (the state, angle and time laws are screened in their own families)
COMMAND_AND_LOAD = (*CONCEALED, "deadzone", "coulomb_asymmetry")


@pytest.fixture(scope="module")
def reports(families):
    return {
        name: diagnose_servo(recs, effects=SERVO_EFFECTS if name == "stribeck" else COMMAND_AND_LOAD)
        for name, recs in families.items()
    }


def test_no_concealed_effect_is_no_missing_physics_from_the_command_line(cli_run, capsys, record_property):
    code, paths, r, _ = cli_run
    record_property("baseline_heldout_over_floor", r["baseline"]["heldout_mae_mrad"] / r["floor"]["mae_mrad"])
    record_property("Dc_relative_error", abs(r["baseline"]["params"]["Dc"] / FRICTION["Dc"] - 1.0))
    assert code == 0
    assert REPORT_KEYS <= set(r), REPORT_KEYS - set(r)
    assert r["verdict"] == "no_missing_physics" and r["findings"] == [] and r["partial"] == []
    assert r["warnings"] == []  # emulated logs in SI units of a plausible motor, with a torque-off phase
    assert {c["effect"] for c in r["candidates"]} == set(SERVO_EFFECTS)
    assert not any(c["accepted"] for c in r["candidates"])
    assert r["holdout"] == {"by": "kp", "value": "8", "recordings": r["holdout"]["recordings"]}
    assert len(r["holdout"]["recordings"]) == 2 and all("kp8" in p for p in r["holdout"]["recordings"])
    assert r["baseline"]["heldout_mae_mrad"] < 1.5 * r["floor"]["mae_mrad"]
    assert r["baseline"]["params"]["Dc"] == pytest.approx(FRICTION["Dc"], rel=0.009)  # measured 2.2e-3 (2026-12-25); 4x
    hashes = {i["path"]: i["sha256"] for i in r["provenance"]["inputs"]}
    assert hashes == {p: sha256_file(p) for p in paths}
    assert r["provenance"]["parameters"]["holdout_by"] == "kp" and r["provenance"]["version"]


def test_the_held_out_recordings_replay_in_mujoco_as_in_the_reference_simulator(cli_run, record_property):
    _, _, r, model = cli_run
    mj = r["mujoco_replay"]
    record_property("mujoco_heldout_mae_mrad", mj["baseline"]["heldout_mae_mrad_mujoco"])
    record_property("reference_heldout_mae_mrad", mj["baseline"]["heldout_mae_mrad_reference"])
    record_property("floor_mae_mrad", r["floor"]["mae_mrad"])
    assert mj["recordings"] == r["holdout"]["recordings"] and mj["model_path"] == str(model)
    base = mj["baseline"]
    assert base["heldout_mae_mrad_reference"] == pytest.approx(r["baseline"]["heldout_mae_mrad"], rel=1e-6)
    # measured 0.414 mrad, 0.031 over the floor 0.383 (reference simulator 0.392; 2026-12-25): floor + 0.12, 3.9x
    assert base["heldout_mae_mrad_mujoco"] < r["floor"]["mae_mrad"] + 0.12, base
    spec = mujoco.MjSpec.from_file(str(model))
    assert spec.actuator("wheel_0_motor").gaintype == mujoco.mjtGain.mjGAIN_DCMOTOR


@pytest.mark.slow
@pytest.mark.parametrize("effect", list(CONCEALED))
def test_the_concealed_effect_is_named_first_with_its_value(reports, effect, record_property):
    r = reports[effect]
    record_property("final_heldout_over_floor", r["final_model"]["heldout_mae_mrad"] / r["floor"]["mae_mrad"])
    assert r["verdict"] == "explained", [(c["effect"], c["reason"]) for c in r["candidates"]]
    first = r["findings"][0]
    assert first["effect"] == effect, [f["effect"] for f in r["findings"]]
    assert first["heldout_mae_mrad_after"] < 0.85 * first["heldout_mae_mrad_before"]
    for name, truth in CONCEALED[effect].items():
        check_against_truth(name, first["params"][name], truth, first["ci95"][name], record_property)
    table = {c["effect"]: c for c in r["candidates"]}
    assert set(CONCEALED) <= set(table)  # the held-out MAE of every candidate against the baseline
    assert table[effect]["heldout_mae_mrad"] == min(c["heldout_mae_mrad"] for c in r["candidates"])
    assert r["final_model"]["heldout_mae_mrad"] < 1.5 * r["floor"]["mae_mrad"]


@pytest.fixture(scope="module")
def more_families():
    return {name: [rec for rec, _ in _family(name)] for name in MORE_CONCEALED}


@pytest.fixture(scope="module")
def more_reports(more_families):
    return {name: diagnose_servo(recs, effects=MORE_CONCEALED[name][1]) for name, recs in more_families.items()}


@pytest.mark.slow
@pytest.mark.parametrize("effect", list(MORE_CONCEALED))
def test_friction_with_a_state_an_angle_or_a_time_course_is_named_with_its_values(
    more_reports, more_families, effect, record_property
):
    r = more_reports[effect]
    record_property("final_heldout_over_floor", r["final_model"]["heldout_mae_mrad"] / r["floor"]["mae_mrad"])
    assert r["verdict"] == "explained", [(c["effect"], c["reason"]) for c in r["candidates"]]
    first, truth = r["findings"][0], MORE_CONCEALED[effect][0]
    assert first["effect"] == effect, [f["effect"] for f in r["findings"]]
    assert first["heldout_mae_mrad_after"] < 0.5 * first["heldout_mae_mrad_before"]
    assert r["final_model"]["heldout_mae_mrad"] < 1.5 * r["floor"]["mae_mrad"]
    found = first["params"]
    if effect == "position_dependent_friction":  # the knots the swing reaches, up to a constant (one is held at 0)
        reached = knot_samples(PositionDependentFriction(), more_families[effect]) >= KNOT_MIN_SAMPLES
        keys = [f"dDc_{i}" for i in range(12) if reached[i]]
        assert 4 <= len(keys) < 12 and [k for k in found if found[k] == 0.0 and k in keys]
        diff = [found[k] - truth[k] for k in keys]
        spread = np.std(diff) / np.std([truth[k] for k in keys])
        record_property("profile_spread_relative", spread)
        assert spread < 0.2, (found, truth)  # measured 0.052 over 8 knots reached (2026-12-25); tolerance 3.9x
        return
    for name, value in truth.items():
        if name == "harmonic":  # an integer the fit picks, not a fitted value
            assert found[name] == value
        else:
            check_against_truth(name, found[name], value, first["ci95"][name], record_property)


@pytest.mark.slow
@pytest.mark.parametrize("effect", ["lugre", "cogging"])
def test_native_friction_findings_replay_in_mujoco(more_families, more_reports, effect):
    """LuGre and cogging are the dcmotor's own elements: the MuJoCo rig with them beats the baseline's."""
    replay = mujoco_replay(more_families[effect], more_reports[effect])
    final, base = replay["final"], replay["baseline"]
    assert final["mjcf_model"] == f"coulomb_viscous+dc_motor+{effect}" and final["not_native"] == []
    assert final["heldout_mae_mrad_mujoco"] < 0.5 * base["heldout_mae_mrad_mujoco"], replay


@pytest.mark.slow
def test_a_latency_finding_replays_in_mujoco_as_the_actuator_delay(families, reports, record_property):
    """The delay is native (actuator delay on the voltage-input dcmotor): MuJoCo tracks the reference with it."""
    replay = mujoco_replay(families["latency"], reports["latency"])
    final, floor = replay["final"], reports["latency"]["floor"]["mae_mrad"]
    record_property("mujoco_heldout_mae_mrad", final["heldout_mae_mrad_mujoco"])
    assert final["mjcf_model"] == "coulomb_viscous+dc_motor+latency" and final["not_native"] == []
    # measured 0.482 mrad, 0.098 over the floor 0.383 (2026-12-25): floor + 0.3 (3.1x; 1.5x the floor was 2x); the
    # baseline's 1.93 mrad stays above the explained limit (1.5x the floor)
    assert final["heldout_mae_mrad_mujoco"] < floor + 0.3, replay
    assert replay["baseline"]["heldout_mae_mrad_mujoco"] > 1.5 * floor, replay


def test_a_free_wheel_cannot_test_the_load_laws_and_a_hold_cannot_test_stribeck():
    wheel = [rec for rec, _ in _family(None, rig=BenchRig(), trajectories=("sin_sin",))]
    cov = coverage(wheel, [servo_run(r) for r in wheel])
    assert not cov["gravity_load"]
    for name in ("load_dependent_friction", "backdrive_asymmetry"):
        assert "free wheel" in untestable_reason(name, cov)
    assert untestable_reason("stribeck", cov) == ""
    held = [rec for rec, _ in _family(None, trajectories=("lift_and_drop",))]
    cov = coverage(held, [servo_run(r) for r in held])
    assert "reverses only" in untestable_reason("stribeck", cov)


def test_a_recording_without_motion_cannot_test_cogging_or_the_knots():
    rec = _family(None, trajectories=("sin_sin",))[0][0]
    still = dataclasses.replace(rec, q=np.full(rec.n, 0.3), qd=np.zeros(rec.n))
    assert cogging_harmonics([still]) == []
    cov = coverage([still], [servo_run(still)])
    assert cov["cogging_harmonics"] == [] and cov["friction_knots_reached"] == 0
    for name in ("cogging", "position_dependent_friction", "friction_drift"):
        assert untestable_reason(name, cov), name


def test_effective_samples_shrink_for_a_smooth_residual(record_property):
    rng = np.random.default_rng(0)
    white = rng.normal(size=4000)
    smooth = np.convolve(white, np.ones(50) / 50, mode="same")
    record_property("white_effective_samples", effective_samples(white))
    record_property("smooth_effective_samples", effective_samples(smooth))
    # white: n exactly on this seed (its lag-1 autocorrelation is negative); 5 %, 3x the estimator's scatter 1/sqrt(n).
    # A 50-sample moving average has an integrated autocorrelation time of 50: measured 69.9 against n/50 = 80 (-12.7 %,
    # the sum stops at the first zero of the estimated autocorrelation); tolerance 4x
    assert effective_samples(white) == pytest.approx(white.size, rel=0.05)
    assert effective_samples(smooth) == pytest.approx(white.size / 50, rel=0.5)


def test_bad_servo_diagnosis_input_is_one_line_exit_2(one_line_error, cli_run, tmp_path):
    _, paths, _, _ = cli_run
    same_kp = [p for p in paths if "kp32" in p]
    cases = [
        (["diagnose", *same_kp, "--holdout-by", "kp"], "needs recordings at two or more kp values"),
        (["diagnose", *paths, "--holdout-value", "8"], "--holdout-value needs --holdout-by"),
        (["diagnose", *paths, "--holdout-by", "kp", "--holdout-value", "16"], "--holdout-value 16 is not among"),
        (["diagnose", *paths, "--fit", str(tmp_path / "fit.json")], "--fit does not apply to servo logs"),
        (["diagnose", paths[0], "data/recordings/ramp_synthetic_a.csv"], "mix servo logs"),
        (["diagnose", "data/recordings/ramp_synthetic_a.csv", "--holdout-by", "kp"], "apply to servo logs"),
        (["diagnose", str(tmp_path / "missing.json")], "no such file"),
    ]
    for argv, needle in cases:
        assert needle in one_line_error(argv), argv


def test_a_log_too_short_for_the_time_hold_out_is_refused_with_the_length_it_needs(one_line_error, tmp_path):
    """One clean lift_and_drop log of 3 s: the last 30 % is the free swing the first 70 % barely holds (the torque
    goes off at 2 s), so a held-out score would measure an extrapolation, not missing physics (it was
    `unexplained`, 58.5 mrad against a floor of 0.38; at 3.6 s, 102 free-swing samples to train on and 215 held
    out, still 1.12 mrad): one line, exit 2, naming the length that would do; from 5 s on the log is diagnosed."""
    rec, load = emulated_servo_log("mx64", 32.0, "lift_and_drop", duration=3.0)
    path = write_bam_json(tmp_path / "short.json", rec, load)
    message = one_line_error(["diagnose", str(path)])
    assert "holds 178 torque-off (free swing) samples but the first 70% only 20 (need as many" in message, message
    assert "record at least 5.1 s per run" in message, message
    runs = {d: emulated_servo_log("mx64", 32.0, "lift_and_drop", duration=d)[0] for d in (3.6, 5.0)}
    assert "holds 215 torque-off (free swing) samples but the first 70% only 102" in time_holdout_gap([runs[3.6]], 0.3)
    assert time_holdout_gap([runs[5.0]], 0.3) == ""
    assert time_holdout_gap([emulated_servo_log("mx64", 32.0, "sin_sin", duration=3.0)[0]], 0.3) == ""
