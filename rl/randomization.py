"""Domain randomization of the robot model: one config and one pure function of (model, rng, ranges)."""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from model_gen.index import RobotIndex
from model_gen.names import N_WHEELS
from sysid.fit.report import read_report
from sysid.provenance import sha256_file
from tribology.errors import BallbotError


class RandomizationError(BallbotError):
    """Randomization ranges that cannot be built from the given source."""


def ball_floor_geoms(m: mujoco.MjModel, idx: RobotIndex) -> tuple[list[int], list[int]]:
    """(explicit contact pairs, floor geoms) through which the ball touches the world body."""
    bg = set(idx.ball_geoms)
    pairs = [
        p
        for p in range(m.npair)
        if (m.pair_geom1[p] in bg and m.geom_bodyid[m.pair_geom2[p]] == 0)
        or (m.pair_geom2[p] in bg and m.geom_bodyid[m.pair_geom1[p]] == 0)
    ]
    floor = [g for g in range(m.ngeom) if m.geom_bodyid[g] == 0 and m.geom_contype[g] | m.geom_conaffinity[g]]
    return pairs, floor


def set_ball_floor_friction(
    m: mujoco.MjModel, idx: RobotIndex, slide: float | None = None, torsion: float | None = None
) -> None:
    """Set the ball-floor sliding / torsional friction in place.

    With explicit pairs their friction is set; otherwise the ball and floor geoms get the
    value (MuJoCo mixes geom friction by maximum, so the contact then has exactly this
    value; torsion only acts in condim >= 4 contacts, i.e. ball-floor).
    """
    pairs, floor = ball_floor_geoms(m, idx)
    if pairs:
        for p in pairs:
            if slide is not None:
                m.pair_friction[p, 0:2] = slide
            if torsion is not None:
                m.pair_friction[p, 2] = torsion
        return
    for g in (*idx.ball_geoms, *floor):
        if slide is not None:
            m.geom_friction[g, 0] = slide
        if torsion is not None:
            m.geom_friction[g, 1] = torsion


@dataclass(frozen=True)
class DomainRandomization:
    """Domain randomization ranges (uniform); None switches a channel off.

    floor_slide: ball-floor tangential friction coefficient; wheel_coulomb: wheel joint
    frictionloss [N m], drawn per wheel; torsion: ball-floor torsional friction [m]; wheel_delay: the
    wheel motors' actuator delay [s], one draw for the three (a model whose motors have a delay buffer
    long enough, ``check_randomization``). source: where the ranges come from ("paper", or the report
    they were taken from).
    """

    floor_slide: tuple[float, float] | None = (0.6, 1.2)
    wheel_coulomb: tuple[float, float] | None = (0.08, 0.12)
    torsion: tuple[float, float] | None = None
    source: str = "paper"
    wheel_delay: tuple[float, float] | None = None


def sample_randomization(rng: np.random.Generator, dr: DomainRandomization | None) -> dict[str, Any]:
    """Draw the friction values of one episode (floor slide, per-wheel Coulomb [N m], torsion [m])."""
    if dr is None:
        return {}
    out: dict[str, Any] = {}
    if dr.floor_slide:
        out["floor_slide"] = float(rng.uniform(*dr.floor_slide))
    if dr.wheel_coulomb:
        out["wheel_coulomb"] = rng.uniform(*dr.wheel_coulomb, size=N_WHEELS).tolist()
    if dr.torsion:
        out["torsion"] = float(rng.uniform(*dr.torsion))
    if dr.wheel_delay:
        out["wheel_delay"] = float(rng.uniform(*dr.wheel_delay))
    return out


def wheel_delay_capacity(m: mujoco.MjModel, idx: RobotIndex) -> float:
    """The longest wheel actuator delay [s] the motors' history buffers hold ((nsample - 1) x timestep;
    0 without a buffer), the least over the three wheels."""
    return float(min(max(int(m.actuator_history[a, 0]) - 1, 0) for a in idx.wheel_actuators) * m.opt.timestep)


def check_randomization(m: mujoco.MjModel, dr: DomainRandomization | None, where: str = "model") -> None:
    """RandomizationError in one line when ``m`` cannot take a draw of ``dr`` (a wheel delay beyond its buffer)."""
    if dr is None or not dr.wheel_delay:
        return
    cap = wheel_delay_capacity(m, RobotIndex.from_model(m))
    if dr.wheel_delay[1] > cap + 1e-12:
        raise RandomizationError(
            f"{where}: its wheel motors' delay buffers hold {cap * 1e3:.1f} ms, the randomized wheel delay "
            f"reaches {dr.wheel_delay[1] * 1e3:.1f} ms (give the motors a longer nsample)"
        )


def apply_randomization(m: mujoco.MjModel, idx: RobotIndex, values: dict[str, Any]) -> None:
    """Write sampled friction values into ``m`` in place."""
    set_ball_floor_friction(m, idx, slide=values.get("floor_slide"), torsion=values.get("torsion"))
    if "wheel_coulomb" in values:
        m.dof_frictionloss[list(idx.wheel_dofs)] = values["wheel_coulomb"]
    if "wheel_delay" in values:
        delay = float(values["wheel_delay"])
        if delay > wheel_delay_capacity(m, idx) + 1e-12:
            raise RandomizationError(f"a wheel delay of {delay * 1e3:.1f} ms is beyond the motors' delay buffers")
        m.actuator_delay[list(idx.wheel_actuators)] = delay


def domain_randomize(
    m: mujoco.MjModel, rng: np.random.Generator, dr: DomainRandomization | None = DomainRandomization()
) -> mujoco.MjModel:
    """A randomized copy of ``m`` (``m`` untouched): a pure function of (model, rng, ranges), either robot variant."""
    out = copy.deepcopy(m)
    apply_randomization(out, RobotIndex.from_model(out), sample_randomization(rng, dr))
    return out


def ranges_from_fit(report_path: str | Path, floor_frac: float = 0.2) -> DomainRandomization:
    """Wheel Coulomb range from a fit report: the Dc ci95, widened to at least +-floor_frac*Dc.

    The synthetic and bench fits give ci95 of a few 1e-6 N m, which would switch the
    randomization off; the floor (paper: 0.08-0.12 around 0.1, i.e. +-20 %) keeps it, and
    ``source`` says which of the two set the range.
    """
    r = read_report(report_path)
    dc = r["params"]["Dc"]
    v = float(dc["value"])
    ci = dc.get("ci95")
    half_ci = (float(ci[1]) - float(ci[0])) / 2 if ci else 0.0
    half = max(half_ci, floor_frac * abs(v))
    which = (
        "ci95" if half_ci >= floor_frac * abs(v) else f"ci95 (+-{half_ci:.2g} N m) widened to +-{floor_frac:.0%} of Dc"
    )
    return DomainRandomization(
        wheel_coulomb=(max(0.0, v - half), v + half),
        source=f"fit report {Path(report_path).name} sha256 {r['sha256'][:16]}: Dc {v:.4g} N m, {which}",
    )


# robot diagnosis effect -> (its parameter, the DomainRandomization channel it sets)
ROBOT_REPORT_CHANNELS = {
    "wheel_coulomb_friction": ("Dc", "wheel_coulomb"),
    "ball_floor_sliding_friction": ("mu_slide", "floor_slide"),
    "ball_floor_torsional_friction": ("mu_torsion", "torsion"),
    "actuation_latency": ("delay", "wheel_delay"),
}


def ranges_from_robot_report(
    report_path: str | Path, prior: DomainRandomization = DomainRandomization(), floor_frac: float = 0.2
) -> DomainRandomization:
    """Friction and wheel delay ranges from a robot diagnosis report (``ballbot diagnose --json``).

    Each channel whose effect is a finding (``ROBOT_REPORT_CHANNELS``) gets that finding's ci95 joined
    with +-``floor_frac`` of its value (a ci95 of a few 1e-6 would switch the channel off; as
    ``ranges_from_fit``); the others keep ``prior``'s range, and ``source`` says which (an effect the
    recording could not test keeps the prior: the recording says nothing about it)."""
    path = Path(report_path)
    try:
        report = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise RandomizationError(f"{path}: not a readable JSON report ({type(exc).__name__})") from None
    if not isinstance(report, dict) or report.get("kind") != "robot" or not isinstance(report.get("findings"), list):
        raise RandomizationError(f"{path}: not a robot diagnosis report (ballbot diagnose --json of a robot recording)")
    found = {f.get("effect"): f for f in report["findings"] if isinstance(f, dict)}
    ranges: dict[str, tuple[float, float] | None] = {}
    said = []
    for effect, (param, channel) in ROBOT_REPORT_CHANNELS.items():
        f = found.get(effect)
        if f is None:
            ranges[channel] = getattr(prior, channel)
            said.append(f"{channel} prior {ranges[channel]} ({effect} not a finding)")
            continue
        try:
            v = float(f["params"][param])
            lo, hi = (float(x) for x in f["ci95"][param])
        except (KeyError, TypeError, ValueError):
            raise RandomizationError(f"{path}: finding {effect} has no value and ci95 of {param}") from None
        band = floor_frac * abs(v)
        ranges[channel] = (max(0.0, min(lo, v - band)), max(hi, v + band))
        said.append(f"{channel} {ranges[channel][0]:.4g}-{ranges[channel][1]:.4g} from the ci95 of {param} {v:.4g}")
    return DomainRandomization(
        **ranges, source=f"robot diagnosis {path.name} sha256 {sha256_file(path)[:16]}: " + "; ".join(said)
    )
