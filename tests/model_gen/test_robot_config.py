"""Robot description files (``ballbot gen --robot-config``): TOML and JSON, degrees, one-line errors, the shipped
examples, and the small robot's compiled geometry, mass, provenance and LQR station keeping."""

from __future__ import annotations

import hashlib
import json
import math
import re
import sys
from dataclasses import fields
from pathlib import Path

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from model_gen import RobotParams, build_robot_spec, generate, read_provenance
from model_gen.params import ModelGenError, with_overrides
from model_gen.robot_config import GROUPS, load_robot_config, read_robot_config, robot_params_from_dict
from tests.conftest import FIT_REPORT

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the shipped descriptions are TOML; the loader then needs the backport
    tomllib = pytest.importorskip("tomli")

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "data" / "robots"
SMALL = ROBOTS / "small_ballbot.toml"
ASROBALLET = ROBOTS / "asroballet.toml"

# what small_ballbot.toml describes
SMALL_BALL_RADIUS = 0.07
SMALL_ZENITH_DEG = 50.0
SMALL_TOTAL_MASS = 5.5
SMALL_TORQUE_LIMIT = 0.5


def _write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def small_model(tmp_path_factory):
    """The small robot written by ``ballbot gen --robot-config`` (exit code, path, stdout)."""
    out = tmp_path_factory.mktemp("small") / "small.xml"
    info = out.with_suffix(".json")
    rc = main(["gen", "--robot-config", str(SMALL), "--out", str(out), "--speed-seconds", "0", "--json", str(info)])
    return rc, out, json.loads(info.read_text())


# --- the format -------------------------------------------------------------------------------------------------------
def test_json_and_toml_give_the_same_params(tmp_path):
    as_json = _write(tmp_path, "small.json", json.dumps(tomllib.loads(SMALL.read_text()), indent=2))
    assert load_robot_config(as_json) == load_robot_config(SMALL)
    toml = _write(
        tmp_path,
        "r.toml",
        'name = "r"\n[ball]\nradius = 0.08\n[wheel]\nzenith_deg = 50\n[wheel_motor]\ntype = "rs05"\ntorque_limit = 2\n',
    )
    js = _write(
        tmp_path,
        "r.json",
        json.dumps(
            {
                "name": "r",
                "ball": {"radius": 0.08},
                "wheel": {"zenith": math.radians(50)},
                "wheel_motor": {"type": "rs05", "torque_limit": 2.0},
            }
        ),
    )
    a, b = load_robot_config(toml), load_robot_config(js)
    assert a == b
    assert a.ball.radius == 0.08 and a.wheel_motor.torque_limit == 2.0
    assert a.wheel_motor.frictionloss == RobotParams().wheel_motor.frictionloss  # the rs05 default, not overridden
    assert a.body == RobotParams().body  # groups left out keep the defaults


def test_degree_keys_convert():
    p = robot_params_from_dict({"wheel": {"zenith_deg": 50, "azimuth0_deg": -30.0}})
    assert p.wheel.zenith == pytest.approx(math.radians(50.0), abs=1e-15)
    assert p.wheel.azimuth0 == pytest.approx(math.radians(-30.0), abs=1e-15)
    assert robot_params_from_dict({"wheel": {"zenith": 0.9}}).wheel.zenith == 0.9  # radians under the field name


def test_motor_types_and_custom_motor():
    p = robot_params_from_dict({"wheel_motor": {"type": "rs01"}, "servo_motor": {"type": "rs05", "armature": 1e-3}})
    assert p.wheel_motor == RobotParams().servo_motor and p.servo_motor.torque_limit == 5.5
    assert p.servo_motor.armature == 1e-3
    custom = {"torque_limit": 0.5, "velocity_limit": 30, "damping": 0.002, "frictionloss": 0.02, "armature": 5e-5}
    assert robot_params_from_dict({"wheel_motor": custom}).wheel_motor.torque_limit == 0.5


BAD = [
    # (id, file name, text or None for a missing file, what the one-line error must name)
    ("unknown field", "small.toml", "[wheel]\nzenit = 0.8\n", "wheel.zenit is not a wheel field"),
    ("unknown group", "r.toml", "[whel]\nradius = 0.03\n", "'whel'"),
    ("unknown top-level key", "r.toml", 'robot = "x"\n', "'robot'"),
    ("number as string", "r.toml", '[ball]\nradius = "0.07"\n', "ball.radius"),
    ("integer field", "r.toml", "[wheel]\nn_rollers = 12.5\n", "wheel.n_rollers"),
    ("boolean field", "r.toml", "[ball]\nshell = 1\n", "ball.shell"),
    ("list length", "r.toml", "[ball]\nrubber_solimp = [0.9, 0.99]\n", "ball.rubber_solimp"),
    ("group not a table", "r.toml", "ball = 0.07\n", "ball must be a table"),
    ("radius in mm", "r.toml", "[ball]\nradius = 70\n", "ball.radius"),
    ("degrees under the radian name", "r.toml", "[wheel]\nzenith = 50\n", "wheel.zenith"),
    ("degrees out of range", "r.toml", "[wheel]\nzenith_deg = 95\n", "wheel.zenith_deg"),
    ("both radians and degrees", "r.toml", "[wheel]\nzenith = 0.8\nzenith_deg = 45\n", "wheel.zenith_deg"),
    ("degrees of a length", "r.toml", "[wheel]\nradius_deg = 3\n", "wheel.radius_deg"),
    ("motor type", "r.toml", '[wheel_motor]\ntype = "rs02"\n', "wheel_motor.type"),
    ("custom motor incomplete", "r.toml", "[wheel_motor]\ntorque_limit = 1.0\n", "wheel_motor.velocity_limit"),
    ("motor field", "r.toml", '[wheel_motor]\ntype = "rs05"\ntorque = 1\n', "wheel_motor.torque"),
    ("motor range", "r.toml", '[servo_motor]\ntype = "rs01"\ntorque_limit = -1\n', "servo_motor.torque_limit"),
    ("link count", "r.toml", "[[body.head]]\nmass = 0.1\n", "body.head"),
    ("link field", "r.json", '{"body": {"arm": [{}, {}, {}, {"mas": 0.1}]}}', "body.arm[3].mas"),
    ("link range", "r.json", '{"body": {"arm": [{"mass": 100}, {}, {}, {}]}}', "body.arm[0].mass"),
    ("rollers larger than the wheel", "r.toml", "[roller]\nfat_radius = 0.06\n", "wheel.radius"),
    ("solver string", "r.toml", '[solver]\ncone = "round"\n', "solver.cone"),
    ("name type", "r.toml", "name = 3\n", "name must be a string"),
    ("TOML syntax", "r.toml", "[wheel]\nradius = \n", "not valid TOML"),
    ("JSON syntax", "r.json", '{"wheel": {"radius": 0.03,}}', "not valid JSON"),
    ("JSON top level", "r.json", "[1, 2]", "top level"),
    ("missing file", "nope.toml", None, "no such file"),
    ("unknown format", "r.yaml", "ball: 1\n", "'.yaml'"),
]


@pytest.mark.parametrize("label,name,text,key", BAD, ids=[b[0] for b in BAD])
def test_bad_description_is_one_line_naming_the_key(tmp_path, monkeypatch, label, name, text, key):
    monkeypatch.chdir(tmp_path)  # the error names the path as given: "robot config small.toml: ..."
    if text is not None:
        _write(tmp_path, name, text)
    with pytest.raises(ModelGenError) as exc:
        load_robot_config(name)
    msg = str(exc.value)
    assert len(msg.splitlines()) == 1, msg
    assert msg.startswith(f"robot config {name}: "), msg
    assert key in msg, msg


PHYSICS = [  # (id, TOML text, what the one-line error must say): the robot as a whole, after the field ranges
    ("wheel larger than the ball", "[ball]\nradius = 0.04\n[wheel]\nradius = 0.05\n", "wheel.radius = 0.05 m is not"),
    (
        "wheels overlap on a small ball",
        "[ball]\nradius = 0.05\n[wheel]\nradius = 0.045\nzenith_deg = 10\n",
        "the three wheels overlap",
    ),
    ("shoulder height in mm", "[body]\nshoulder_height = 300\n", "body.shoulder_height = 300 m is implausible"),
    ("imu position in mm", "[body]\nimu_pos = [0, 0, 150]\n", "body.imu_pos[2] = 150 m"),
    ("neck below the shoulders", "[body]\nneck_height = 0.5\n", "body.neck_height = 0.5 m is not above"),
    ("shoulders inside the ball", "[body]\nshoulder_height = 0.05\nneck_height = 0.9\n", "body.shoulder_height"),
    ("hub wider than the wheel", "[wheel]\nhub_halfwidth = 0.08\n", "wheel.hub_halfwidth = 0.08 m"),
    (
        "duplicate link names",
        '[[body.arm]]\nname = "a"\n[[body.arm]]\nname = "a"\n[[body.arm]]\n[[body.arm]]\n',
        "body link name 'a' is used twice",
    ),
    ("solver iterations 0", "[solver]\niterations = 0\n", "solver.iterations = 0 must be at least 1"),
    ("frame_skip 0", "[solver]\nframe_skip = 0\n", "solver.frame_skip = 0 must be at least 1"),
    ("frame_skip negative", "[solver]\nframe_skip = -5\n", "solver.frame_skip = -5"),
    ("shoulder height not a number", "[body]\nshoulder_height = nan\n", "shoulder_height = nan must be a finite"),
    ("negative torsional friction", "[solver]\nfloor_friction = [1.0, -0.01, 1e-4]\n", "floor_friction[1] = -0.01"),
]


@pytest.mark.parametrize("label,text,words", PHYSICS, ids=[c[0] for c in PHYSICS])
def test_implausible_robot_is_one_line_naming_the_key(tmp_path, monkeypatch, label, text, words):
    monkeypatch.chdir(tmp_path)
    _write(tmp_path, "r.toml", text)
    with pytest.raises(ModelGenError) as exc:
        load_robot_config("r.toml")
    msg = str(exc.value)
    assert len(msg.splitlines()) == 1 and msg.startswith("robot config r.toml: ") and words in msg, msg


def test_mm_heights_are_named_as_mm(tmp_path):
    path = _write(tmp_path, "r.toml", "[body]\nshoulder_height = 300\n")
    with pytest.raises(ModelGenError, match=r"shoulder_height = 300 m .*; in mm\? 0\.3 m"):
        load_robot_config(path)


def test_cli_frame_skip_zero_and_set_are_one_line(tmp_path, capsys):
    path = _write(tmp_path, "r.toml", "[solver]\nframe_skip = 0\n")
    out = tmp_path / "m.xml"
    for argv in (
        ["gen", "--robot-config", str(path), "--out", str(out), "--speed-seconds", "0"],
        ["gen", "--set", "solver.frame_skip=-1", "--out", str(out), "--speed-seconds", "0"],
        ["gen", "--set", "body.neck_height=0.5", "--out", str(out), "--speed-seconds", "0"],
    ):
        rc = main(argv)
        err = capsys.readouterr().err.strip()
        assert rc == 2 and len(err.splitlines()) == 1 and "internal error" not in err, err
        assert "solver.frame_skip" in err or "body.neck_height" in err, err
    assert not out.exists()


def test_byte_order_mark_is_skipped(tmp_path):
    text = SMALL.read_text()
    bom = tmp_path / "small.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert load_robot_config(bom) == load_robot_config(SMALL)
    js = tmp_path / "r.json"
    js.write_bytes(b"\xef\xbb\xbf" + b'{"ball": {"radius": 0.08}}')
    assert load_robot_config(js).ball.radius == 0.08


def test_toml_without_tomllib_is_one_line(tmp_path, monkeypatch):
    path = _write(tmp_path, "r.toml", "[ball]\nradius = 0.08\n")
    monkeypatch.setitem(sys.modules, "tomllib", None)  # as on Python 3.10 without the tomli backport
    monkeypatch.setitem(sys.modules, "tomli", None)
    with pytest.raises(ModelGenError, match=r"^robot config .*r\.toml: reading TOML needs Python 3\.11") as exc:
        load_robot_config(path)
    assert len(str(exc.value).splitlines()) == 1
    js = _write(tmp_path, "r.json", '{"ball": {"radius": 0.08}}')
    assert load_robot_config(js).ball.radius == 0.08  # JSON needs nothing


# --- the shipped descriptions -----------------------------------------------------------------------------------------
def test_asroballet_file_is_the_default_robot():
    assert load_robot_config(ASROBALLET) == RobotParams()


@pytest.mark.parametrize("path", [ASROBALLET, SMALL], ids=["asroballet", "small_ballbot"])
def test_shipped_descriptions_load_and_compile(path):
    cfg = read_robot_config(path)
    assert cfg.name and cfg.notes
    m = build_robot_spec(cfg.params).compile()
    assert m.nu == 13 and m.body("world").subtreemass[0] == pytest.approx(cfg.params.body.total_mass, rel=1e-9)


def test_small_robot_has_the_described_geometry_and_mass(small_model, record_property):
    rc, path, _ = small_model
    assert rc == 0
    m = mujoco.MjModel.from_xml_path(str(path))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    assert m.geom_size[m.geom("ball").id, 0] == pytest.approx(SMALL_BALL_RADIUS, abs=1e-12)
    assert float(m.body_mass.sum()) == pytest.approx(SMALL_TOTAL_MASS, abs=1e-9)
    # the wheel zenith from the contact geometry: every roller-ball contact point at the initial pose
    centre, ball = d.xpos[m.body("ball").id], m.geom("ball").id
    zeniths = []
    for c in d.contact[: d.ncon]:
        g1, g2 = int(c.geom[0]), int(c.geom[1])
        if ball in (g1, g2) and 0 not in (m.geom_bodyid[g1], m.geom_bodyid[g2]):
            v = c.pos - centre
            zeniths.append(math.degrees(math.acos(v[2] / np.linalg.norm(v))))
    assert len(zeniths) >= 3
    record_property("zenith_error_deg", float(np.abs(np.array(zeniths) - SMALL_ZENITH_DEG).max()))
    np.testing.assert_allclose(zeniths, SMALL_ZENITH_DEG, atol=1.5e-4)  # measured 3.9e-5 deg; 3.9x
    for k in range(3):
        a = m.actuator(f"wheel_{k}_motor")
        np.testing.assert_allclose(a.ctrlrange, [-SMALL_TORQUE_LIMIT, SMALL_TORQUE_LIMIT])


def test_small_robot_settles_on_its_ball(small_model, record_property):
    """Held upright with zero wheel torque, the wheels carry the weight of all but the ball along the 50 deg normals."""
    from model_gen.robot import wheel_ball_normal_force
    from model_gen.state import upright_data

    m = mujoco.MjModel.from_xml_path(str(small_model[1]))
    d = upright_data(m, settle_steps=600)
    expected = m.body("torso").subtreemass[0] * 9.81 / math.cos(math.radians(SMALL_ZENITH_DEG))
    record_property("normal_force_rel_error", abs(wheel_ball_normal_force(m, d) / expected - 1.0))
    record_property("ball_height_error", abs(d.xpos[m.body("ball").id][2] - SMALL_BALL_RADIUS))
    # measured rel 2.86e-2 and 1.97e-3 m (the ball ~2 mm into the floor; 2026-12-25); 3.5x (were 1.7x, 1.5x)
    assert wheel_ball_normal_force(m, d) == pytest.approx(expected, rel=0.1)
    assert d.xpos[m.body("ball").id][2] == pytest.approx(SMALL_BALL_RADIUS, abs=0.007)


def test_provenance_keeps_the_description_file(small_model):
    _, path, info = small_model
    prov = read_provenance(mujoco.MjModel.from_xml_path(str(path)))["robot_config"]
    digest = hashlib.sha256(SMALL.read_bytes()).hexdigest()
    assert prov["sha256"] == digest and prov["contents"] == SMALL.read_text() and prov["name"] == "small ballbot"
    assert f"robot config {SMALL} sha256 {digest}" in path.read_text()  # header comment
    assert info["robot_config"]["sha256"] == digest
    assert info["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()  # of the file as rewritten


def test_small_robot_lqr_keeps_station(small_model, tmp_path):
    from rl.control.lqr import design

    m = mujoco.MjModel.from_xml_path(str(small_model[1]))
    d = design(m, model_path=str(small_model[1]))
    assert d.controllable and np.abs(d.eig_closed).max() < 1.0
    out = tmp_path / "station.json"
    argv = ["eval", "--controller", "lqr", "--task", "station", "--level", "1", "--trials", "3"]
    rc = main([*argv, "--model", str(small_model[1]), "--workers", "1", "--no-progress", "--json", str(out)])
    assert rc == 0
    assert json.loads(out.read_text())["cells"]["station/1"]["success_rate"] == 100.0


# --- the command line -------------------------------------------------------------------------------------------------
def test_cli_with_fit_and_set_matches_generate(tmp_path, capsys):
    """--robot-config with --fit and --set: the model equals generate() of the same parameters, plus the provenance."""
    fit = _write(tmp_path, "fit.json", json.dumps(FIT_REPORT))
    out = tmp_path / "m.xml"
    argv = ["gen", "--robot-config", str(SMALL), "--fit", str(fit), "--set", "ball.mass=0.6", "--speed-seconds", "0"]
    assert main([*argv, "--out", str(out)]) == 0
    capsys.readouterr()
    ref_path, _ = generate(
        str(fit), out=tmp_path / "ref.xml", params=with_overrides(load_robot_config(SMALL), {"ball.mass": 0.6})
    )
    a, b = mujoco.MjModel.from_xml_path(str(out)), mujoco.MjModel.from_xml_path(str(ref_path))
    for name in ("body_mass", "geom_size", "dof_frictionloss", "dof_damping", "dof_armature", "dof_solref"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(a.dof_solimp, b.dof_solimp)
    np.testing.assert_array_equal(a.actuator_ctrlrange, b.actuator_ctrlrange)
    prov = read_provenance(a)
    assert prov["fit_reports"][0]["sha256"] and prov["robot_config"]["sha256"]
    assert prov["params"]["ball"]["mass"] == 0.6 and prov["identified"]["wheels"]["wheel_0"]["values"]["Dc"] == 0.1


@pytest.mark.parametrize(
    "text,key",
    [("[wheel]\nzenit = 0.8\n", "wheel.zenit"), ("[wheel]\nradius = \n", "not valid TOML"), (None, "no such file")],
    ids=["unknown key", "syntax", "missing"],
)
def test_cli_bad_description_exits_2_with_one_line(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    if text is not None:
        path.write_text(text)
    rc = main(["gen", "--robot-config", str(path), "--out", str(tmp_path / "m.xml"), "--speed-seconds", "0"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("ballbot gen: error: robot config ") and key in err, err
    assert not (tmp_path / "m.xml").exists()


# --- the documentation ------------------------------------------------------------------------------------------------
def test_docs_table_names_every_key():
    doc = (ROOT / "docs" / "model-gen.md").read_text()
    section = doc[doc.index("## Describing another robot") :]
    section = section[: section.find("\n## ", 1)] if "\n## " in section[1:] else section
    for group, cls in GROUPS.items():
        for f in fields(cls):
            assert re.search(rf"\b{group}\b.*`{f.name}(_deg)?`", section), f"{group}.{f.name} not in the docs table"


# --- any description ends in parameters or one ModelGenError ---------------------------------------------------------
def _description_strategy():
    from hypothesis import strategies as st

    value = st.one_of(
        st.floats(allow_nan=True, allow_infinity=True, width=64),
        st.integers(min_value=-(10**20), max_value=10**20),
        st.booleans(),
        st.text(max_size=5),
        st.lists(st.floats(-1e6, 1e6), max_size=4),
    )
    base = tomllib.loads(SMALL.read_text())
    keys = [(g, k) for g, table in base.items() if isinstance(table, dict) for k in table if k not in ("head", "arm")]
    return st.dictionaries(st.sampled_from(keys), value, max_size=4).map(
        lambda changes: {
            **base,
            **{g: {**base[g], **{k: v for (gg, k), v in changes.items() if gg == g}} for g in {g for g, _ in changes}},
        }
    )


def test_any_changed_description_is_params_or_one_line_error():
    from hypothesis import given, settings

    @settings(max_examples=150, deadline=1000, derandomize=True)
    @given(_description_strategy())
    def check(d):
        try:
            p = robot_params_from_dict(d, source="robot config r.toml")
        except ModelGenError as exc:
            assert len(str(exc).splitlines()) == 1 and str(exc).startswith("robot config r.toml: "), str(exc)
            return
        assert isinstance(p, RobotParams)
        numbers = _numbers(p.to_json())
        assert all(math.isfinite(x) for x in numbers), numbers  # no NaN or inf accepted anywhere

    check()


def _numbers(x) -> list[float]:
    if isinstance(x, dict):
        return [n for v in x.values() for n in _numbers(v)]
    if isinstance(x, list):
        return [n for v in x for n in _numbers(v)]
    return [float(x)] if isinstance(x, (int, float)) and not isinstance(x, bool) else []
