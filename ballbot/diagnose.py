"""``ballbot diagnose RECORDING [--fit FIT.json] [--json REPORT] [--plots DIR] [--write-model OUT.xml]``.

A motor recording (one motor on a bench) goes to the motor diagnosis; a robot recording (the whole
robot balancing: ``tau_cmd_k``/``q_k``/``qd_k`` per wheel, IMU, ...), or any recording with
``--robot`` or ``--columns``, goes to the robot diagnosis against ``--model`` (or the robot generated
from ``--robot-config`` / ``--fit``, default the asRoBallet robot). Servo logs (``input: servo``, BAM JSON
or CSV/MCAP with the servo columns) go to the closed-loop servo diagnosis (:mod:`sysid.diagnosis.servo`,
``--holdout-by``/``--holdout-value``), with the held-out recordings replayed on the MuJoCo pendulum rig
(:mod:`model_gen.servo_replay`; ``--write-model`` writes that rig).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ballbot.cli import warn
from ballbot.paths import output_dir, output_file


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "recordings",
        nargs="+",
        metavar="RECORDING",
        help="CSV or MCAP recording(s) of one motor, servo logs (BAM JSON, ...), or one robot recording",
    )
    p.add_argument("--fit", metavar="FIT.json", help="fit report whose J, Dc, Dv start the baseline")
    p.add_argument("--json", metavar="REPORT", help="write the diagnosis report (JSON) here")
    p.add_argument("--plots", metavar="DIR", help="write PNG plots here")
    p.add_argument(
        "--write-model",
        metavar="OUT.xml",
        help="write the improved MJCF (the bench rig; the robot for a robot recording) and confirm it",
    )
    p.add_argument("--motor", help="diagnose this motor (default: the only one)")
    p.add_argument("--holdout", type=float, default=0.3, metavar="FRACTION", help="time-split hold-out (default 0.3)")
    sv = p.add_argument_group("servo logs (input: servo)")
    sv.add_argument(
        "--holdout-by",
        choices=("kp", "trajectory"),
        help="hold out every recording at one firmware kp or one trajectory (default: kp when the logs have two or "
        "more gains, else trajectory, else the last 30 %% of each)",
    )
    sv.add_argument(
        "--holdout-value",
        metavar="VALUE",
        help="with --holdout-by: the kp or trajectory held out (default: the lowest kp, or the last trajectory in "
        "sorted order)",
    )
    r = p.add_argument_group("robot recordings")
    r.add_argument(
        "--robot", action="store_true", help="the recording is of the whole robot (found by itself otherwise)"
    )
    r.add_argument("--model", metavar="MODEL.xml", help="robot MJCF to diagnose against (default: the generated robot)")
    r.add_argument(
        "--robot-config", metavar="FILE", help="generate the robot to diagnose against from this description"
    )
    r.add_argument("--columns", metavar="MAP.json", help="column map of a foreign robot log (names, scale, sign)")
    r.add_argument(
        "--horizon", type=float, default=None, metavar="S", help="prediction horizon after each restart [s] (0.25)"
    )
    r.add_argument(
        "--stride",
        type=float,
        default=None,
        metavar="S",
        help="time between restarts [s] (default: duration / 160, at least 0.2); larger is faster",
    )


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


def format_servo_report(r: dict) -> str:
    b, ho = r["baseline"], r["holdout"]
    held = f"{ho['by']} {ho['value']}" if "value" in ho else f"last {ho['fraction']:.0%} of each recording"
    lines = [f"verdict: {r['verdict']}"]
    lines.append(
        "baseline coulomb_viscous+dc_motor: "
        + " ".join(f"{k}={b['params'][k]:.4g}" for k in ("kt", "R", "J", "Dc", "Dv"))
        + f"  held-out MAE {b['heldout_mae_mrad']:.3f} mrad ({held}; floor {r['floor']['mae_mrad']:.3f} mrad)"
    )
    for c in r["candidates"]:
        lines.append(
            f"candidate {c['effect']}: held-out MAE {c['heldout_mae_mrad']:.3f} mrad "
            f"({100 * c['relative_change']:+.1f} %), {'accepted' if c['accepted'] else 'rejected'}: {c['reason']}"
        )
    for i, f in enumerate(r["findings"], 1):
        params = ", ".join(f"{k}={v:.4g} {f['units'][k]}" for k, v in f["params"].items())
        lines.append(
            f"finding {i}: {f['effect']} ({params})  held-out MAE {f['heldout_mae_mrad_before']:.3f} -> "
            f"{f['heldout_mae_mrad_after']:.3f} mrad"
        )
        lines.append(f"    in MJCF: {f['mjcf']}")
        for alt in f["evidence"].get("indistinguishable_from", []):
            lines.append(f"    as well explained by {alt} (held-out MAE within the floor margin)")
    for f in r["partial"]:
        lines.append(
            f"partial (does not explain the residual): {f['effect']}  held-out MAE "
            f"{f['heldout_mae_mrad_before']:.3f} -> {f['heldout_mae_mrad_after']:.3f} mrad"
        )
    for n in r["not_tested"]:
        lines.append(f"not tested: {n['effect']}: {n['reason']}")
    mj = r.get("mujoco_replay")
    if mj and "skipped" in mj:
        lines.append(f"MuJoCo replay skipped: {mj['skipped']}")
    elif mj:
        b, f = mj["baseline"], mj["final"]
        lines.append(
            f"MuJoCo pendulum replay (held-out): MAE {b['heldout_mae_mrad_mujoco']:.3f} mrad baseline -> "
            f"{f['heldout_mae_mrad_mujoco']:.3f} {f['model']} (reference simulator "
            f"{b['heldout_mae_mrad_reference']:.3f} -> {f['heldout_mae_mrad_reference']:.3f})"
            + (f"; not expressible natively: {', '.join(f['not_native'])}" if f["not_native"] else "")
            + (f"; model {mj['model_path']}" if mj.get("model_path") else "")
        )
    lines.append(f"diagnosis took {r['time_s']:.1f} s")
    return "\n".join(lines)


def run_servo(args: argparse.Namespace, recordings: list) -> int:
    from sysid.diagnosis.servo import diagnose_servo
    from sysid.errors import FitError
    from sysid.provenance import provenance

    if args.fit:
        raise FitError("--fit does not apply to servo logs (the servo diagnosis is closed loop)")
    report = diagnose_servo(recordings, args.holdout_by, args.holdout_value, note=lambda m: warn("ballbot diagnose", m))
    from model_gen.servo_replay import mujoco_replay

    report["mujoco_replay"] = mujoco_replay(recordings, report, args.write_model)
    inputs = [{"path": p, "sha256": h} for p, h in dict.fromkeys((r.source, r.sha256) for r in recordings)]
    report["provenance"] = provenance(
        inputs,
        {
            "holdout_by": report["holdout"]["by"],
            "holdout_value": report["holdout"].get("value"),
            "holdout_fraction": report["holdout"].get("fraction"),
            "candidates": [c["effect"] for c in report["candidates"]],
            "rule": report["rule"],
        },
    )
    print(format_servo_report(report))
    if args.plots:
        from sysid.fit.servo_plots import servo_diagnosis_plots

        paths = servo_diagnosis_plots(report, recordings, args.plots)
        print("plots: " + ", ".join(str(p) for p in paths))
    _write_json(report, args.json)
    return 0


def _write_json(report: dict, path: str | None) -> None:
    """Write the report as JSON to ``path`` (when given) and say so."""
    if path:
        from sysid.output import jsonable

        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(jsonable(report), indent=2) + "\n")
        print(f"diagnosis report: {path}")


def _is_robot(args: argparse.Namespace) -> bool:
    from robot_sysid.recording import is_robot_recording

    if args.robot or args.columns or args.model or args.robot_config:
        return True
    return len(args.recordings) == 1 and is_robot_recording(args.recordings[0])


def format_robot_report(r: dict) -> str:
    b, imp = r["baseline"], r["improved"]
    lines = [f"verdict: {r['verdict']}"]
    p = r["prediction"]
    lines.append(
        f"prediction from measured states: {p['restarts']} restarts ({p['restarts_heldout']} held out), horizon "
        f"{p['horizon_s']:g} s; error / floor {b['excess']:.2f} nominal -> {imp['excess']:.2f}"
    )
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
        for alt in f["evidence"].get("indistinguishable_from", []):
            t_alt = alt["paired_t_vs_finding"]
            lines.append(f"    as well explained by {alt['effect']} (paired t {t_alt:.1f}): {alt['tell_apart']}")
    for f in r.get("partial_findings", []):
        lines.append(f"partial (does not explain the mismatch): {f['effect']} {f['params']}")
    mm = r["mismatch"]
    if r["verdict"] != "no_missing_physics":
        sig = ", ".join(f"{s['signal']} x{s['excess']:.1f}" for s in mm["signals"][:3])
        where = ", ".join(f"{a:.1f}-{b:.1f}" for a, b in mm["t_ranges"][:5]) + (
            " ..." if len(mm["t_ranges"]) > 5 else ""
        )
        lines.append(f"mismatch: signals {sig}; t {where or 'none singled out'} s")
        worst = sorted(mm["regimes"].items(), key=lambda kv: -kv[1]["excess_before"])[:3]
        lines.append("    regimes: " + ", ".join(f"{k} x{v['excess_before']:.1f}" for k, v in worst))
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


def run_robot(args: argparse.Namespace) -> int:
    from robot_sysid.diagnosis import RobotDiagnosisOptions, diagnose_robot
    from robot_sysid.diagnosis.effects import RobotDiagnosisError
    from robot_sysid.diagnosis.model import confirm_written, load_spec, split_delays, write_improved
    from robot_sysid.recording import load_robot_recording
    from sysid.provenance import provenance, sha256_file

    if len(args.recordings) != 1:
        raise RobotDiagnosisError("the robot diagnosis takes one robot recording")
    if sum(x is not None for x in (args.model, args.robot_config, args.fit)) > 1:
        raise RobotDiagnosisError("give one of --model, --robot-config, --fit")
    if args.horizon is not None and not 0.05 <= args.horizon <= 1.0:
        raise RobotDiagnosisError(f"--horizon must be within [0.05, 1.0] s, got {args.horizon}")
    if args.stride is not None and not 0.05 <= args.stride <= 10.0:
        raise RobotDiagnosisError(f"--stride must be within [0.05, 10] s, got {args.stride}")
    output_file(args.json, "--json")
    output_dir(args.plots, "--plots")
    output_file(args.write_model, "--write-model")
    rec = load_robot_recording(args.recordings[0], columns=args.columns)
    for message in rec.warnings:
        warn("ballbot diagnose", message)
    inputs = [{"path": rec.source, "sha256": rec.sha256}]
    if args.fit:
        import tempfile

        from model_gen.identified import generate

        with tempfile.TemporaryDirectory(prefix="ballbot_diag_") as tmp:
            path, _info = generate(args.fit, out=Path(tmp) / "robot.xml", speed_seconds=0.0)
            spec, _src = load_spec(path)
        src = {"model": "generated from fit report", "fit": args.fit}
        inputs.append({"fit_report": args.fit, "sha256": sha256_file(args.fit)})
    elif args.robot_config:
        from model_gen.robot_config import read_robot_config

        cfg = read_robot_config(args.robot_config)
        spec, src = load_spec(None, cfg.params)
        inputs.append({"robot_config": args.robot_config, "sha256": cfg.sha256})
    else:
        spec, src = load_spec(args.model)
        if args.model:
            inputs.append({"model": args.model, "sha256": src["sha256"]})
    m, base_path = split_delays(spec)
    kw = {"horizon_s": args.horizon} if args.horizon else {}
    options = RobotDiagnosisOptions(base_path=base_path, stride_s=args.stride, **kw)
    report, internals = diagnose_robot(rec, m, options)
    report["model"] = src
    report["warnings"] = list(rec.warnings)
    params = {"horizon_s": options.horizon_s, "stride_s": report["prediction"]["stride_s"], "columns": args.columns}
    report["provenance"] = provenance(inputs, params)
    if args.write_model:
        out, notes = write_improved(spec, report, args.write_model, {"recording": inputs[0]})
        report["written_model"] = confirm_written(
            out, m, base_path, report, rec, internals["windows"], internals["test"], internals["scales"]
        )
        report["written_model"]["changes"] = notes
    print(format_robot_report(report))
    if args.plots:
        from robot_sysid.diagnosis.plots import robot_diagnosis_plots

        paths = robot_diagnosis_plots(report, internals, rec, args.plots)
        print("plots: " + ", ".join(str(p) for p in paths))
    _write_json(report, args.json)
    return 0


def run(args: argparse.Namespace) -> int:
    if _is_robot(args):
        return run_robot(args)
    from sysid.diagnosis.selection import diagnose
    from sysid.errors import FitError
    from sysid.fit.batch import group_by_motor
    from sysid.fit.report import read_report
    from sysid.fit.servo import is_servo
    from sysid.provenance import provenance
    from sysid.recording.load import load_recordings

    if not 0.1 <= args.holdout <= 0.5:
        raise FitError(f"--holdout must be within [0.1, 0.5], got {args.holdout}")
    output_file(args.json, "--json")
    output_dir(args.plots, "--plots")
    output_file(args.write_model, "--write-model")
    recordings = load_recordings(args.recordings)
    if is_servo(recordings):
        return run_servo(args, recordings)
    if args.holdout_by or args.holdout_value:
        raise FitError("--holdout-by and --holdout-value apply to servo logs (input: servo)")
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
    _write_json(report, args.json)
    return 0
