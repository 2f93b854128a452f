"""The units sanity layer: implausible data ends in one line naming column, sample and cause (exit 2), never a
wrong answer with exit 0; what is only suspicious reaches the report's warnings. Each class over several cases."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ballbot.cli import main
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.recording.base import Recording
from sysid.recording.csv_file import read_csv, write_csv
from tribology import SensorSpec

TRUTH = {"J": 6.0e-4, "Dc": 0.10, "Dv": 0.005}


@pytest.fixture(scope="module")
def clean() -> Recording:
    return synthetic_recording(
        TRUTH, RampExperiment(rate=0.1, peak=0.2, cycles=2), sensor=SensorSpec(qd_noise=0.02), seed=11
    )


def _variant(rec: Recording, **arrays) -> Recording:
    out = rec.slice(0, rec.n)
    for name, value in arrays.items():
        setattr(out, name, np.asarray(value, dtype=float))
    return out


def _fit(tmp_path, rec: Recording, capsys, meta: dict | None = None, name: str = "r.csv"):
    path = write_csv(tmp_path / name, rec, meta=meta)
    rc = main(["fit", str(path), "--json", str(tmp_path / "fit.json")])
    out = capsys.readouterr()
    return rc, out.err.strip(), tmp_path / "fit.json"


def _one_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1 and "Traceback" not in err and "internal error" not in err, err
    return lines[0]


@pytest.mark.parametrize("magnitude", [1e308, 1e200, 1e20, 1e6, 300.0])
def test_a_velocity_spike_is_named_with_its_sample(tmp_path, capsys, clean, magnitude):
    k = clean.n // 2
    qd = clean.qd.copy()
    qd[k] = magnitude
    rc, err, _ = _fit(tmp_path, _variant(clean, qd=qd), capsys)
    line = _one_line(err)
    assert rc == 2 and "qd" in line and f"sample {k} " in line and "corrupt" in line, line


def test_degrees_in_both_angle_columns_are_refused(tmp_path, capsys, clean):
    rec = _variant(clean, q=np.degrees(clean.q), qd=np.degrees(clean.qd))
    rc, err, _ = _fit(tmp_path, rec, capsys)
    line = _one_line(err)
    assert rc == 2 and "deg/s" in line


@pytest.mark.parametrize("where", ["last", "middle", "pause"])
def test_a_hole_in_the_time_base_splits_the_recording(tmp_path, capsys, clean, where, record_property):
    """A corrupt stamp, a 1000 s hole or a 2 s pause: the pieces are fitted jointly, the split is reported."""
    t = clean.t.copy()
    if where == "last":
        t[-1] = 1e308
    else:
        t[clean.n // 2 :] += 1000.0 if where == "middle" else 2.0
    rc, err, fit = _fit(tmp_path, _variant(clean, t=t), capsys)
    report = json.loads(fit.read_text())
    assert rc == 0 and any("time hole" in w for w in report["warnings"]) and "split" in err
    for name in ("Dc", "J"):
        record_property(f"{name}_relative_error", abs(report["params"][name]["value"] / TRUTH[name] - 1.0))
    # measured 1.46e-5 (Dc) and 4.96e-5 (J) relative in all three cases (2026-12-25); tolerances 4.1x, 4.0x
    assert report["params"]["Dc"]["value"] == pytest.approx(TRUTH["Dc"], rel=6e-5)
    assert report["params"]["J"]["value"] == pytest.approx(TRUTH["J"], rel=2e-4)
    assert all(np.isfinite(report["params"][k]["ci95"]).all() for k in ("J", "Dc", "Dv"))


def test_a_recording_built_in_code_with_a_hole_is_refused(clean):
    from tribology.errors import RecordingError

    t = clean.t.copy()
    t[clean.n // 2 :] += 1000.0
    with pytest.raises(RecordingError, match="time jumps by 1000"):
        _variant(clean, t=t).validate()


@pytest.mark.parametrize("value", [1e308, 1e7])
def test_a_corrupt_angle_is_refused(tmp_path, capsys, clean, value):
    q = clean.q.copy()
    q[clean.n // 3] = value
    rc, err, _ = _fit(tmp_path, _variant(clean, q=q), capsys)
    line = _one_line(err)
    assert rc == 2 and "|q|" in line and "corrupt" in line


@pytest.mark.parametrize(
    "meta, word",
    [
        ({"motor_model": "rs99"}, "not a known motor model"),
        ({"motor_model": 5}, "motor_model"),
        ({"qd_range": "fast"}, "qd_range"),
        ({"tau_range": -3}, "tau_range"),
    ],
)
def test_bad_metadata_is_named(tmp_path, capsys, clean, meta, word):
    rc, err, _ = _fit(tmp_path, clean, capsys, meta={**clean.meta, **meta})
    line = _one_line(err)
    assert rc == 2 and word in line


def test_an_unknown_motor_with_its_ranges_is_accepted(tmp_path, capsys, clean, record_property):
    meta = {**clean.meta, "motor_model": "custom", "qd_range": 60.0, "tau_range": 8.0}
    rc, err, fit = _fit(tmp_path, clean, capsys, meta=meta)
    assert rc == 0, err
    dc = json.loads(fit.read_text())["params"]["Dc"]["value"]
    record_property("Dc_relative_error", abs(dc / TRUTH["Dc"] - 1.0))
    assert dc == pytest.approx(TRUTH["Dc"], rel=6e-5)  # measured 1.46e-5 (2026-12-25); 4.1x


def test_a_temperature_in_kelvin_is_refused(tmp_path, capsys, clean):
    rec = _variant(clean, temp_c=np.full(clean.n, 300.0))
    rc, err, _ = _fit(tmp_path, rec, capsys)
    assert rc == 2 and "temp_c" in _one_line(err)


def test_a_byte_order_mark_changes_nothing(tmp_path, clean):
    plain = write_csv(tmp_path / "plain.csv", clean)
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + plain.read_bytes())
    a, b = read_csv(plain)[0], read_csv(bom)[0]
    assert a.meta == b.meta and a.motor_model == b.motor_model and np.array_equal(a.qd, b.qd)


def test_messages_name_the_file_line(tmp_path, clean):
    path = write_csv(tmp_path / "r.csv", clean)
    lines = path.read_text().splitlines()
    header = sum(1 for ln in lines if ln.startswith("#"))
    k = 1234
    rec = read_csv(path)[0]
    assert rec.sample_name(k) == f"sample {k} (file line {header + 2 + k})"  # after the metadata and the header


@pytest.mark.parametrize("jitter", [0.3, 0.5])
def test_jittered_time_stamps_are_reported_not_refused(tmp_path, capsys, clean, jitter):
    rng = np.random.default_rng(int(jitter * 10))
    dt = np.diff(clean.t)
    t = np.concatenate([[clean.t[0]], clean.t[0] + np.cumsum(dt * (1 + jitter * rng.uniform(-1, 1, dt.size)))])
    rc, err, fit = _fit(tmp_path, _variant(clean, t=t), capsys)
    assert rc == 0
    warnings = json.loads(fit.read_text())["warnings"]
    assert any("jittered" in w for w in warnings) and "jittered" in err


def test_a_short_gap_is_a_warning(tmp_path, capsys, clean):
    t = clean.t.copy()
    t[clean.n // 2 :] += 20 * clean.dt
    rc, err, fit = _fit(tmp_path, _variant(clean, t=t), capsys)
    assert rc == 0
    assert any("time gap" in w for w in json.loads(fit.read_text())["warnings"]) and "time gap" in err


def test_implausible_fitted_values_are_warned(tmp_path, capsys):
    heavy = synthetic_recording(
        {"J": 0.2, "Dc": 0.1, "Dv": 0.005}, RampExperiment(rate=0.5, peak=1.0, cycles=2), seed=2
    )
    rc, err, fit = _fit(tmp_path, heavy, capsys)
    assert rc == 0
    warnings = json.loads(fit.read_text())["warnings"]
    assert any("fitted J" in w and "plausible" in w for w in warnings) and "plausible" in err


def test_a_clean_recording_has_no_warnings(tmp_path, capsys, clean):
    rc, err, fit = _fit(tmp_path, clean, capsys)
    assert rc == 0 and json.loads(fit.read_text())["warnings"] == [] and "warning" not in err


def test_solver_failure_is_exit_3_with_what_to_try(tmp_path, capsys, clean, monkeypatch):
    from sysid.fit import problem

    real = problem.OutputErrorProblem.solve

    def failing(self, start, *a, **kw):  # Ipopt gives up far from the optimum
        values, info = real(self, start, *a, **kw)
        return {**values, "Dc": 1.5 * values["Dc"]}, {**info, "status": "Maximum_Iterations_Exceeded", "success": False}

    monkeypatch.setattr(problem.OutputErrorProblem, "solve", failing)
    rc, err, fit = _fit(tmp_path, clean, capsys)
    line = _one_line(err)
    assert rc == 3 and "did not converge" in line and "try:" in line and not fit.exists()


def test_non_finite_intervals_are_a_solver_error(tmp_path, capsys, clean, monkeypatch):
    from sysid.fit import problem

    monkeypatch.setattr(problem.OutputErrorProblem, "covariance", lambda self, v: (np.full((3, 3), math.nan), 0.1))
    rc, err, fit = _fit(tmp_path, clean, capsys)
    assert rc == 3 and "NaN intervals" in _one_line(err) and not fit.exists()


def test_fitting_a_cut_off_mcap_says_so_in_the_output_and_the_report(tmp_path, capsys):
    from sysid.experiment.runner import run_emulated_experiment

    path = run_emulated_experiment(
        tmp_path / "full.mcap", emulate_params=TRUTH, experiment=RampExperiment(rate=0.4, peak=0.2, rest=0.3, lead=0.2)
    )
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: int(len(data) * 0.9)])  # what a killed logger leaves behind
    rc = main(["fit", str(cut), "--json", str(tmp_path / "fit.json")])
    err = capsys.readouterr().err
    warnings = json.loads((tmp_path / "fit.json").read_text())["warnings"]
    assert rc == 0 and any("truncated" in w for w in warnings) and "truncated" in err
    rc = main(["fit", str(path), "--json", str(tmp_path / "full.json")])
    assert rc == 0 and not any("truncated" in w for w in json.loads((tmp_path / "full.json").read_text())["warnings"])


def _fast_spin(peak: float) -> Recording:
    """2 s at 500 Hz: the wheel spins up to ``peak`` rad/s and back; the reply clamps qd at the rs05's 50 rad/s."""
    t = np.arange(0.0, 2.0, 0.002)
    v = peak * np.sin(np.pi * t / 2.0) ** 4
    q = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(t))])
    return Recording(t=t, tau_cmd=np.full(t.size, 0.5), q=q, qd=np.clip(v, -50.0, 50.0), meta={"motor_model": "rs05"})


def test_q_may_outrun_a_saturated_qd(clean):
    rec = _fast_spin(160.0)
    assert np.max(np.abs(np.diff(rec.q))) > 2 * 50.0 * 0.002 + 0.05  # the angle steps beyond what qd allows
    warnings = rec.validate()
    assert any("saturated" in w for w in warnings)


@pytest.mark.parametrize("jump", [0.5, 3.0, -20.0])
def test_an_angle_jump_is_named(tmp_path, capsys, clean, jump):
    q = clean.q.copy()
    k = clean.n // 4
    q[k:] += jump
    rc, err, _ = _fit(tmp_path, _variant(clean, q=q), capsys)
    line = _one_line(err)
    assert rc == 2 and "q jumps" in line and f"sample {k} " in line


def test_an_optimum_ipopt_cannot_polish_is_accepted_as_settled(tmp_path, capsys, record_property):
    """Non-smooth stick friction can keep Ipopt below its tolerance at the optimum (a short recording here)."""
    rec = synthetic_recording(TRUTH, RampExperiment(rate=1.0, peak=0.2, rest=0.2, lead=0.1, cycles=1), seed=1)
    rc, err, fit = _fit(tmp_path, rec.slice(0, 600), capsys)
    report = json.loads(fit.read_text())
    assert rc == 0 and report["solver"]["status"].startswith("settled (Maximum_Iterations_Exceeded")
    # measured 2.8e-4, 7.4e-4, 1.9e-3 relative (2026-12-25); tolerances 4.2x, 4.1x, 4.1x
    for name, rel in (("J", 1.2e-3), ("Dc", 3e-3), ("Dv", 8e-3)):
        record_property(f"{name}_relative_error", abs(report["params"][name]["value"] / TRUTH[name] - 1.0))
        assert report["params"][name]["value"] == pytest.approx(TRUTH[name], rel=rel)


def test_pieces_name_their_samples_as_in_the_file(tmp_path, capsys, clean):
    k = clean.n // 2
    t, q = clean.t.copy(), clean.q.copy()
    t[k:] += 2.0  # a pause: the loader splits here
    q[k + 1000 :] += 3.0  # and a corrupt jump in the second piece
    rc, err, _ = _fit(tmp_path, _variant(clean, t=t, q=q), capsys)
    line = _one_line(err.splitlines()[-1])
    assert rc == 2 and f"sample {k + 1000} (file line" in line and "piece 2 of 2" in line, line


@pytest.mark.parametrize("ending", [",", ",,"])
def test_trailing_commas_change_nothing(tmp_path, capsys, clean, ending):
    path = write_csv(tmp_path / "r.csv", clean)
    path.write_text("\n".join(ln if ln.startswith("#") else ln + ending for ln in path.read_text().splitlines()))
    rec = read_csv(path)[0]
    assert np.array_equal(rec.qd, read_csv(write_csv(tmp_path / "p.csv", clean))[0].qd)
