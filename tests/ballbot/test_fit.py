"""`ballbot fit`: table, JSON report with params/CI/units, breakaway, metrics, provenance, plots."""

from __future__ import annotations

import json

import pytest

from ballbot.cli import main
from sysid.fit.report import read_report
from sysid.provenance import sha256_file
from sysid.recording.csv_file import write_csv
from tests.conftest import TRUTH

# relative error tolerances, 4.0x the measured 1.77e-4 (J), 5.05e-5 (Dc), 1.25e-4 (Dv) on this recording (2026-12-25)
VALUE_TOL = {"J": 7e-4, "Dc": 2e-4, "Dv": 5e-4}


@pytest.fixture(scope="module")
def fitted(tmp_path_factory, ramp_recording):
    d = tmp_path_factory.mktemp("fit")
    csv = write_csv(d / "ramp.csv", ramp_recording)
    code = main(["fit", str(csv), "--json", str(d / "fit.json"), "--plots", str(d / "plots")])
    assert code == 0
    return d, csv


def test_report_contents(fitted, record_property):
    d, csv = fitted
    report = json.loads((d / "fit.json").read_text())
    assert report["schema"] == "ballbot-sysid/fit/1"
    for name, units in (("J", "kg m^2"), ("Dc", "N m"), ("Dv", "N m s/rad")):
        p = report["params"][name]
        record_property(f"{name}_rel_error", abs(p["value"] / TRUTH[name] - 1.0))
        record_property(f"{name}_ci95_width_rel", (p["ci95"][1] - p["ci95"][0]) / TRUTH[name])
        assert p["units"] == units
        assert p["ci95"][0] <= TRUTH[name] <= p["ci95"][1]  # the interval covers the truth
        # and is informative: half-width within the value tolerance (measured widths 9.6e-4, 2.1e-4, 3.7e-4 rel)
        assert p["ci95"][1] - p["ci95"][0] < 2 * VALUE_TOL[name] * TRUTH[name]
        assert abs(p["value"] - TRUTH[name]) / TRUTH[name] < VALUE_TOL[name]
    br = report["breakaway"]
    for side in ("pos", "neg"):
        record_property(f"breakaway_{side}_rel_error", abs(br[side]["tau"] / TRUTH["Dc"] - 1.0))
    # measured rel 5.29e-3 (pos), 5.03e-3 (neg) (2026-12-25); tolerance 3.8x, 4.0x
    assert br["pos"]["tau"] == pytest.approx(TRUTH["Dc"], rel=0.02)
    assert br["neg"]["tau"] == pytest.approx(TRUTH["Dc"], rel=0.02)
    assert br["pos"]["n_events"] == 2 and br["neg"]["n_events"] == 2
    ho = report["metrics"]["heldout"]
    record_property("heldout_nrmse", ho["nrmse"])  # measured 5.33e-3 (2026-12-25); tolerance 3.75x
    assert 0 < ho["nrmse"] < 0.02 and ho["fit_percent"] == pytest.approx(100 * (1 - ho["nrmse"]))
    assert report["metrics"]["whiteness"]["white"] is True
    prov = report["provenance"]
    assert prov["inputs"][0]["sha256"] == sha256_file(csv)
    assert prov["tool"] == "ballbot-sysid" and prov["version"] and prov["time"]


def test_plots_written(fitted):
    d, _ = fitted
    for name in ("velocity", "residual", "friction_curve"):
        path = d / "plots" / f"fit_motor1_{name}.png"
        assert path.exists() and path.stat().st_size > 10_000


def test_read_report_checks_fields(fitted, tmp_path):
    d, _ = fitted
    report = read_report(d / "fit.json")
    assert report["sha256"] == sha256_file(d / "fit.json")
    bad = json.loads((d / "fit.json").read_text())
    del bad["params"]["Dv"]["value"]
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    from tribology.errors import ReportError

    with pytest.raises(ReportError, match="params.Dv.value"):
        read_report(tmp_path / "bad.json")


def test_multi_motor_csv_gives_one_fit_per_motor(tmp_path, ramp_recording, capsys):
    a = ramp_recording.slice(0, ramp_recording.n)
    b = ramp_recording.slice(0, ramp_recording.n)
    b.motor = "7"
    csv = write_csv(tmp_path / "two.csv", [a, b])
    assert main(["fit", str(csv), "--json", str(tmp_path / "two.json")]) == 0
    report = json.loads((tmp_path / "two.json").read_text())
    assert set(report["motors"]) == {"1", "7"}
    assert "motor 7" in capsys.readouterr().out
