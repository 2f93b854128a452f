"""Bad input to ``ballbot gen``: one line naming the field, non-zero exit."""

from __future__ import annotations

import json

import pytest

from ballbot.cli import main
from tests.conftest import FIT_REPORT


def _report(tmp_path, mutate):
    rep = json.loads(json.dumps(FIT_REPORT))
    mutate(rep)
    path = tmp_path / "fit.json"
    path.write_text(json.dumps(rep) if not isinstance(rep, str) else rep)
    return str(path)


def _run(capsys, argv):
    rc = main(argv)
    err = capsys.readouterr().err.strip()
    return rc, err


CASES = [
    ("schema", lambda r: r.update(schema="other/1"), "'schema'"),
    ("missing Dv", lambda r: r["params"].pop("Dv"), "params.Dv.value"),
    ("non-number Dc", lambda r: r["params"]["Dc"].update(value="0.1"), "params.Dc.value"),
    ("mN m unit", lambda r: r["params"]["Dc"].update(value=100.0, units="mN m"), "params.Dc.units"),
    ("Dc out of range", lambda r: r["params"]["Dc"].update(value=100.0), "params.Dc.value"),
    ("J below wheel inertia", lambda r: r["params"]["J"].update(value=1e-5), "params.J.value"),
    ("negative breakaway", lambda r: r.update(breakaway={"pos": {"tau": -1.0}}), "breakaway.pos.tau"),
]


@pytest.mark.parametrize("label,mutate,field", CASES, ids=[c[0] for c in CASES])
def test_bad_fit_report_names_field(tmp_path, capsys, label, mutate, field):
    rc, err = _run(
        capsys, ["gen", "--fit", _report(tmp_path, mutate), "--out", str(tmp_path / "m.xml"), "--speed-seconds", "0"]
    )
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert field in err
    assert not (tmp_path / "m.xml").exists()


def test_malformed_json(tmp_path, capsys):
    path = tmp_path / "fit.json"
    path.write_text('{"schema": "ballbot-sysid/fit/1", "params": ')
    rc, err = _run(capsys, ["gen", "--fit", str(path), "--out", str(tmp_path / "m.xml")])
    assert rc == 2 and len(err.splitlines()) == 1 and "not valid JSON" in err


def test_missing_report_file(tmp_path, capsys):
    rc, err = _run(capsys, ["gen", "--fit", str(tmp_path / "nope.json"), "--out", str(tmp_path / "m.xml")])
    assert rc == 2 and "no such fit report" in err


@pytest.mark.parametrize(
    "override,field",
    [
        ("wheel.n_rollers=2", "wheel.n_rollers"),
        ("wheel.radius=0", "wheel.radius"),
        ("wheel.radius=-0.05", "wheel.radius"),
        ("ball.radius=110", "ball.radius"),  # mm instead of m
        ("roller.fat_mass=16", "roller.fat_mass"),  # g instead of kg
        ("wheel.zenith=45", "wheel.zenith"),  # degrees instead of radians
        ("wheel.n_rollers=7", "wheel.n_rollers"),  # odd count cannot alternate
        ("wheel.nope=1", "wheel"),
    ],
)
def test_bad_parameter_names_field(tmp_path, capsys, override, field):
    rc, err = _run(capsys, ["gen", "--set", override, "--out", str(tmp_path / "m.xml"), "--speed-seconds", "0"])
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert field in err


def test_three_fits_needed_or_one(tmp_path, capsys):
    a = _report(tmp_path, lambda r: None)
    rc, err = _run(
        capsys, ["gen", "--fit", a, "--fit", a, "--out", str(tmp_path / "m.xml"), "--speed-seconds", "0", "--no-tune"]
    )
    assert rc == 2 and "--fit gave 2" in err
