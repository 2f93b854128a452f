"""The robot diagnosis's result, its report (JSON) and the report's console text.

:class:`RobotDiagnosis` gathers what the selection in :mod:`robot_sysid.diagnosis.diagnose` produced;
:func:`build_report` turns it into the report (errors as normalised costs and NRMSE per signal, the floor,
the located mismatch, findings with their parameters in SI units); :func:`format_report` is the text
``ballbot diagnose`` prints for a report.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from robot_sysid.diagnosis.effects import Excitation, RobotEffect
from robot_sysid.diagnosis.fit import EffectFit, Scales, signal_errors, window_costs
from robot_sysid.diagnosis.floor import SensorNoise
from robot_sysid.diagnosis.predict import SIGNAL_UNITS, Prediction, RestModel, Windows
from robot_sysid.diagnosis.verdict import structure_signature
from robot_sysid.recording import RobotRecording
from sysid.output import jsonable


@dataclass
class Scored:
    """A model variant scored on the restarts."""

    effects: tuple[RobotEffect, ...]
    values: dict[str, dict[str, float]]
    fit: EffectFit | None
    prediction: Prediction  # on all restarts
    train_cost: float
    test_cost: float


@dataclass
class RobotDiagnosis:
    """What a robot diagnosis produced: its restarts, the models scored on them, the selection and the verdict."""

    rec: RobotRecording
    rest_model: RestModel  # the model diagnosed against
    horizon_s: float  # s, prediction horizon after each restart
    stride_s: float  # s, between the uniform restarts
    turn_onset_restarts: int  # restarts added just before hard turn starts and stops
    excluded: dict  # spans left out of the restarts (falls, IMU jumps, held still) and how many restarts they took
    split: str  # how the held-out restarts are chosen
    windows: Windows  # the restarts, isolated events left out
    test: np.ndarray  # held-out mask over ``windows``
    scales: Scales  # per-signal scales of the costs
    events: dict  # the isolated events left out of the fit and the scores (the report's entry)
    excitation: Excitation
    sensor_noise: SensorNoise
    not_tested: list[dict]  # effects the recording cannot test, with the reason
    tested_one_way: list[dict]  # effects it tests in one direction only, with the reason
    screening: list[list[dict]]  # per selection step, each candidate's one-step training gain
    nominal: Scored
    final: Scored  # the nominal model with the accepted effects
    accepted: list[dict]  # evidence per accepted effect: held-out gain, paired t, indistinguishable alternatives
    bounds: dict[str, dict]  # per effect, the parameters bounded from one side only
    floor: Prediction  # the nominal model's model-consistent floor
    floor_cost: float  # its cost
    floor_cost_after: float  # the floor the improved model is judged against (the higher of the two)
    excess_before: float  # nominal cost / floor cost
    excess_after: float  # improved cost / its floor cost
    verdict: str  # explained, unexplained or no_missing_physics
    regimes: dict[str, np.ndarray]  # per regime, the restarts whose horizon is in it
    flagged: np.ndarray  # restarts whose nominal error stands out
    excess_after_nominal_floor: float = float("nan")  # improved cost / the nominal model's floor cost
    verdict_reason: str = ""  # why the verdict is what it is
    warnings: list[str] = field(default_factory=list)  # what the verdict rule found off (low excess, floor)
    at_bound: dict[str, list[str]] = field(default_factory=dict)  # per effect, the parameters pinned at a bound
    rejected: list[dict] = field(default_factory=list)  # fitted candidates whose own signal groups did not improve
    effective: bool = False  # the findings stand in for a structural difference (verdict rule 1): effective values


def t_ranges(rec: RobotRecording, windows: Windows, mask: np.ndarray) -> list[list[float]]:
    """Merged [t0, t1] ranges [s, recording time] of the flagged restarts' horizons."""
    out: list[list[float]] = []
    for k in windows.start[mask]:
        a, b = float(rec.t[k]), float(rec.t[k + windows.horizon])
        if out and a <= out[-1][1] + 1e-9:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return [[round(a, 3), round(b, 3)] for a, b in out]


def build_report(r: RobotDiagnosis) -> dict:
    """The robot diagnosis report (without its ``wall_s``): numbers as Python floats, NaN/inf as None."""
    nominal, final, scales, test = r.nominal, r.final, r.scales, r.test
    floor_sig = signal_errors(r.floor, scales)
    nom_sig = signal_errors(nominal.prediction, scales, test)
    fin_sig = signal_errors(final.prediction, scales, test)
    mismatch = _mismatch(r, nom_sig, floor_sig)
    findings = _findings(r, nom_sig, fin_sig, mismatch["structure"])
    report = {
        "kind": "robot",
        "verdict": r.verdict,
        "verdict_reason": r.verdict_reason,
        "structure_differs": r.effective,
        "warnings": list(r.warnings),
        "baseline": {
            "heldout_cost": nominal.test_cost,
            "train_cost": nominal.train_cost,
            "heldout_nrmse": nom_sig,
            "excess": r.excess_before,
        },
        "improved": {
            "heldout_cost": final.test_cost,
            "heldout_nrmse": fin_sig,
            "excess": r.excess_after,
            "excess_nominal_floor": r.excess_after_nominal_floor,
            "effects": [e.name for e in final.effects],
            "floor_cost": r.floor_cost_after,
        },
        "noise_floor": {"cost": r.floor_cost, "nrmse": floor_sig, "sensor_noise": r.sensor_noise.to_json()},
        "mismatch": mismatch,
        "findings": findings if r.verdict == "explained" else [],
        "partial_findings": findings if r.verdict != "explained" else [],
        "rejected": r.rejected,
        "not_tested": r.not_tested,
        "screening": r.screening,
        "prediction": {
            "horizon_s": r.horizon_s,
            "horizon_samples": r.windows.horizon,
            "restarts": int(len(r.windows.start)),
            "restarts_heldout": int(test.sum()),
            "split": r.split,
            "turn_onset_restarts": r.turn_onset_restarts,
            "excluded_spans": r.excluded["spans"],
            "restarts_excluded": r.excluded["restarts"],
            "stride_s": r.stride_s,
            # fields the log did not record, and how they were made (a gyro from the orientation, a constant)
            "derived": dict(getattr(r.rec, "derived", None) or {}),
        },
        "excitation": r.excitation.__dict__,
        "recording": {
            "duration_s": float(r.rec.t[-1] - r.rec.t[0]),
            "rate_hz": float(1.0 / np.median(np.diff(r.rec.t))),
            "timing": getattr(r.rec, "timing", None),
        },
        "tested_one_way": r.tested_one_way,
    }
    return jsonable(report)


def _mismatch(r: RobotDiagnosis, nom_sig: dict[str, float], floor_sig: dict[str, float]) -> dict:
    """Where the nominal model misses: signals by excess over the floor, time ranges, regimes, events."""
    wc_nom = window_costs(r.nominal.prediction, r.scales)
    wc_fin = window_costs(r.final.prediction, r.scales)
    regime_rows = {}
    for name, mask in r.regimes.items():
        if mask.any():
            regime_rows[name] = {
                "restarts": int(mask.sum()),
                "excess_before": round(float(np.mean(wc_nom[mask]) / r.floor_cost), 3),
                "excess_after": round(float(np.mean(wc_fin[mask]) / r.floor_cost), 3),
            }
    signals = sorted(nom_sig, key=lambda s: -nom_sig[s] / max(floor_sig[s], 1e-12))
    ratio = {s: round(nom_sig[s] / max(floor_sig[s], 1e-12), 3) for s in signals}
    return {
        "signals": [{"signal": s, "units": SIGNAL_UNITS[s], "excess": ratio[s]} for s in signals],
        # the pattern that points to the model's structure when no effect removes a large excess (or None)
        "structure": structure_signature(ratio, r.excess_before, r.excess_after),
        "t_ranges": t_ranges(r.rec, r.windows, r.flagged),
        "regimes": regime_rows,
        "restarts_flagged": int(r.flagged.sum()),
        "events": r.events,
    }


STANDS_IN_FOR = (
    "a difference of the model's structure that the vocabulary does not name (geometry, contact, mass distribution "
    "or numerics): the value is an effective one that predicts held-out data better, not a measured physical value"
)


def stands_in_for(e: RobotEffect, effective: bool, structure: dict | None = None) -> str:
    """What a finding of ``e`` stands for: a structural difference (``effective``, or the one the located
    mismatch's ``structure`` signature points to) and, for an effect whose parameter is an aggregate
    (``aggregate_of``), every physical difference it lumps together."""
    parts = [STANDS_IN_FOR] if effective else []
    if structure and structure.get("signature") != "unlocated" and not effective:
        parts.append(f"the difference of the model's structure the located mismatch points to: {structure['pattern']}")
    if e.aggregate_of:
        parts.append(
            f"an aggregate: the value is the lumped difference of {'; '.join(e.aggregate_of)}; the finding says "
            "by how much the aggregate differs, not which of these does"
        )
    return ". ".join(parts)


def _findings(
    r: RobotDiagnosis, nom_sig: dict[str, float], fin_sig: dict[str, float], structure: dict | None = None
) -> list[dict]:
    """One entry per effect of the final model: values, units, nominal values, 95 % intervals, evidence, MJCF."""
    final, rm = r.final, r.rest_model
    findings = []
    for i, e in enumerate(final.effects):
        vals = final.values[e.name]
        ci95 = {k: list(v) for k, v in (final.fit.ci95[e.name] if final.fit else {}).items()}
        one_sided = r.bounds.get(e.name, {})
        for p in e.params:  # a value bounded from one side only: from its bound to the parameter's limit
            if p.name in one_sided:
                b = one_sided[p.name]
                ci95[p.name] = [b["value"], p.upper] if b["bound"] == "lower" else [p.lower, b["value"]]
        stands_for = stands_in_for(e, r.effective, structure)
        findings.append(
            {
                "effect": e.name,
                "physics": e.physics,
                "params": {k: float(v) for k, v in vals.items()},
                "units": {p.name: p.units for p in e.params},
                "nominal": e.nominal(rm.m, rm.idx),
                "ci95": ci95,
                "one_sided": one_sided,
                "at_bound": e.name in r.at_bound,
                "at_bound_params": list(r.at_bound.get(e.name, [])),
                "heldout_cost_before": r.nominal.test_cost,
                "heldout_cost_after": final.test_cost,
                "heldout_nrmse_before": nom_sig,
                "heldout_nrmse_after": fin_sig,
                "evidence": r.accepted[i] if i < len(r.accepted) else {},
                "mjcf": e.mjcf,
                "native": e.native,
                "effective": r.effective,
                "aggregate_of": list(e.aggregate_of),
                **({"stands_in_for": stands_for} if stands_for else {}),
            }
        )
    return findings


def format_report(r: dict) -> str:
    """The console text of a robot diagnosis report (with its ``written_model`` when there is one)."""
    b, imp = r["baseline"], r["improved"]
    lines = [f"verdict: {r['verdict']}" + (f" ({r['verdict_reason']})" if r.get("verdict_reason") else "")]
    p = r["prediction"]
    lines.append(
        f"prediction from measured states: {p['restarts']} restarts ({p['restarts_heldout']} held out), horizon "
        f"{p['horizon_s']:g} s; error / floor {b['excess']:.2f} nominal -> {imp['excess']:.2f}"
    )
    if r.get("wiring"):
        lines.append(r["wiring"]["message"])
    lines.append(
        "held-out NRMSE per signal (nominal -> improved): "
        + ", ".join(f"{k} {v:.3f}->{imp['heldout_nrmse'][k]:.3f}" for k, v in b["heldout_nrmse"].items())
    )
    for i, f in enumerate(r["findings"], 1):
        params = ", ".join(f"{k}={v:.4g} {f['units'][k]}" for k, v in f["params"].items())
        lines.append(
            f"finding {i}: {f['effect']} ({params})  held-out cost {f['heldout_cost_before']:.4g} -> "
            f"{f['heldout_cost_after']:.4g}"
        )
        lines.append(f"    in MJCF: {f['mjcf']}")
        if f.get("stands_in_for"):
            lines.append(f"    stands for: {f['stands_in_for']}")
        for alt in f["evidence"].get("indistinguishable_from", []):
            t_alt = alt["paired_t_vs_finding"]
            how = "screened alike, held-out" if alt.get("by") == "screening gain" else "as well explained by"
            lines.append(f"    {how} {alt['effect']} (paired t {t_alt:.1f}): {alt['tell_apart']}")
    for f in r.get("partial_findings", []):
        pinned = f" (pinned at a bound: {', '.join(f['at_bound_params'])})" if f.get("at_bound") else ""
        kind = "effective (stands in for a structural difference)" if f.get("effective") else "partial"
        lines.append(f"{kind} (does not explain the mismatch): {f['effect']} {f['params']}{pinned}")
        if f.get("stands_in_for"):
            lines.append(f"    stands for: {f['stands_in_for']}")
    for f in r.get("rejected", []):
        lines.append(f"rejected: {f['effect']}: {f['reason']}")
    mm = r["mismatch"]
    if r["verdict"] != "no_missing_physics":
        sig = ", ".join(f"{s['signal']} x{s['excess']:.1f}" for s in mm["signals"][:3])
        where = ", ".join(f"{a:.1f}-{b:.1f}" for a, b in mm["t_ranges"][:5]) + (
            " ..." if len(mm["t_ranges"]) > 5 else ""
        )
        lines.append(f"mismatch: signals {sig}; t {where or 'none singled out'} s")
        worst = sorted(mm["regimes"].items(), key=lambda kv: -kv[1]["excess_before"])[:3]
        lines.append("    regimes: " + ", ".join(f"{k} x{v['excess_before']:.1f}" for k, v in worst))
        st = mm.get("structure")
        if st:
            lines.append(f"    structure ({st['signature']}): {st['pattern']}; {st['reason']}")
    for n in r["not_tested"]:
        lines.append(f"not tested: {n['effect']}: {n['reason']}")
    for n in r.get("tested_one_way", []):
        lines.append(f"tested one way only: {n['effect']}: {n['reason']}")
    w = r.get("written_model")
    if w:
        lines.append(
            f"written model {w['model']}: held-out cost {w['heldout_cost_nominal']:.4g} nominal -> "
            f"{w['heldout_cost_improved']:.4g} improved (same {w['restarts_heldout']} restarts)"
        )
    lines.append(f"diagnosis took {r['wall_s']:.1f} s")
    return "\n".join(lines)
