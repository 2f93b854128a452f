"""The robot diagnosis's verdict rule, on costs and floors alone (no simulation).

The excess is a model's prediction cost over the model-consistent floor (:mod:`robot_sysid.diagnosis.floor`).

- No accepted effect: ``no_missing_physics`` when the nominal excess is below EXCESS_LIMIT, else
  ``unexplained``.
- Accepted effects: ``explained`` only when all of these hold, else ``unexplained``:
  1. the excess after the findings, over the higher of the nominal model's floor and the improved model's
     own, is below EXPLAINED_EXCESS. Below max(EXPLAINED_EXCESS, EXPLAINED_SHARE x the nominal excess) but
     not below EXPLAINED_EXCESS, the findings predict held-out data much better yet leave more than a correct
     model leaves: they stand in for a difference of the model's structure the vocabulary does not name
     (``effective``: the values are effective ones, not the physics), and the verdict is ``unexplained``;
  2. the excess over the *nominal* model's floor falls too, by at least MIN_FALL of the nominal excess
     (an improved model whose own floor is high is otherwise judged against that floor only);
  3. at least one finding is not pinned at a bound of its parameters (a value at a bound says the fit ran
     out of range, not that it found the physics).
- Warnings: an excess below LOW_EXCESS (before or after the findings) says the floor or the data is off
  (the model predicts better than a correct model would), and an improved floor more than FLOOR_RATIO_WARN
  times the nominal one says the findings change what the restarts can rebuild.
"""

from __future__ import annotations

from dataclasses import dataclass

EXCESS_LIMIT = 1.6  # nominal error / floor above which the prediction misses
EXPLAINED_EXCESS = 1.6  # error / floor after the findings for ``explained``
EXPLAINED_SHARE = 0.3  # ... or this share of the nominal excess, when that is higher
MIN_FALL = 0.08  # the excess over the nominal floor must fall by this share of the nominal excess
# an excess below this says the floor or the data is off; correct models on the twins measured 0.71-1.06
# (docs/results/robot_diagnosis/families_seed0.json: nominal twins 0.75-0.96, after a right finding 0.71-1.36)
LOW_EXCESS = 0.65
FLOOR_RATIO_WARN = 2.0  # improved floor / nominal floor above which the floor itself is in question


@dataclass(frozen=True)
class VerdictCosts:
    """What the verdict is decided on: costs (mean over signal groups of NRMSE^2 [-]) on the same restarts."""

    nominal: float  # the nominal model's prediction cost
    final: float  # the model with the accepted effects
    floor: float  # the nominal model's floor cost
    floor_improved: float | None = None  # the improved model's own floor cost (None without effects)
    effects: int = 0  # accepted effects
    at_bound: int = 0  # of them, the findings pinned at a bound of a parameter


@dataclass(frozen=True)
class Verdict:
    """The verdict with the excesses it was decided on and the warnings it raises."""

    verdict: str  # explained, unexplained or no_missing_physics
    excess_before: float  # nominal cost / nominal floor
    excess_after: float  # final cost / the higher of the two floors
    excess_after_nominal_floor: float  # final cost / nominal floor
    floor_after: float  # the floor the final model is judged against
    reason: str  # why the verdict is what it is (one sentence)
    warnings: tuple[str, ...] = ()
    effective: bool = False  # the findings stand in for a structural difference (rule 1): effective values


def robot_verdict(c: VerdictCosts) -> Verdict:
    """The verdict of a robot diagnosis from its costs (module docstring)."""
    floor = max(c.floor, 1e-300)
    ex0 = c.nominal / floor
    floor_after = max(floor, c.floor_improved) if c.effects and c.floor_improved is not None else floor
    ex1 = c.final / floor_after
    ex1_nom = c.final / floor
    warnings = _warnings(c, ex0, ex1, ex1_nom, floor, floor_after)
    if not c.effects:
        if ex0 < EXCESS_LIMIT:
            return Verdict("no_missing_physics", ex0, ex0, ex0, floor, f"excess {ex0:.2f} < {EXCESS_LIMIT:g}", warnings)
        reason = f"excess {ex0:.2f} >= {EXCESS_LIMIT:g} and no effect of the vocabulary was accepted"
        return Verdict("unexplained", ex0, ex0, ex0, floor, reason, warnings)
    limit = max(EXPLAINED_EXCESS, EXPLAINED_SHARE * ex0)
    if ex1 >= limit:
        reason = f"excess after the findings {ex1:.2f} >= {limit:.2f}"
    elif ex1_nom > (1.0 - MIN_FALL) * ex0:
        reason = (
            f"the excess over the nominal model's floor does not fall ({ex0:.2f} -> {ex1_nom:.2f}); it falls only "
            "over the improved model's own floor"
        )
    elif c.at_bound >= c.effects:
        reason = "every finding is pinned at a bound of its parameters"
    elif ex1 >= EXPLAINED_EXCESS:
        reason = (
            f"the findings lower the excess {ex0:.2f} -> {ex1:.2f} but leave more than a correct model leaves "
            f"(>= {EXPLAINED_EXCESS:g}): they stand in for a difference of the model's structure that the vocabulary "
            "does not name; their values are effective, not physical"
        )
        return Verdict("unexplained", ex0, ex1, ex1_nom, floor_after, reason, warnings, effective=True)
    else:
        return Verdict("explained", ex0, ex1, ex1_nom, floor_after, f"excess {ex0:.2f} -> {ex1:.2f}", warnings)
    return Verdict("unexplained", ex0, ex1, ex1_nom, floor_after, reason, warnings)


def _warnings(c: VerdictCosts, ex0: float, ex1: float, ex1_nom: float, floor: float, floor_after: float) -> tuple:
    out = []
    low = [("nominal", ex0)] if ex0 < LOW_EXCESS else []
    if c.effects and ex1 < LOW_EXCESS:
        low.append(("after the findings", ex1))
    elif c.effects and ex1_nom < LOW_EXCESS:
        low.append(("after the findings over the nominal floor", ex1_nom))
    for name, v in low:
        out.append(
            f"excess {name} {v:.2f} is below {LOW_EXCESS:g}: the model predicts better than a correct model "
            "would, so the floor (the sensor noise estimated from the recording) or the data is off; not a success"
        )
    if c.effects and floor_after > FLOOR_RATIO_WARN * floor:
        out.append(
            f"the improved model's floor is {floor_after / floor:.1f}x the nominal one: the findings change what the "
            "restarts can rebuild from the sensors, so its excess is judged over the nominal floor too"
        )
    return tuple(out)


# The located mismatch's structural signature: with a large nominal excess the findings do not remove, the pattern
# of the signal groups' excesses (held-out NRMSE over the floor's) says which part of the model's structure differs.
# Measured on the structural twins (docs/results/structural_twins.json, located rows): rollers of another shape and
# count give yaw 11.1, wheel rate 8.1, tilt 3.8; softer contacts with rolling friction at the rollers give gyro
# 11.4, wheel rate 10.3, tilt 6.5, yaw 2.3; the torso inertia off-diagonal with the arms moved gyro 2.9, wheel rate
# 2.9, tilt 1.7, yaw 1.2.
STRUCTURE_EXCESS = 5.0  # nominal excess (cost over floor) from which a mismatch left over is read for structure
KINEMATIC_RATIO = 2.0  # yaw over tilt (and wheel rate over tilt, at 0.75 of it) for the wheel-ball map
ALIKE_SHARE = 0.5  # a group within this share of the largest excess misses "alike"


def structure_signature(signals: dict[str, float], excess_before: float, excess_after: float) -> dict | None:
    """The pattern of the signal groups' excesses ``signals`` (NRMSE over the floor's, per group) that points to the
    model's structure, when the nominal excess is at least STRUCTURE_EXCESS and the findings leave at least
    EXPLAINED_EXCESS (no effect of the vocabulary removes it); None otherwise.

    ``wheel_ball_map``: the yaw and the wheel rates miss far more than the tilt (the map between the wheels and the
    ball differs: roller shape and count, wheel and roller radii, wheel angles); ``balance_dynamics``: the tilt, the
    gyro and the wheel rates miss alike and the yaw far less (the balance dynamics differ: mass distribution and
    inertia, contact compliance, rolling resistance at a contact); ``unlocated`` otherwise."""
    if excess_before < STRUCTURE_EXCESS or excess_after < EXPLAINED_EXCESS or not signals:
        return None
    r = {g: float(v) for g, v in signals.items()}
    top = max(r.values())
    alike = sorted((g for g, v in r.items() if v >= ALIKE_SHARE * top), key=lambda g: -r[g])
    tilt, yaw, wheel = r.get("tilt", 0.0), r.get("yaw", 0.0), r.get("wheel_rate", 0.0)
    if tilt > 0 and yaw >= KINEMATIC_RATIO * tilt and wheel >= 0.75 * KINEMATIC_RATIO * tilt:
        name = "wheel_ball_map"
        pattern = (
            f"yaw x{yaw:.1f} and wheel rate x{wheel:.1f} over their floors, tilt x{tilt:.1f}: the map between the "
            "wheels and the ball differs (roller shape and count, wheel and roller radii, wheel angles)"
        )
    elif {"tilt", "gyro", "wheel_rate"} <= set(alike) and "yaw" not in alike:
        name = "balance_dynamics"
        pattern = (
            f"tilt x{tilt:.1f}, gyro x{r.get('gyro', 0.0):.1f} and wheel rate x{wheel:.1f} miss alike, yaw "
            f"x{yaw:.1f}: the balance dynamics differ (mass distribution and inertia, contact compliance, rolling "
            "resistance at a contact)"
        )
    else:
        name = "unlocated"
        pattern = "the largest excesses: " + ", ".join(f"{g} x{r[g]:.1f}" for g in alike)
    reason = (
        f"nominal excess {excess_before:.1f}; after the findings {excess_after:.2f} (>= {EXPLAINED_EXCESS:g}): no "
        "effect of the vocabulary removes it: a difference the vocabulary does not name (the model's structure, or "
        "an effect outside the vocabulary)"
    )
    return {"signature": name, "groups": alike, "pattern": pattern, "reason": reason}
