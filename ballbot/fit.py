"""``ballbot fit RECORDING... [--json OUT] [--report OUT.html] [--plots DIR]``."""

from __future__ import annotations

import argparse
from functools import partial

from ballbot.cli import warn
from ballbot.paths import distinct_outputs, output_dir, output_file
from ballbot.report import report_file
from sysid.fit.batch import fit_files, tables
from sysid.fit.report import write_report


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "recordings", nargs="+", metavar="RECORDING", help="CSV, MCAP or BAM JSON recording(s), one or more motors"
    )
    p.add_argument("--json", metavar="OUT", help="write the fit report (JSON) here")
    p.add_argument(
        "--report",
        metavar="OUT.html",
        help="write one self-contained HTML page here (parameters, scores, interactive plots; opens offline)",
    )
    p.add_argument(
        "--plots",
        metavar="DIR",
        help="write PNG plots here (velocity, residual, friction curve; servo logs: angle and angle error)",
    )
    p.add_argument("--motor", help="fit only this motor id (default: every motor, one fit each)")
    p.add_argument(
        "--holdout",
        type=float,
        default=0.3,
        metavar="FRACTION",
        help="last fraction of each recording held out for validation (default 0.3; 0 disables)",
    )
    p.add_argument(
        "--holdout-by",
        choices=("kp", "trajectory"),
        help="servo logs: hold out every recording at one firmware kp or one trajectory (replaces --holdout)",
    )
    p.add_argument(
        "--holdout-value",
        metavar="VALUE",
        help="with --holdout-by: the kp or trajectory held out (default the last in sorted order: the highest kp)",
    )
    p.add_argument(
        "--effects",
        default="",
        metavar="NAME[,NAME]",
        help="servo logs: effects on top of the Coulomb-viscous baseline (stribeck, load_dependent_friction, "
        "backdrive_asymmetry, latency, deadzone, coulomb_asymmetry, lugre, cogging, friction_drift, "
        "position_dependent_friction)",
    )


def run(args: argparse.Namespace) -> int:
    from tribology.errors import FitError

    if not 0.0 <= args.holdout < 0.9:
        raise FitError(f"--holdout must be in [0, 0.9), got {args.holdout}")
    if args.holdout_value is not None and args.holdout_by is None:
        raise FitError("--holdout-value needs --holdout-by kp or --holdout-by trajectory")
    effects = [e.strip() for e in args.effects.split(",") if e.strip()]
    output_file(args.json, "--json")
    report_file(args.report)
    output_dir(args.plots, "--plots")
    distinct_outputs(
        (("--json", args.json), ("--report", args.report), ("--plots", args.plots)),
        (("input recording", args.recordings),),
    )
    results, report = fit_files(
        args.recordings,
        args.motor,
        args.holdout,
        warn=partial(warn, "ballbot fit"),
        holdout_by=args.holdout_by,
        holdout_value=args.holdout_value,
        effects=effects,
    )
    print(tables(results, report))
    if args.json:
        path = write_report(report, args.json)
        print(f"fit report: {path}")
    if args.report:
        from ballbot.report import write_fit_page

        print(f"HTML report: {write_fit_page(args.report, report, results)}")
    if args.plots:
        from sysid.fit.electrical import model_for
        from sysid.fit.plots import fit_plots
        from sysid.fit.servo_plots import servo_fit_plots

        for motor, (result, _) in results.items():
            if result.metrics.get("output") == "q":  # a servo fit: measured vs simulated angle
                paths = servo_fit_plots(result, args.plots, prefix=f"fit_motor{motor}")
            else:
                paths = fit_plots(result, model_for(result.model), args.plots, prefix=f"fit_motor{motor}")
            print("plots: " + ", ".join(str(p) for p in paths))
    return 0
