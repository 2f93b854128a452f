"""The robot verdict rule on made-up costs and floors (no simulation), and the acceptance's physical-groups
measure and at-bound test on made-up predictions.

Each threshold is probed on both sides, so a changed threshold or a verdict set unconditionally fails here."""

from __future__ import annotations

import numpy as np
import pytest

from robot_sysid.diagnosis.diagnose import AT_BOUND, PHYSICAL_GROUPS, ROBOT_EFFECTS, at_bound
from robot_sysid.diagnosis.fit import SCALE_FLOORS, Scales, group_cost
from robot_sysid.diagnosis.predict import Prediction, Windows
from robot_sysid.diagnosis.report import Scored
from robot_sysid.diagnosis.verdict import (
    EXCESS_LIMIT,
    EXPLAINED_EXCESS,
    EXPLAINED_SHARE,
    LOW_EXCESS,
    MIN_FALL,
    VerdictCosts,
    robot_verdict,
)


def test_the_thresholds_are_the_documented_ones():
    assert (EXCESS_LIMIT, EXPLAINED_EXCESS, EXPLAINED_SHARE, MIN_FALL) == (1.6, 1.6, 0.3, 0.08)


@pytest.mark.parametrize(("excess", "verdict"), [(1.0, "no_missing_physics"), (1.59, "no_missing_physics")])
def test_no_effect_and_no_excess_is_no_missing_physics(excess, verdict):
    v = robot_verdict(VerdictCosts(nominal=excess * 0.01, final=excess * 0.01, floor=0.01))
    assert v.verdict == verdict
    assert v.excess_before == pytest.approx(excess) and v.excess_after == pytest.approx(excess)


@pytest.mark.parametrize("excess", [1.61, 5.0, 40.0])
def test_no_effect_with_an_excess_is_unexplained(excess):
    v = robot_verdict(VerdictCosts(nominal=excess * 0.01, final=excess * 0.01, floor=0.01))
    assert v.verdict == "unexplained"
    assert "no effect" in v.reason


@pytest.mark.parametrize(
    ("ex0", "ex1", "verdict", "effective"),
    [
        (3.0, 1.55, "explained", False),  # below 1.6 (0.3 x 3 = 0.9 is lower)
        (3.0, 1.65, "unexplained", False),  # above 1.6
        (10.0, 1.59, "explained", False),
        (10.0, 1.61, "unexplained", True),  # below 0.3 x 10 = 3, not below 1.6: effective
        (10.0, 2.9, "unexplained", True),
        (10.0, 3.1, "unexplained", False),  # above 0.3 x 10: the findings do not stand in for anything
        (40.0, 11.9, "unexplained", True),
        (40.0, 12.1, "unexplained", False),
    ],
)
def test_effects_are_explained_below_1_6_and_effective_below_0_3_of_the_nominal_excess(ex0, ex1, verdict, effective):
    v = robot_verdict(VerdictCosts(nominal=ex0, final=ex1, floor=1.0, floor_improved=1.0, effects=1))
    assert (v.verdict, v.effective) == (verdict, effective)
    assert v.excess_before == pytest.approx(ex0) and v.excess_after == pytest.approx(ex1)
    if effective:
        assert "structure" in v.reason and "effective" in v.reason


def test_the_excess_after_is_taken_over_the_higher_floor():
    # nominal excess 4 (limit 1.6): cost 2.0 is 2.0 over the nominal floor, 1.33 over an improved floor of 1.5
    own_higher = robot_verdict(VerdictCosts(nominal=4.0, final=2.0, floor=1.0, floor_improved=1.5, effects=1))
    assert own_higher.verdict == "explained"
    assert own_higher.floor_after == pytest.approx(1.5) and own_higher.excess_after == pytest.approx(2.0 / 1.5)
    assert own_higher.excess_after_nominal_floor == pytest.approx(2.0)
    # a lower improved floor does not lower the bar: the nominal floor stays
    own_lower = robot_verdict(VerdictCosts(nominal=4.0, final=2.0, floor=1.0, floor_improved=0.5, effects=1))
    assert own_lower.verdict == "unexplained"
    assert own_lower.floor_after == pytest.approx(1.0) and own_lower.excess_after == pytest.approx(2.0)


def test_a_fall_over_the_improved_floor_alone_is_not_explained():
    """The confident-wrong-answer pattern: the improved model's own floor is 20x the nominal one, so its excess
    reads 20 -> 0.95, while over the nominal floor the prediction is no better (20 -> 19)."""
    v = robot_verdict(VerdictCosts(nominal=20.0, final=19.0, floor=1.0, floor_improved=20.0, effects=2))
    assert v.excess_after == pytest.approx(0.95)
    assert v.verdict == "unexplained"
    assert "nominal model's floor" in v.reason
    assert any("20.0x the nominal" in w for w in v.warnings)


@pytest.mark.parametrize(("ex1", "verdict"), [(0.91, "explained"), (0.93, "unexplained"), (1.2, "unexplained")])
def test_the_excess_over_the_nominal_floor_must_fall_by_min_fall(ex1, verdict):
    """Nominal excess 1.0 (an effect accepted on its held-out gain with no excess): every ex1 here is below 1.6,
    so only the fall over the nominal floor, by MIN_FALL (0.08) at least, decides."""
    v = robot_verdict(VerdictCosts(nominal=1.0, final=ex1, floor=1.0, floor_improved=0.9, effects=1))
    assert v.verdict == verdict


def test_findings_pinned_at_a_bound_never_explain_alone():
    base = {"nominal": 10.0, "final": 1.0, "floor": 1.0, "floor_improved": 1.0}
    assert robot_verdict(VerdictCosts(**base, effects=1, at_bound=1)).verdict == "unexplained"
    assert robot_verdict(VerdictCosts(**base, effects=3, at_bound=3)).verdict == "unexplained"
    assert robot_verdict(VerdictCosts(**base, effects=3, at_bound=2)).verdict == "explained"
    assert robot_verdict(VerdictCosts(**base, effects=1, at_bound=0)).verdict == "explained"


@pytest.mark.parametrize(
    ("costs", "n_low"),
    [
        (VerdictCosts(nominal=1.0, final=1.0, floor=1.0), 0),
        (VerdictCosts(nominal=LOW_EXCESS - 0.01, final=LOW_EXCESS - 0.01, floor=1.0), 1),  # nominal
        (VerdictCosts(nominal=5.0, final=LOW_EXCESS - 0.01, floor=1.0, floor_improved=1.0, effects=1), 1),
        (VerdictCosts(nominal=5.0, final=LOW_EXCESS + 0.01, floor=1.0, floor_improved=1.0, effects=1), 0),
    ],
)
def test_an_excess_below_low_excess_is_a_warning(costs, n_low):
    v = robot_verdict(costs)
    assert sum(f"below {LOW_EXCESS:g}" in w for w in v.warnings) == n_low
    assert all("not a success" in w for w in v.warnings if "below" in w)


def _prediction(residual: dict[str, np.ndarray], measured: dict[str, np.ndarray]) -> Prediction:
    nw = next(iter(residual.values())).shape[0]
    return Prediction(residual, Windows(np.arange(nw), 4, 0.04), measured, measured)


def test_group_cost_leaves_out_a_constant_column():
    rng = np.random.default_rng(0)
    nw, h = 20, 4
    moving = rng.normal(0.0, 0.5, size=(nw, h, 2))
    measured = {"gyro": np.concatenate([moving, np.zeros((nw, h, 1))], axis=2), "tilt": rng.normal(0, 0.05, (nw, h, 2))}
    scales = Scales.from_prediction(_prediction(measured, measured))
    assert scales.informative["gyro"].tolist() == [True, True, False]
    assert scales.values["gyro"][2] == SCALE_FLOORS["gyro"]
    # the error sits in the constant column only: at its scale floor it dominates the group's NRMSE, yet the
    # physical-groups measure does not see it
    residual = {"gyro": np.zeros((nw, h, 3)), "tilt": 0.1 * measured["tilt"]}
    residual["gyro"][..., 2] = 0.3
    p = _prediction(residual, measured)
    assert group_cost(p, scales, ("tilt",)) == pytest.approx(0.01, rel=0.05)
    assert group_cost(p, scales, ("gyro",)) == 0.0
    assert group_cost(p, scales, ("gyro", "tilt")) == pytest.approx(0.005, rel=0.05)
    assert np.isnan(group_cost(p, scales, ("position",)))  # a group the prediction lacks
    residual["tilt"][:5] = 0.0  # the mask selects restarts
    assert group_cost(p, scales, ("tilt",), mask=np.arange(nw) < 5) == 0.0
    assert group_cost(p, scales, ("tilt",), mask=np.arange(nw) >= 5) > 0.009


def test_every_effect_names_the_groups_that_carry_its_physics():
    groups = {"tilt", "yaw", "gyro", "wheel_rate", "position"}
    for e in ROBOT_EFFECTS:
        assert e.name in PHYSICAL_GROUPS, e.name  # each effect of the vocabulary says which groups it must improve
        assert set(PHYSICAL_GROUPS[e.name]) <= groups and PHYSICAL_GROUPS[e.name]
    # a torque scale must predict tilt or wheel rates better, not only the gyro
    assert "gyro" not in PHYSICAL_GROUPS["wheel_torque_scale"]
    assert set(PHYSICAL_GROUPS["wheel_torque_scale"]) == {"tilt", "wheel_rate"}


def test_at_bound_flags_a_value_pinned_at_its_parameter_bound():
    by_name = {e.name: e for e in ROBOT_EFFECTS}
    scale, latency = by_name["wheel_torque_scale"], by_name["actuation_latency"]
    lo, typ = scale.params[1].lower, scale.params[1].scale
    values = {
        scale.name: {"scale_0": 1.0, "scale_1": lo + 0.5 * AT_BOUND * typ, "scale_2": 0.9},
        latency.name: {"delay": 0.015},
    }
    p = _prediction({"tilt": np.zeros((3, 4, 2))}, {"tilt": np.zeros((3, 4, 2))})
    s = Scored((scale, latency), values, None, p, 0.0, 0.0)
    assert at_bound(s) == {"wheel_torque_scale": ["scale_1"]}
    values[scale.name]["scale_1"] = lo + 2 * AT_BOUND * typ
    assert at_bound(s) == {}
    # a contact time constant of 5 ms (range 4-200 ms, typical size 10 ms) is a finding, not a bound
    soft = by_name["wheel_contact_softness"]
    s = Scored((soft,), {soft.name: {"timeconst": 0.005}}, None, p, 0.0, 0.0)
    assert at_bound(s) == {}
    s.values[soft.name]["timeconst"] = soft.params[0].lower
    assert at_bound(s) == {"wheel_contact_softness": ["timeconst"]}
