"""What a robot finding stands for, and the located mismatch's structural signature, on made-up reports and
excesses (no simulation).

An effect whose parameter is an aggregate (the CoM offset is the first moment of all the mass above the ball; in
balance an IMU tilt reads as a CoM offset) says so in every finding of it; the structural signature names the
signal pattern that points to the model's structure when the findings leave the excess over the floor; two effects
the screening cannot tell apart are listed as indistinguishable."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from robot_sysid.diagnosis.diagnose import SCREEN_TIE, TIE_T, _acceptance
from robot_sysid.diagnosis.effects import ROBOT_EFFECTS
from robot_sysid.diagnosis.fit import Scales, cost
from robot_sysid.diagnosis.predict import Prediction, Windows
from robot_sysid.diagnosis.report import STANDS_IN_FOR, Scored, format_report, stands_in_for
from robot_sysid.diagnosis.verdict import EXPLAINED_EXCESS, STRUCTURE_EXCESS, structure_signature

BY_NAME = {e.name: e for e in ROBOT_EFFECTS}


def test_the_com_offset_and_the_imu_tilt_say_what_they_aggregate():
    com, tilt = BY_NAME["torso_com_offset"].aggregate_of, BY_NAME["imu_mount_tilt"].aggregate_of
    assert any("arms" in a for a in com) and any("payload" in a for a in com)
    assert any("IMU" in a for a in com)  # in balance a tilted IMU reads as a CoM offset ...
    assert any("centre of mass" in a for a in tilt)  # ... and the other way round
    assert "above the ball" in BY_NAME["torso_com_offset"].physics
    # a latency or a friction is one physical thing, not a sum of several
    assert not BY_NAME["actuation_latency"].aggregate_of and not BY_NAME["wheel_coulomb_friction"].aggregate_of


def test_stands_in_for_names_the_aggregate_and_the_structure_when_effective():
    com, latency = BY_NAME["torso_com_offset"], BY_NAME["actuation_latency"]
    text = stands_in_for(com, effective=False)
    assert "aggregate" in text and "arms" in text and STANDS_IN_FOR not in text
    both = stands_in_for(com, effective=True)
    assert both.startswith(STANDS_IN_FOR) and "arms" in both
    assert stands_in_for(latency, effective=True) == STANDS_IN_FOR
    assert stands_in_for(latency, effective=False) == ""
    # the located mismatch points to the structure: a partial finding stands in for that difference
    st = structure_signature(ROLLERS, 25.9, 8.96)
    assert st["pattern"] in stands_in_for(latency, effective=False, structure=st)
    assert stands_in_for(latency, effective=True, structure=st) == STANDS_IN_FOR
    # an unlocated mismatch points to nothing: a partial finding is not said to stand in for it
    unlocated = {"signature": "unlocated", "pattern": "the largest excesses: yaw x3.0"}
    assert stands_in_for(latency, effective=False, structure=unlocated) == ""
    # the reason does not claim structure alone: an effect outside the vocabulary leaves an excess too
    assert "outside the vocabulary" in st["reason"]


def _report(findings: list[dict], partial: list[dict], verdict: str) -> dict:
    nrmse = {"tilt": 0.1, "gyro": 0.1, "wheel_rate": 0.1, "yaw": 0.1, "position": 0.1}
    return {
        "verdict": verdict,
        "baseline": {"excess": 9.9, "heldout_nrmse": nrmse},
        "improved": {"excess": 1.34, "heldout_nrmse": nrmse},
        "prediction": {"restarts": 100, "restarts_heldout": 30, "horizon_s": 0.25},
        "findings": findings,
        "partial_findings": partial,
        "mismatch": {"signals": [{"signal": "gyro", "excess": 2.9}], "t_ranges": [], "regimes": {}},
        "not_tested": [],
        "wall_s": 1.0,
    }


def test_the_text_report_prints_what_a_finding_stands_for():
    com = BY_NAME["torso_com_offset"]
    f = {
        "effect": com.name,
        "params": {"dx": 0.013, "dy": 0.0},
        "units": {"dx": "m", "dy": "m"},
        "heldout_cost_before": 1.0,
        "heldout_cost_after": 0.2,
        "mjcf": com.mjcf,
        "evidence": {},
        "aggregate_of": list(com.aggregate_of),
        "stands_in_for": stands_in_for(com, False),
    }
    text = format_report(_report([f], [], "explained"))
    assert "stands for: an aggregate" in text and "arms" in text
    text = format_report(_report([], [{**f, "effective": True}], "unexplained"))
    assert "stands for: " in text and "the torso's own centre of mass" in text


# per-group excesses shaped like the structural twins' (scripts/structural_twins.py --mismatch-only, seed 0)
ROLLERS = {"tilt": 3.8, "gyro": 7.0, "wheel_rate": 8.1, "yaw": 11.1, "position": 2.2}
CONTACT = {"tilt": 6.5, "gyro": 11.4, "wheel_rate": 10.3, "yaw": 2.3, "position": 3.7}


@pytest.mark.parametrize(
    ("signals", "signature", "first"),
    [(ROLLERS, "wheel_ball_map", "yaw"), (CONTACT, "balance_dynamics", "gyro")],
)
def test_the_signature_names_the_pattern_of_the_groups(signals, signature, first):
    st = structure_signature(signals, excess_before=40.0, excess_after=40.0)
    assert st["signature"] == signature and st["groups"][0] == first
    assert "structure" in st["reason"]


def test_the_wheel_ball_map_needs_yaw_and_wheel_rates_over_the_tilt():
    # yaw twice the tilt and the wheel rates 1.5x: the map; the wheel rates at the tilt's level: not the map
    assert structure_signature({"tilt": 2.0, "yaw": 4.0, "wheel_rate": 3.0}, 10, 10)["signature"] == "wheel_ball_map"
    assert structure_signature({"tilt": 2.0, "yaw": 3.9, "wheel_rate": 3.0}, 10, 10)["signature"] != "wheel_ball_map"
    assert structure_signature({"tilt": 2.0, "yaw": 4.0, "wheel_rate": 2.9}, 10, 10)["signature"] != "wheel_ball_map"


def test_balance_dynamics_needs_tilt_gyro_and_wheel_rates_alike_and_the_yaw_apart():
    alike = {"tilt": 5.0, "gyro": 9.0, "wheel_rate": 10.0, "yaw": 4.9, "position": 1.0}
    assert structure_signature(alike, 10, 10)["signature"] == "balance_dynamics"
    assert structure_signature({**alike, "tilt": 4.9}, 10, 10)["signature"] == "unlocated"  # tilt under half
    st = structure_signature({**alike, "yaw": 5.1}, 10, 10)  # yaw alike too: neither pattern
    assert st["signature"] == "unlocated" and st["groups"] == ["wheel_rate", "gyro", "yaw", "tilt"]


def test_no_signature_when_the_excess_is_small_or_a_finding_removes_it():
    assert structure_signature(ROLLERS, STRUCTURE_EXCESS - 0.01, 40.0) is None
    assert structure_signature(ROLLERS, 40.0, EXPLAINED_EXCESS - 0.01) is None  # a finding brings it under 1.6
    assert structure_signature(ROLLERS, STRUCTURE_EXCESS, EXPLAINED_EXCESS) is not None


def test_the_text_report_prints_the_signature():
    r = _report([], [], "unexplained")
    r["mismatch"]["structure"] = structure_signature(ROLLERS, 37.8, 37.8)
    assert "structure (wheel_ball_map): yaw x11.1" in format_report(r)


def _scored(name: str, residual_factor: np.ndarray, measured: dict, scales: Scales) -> Scored:
    p = Prediction(
        {"tilt": residual_factor[:, None, None] * measured["tilt"]},
        Windows(np.arange(len(residual_factor)), 4, 0.04),
        measured,
        measured,
    )
    effects = (BY_NAME[name],) if name else ()
    values = {name: {"x": 1.0}} if name else {}
    return Scored(effects, values, None, p, cost(p, scales), cost(p, scales))


@pytest.mark.parametrize(
    ("alt_gain", "alt_factor", "listed"),
    [
        (0.344, 0.75, "screening gain"),  # the duty robot's damping against the torque scale's 0.380: 9.5 % apart
        (0.33, 0.75, None),  # 13 % apart, and the held-out restarts tell them apart: not listed
        (0.10, 0.70, "held-out paired t"),  # screened far apart, held out alike
        (0.60, 0.75, None),  # screened far HIGHER (58 %) and held out worse: not "screened alike" either
    ],
)
def test_a_runner_up_screened_alike_is_listed_as_indistinguishable(alt_gain, alt_factor, listed):
    rng = np.random.default_rng(1)
    nw = 30
    measured = {"tilt": rng.normal(0.0, 0.05, (nw, 4, 2))}
    scales = Scales.from_prediction(Prediction(measured, Windows(np.arange(nw), 4, 0.04), measured, measured))
    r = SimpleNamespace(scales=scales, test=np.ones(nw, bool))
    current = _scored("", np.ones(nw), measured, scales)
    best = _scored("wheel_torque_scale", np.full(nw, 0.7) + 0.02 * rng.normal(size=nw), measured, scales)
    # the runner-up predicts every held-out restart worse than the finding (paired t far over TIE_T) unless alike
    alt_res = np.full(nw, alt_factor) + (0.02 * rng.normal(size=nw) if alt_factor == 0.70 else 0.0)
    alt = _scored("wheel_viscous_damping", alt_res, measured, scales)
    ev = _acceptance(r, current, [best, alt], {"wheel_torque_scale": 0.380, "wheel_viscous_damping": alt_gain})
    assert ev["effect"] == "wheel_torque_scale"
    by = [a["by"] for a in ev["indistinguishable_from"]]
    assert by == ([listed] if listed else [])
    if listed:
        assert "steady command" in ev["indistinguishable_from"][0]["tell_apart"]
    assert TIE_T == 2.0 and SCREEN_TIE == 0.1
