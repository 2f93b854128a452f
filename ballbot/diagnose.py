"""``ballbot diagnose RECORDING [--fit FIT.json] [--json REPORT] [--report OUT.html] [--plots DIR]
[--write-model OUT.xml]``.

A motor recording (one motor on a bench) goes to the motor diagnosis (:mod:`model_gen.motor_diagnosis`,
confirmed on the MuJoCo bench rig with ``--write-model``); a robot recording (the whole robot balancing:
``tau_cmd_k``/``q_k``/``qd_k`` per wheel, IMU, ...), or any recording with ``--robot`` or ``--columns``,
goes to the robot diagnosis (:mod:`robot_sysid.diagnosis.run`) against ``--model`` (or the robot generated
from ``--robot-config`` / ``--fit``, default the asRoBallet robot). Servo logs (``input: servo``, BAM JSON
or CSV/MCAP with the servo columns) go to the closed-loop servo diagnosis (:mod:`model_gen.servo_diagnosis`,
``--holdout-by``/``--holdout-value``), with the held-out recordings replayed on the MuJoCo pendulum rig
(``--write-model`` writes that rig). This module checks the options, picks the kind, calls its entry point
and prints the text, plots, JSON report and HTML page it returns (:func:`ballbot.report.show_diagnosis`).
"""

from __future__ import annotations

import argparse

from ballbot.cli import warn
from ballbot.paths import distinct_outputs, output_dir, output_file
from ballbot.report import report_file, show_diagnosis


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "recordings",
        nargs="+",
        metavar="RECORDING",
        help="CSV or MCAP recording(s) of one motor, servo logs (BAM JSON, ...), or one robot recording",
    )
    p.add_argument("--fit", metavar="FIT.json", help="fit report whose J, Dc, Dv start the baseline")
    p.add_argument("--json", metavar="REPORT", help="write the diagnosis report (JSON) here")
    p.add_argument(
        "--report",
        metavar="OUT.html",
        help="write one self-contained HTML page here (verdict, tables, interactive plots; opens offline)",
    )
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
    r.add_argument(
        "--strict",
        action="store_true",
        help="warnings about the recording or the verdict are errors (one line, exit 2)",
    )
    r.add_argument(
        "--no-wiring-check",
        action="store_true",
        help="skip the check of the log's wheel order and signs against the model (run before any fit)",
    )


def run(args: argparse.Namespace) -> int:
    """Diagnose a robot recording, servo logs or one motor's recordings; the exit status."""
    if _is_robot(args):
        return run_robot(args)
    from sysid.fit.servo import is_servo
    from sysid.recording.load import load_recordings
    from tribology.errors import FitError

    if not 0.1 <= args.holdout <= 0.5:
        raise FitError(f"--holdout must be within [0.1, 0.5], got {args.holdout}")
    _check_outputs(args)
    recordings = load_recordings(args.recordings)
    if is_servo(recordings):
        return run_servo(args, recordings)
    if args.holdout_by or args.holdout_value:
        raise FitError("--holdout-by and --holdout-value apply to servo logs (input: servo)")
    from model_gen.motor_diagnosis import diagnose_motor

    diagnosis = diagnose_motor(recordings, args.motor, args.fit, args.holdout, args.write_model, note=_note)
    return show_diagnosis(diagnosis, args.plots, args.json, args.report)


def run_servo(args: argparse.Namespace, recordings: list) -> int:
    """Diagnose servo logs (already loaded); the exit status."""
    from model_gen.servo_diagnosis import diagnose_servo_logs
    from tribology.errors import FitError

    if args.fit:
        raise FitError("--fit does not apply to servo logs (the servo diagnosis is closed loop)")
    diagnosis = diagnose_servo_logs(recordings, args.holdout_by, args.holdout_value, args.write_model, note=_note)
    return show_diagnosis(diagnosis, args.plots, args.json, args.report)


def run_robot(args: argparse.Namespace) -> int:
    """Diagnose one robot recording; the exit status."""
    from robot_sysid.diagnosis import RobotDiagnosisError
    from robot_sysid.diagnosis.run import diagnose_robot_recording

    if len(args.recordings) != 1:
        raise RobotDiagnosisError("the robot diagnosis takes one robot recording")
    if sum(x is not None for x in (args.model, args.robot_config, args.fit)) > 1:
        raise RobotDiagnosisError("give one of --model, --robot-config, --fit")
    if args.horizon is not None and not 0.05 <= args.horizon <= 1.0:
        raise RobotDiagnosisError(f"--horizon must be within [0.05, 1.0] s, got {args.horizon}")
    if args.stride is not None and not 0.05 <= args.stride <= 10.0:
        raise RobotDiagnosisError(f"--stride must be within [0.05, 10] s, got {args.stride}")
    _check_outputs(args)
    diagnosis = diagnose_robot_recording(
        args.recordings[0],
        args.columns,
        args.model,
        args.robot_config,
        args.fit,
        args.horizon,
        args.stride,
        args.write_model,
        note=_note,
        strict=args.strict,
        wiring=not args.no_wiring_check,
    )
    return show_diagnosis(diagnosis, args.plots, args.json, args.report)


def _is_robot(args: argparse.Namespace) -> bool:
    from robot_sysid.recording import is_robot_recording

    if args.robot or args.columns or args.model or args.robot_config:
        return True
    return len(args.recordings) == 1 and is_robot_recording(args.recordings[0])


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse output paths that cannot be written, or that name an input or another output, before any work."""
    output_file(args.json, "--json")
    report_file(args.report)
    output_dir(args.plots, "--plots")
    output_file(args.write_model, "--write-model")
    distinct_outputs(
        (
            ("--json", args.json),
            ("--report", args.report),
            ("--plots", args.plots),
            ("--write-model", args.write_model),
        ),
        (
            ("input recording", args.recordings),
            ("--fit report", args.fit),
            ("--model", args.model),
            ("--robot-config", args.robot_config),
            ("--columns map", args.columns),
        ),
    )


def _note(message: str) -> None:
    warn("ballbot diagnose", message)
