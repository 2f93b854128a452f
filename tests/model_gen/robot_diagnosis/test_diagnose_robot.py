"""The robot diagnosis on emulated robots with one concealed effect each (rl.twin), against their truth.

Short recordings (30 s of the seeded balance script) keep the suite fast; the 60 s families over several
seeds and magnitudes are ``scripts/robot_diagnosis_families.py`` (table in docs/diagnosis.md).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json

import numpy as np
import pytest

from ballbot.cli import main
from model_gen.robot import build_robot_spec
from model_gen.robot_diagnosis import RobotDiagnosisOptions, diagnose_robot
from rl.twin import BalanceScript, nominal_setup, parse_effects, run_twin
from sysid.recording.robot import write_robot_mcap

DURATION = 30.0
STRIDE = 0.3  # s between restarts (100 restarts; the default 0.2 gives 150): the suite's time
CASES = {  # twin effects, seed, restart stride [s] (the verdict-only cases need fewer restarts)
    "nominal": ([], 11, 0.5),
    "latency": (["latency=0.015"], 12, None),  # through the command line at the default stride
    "scale": (["wheel_torque_scale_1=0.8"], 13, STRIDE),
    "outside": (["disturbance_amplitude=1.0", "disturbance_frequency=1.5"], 14, 0.5),
}


@pytest.fixture(scope="module")
def model():
    return build_robot_spec().compile()


@pytest.fixture(scope="module")
def recordings():
    setup = nominal_setup(None, 100.0)
    return {
        name: run_twin(None, parse_effects(fx), BalanceScript(seed=seed, duration=DURATION), seed=seed, setup=setup)
        for name, (fx, seed, _) in CASES.items()
    }


@pytest.fixture(scope="module")
def cli_run(recordings, tmp_path_factory):
    """The latency case through the command line: MCAP file in, report JSON and improved MJCF out."""
    tmp = tmp_path_factory.mktemp("robot_cli")
    rec_path = tmp / "latency.mcap"
    write_robot_mcap(recordings["latency"], rec_path)
    out_json, out_xml = tmp / "report.json", tmp / "improved.xml"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        # the default restart stride, as a user runs it: the fitted delay's closed-loop bias (+1-3 ms) grows
        # with fewer restarts (18.4 ms for 15 ms at 0.3 s, 17.4 ms at the default 0.2 s; mujoco 4.2.0)
        rc = main(["diagnose", str(rec_path), "--json", str(out_json), "--write-model", str(out_xml)])
    return {"rc": rc, "stdout": buf.getvalue(), "rec_path": rec_path, "json": out_json, "xml": out_xml}


@pytest.fixture(scope="module")
def reports(recordings, model, cli_run):
    out = {
        name: diagnose_robot(rec, model, RobotDiagnosisOptions(stride_s=CASES[name][2]))[0]
        for name, rec in recordings.items()
        if name != "latency"
    }
    out["latency"] = json.loads(cli_run["json"].read_text())
    return out


def test_no_concealed_effect_gives_no_missing_physics(reports):
    r = reports["nominal"]
    assert r["verdict"] == "no_missing_physics"
    assert r["findings"] == [] and r["partial_findings"] == []
    assert r["baseline"]["excess"] < 1.6


def test_latency_is_named_first_within_3_ms_and_improves_held_out(reports, recordings):
    r = reports["latency"]
    assert r["verdict"] == "explained"
    first = r["findings"][0]
    assert first["effect"] == "actuation_latency"
    applied = recordings["latency"].meta["truth"]["latency_applied_s"]
    assert abs(first["params"]["delay"] - applied) < 0.003
    assert first["heldout_cost_after"] < 0.8 * first["heldout_cost_before"]
    lo, hi = first["ci95"]["delay"]
    assert lo <= first["params"]["delay"] <= hi
    assert first["one_sided"] == {}  # a longer delay predicts worse: bounded on both sides


def test_a_weak_wheel_is_named_with_its_torque_scale(reports):
    r = reports["scale"]
    assert r["verdict"] == "explained"
    first = r["findings"][0]
    assert first["effect"] == "wheel_torque_scale"
    s = first["params"]
    assert abs(s["scale_1"] - 0.8) < 0.16
    assert abs(s["scale_0"] - 1.0) < 0.1 and abs(s["scale_2"] - 1.0) < 0.1
    assert first["one_sided"] == {}


def test_physics_outside_the_vocabulary_is_unexplained_and_located(reports):
    r = reports["outside"]
    assert r["verdict"] == "unexplained"
    assert r["findings"] == []
    assert r["baseline"]["excess"] > 1.6
    assert r["mismatch"]["t_ranges"]
    assert r["mismatch"]["signals"][0]["excess"] > 1.6


def test_untestable_effects_are_listed_with_the_excitation_they_need(reports):
    for r in reports.values():
        names = {n["effect"]: n["reason"] for n in r["not_tested"]}
        assert "ball_floor_sliding_friction" in names  # balancing never nears the floor's friction cone
        assert "slip limit" in names["ball_floor_sliding_friction"]
        # the rollers never near their traction limit, and the floor holds the ball from spinning in the turns
        assert "traction limit" in names["wheel_ball_friction"]
        one_way = {n["effect"]: n["reason"] for n in r["tested_one_way"]}
        assert "a higher coefficient cannot show" in one_way["ball_floor_torsional_friction"]


def test_report_states_horizon_restarts_and_per_signal_errors(reports):
    r = reports["latency"]
    p = r["prediction"]
    assert p["horizon_s"] == pytest.approx(0.25) and p["restarts_heldout"] > 10
    for key in ("tilt", "gyro", "wheel_rate", "yaw", "position"):
        assert np.isfinite(r["baseline"]["heldout_nrmse"][key])
        assert np.isfinite(r["improved"]["heldout_nrmse"][key])
    json.dumps(r)  # JSON-safe


def test_ballbot_diagnose_robot_recording_writes_the_improved_model(cli_run):
    assert cli_run["rc"] == 0
    text = cli_run["stdout"]
    assert "verdict: explained" in text and "actuation_latency" in text
    report = json.loads(cli_run["json"].read_text())
    w = report["written_model"]
    assert w["heldout_cost_improved"] < 0.8 * w["heldout_cost_nominal"]
    assert 'delay="' in cli_run["xml"].read_text()
    assert report["provenance"]["inputs"][0]["sha256"] == hashlib.sha256(cli_run["rec_path"].read_bytes()).hexdigest()


def test_another_robot_description_with_a_stiffer_ball_rubber():
    """A smaller robot (data/robots/small_ballbot.toml: 0.07 m ball, 5.5 kg) whose ball rubber is 4x stiffer
    than modelled (contact time constant 0.005 s for 0.02 s): named with its time constant."""
    from pathlib import Path

    from model_gen.robot_config import load_robot_config

    params = load_robot_config(Path(__file__).resolve().parents[3] / "data" / "robots" / "small_ballbot.toml")
    script = BalanceScript(seed=15, duration=20.0, push_force=(5.0, 10.0), speed=(0.1, 0.25))  # 64 restarts
    rec = run_twin(params, parse_effects(["wheel_contact_timeconst=0.005"]), script, seed=15)
    report, _ = diagnose_robot(rec, build_robot_spec(params).compile(), RobotDiagnosisOptions(stride_s=STRIDE))
    assert report["verdict"] == "explained"
    first = report["findings"][0]
    assert first["effect"] == "wheel_contact_softness"
    truth = rec.meta["truth"]["model"]["wheel_ball_solref"][0]
    assert abs(first["params"]["timeconst"] - truth) < 0.2 * truth
    assert first["nominal"]["timeconst"] > 3 * truth  # the model's rubber is the softer one
    assert first["heldout_cost_after"] < 0.5 * first["heldout_cost_before"]


@pytest.mark.parametrize(
    ("mapping", "needle"),
    [({"fields": {"gyro_x": {"column": "no_such_column"}}}, "no_such_column"), ({"fields": {"q_0": 3}}, "q_0")],
)
def test_ballbot_diagnose_bad_robot_input_is_one_line_exit_2(recordings, tmp_path, capsys, mapping, needle):
    from sysid.recording.robot import write_robot_csv

    rec_path = tmp_path / "robot.csv"
    write_robot_csv(recordings["nominal"].slice(0, 400), rec_path)
    cmap = tmp_path / "map.json"
    cmap.write_text(json.dumps(mapping))
    rc = main(["diagnose", str(rec_path), "--columns", str(cmap)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--stride", "0.01"], "--stride"),
        (["--horizon", "5"], "--horizon"),
        (["--model", "no_such_model.xml"], "no such file"),
        (["--model", "NOT_MJCF"], "not a loadable MJCF"),
        (["--model", "NOT_MJCF", "--robot-config", "data/robots/small_ballbot.toml"], "one of --model"),
        (["SECOND"], "one robot recording"),
    ],
)
def test_ballbot_diagnose_bad_robot_options_are_one_line_exit_2(recordings, tmp_path, capsys, extra, needle):
    from sysid.recording.robot import write_robot_csv

    rec_path = tmp_path / "robot.csv"
    write_robot_csv(recordings["nominal"].slice(0, 400), rec_path)
    bad_model = tmp_path / "bad.xml"
    bad_model.write_text("<mujoco><worldbody><body></mujoco>")
    args = [{"NOT_MJCF": str(bad_model), "SECOND": str(rec_path)}.get(a, a) for a in extra]
    rc = main(["diagnose", str(rec_path), *args, "--robot"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and needle in err
