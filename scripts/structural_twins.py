"""Robot diagnosis on twins whose structure is not the model's: does it name an effect it should not, and does it
still name a concealed effect first?

Each case runs the robot twin (rl.twin) with one structural difference from the model the diagnosis predicts
with (another integrator and physics step, radii and wheel angles off, rollers of another shape and count, the
contacts' softness and rolling friction, the torso's inertia off-diagonal and the arms moved; the kinds in
``STRUCTURES``), alone or with a concealed effect of the vocabulary on top (``CONCEALED``), balanced by the
nominal LQR through the seeded mixed script, and diagnoses the recording against the nominal model.

Judged per case:
- no concealed effect: ``no_missing_physics`` with no finding, or ``unexplained`` with no finding (honest:
  the mismatch stays located), pass; findings of an ``unexplained`` report that the report marks
  ``effective`` (standing in for a structural difference), ``effective`` (honest); partial findings of an
  ``unexplained`` report whose located mismatch has a structural signature (``mismatch.structure``: the findings
  stand in for the difference it points to), ``structure`` (honest); other partial findings of an
  ``unexplained`` report, ``partial``; findings of an ``explained`` report whose effects are all aggregates that
  the report says they stand for (``aggregate_of``, ``stands_in_for``: the CoM offset is the first moment of all
  the mass above the ball), ``aggregate`` (honest); any other finding of an ``explained`` report is a physical
  claim about a twin that differs only in its structure, ``claim``;
- a concealed effect: the families' rule (``scripts/robot_diagnosis_families.py``'s ``judge``: the right
  effect first, its parameter within the families' tolerance, latency 3 ms, torque scale 0.16; ``tie`` when it
  is the first finding's indistinguishable alternative); the table adds how many findings of an ``explained``
  report name another effect (claims the twin does not bear out).

Rows are written after every case (``--json``), and the Markdown table at the end (``--md``).

    nice -n 10 python scripts/structural_twins.py --seeds 2 --duration 30 --stride 0.3 \\
        --json docs/results/structural_twins.json --md docs/results/structural_twins.md
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

STRUCTURES: dict[str, list[str]] = {
    # kind: the twin's structural difference (rl.twin --twin-effect items)
    "numerics": ["timestep_ms=0.5", "solver_iterations=20", "solver_tolerance=1e-6", "noslip_iterations=3"],
    "integrator": ["integrator=rk4"],
    "ball_radius": ["ball_radius_scale=1.01"],
    "wheel_geometry": [
        "wheel_radius_scale=0.99",
        "wheel_zenith_offset_deg=0.5",
        "wheel_azimuth_offset_1_deg=1",
        "wheel_azimuth_offset_2_deg=-0.5",
    ],
    "rollers": ["n_rollers=10", "roller_primitive=capsule", "roller_radius_scale=1.03"],
    "contact": [
        "floor_contact_timeconst=0.01",
        "floor_contact_dampratio=0.7",
        "wheel_contact_dampratio=0.7",
        "wheel_rolling_friction=0.0005",
    ],
    "mass": ["torso_inertia_ixy=0.005", "torso_inertia_ixz=0.02", "arm_offset_x=0.03"],
}
CONCEALED: dict[str, tuple[list[str], dict]] = {
    # name: (vocabulary effect on top, the families' expectation)
    "none": ([], {}),
    "latency": (["latency=0.02"], {"effect": "actuation_latency", "param": ("delay", 0.02), "tol": 0.003}),
    "scale": (
        ["wheel_torque_scale_1=0.8"],
        {"effect": "wheel_torque_scale", "param": ("scale_1", 0.8), "tol": 0.16},
    ),
    "com": (["com_offset_x=0.02"], {"effect": "torso_com_offset", "param": ("dx", 0.02), "tol": 0.005}),
}


# the structure kinds whose difference an aggregate effect (a CoM offset, an IMU tilt, the torso's mass) can honestly
# lump: an aggregate finding on any other kind is graded a claim
AGGREGATE_KINDS = ("mass",)


def judge_structural(report: dict, kind: str) -> tuple[str, str]:
    """No concealed effect on a twin of structure ``kind``: ('pass' | 'aggregate' | 'effective' | 'structure' |
    'partial' | 'claim', detail)."""
    named = [f["effect"] for f in report["findings"]]
    partial = [f["effect"] for f in report.get("partial_findings", [])]
    if named and kind in AGGREGATE_KINDS and all(f.get("aggregate_of") for f in report["findings"]):
        return "aggregate", f"explained by {named}, each said to be an aggregate (stands_in_for)"
    if named:
        return "claim", f"explained by {named}"
    structure = (report.get("mismatch") or {}).get("structure")
    if partial and all(f.get("effective") for f in report["partial_findings"]):
        return "effective", f"{report['verdict']}, effective {partial} (standing in for the structure)"
    if partial and structure and structure.get("signature") != "unlocated":
        return "structure", f"{report['verdict']}, {partial} standing in for the {structure['signature']} signature"
    if partial:
        return "partial", f"{report['verdict']}, partial {partial}"
    return "pass", report["verdict"]


def _findings(report: dict) -> list[dict]:
    out = []
    for f in report["findings"] + report.get("partial_findings", []):
        out.append(
            {
                "effect": f["effect"],
                "params": {k: round(float(v), 6) for k, v in f["params"].items()},
                "heldout_gain": f["evidence"].get("heldout_gain"),
                "paired_t": f["evidence"].get("paired_t"),
                "effective": bool(f.get("effective")),
                "aggregate_of": list(f.get("aggregate_of", [])),
            }
        )
    return out


def run_case(kind: str, concealed: str, seed: int, args: argparse.Namespace, setup, model, judge) -> dict:
    from rl.twin import BalanceScript, TwinFallError, TwinRunOptions, parse_effects, run_twin
    from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot

    items = STRUCTURES[kind] + CONCEALED[concealed][0]
    row: dict = {"structure": kind, "concealed": concealed, "twin": items, "seed": seed, "duration_s": args.duration}
    t0 = time.perf_counter()
    try:
        rec = run_twin(
            None,
            parse_effects(items),
            BalanceScript(seed=seed, duration=args.duration),
            TwinRunOptions(seed=seed),
            setup=setup,
        )
    except TwinFallError as exc:
        return {**row, "status": "fell", "detail": str(exc)[:200]}
    row["twin_wall_s"] = round(time.perf_counter() - t0, 1)
    t1 = time.perf_counter()
    effects = () if args.mismatch_only else RobotDiagnosisOptions().effects
    report, _ = diagnose_robot(rec, model, RobotDiagnosisOptions(stride_s=args.stride, effects=effects))
    row["diagnosis_wall_s"] = round(time.perf_counter() - t1, 1)
    mm = report["mismatch"]
    located = {
        "signals_all": {s["signal"]: s["excess"] for s in mm["signals"]},
        "regimes": {k: v["excess_before"] for k, v in mm["regimes"].items()},
        "structure_signature": mm.get("structure"),
    }
    if args.mismatch_only:  # no effect screened: the structural signature (which needs the findings' excess) is not
        located.pop("structure_signature")
        return {**row, "status": "located", "excess": [report["baseline"]["excess"]], **located}
    exp = CONCEALED[concealed][1]
    status, detail = judge(report, exp) if exp else judge_structural(report, kind)
    sig = report["mismatch"]["signals"]
    return {
        **row,
        "status": status,
        "detail": detail,
        "verdict": report["verdict"],
        "findings": _findings(report),
        "excess": [report["baseline"]["excess"], report["improved"]["excess"]],
        "mismatch_signals": {s["signal"]: s["excess"] for s in sig[:3]},
        "restarts_flagged": report["mismatch"]["restarts_flagged"],
        "restarts": report["prediction"]["restarts"],
        **located,
    }


def _wrong_claims(row: dict) -> str:
    """With a concealed effect and the verdict ``explained``: how many findings name another effect (physical
    claims the twin does not bear out), as text for the status column."""
    exp = CONCEALED[row["concealed"]][1]
    if not exp or row["verdict"] != "explained":
        return ""
    n = sum(f["effect"] != exp["effect"] for f in row["findings"])
    return f", {n} other finding{'s' if n != 1 else ''}" if n else ""


def table(rows: list[dict]) -> str:
    """Markdown: one line per case."""
    lines = [
        "| structure | concealed | seed | status | verdict | named (fitted) | excess nominal -> after | top signals "
        "| structure signature |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["status"] == "fell":
            lines.append(f"| {r['structure']} | {r['concealed']} | {r['seed']} | fell | - | - | - | - | - |")
            continue
        named = "; ".join(
            f"`{f['effect']}` " + ", ".join(f"{k} {v:.4g}" for k, v in f["params"].items()) for f in r["findings"]
        )
        if named and r["verdict"] != "explained":
            named = "partial: " + named
        sig = ", ".join(f"{k} x{v:.1f}" for k, v in r["mismatch_signals"].items())
        status = r["status"] + _wrong_claims(r)
        lines.append(
            f"| {r['structure']} | {r['concealed']} | {r['seed']} | {status} | `{r['verdict']}` | {named or '-'} "
            f"| {r['excess'][0]:.2f} -> {r['excess'][1]:.2f} | {sig} "
            f"| {(r.get('structure_signature') or {}).get('signature', '-')} |"
        )
    return "\n".join(lines) + "\n"


def located_table(rows: list[dict]) -> str:
    """Markdown for ``--mismatch-only`` rows: every signal group's excess over its floor (NRMSE ratio)."""
    groups = ("tilt", "gyro", "wheel_rate", "yaw", "position")
    lines = [
        "| structure | concealed | seed | excess nominal | " + " | ".join(groups) + " |",
        "|---|---|---|---|" + "---|" * len(groups),
    ]
    for r in rows:
        if r["status"] == "fell":
            lines.append(f"| {r['structure']} | {r['concealed']} | {r['seed']} | fell |" + " - |" * len(groups))
            continue
        sig = " | ".join(f"{r['signals_all'].get(g, float('nan')):.2f}" for g in groups)
        lines.append(f"| {r['structure']} | {r['concealed']} | {r['seed']} | {r['excess'][0]:.2f} | {sig} |")
    return "\n".join(lines) + "\n"


def rejudge(rows: list[dict], located: list[dict]) -> list[dict]:
    """The rows with nothing concealed judged again by :func:`judge_structural` with the effects' ``aggregate_of``
    (rows made before the report carried it; the diagnosis's numbers do not change with it), and the structural
    signature (:func:`robot_sysid.diagnosis.verdict.structure_signature`) of every row that has a located row of
    the same twin (``--mismatch-only``: every signal's excess, the same nominal excess) from this row's excesses.
    A changed status keeps the old one as ``status_at_run``."""
    from robot_sysid.diagnosis.effects import ROBOT_EFFECTS
    from robot_sysid.diagnosis.verdict import structure_signature

    aggregate = {e.name: list(e.aggregate_of) for e in ROBOT_EFFECTS}
    where = {(r["structure"], r["concealed"], r["seed"], r["duration_s"]): r for r in located if "signals_all" in r}
    out = []
    for r in rows:
        r = dict(r)
        loc = where.get((r["structure"], r["concealed"], r["seed"], r["duration_s"]))
        if r["status"] == "fell":
            out.append(r)
            continue
        if loc is not None and abs(loc["excess"][0] - r["excess"][0]) <= 1e-9 * r["excess"][0]:
            r["signals_all"] = loc["signals_all"]
            r["structure_signature"] = structure_signature(loc["signals_all"], *r["excess"])
        if r["concealed"] == "none":
            found = [
                {**f, "aggregate_of": f.get("aggregate_of") or aggregate.get(f["effect"], [])} for f in r["findings"]
            ]
            explained = r["verdict"] == "explained"
            status, detail = judge_structural(
                {
                    "verdict": r["verdict"],
                    "findings": found if explained else [],
                    "partial_findings": [] if explained else found,
                    "mismatch": {"structure": r.get("structure_signature")},
                },
                r["structure"],
            )
            if status != r["status"]:
                r.update(status_at_run=r["status"], status=status, detail=detail, findings=found)
        out.append(r)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--structures", default=",".join(STRUCTURES), help="comma-separated kinds of STRUCTURES")
    ap.add_argument("--concealed", default="none,latency,scale", help="comma-separated names of CONCEALED")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--duration", type=float, default=30.0, help="twin recording [s]")
    ap.add_argument("--stride", type=float, default=0.3, help="s between the diagnosis's restarts")
    ap.add_argument("--json", default=None, help="rows (rewritten after every case; existing rows are kept)")
    ap.add_argument("--md", default=None, help="Markdown table of all rows")
    ap.add_argument(
        "--mismatch-only",
        action="store_true",
        help="no effect screened: only the nominal model's located mismatch (every signal's excess, the regimes)",
    )
    ap.add_argument(
        "--rejudge",
        default=None,
        metavar="LOCATED_JSON",
        help="run no twin: judge the --json rows again and add the structural signature from these located rows",
    )
    args = ap.parse_args()
    if args.rejudge:
        if not (args.json and Path(args.json).exists() and Path(args.rejudge).exists()):
            ap.exit(2, "--rejudge needs an existing --json file of rows and an existing located-rows file\n")
        if args.md and Path(args.md).resolve() in (Path(args.json).resolve(), Path(args.rejudge).resolve()):
            ap.exit(2, f"--md {args.md} would overwrite an input of --rejudge\n")
        sys.path[:0] = [str(Path(__file__).resolve().parent.parent)]
        try:
            rows = rejudge(json.loads(Path(args.json).read_text()), json.loads(Path(args.rejudge).read_text()))
        except (json.JSONDecodeError, KeyError, TypeError, IndexError) as exc:
            ap.exit(2, f"--rejudge: {args.json} or {args.rejudge} is not a file of rows this script wrote ({exc!r})\n")
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
        if args.md:
            Path(args.md).write_text(table(rows))
        return 0
    kinds, conc = args.structures.split(","), args.concealed.split(",")
    bad = [k for k in kinds if k not in STRUCTURES] + [c for c in conc if c not in CONCEALED]
    if bad:
        ap.exit(2, f"unknown {', '.join(bad)}; structures {', '.join(STRUCTURES)}, concealed {', '.join(CONCEALED)}\n")

    here = Path(__file__).resolve().parent
    sys.path[:0] = [str(here.parent), str(here)]  # the project and the robot families' judge
    from robot_diagnosis_families import judge

    from model_gen.robot import build_robot_spec
    from rl.twin import nominal_setup

    model, setup = build_robot_spec().compile(), nominal_setup(None, 100.0)
    rows: list[dict] = json.loads(Path(args.json).read_text()) if args.json and Path(args.json).exists() else []
    done = {(r["structure"], r["concealed"], r["seed"], r["duration_s"]) for r in rows}
    # seed by seed, the structure alone before the concealed effects: a short run still covers every kind
    order = [(k, c, s) for s in range(args.seed0, args.seed0 + args.seeds) for c in conc for k in kinds]
    for kind, concealed, seed in order:
        if (kind, concealed, seed, args.duration) in done:
            continue
        row = run_case(kind, concealed, seed, args, setup, model, judge)
        rows.append(row)
        print(
            f"{row['status']:5s} {kind:14s} {concealed:8s} seed {seed}  {row.get('detail', '')}  "
            f"excess {row.get('excess')}  ({row.get('twin_wall_s')} + {row.get('diagnosis_wall_s')} s)",
            flush=True,
        )
        if args.json:
            Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
        if args.md:
            Path(args.md).write_text(located_table(rows) if args.mismatch_only else table(rows))
    n_ok = sum(r["status"] in ("pass", "tie") for r in rows)
    walls = [r["diagnosis_wall_s"] for r in rows if "diagnosis_wall_s" in r]
    print(f"{n_ok}/{len(rows)} pass or tie; median {np.median(walls) if walls else 0:.0f} s per diagnosis")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
