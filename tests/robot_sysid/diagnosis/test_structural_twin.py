"""The robot diagnosis on a twin whose structure is not the model's (rl.twin.structure): a ball 1 % larger than the
model's, no concealed effect of the vocabulary. No effect stands for that difference physically, so the report
must not say ``explained`` with a physical finding (one the report does not mark ``effective``, standing in for
a structural difference). The families over every structural kind are ``scripts/structural_twins.py``
(table in docs/diagnosis.md)."""

from __future__ import annotations

import pytest

from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot

DURATION = 30.0  # s of the seeded balance script, as the other robot-diagnosis tests
SEED = 11


@pytest.fixture(scope="module")
def ball_radius_report():
    rec = run_twin(
        None,
        parse_effects(["ball_radius_scale=1.01"]),
        BalanceScript(seed=SEED, duration=DURATION),
        TwinRunOptions(seed=SEED),
        setup=nominal_setup(None, 100.0),
    )
    report, _ = diagnose_robot(rec, build_robot_spec().compile(), RobotDiagnosisOptions(stride_s=0.5))
    return rec, report


@pytest.mark.slow
def test_a_ball_one_percent_larger_is_never_explained_by_a_physical_finding(ball_radius_report, record_property):
    rec, report = ball_radius_report
    # the structure reached the data: the twin's ball is 1 % larger, the model the diagnosis is given is nominal
    assert rec.meta["truth"]["model"]["ball_radius_m"] == pytest.approx(1.01 * RobotParams().ball.radius)
    assert rec.meta["params"]["ball"]["radius"] == RobotParams().ball.radius
    physical = [f["effect"] for f in report["findings"] if not f.get("effective")]
    record_property("verdict", report["verdict"])
    record_property("excess", [report["baseline"]["excess"], report["improved"]["excess"]])
    record_property("findings", [f["effect"] for f in report["findings"] + report["partial_findings"]])
    assert not (report["verdict"] == "explained" and physical), (report["verdict"], physical)
    if report["verdict"] == "unexplained":  # honest only with the mismatch located
        assert report["mismatch"]["signals"] and report["mismatch"]["signals"][0]["excess"] > 1.0
