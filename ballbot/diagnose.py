"""``ballbot diagnose RECORDING [--fit FIT.json] [--json REPORT] [--plots DIR] [--write-model OUT.xml]``."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ballbot.cli import warn
from ballbot.paths import output_dir, output_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("recordings", nargs="+", metavar="RECORDING", help="CSV or MCAP recording(s) of one motor")
    p.add_argument("--fit", metavar="FIT.json", help="fit report whose J, Dc, Dv start the baseline")
    p.add_argument("--json", metavar="REPORT", help="write the diagnosis report (JSON) here")
    p.add_argument("--plots", metavar="DIR", help="write PNG plots here")
    p.add_argument(
        "--write-model", metavar="OUT.xml", help="write the improved bench-rig MJCF and confirm it in MuJoCo"
    )
    p.add_argument("--motor", help="diagnose this motor (default: the only one)")
    p.add_argument("--holdout", type=float, default=0.3, metavar="FRACTION", help="time-split hold-out (default 0.3)")


def format_report(r: dict) -> str:
    lines = [f"verdict: {r['verdict']}"]
    b = r["baseline"]
    lines.append(
        f"baseline coulomb_viscous: J={b['params']['J']:.4g} Dc={b['params']['Dc']:.4g} "
        f"Dv={b['params']['Dv']:.4g}  held-out NRMSE {b['heldout_nrmse']:.4f}  (noise {r['noise_qd']:.3g} rad/s)"
    )
    for i, f in enumerate(r["findings"], 1):
        params = ", ".join(
            f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
            for k, v in f["params"].items()
            if not isinstance(v, list)
        )
        lines.append(
            f"finding {i}: {f['effect']} ({params})  held-out NRMSE {f['heldout_nrmse_before']:.4f} -> "
            f"{f['heldout_nrmse_after']:.4f}"
        )
        lines.append(f"    in MJCF: {f['mjcf']}")
    for f in r.get("partial", []):
        lines.append(
            f"partial (does not explain the residual): {f['effect']}  held-out NRMSE "
            f"{f['heldout_nrmse_before']:.4f} -> {f['heldout_nrmse_after']:.4f}"
        )
    for m in r["mismatch"]:
        where = []
        if "t_ranges" in m and m["t_ranges"]:
            where.append(
                "t "
                + ", ".join(f"{a:.2f}-{b:.2f}" for a, b in m["t_ranges"][:4])
                + (" ..." if len(m["t_ranges"]) > 4 else "")
                + " s"
            )
        if "q_range" in m:
            where.append(f"q {m['q_range'][0]:.2f}..{m['q_range'][1]:.2f} rad")
        if "freq_hz" in m:
            where.append(f"{m['freq_hz']:.2f} Hz")
        if "lag_s" in m:
            where.append(f"lag {m['lag_s'] * 1000:.0f} ms")
        if "harmonic" in m:
            where.append(f"{m['harmonic']} cycles/rev")
        lines.append(f"mismatch {m['kind']}: {'; '.join(where)}")
    for n in r["not_tested"]:
        lines.append(f"not tested: {n['effect']}{' (' + n['variant'] + ')' if 'variant' in n else ''}: {n['reason']}")
    mj = r.get("mujoco")
    if mj:
        lines.append(
            f"MuJoCo bench replay (held-out): NRMSE {mj['heldout_nrmse_nominal']:.4f} nominal -> "
            f"{mj['heldout_nrmse_improved']:.4f} improved"
            + (f"; not expressible natively: {', '.join(mj['not_native'])}" if mj["not_native"] else "")
            + (f"; model {mj['model']}" if mj.get("model") else "")
        )
    lines.append(f"diagnosis took {r['time_s']:.1f} s")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from sysid.diagnosis.selection import diagnose
    from sysid.errors import FitError
    from sysid.fit.batch import group_by_motor
    from sysid.fit.report import read_report
    from sysid.provenance import provenance
    from sysid.recording.load import load_recordings

    if not 0.1 <= args.holdout <= 0.5:
        raise FitError(f"--holdout must be within [0.1, 0.5], got {args.holdout}")
    output_file(args.json, "--json")
    output_dir(args.plots, "--plots")
    output_file(args.write_model, "--write-model")
    recordings = load_recordings(args.recordings)
    groups = group_by_motor(recordings)
    if args.motor is None and len(groups) > 1:
        raise FitError(f"recordings hold motors {', '.join(groups)}; choose one with --motor")
    motor = args.motor or next(iter(groups))
    if motor not in groups:
        raise FitError(f"no recording of motor {motor!r} (found {', '.join(groups)})")
    recs = groups[motor]
    warnings = []
    for rec in recs:
        for message in rec.validate():
            warnings.append(message)
            warn("ballbot diagnose", message)
    initial = None
    fit_info = None
    if args.fit:
        fit = read_report(args.fit)
        initial = {k: fit["params"][k]["value"] for k in ("J", "Dc", "Dv")}
        fit_info = {"path": fit["path"], "sha256": fit["sha256"]}
    diag = diagnose(recs, initial=initial, holdout=args.holdout)
    report = diag.report
    report["warnings"] = warnings
    if args.write_model:
        from model_gen.confirm import mujoco_confirmation

        report["mujoco"] = mujoco_confirmation(diag, recs, args.write_model)
    inputs = [
        {"path": p, "sha256": h, "motor": m} for p, h, m in dict.fromkeys((r.source, r.sha256, r.motor) for r in recs)
    ]
    if fit_info:
        inputs.append({"fit_report": fit_info["path"], "sha256": fit_info["sha256"]})
    report["provenance"] = provenance(inputs, {"holdout": args.holdout, "motor": motor})
    print(format_report(report))
    if args.plots:
        from sysid.diagnosis.plots import diagnosis_plots

        paths = diagnosis_plots(diag, args.plots, recs[0].dt)
        print("plots: " + ", ".join(str(p) for p in paths))
    if args.json:
        from sysid.output import jsonable

        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(jsonable(report), indent=2) + "\n")
        print(f"diagnosis report: {args.json}")
    return 0
