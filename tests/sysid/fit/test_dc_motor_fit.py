"""Fitting voltage/duty-driven DC motors: two of kt, R, J fixed from the metadata, the rest recovered; bad input is
one line and exit 2 through ``ballbot fit``."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest

from ballbot.cli import main
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_voltage_recording
from sysid.fit.batch import fit_motor_recordings
from sysid.recording.csv_file import write_csv
from tribology import BenchSimulator, ComposedModel, DCMotor, SensorSpec
from tribology.errors import FitError

TRUTH = dict(J=2e-3, Dc=0.03, Dv=0.002, kt=0.3, R=3.0)  # 12 V gear motor at the output shaft; J*R/kt^2 = 62 ms
RATE = 250.0
SENSOR = SensorSpec(rate_hz=RATE, qd_noise=0.05)
KEYS = {"kt": "torque_constant", "R": "resistance", "J": "inertia"}


def duty_profile(rate: float) -> np.ndarray:
    """A slow ramp from rest (breakaway), duty steps while moving (transients, both directions), a ramp back."""
    up = RampExperiment(rate=0.05, peak=0.15, rest=0.0, directions="pos", lead=0.0).profile(rate)
    rest = np.zeros(int(round(0.8 * rate)))
    steps = [np.full(int(round(0.6 * rate)), d) for d in (0.3, 0.7, 0.95, 0.2, -0.3, -0.7, -0.95, -0.2)]
    return np.concatenate([rest, up[: up.size // 2], *steps, rest, -up, rest])


def recording(seed: int = 0, known=("kt", "R"), **meta):
    rec = synthetic_voltage_recording(TRUTH, duty_profile(RATE), 12.0, known=known, sensor=SENSOR, seed=seed)
    rec.meta.update(meta)
    return rec


# Relative-error tolerance per (known, seed) and fitted quantity ("emf": kt^2/R), about 4x the error measured on
# that case (2026-12-25, `pytest -n 0 tests/sysid/fit/test_dc_motor_fit.py -k two_known`; the fit is deterministic):
# kt+R  seed 0: J 5.1e-5, Dc 5.1e-4, Dv 2.6e-3; seed 1: J 7.2e-4, Dc 4.0e-4, Dv 9.9e-4; seed 2: J 8.4e-4, Dc 1.7e-3,
#       Dv 4.5e-4
# kt+J  seed 0: R 5.1e-5, Dc 5.6e-4, Dv 2.5e-3; seed 1: R 7.2e-4, Dc 1.1e-3, Dv 1.7e-3; seed 2: R 8.4e-4, Dc 2.5e-3,
#       Dv 1.3e-3 (emf as R)
# R+J   seed 0: kt 5.1e-5, Dc 5.6e-4, Dv 3.3e-3, emf 1.0e-4; seed 1: kt 7.2e-4, Dc 1.1e-3, Dv 9.1e-3, emf 1.4e-3;
#       seed 2: kt 8.4e-4, Dc 2.5e-3, Dv 1.1e-2, emf 1.7e-3
TOL_FREE = {
    ("kt+R", 0): {"J": 2e-4, "Dc": 2e-3, "Dv": 0.01},
    ("kt+R", 1): {"J": 3e-3, "Dc": 2e-3, "Dv": 4e-3},
    ("kt+R", 2): {"J": 3e-3, "Dc": 7e-3, "Dv": 2e-3},
    ("kt+J", 0): {"R": 2e-4, "Dc": 2e-3, "Dv": 0.01, "emf": 2e-4},
    ("kt+J", 1): {"R": 3e-3, "Dc": 5e-3, "Dv": 7e-3, "emf": 3e-3},
    ("kt+J", 2): {"R": 3e-3, "Dc": 0.01, "Dv": 5e-3, "emf": 3e-3},
    ("R+J", 0): {"kt": 2e-4, "Dc": 2e-3, "Dv": 0.01, "emf": 4e-4},
    ("R+J", 1): {"kt": 3e-3, "Dc": 5e-3, "Dv": 0.04, "emf": 6e-3},
    ("R+J", 2): {"kt": 3e-3, "Dc": 0.01, "Dv": 0.05, "emf": 7e-3},
}


@pytest.mark.parametrize("known", [("kt", "R"), ("kt", "J"), ("R", "J")], ids=lambda k: "+".join(k))
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fit_recovers_the_free_parameters_with_two_known(known, seed, record_property):
    results, report = fit_motor_recordings([recording(seed, known)], holdout_fraction=0.0)
    result = results["1"][0]
    assert result.model == "coulomb_viscous+dc_motor"
    for name in known:
        assert result.params[name].value == TRUTH[name] and result.params[name].std == 0.0
    free = [n for n in TRUTH if n not in known]
    errors = {n: abs(result.params[n].value / TRUTH[n] - 1.0) for n in free}
    e = report["electrical"]
    errors["emf"] = abs(e["back_emf_damping"] / (TRUTH["kt"] ** 2 / TRUTH["R"]) - 1.0)
    for n, err in errors.items():
        record_property(f"{n}_relative_error", err)
    tol = TOL_FREE["+".join(known), seed]
    if "emf" not in tol:  # kt and R both known: kt^2/R is computed from the metadata, exact
        assert errors.pop("emf") < 1e-12
    assert all(errors[n] <= tol[n] for n in errors), (errors, tol)
    assert e["fixed_from_metadata"] == {KEYS[n]: TRUTH[n] for n in known} and sorted(e["fitted"]) == sorted(free)


def test_ballbot_fit_on_a_duty_csv_reports_the_electrical_model(tmp_path, capsys, record_property):
    rec = recording(0)
    path = write_csv(tmp_path / "duty.csv", rec)
    assert "duty" in path.read_text().splitlines()[len(rec.meta) + 1]  # the duty column as recorded
    assert main(["fit", str(path), "--json", str(tmp_path / "fit.json")]) == 0
    out = capsys.readouterr().out
    assert "electrical: tau = kt/R*(V - kt*qd)" in out and "input duty" in out
    report = json.loads((tmp_path / "fit.json").read_text())
    assert (
        report["model"] == "coulomb_viscous+dc_motor" and report["provenance"]["parameters"]["model"] == report["model"]
    )
    assert report["electrical"]["input"] == "duty" and report["electrical"]["supply_voltage"] == 12.0
    b = report["breakaway"]["pos"]
    j_err, b_err = abs(report["params"]["J"]["value"] / TRUTH["J"] - 1.0), abs(b["tau"] / TRUTH["Dc"] - 1.0)
    record_property("J_relative_error", j_err)
    record_property("breakaway_relative_error", b_err)
    assert j_err < 2e-4  # measured 5.1e-5 on this case (2026-12-25); tolerance 4x
    # breakaway read off the voltage ramp, reported in N m (kt/R*V at rest)
    assert b_err < 0.15  # measured 0.044 on this case (2026-12-25); tolerance 3.4x
    assert b["voltage"] == pytest.approx(b["tau"] * 10.0)


def _loop_recording(rate: float, jitter: float, seed: int) -> dict:
    """A software loop at ``rate`` with period jitter: duty sent each iteration, the encoder count logged."""
    fine = duty_profile(1000.0)
    rng = np.random.default_rng(seed)
    periods = (1.0 + jitter * math.sqrt(3.0) * rng.uniform(-1.0, 1.0, int(fine.size / 1000.0 * rate))) / rate
    t = np.concatenate([[0.0], np.cumsum(periods)])
    t = t[t < fine.size / 1000.0 - 0.01]
    duty = fine[(t * 1000.0).astype(int)]
    sim = BenchSimulator(ComposedModel([DCMotor()]), TRUTH, sensor=SensorSpec(rate_hz=1000.0), substeps=5)
    q = np.empty(t.size)
    for k in range(t.size):
        q[k] = sim.q
        sim.command(12.0 * duty[k])
        if k + 1 < t.size:
            sim.advance(t[k + 1] - t[k])
    return {"t": t, "duty": duty, "counts": np.floor(q / (2 * math.pi / (48 * 30)))}


def test_ballbot_fit_on_encoder_counts_from_a_jittered_loop(tmp_path, capsys, record_property):
    """150 Hz, 20 % period jitter, 1440 counts/rev: J within 5 % (the 50 ms smoothing biases it by about +1.3 %)."""
    data = _loop_recording(150.0, 0.2, 0)
    path = tmp_path / "enc.csv"
    with open(path, "w") as f:
        f.write("# input: duty\n# supply_voltage: 12\n# torque_constant: 0.3\n# resistance: 3\n")
        f.write("# counts_per_rev: 48\n# gear_ratio: 30\nt,duty,counts\n")
        for k in range(data["t"].size):
            f.write(f"{data['t'][k]:.6f},{data['duty'][k]:.4f},{int(data['counts'][k])}\n")
    assert main(["fit", str(path), "--json", str(tmp_path / "fit.json")]) == 0
    err = capsys.readouterr().err
    assert "velocity derived from encoder counts" in err and "jitter std 20" in err
    report = json.loads((tmp_path / "fit.json").read_text())
    assert any("jitter std" in w for w in report["warnings"])
    # measured relative errors 1.34e-2, 2.8e-3, 6.8e-3 (2026-12-25); tolerances 3.7x, 3.5x, 3.7x
    for name, tol in (("J", 0.05), ("Dc", 0.01), ("Dv", 0.025)):
        err = abs(report["params"][name]["value"] / TRUTH[name] - 1.0)
        record_property(f"{name}_relative_error", err)
        assert err < tol, (name, err)


def test_one_known_value_is_not_enough():
    rec = recording(0, known=("kt",))
    with pytest.raises(FitError) as exc:
        fit_motor_recordings([rec])
    message = str(exc.value)
    assert "\n" not in message and "cannot separate" in message
    assert "resistance" in message and "inertia" in message and "known: torque_constant" in message


def _one_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if "warning" not in ln]
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return re.sub(r"\S*pytest-of-\S*", "PATH", lines[0])


@pytest.mark.parametrize(
    "case, needles",
    [
        ("duty_over_range", ("duty is 1.3", "sample 300 (file line", "[-1.05, 1.05]")),
        ("no_supply", ("input: duty needs metadata supply_voltage",)),
        ("unknown_input", ("metadata input is 'pwm'", "torque, duty, voltage")),
        ("one_known", ("cannot separate kt, R and J", "resistance [ohm]", "inertia [kg m^2]")),
        ("none_known", ("add two of torque_constant [N m/A], resistance [ohm], inertia [kg m^2]",)),
        ("voltage_over_supply", ("17.1 V", "beyond the supply_voltage 12 V")),
        ("duty_without_input", ("column duty but no metadata input: duty",)),
        ("bad_resistance", ("metadata resistance is -3", "positive number in ohm")),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, case, needles):
    rec = recording(0)
    meta = dict(rec.meta)
    if case == "duty_over_range":
        rec.duty[300] = 1.3
    elif case == "no_supply":
        del meta["supply_voltage"]
    elif case == "unknown_input":
        meta["input"] = "pwm"
    elif case == "one_known":
        del meta["resistance"]
    elif case == "none_known":
        del meta["resistance"], meta["torque_constant"]
    elif case == "voltage_over_supply":
        rec.duty, meta["input"] = None, "voltage"
        rec.tau_cmd = rec.tau_cmd * 1.5  # up to 17.1 V on a 12 V supply
    elif case == "duty_without_input":
        del meta["input"]
    elif case == "bad_resistance":
        meta["resistance"] = -3
    path = write_csv(tmp_path / "bad.csv", rec, meta=meta)
    rc = main(["fit", str(path)])
    line = _one_line(capsys.readouterr().err)
    assert rc == 2, line
    for needle in needles:
        assert needle in line, line


@pytest.mark.parametrize(
    "drop, needle",
    [("resistance", "cannot separate kt, R and J"), ("supply_voltage", "input: duty needs metadata supply_voltage")],
)
def test_diagnose_refuses_an_unusable_duty_recording_in_one_line(tmp_path, capsys, drop, needle):
    """The diagnosis converts volts to torque with kt/R: without what that needs it stops before any fit."""
    rec = recording(0)
    meta = {k: v for k, v in rec.meta.items() if k != drop}
    path = write_csv(tmp_path / "bad.csv", rec, meta=meta)
    rc = main(["diagnose", str(path)])
    line = _one_line(capsys.readouterr().err)
    assert rc == 2 and needle in line, line
