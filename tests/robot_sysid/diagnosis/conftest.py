"""Emulated robots with one concealed effect each (rl.twin), shared by the robot-diagnosis test files.

Short recordings (20-30 s of the seeded balance script) and wide restart strides keep the suite fast; the 60 s
families over several seeds and magnitudes are ``scripts/robot_diagnosis_families.py`` (table in
docs/diagnosis.md). A test file names the twins it needs in ``TWINS``; the fixtures build those only (the files run
on separate workers).
"""

from __future__ import annotations

import contextlib
import io
import json

import pytest

from ballbot.cli import main
from model_gen.robot import build_robot_spec
from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot
from robot_sysid.recording import write_robot_mcap

VERDICT_STRIDE = 0.5  # s between restarts for the verdict-only cases (40 over their 20 s script)
CASES = {  # twin effects, seed, restart stride [s], script duration [s]
    "nominal": ([], 11, VERDICT_STRIDE, 20.0),
    # through the command line at the default stride (100 restarts); at 15 s (75) the delay is not found
    "latency": (["latency=0.015"], 12, None, 20.0),
    # 100 restarts: at 0.5 s (60) the weak wheel's scale comes out 0.037 off instead of 0.0002 (2026-12-25)
    "scale": (["wheel_torque_scale_1=0.8"], 13, 0.3, 30.0),
    "outside": (["disturbance_amplitude=1.0", "disturbance_frequency=1.5"], 14, VERDICT_STRIDE, 20.0),
}


@pytest.fixture(scope="module")
def model():
    return build_robot_spec().compile()


@pytest.fixture(scope="module")
def recordings(request):
    setup = nominal_setup(None, 100.0)
    out = {}
    for name in request.module.TWINS:
        fx, seed, _, duration = CASES[name]
        out[name] = run_twin(
            None, parse_effects(fx), BalanceScript(seed=seed, duration=duration), TwinRunOptions(seed=seed), setup=setup
        )
    return out


@pytest.fixture(scope="module")
def cli_run(recordings, tmp_path_factory):
    """The latency case through the command line: MCAP file in, report JSON and improved MJCF out."""
    tmp = tmp_path_factory.mktemp("robot_cli")
    rec_path = tmp / "latency.mcap"
    write_robot_mcap(recordings["latency"], rec_path)
    out_json, out_xml = tmp / "report.json", tmp / "improved.xml"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        # the default restart stride, as a user runs it: the fitted delay is long by the closed-loop bias (+1-3 ms;
        # 17.28 ms for 15 ms on this 20 s case at the default 0.2 s, 17.40 ms on 30 s; 18.4 ms on 30 s at 0.3 s)
        rc = main(["diagnose", str(rec_path), "--json", str(out_json), "--write-model", str(out_xml)])
    return {"rc": rc, "stdout": buf.getvalue(), "rec_path": rec_path, "json": out_json, "xml": out_xml}


@pytest.fixture(scope="module")
def reports(request, recordings, model):
    out = {
        name: diagnose_robot(rec, model, RobotDiagnosisOptions(stride_s=CASES[name][2]))[0]
        for name, rec in recordings.items()
        if name != "latency"
    }
    if "latency" in recordings:
        out["latency"] = json.loads(request.getfixturevalue("cli_run")["json"].read_text())
    return out


def _untestable_listed(report: dict) -> None:
    """The effects balancing cannot test are listed with the excitation they need."""
    names = {n["effect"]: n["reason"] for n in report["not_tested"]}
    assert "ball_floor_sliding_friction" in names  # balancing never nears the floor's friction cone
    assert "slip limit" in names["ball_floor_sliding_friction"]
    # the rollers never near their traction limit, and the floor holds the ball from spinning in the turns
    assert "traction limit" in names["wheel_ball_friction"]
    one_way = {n["effect"]: n["reason"] for n in report["tested_one_way"]}
    assert "a higher coefficient cannot show" in one_way["ball_floor_torsional_friction"]


@pytest.fixture()
def untestable_listed():
    """The check that a report lists what balancing cannot test (``untestable_listed(report)``)."""
    return _untestable_listed
