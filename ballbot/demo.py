"""``ballbot demo``: the whole pipeline on bundled and emulated data, start to finish, as eight stages
(fit, CAN log and fit, model generation, motor diagnosis, robot log and diagnosis, LQR, LQR on the twin,
policies on a latency twin; README.md "What ``ballbot demo`` does" describes each).

The motor stages (1-4) are :mod:`model_gen.motor_demo`'s; the robot stages run ``ballbot`` subcommands and
:func:`rl.benchmark.evaluate.lqr_station_demo`.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from ballbot.cli import main as ballbot_main
from ballbot.cli import warn
from ballbot.paths import output_dir
from model_gen import motor_demo as M
from model_gen.motor_demo import CONCEALED_COGGING, DATA, EMULATED_TRUTH  # noqa: F401 - the demo's truths, named here

ROBOT_CONCEALED = "wheel_torque_scale_1=0.8"  # wheel 1 delivers 80 % of the commanded torque
ROBOT_SECONDS = 30.0
TRANSFER_TWIN = "latency=0.025"  # the closing stage's twin: 25 ms wheel actuation latency
TRANSFER_POLICY = DATA / "policies" / "transfer" / "latency_velocity"
TRANSFER_TRIALS = 12


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        default="ballbot-demo",
        metavar="DIR",
        help="where reports, plots and models go (default ./ballbot-demo)",
    )
    p.add_argument("--skip-lqr", action="store_true", help="leave out the LQR station-keeping stage")
    p.add_argument(
        "--skip-policies", action="store_true", help="leave out the closing stage (shipped policies on a twin)"
    )


@dataclass
class _Demo:
    """What the stages share: the output folder (the files earlier stages made are in it) and the warning
    printer."""

    out: Path
    say: Callable[[str], None]


STAGES: list[tuple[str, Callable[[_Demo], int], str | None]] = []  # (title, stage, the option leaving it out)


def _stage(title: str, skip: str | None = None) -> Callable[[Callable[[_Demo], int]], Callable[[_Demo], int]]:
    """Register the decorated function as the next stage: printed under ``title``, left out by option ``skip``;
    it returns 0, or 1 to end the demo (a command it ran failed)."""

    def register(stage: Callable[[_Demo], int]) -> Callable[[_Demo], int]:
        STAGES.append((title, stage, skip))
        return stage

    return register


def _show(lines: Iterable[str]) -> int:
    """Print a library stage's lines as they come; 0."""
    for line in lines:
        print(line)
    return 0


@_stage("1. fit the bundled example recordings (synthetic; truth in data/recordings/README.md)")
def _fit_examples(demo: _Demo) -> int:
    return _show(M.fit_examples(demo.out, demo.say))


@_stage("2. emulated ramp experiment over virtual CAN -> MCAP -> fit")
def _emulated_ramp(demo: _Demo) -> int:
    return _show(M.emulated_ramp(demo.out, demo.say))


@_stage("3. regenerate the roller-level robot from the fit")
def _regenerate(demo: _Demo) -> int:
    return _show(M.regenerate(demo.out))


@_stage("4. diagnosis: an emulated motor with a concealed effect (the tool is not told which)")
def _motor_diagnosis(demo: _Demo) -> int:
    return _show(M.motor_diagnosis(demo.out))


@_stage("5. robot diagnosis: the emulated robot balancing with a concealed effect (not told which)")
def _robot_diagnosis(demo: _Demo) -> int:
    out, robot_rec = demo.out, demo.out / "robot_balance.mcap"
    argv = ["log", "--experiment", "balance", "--twin-effect", ROBOT_CONCEALED, "--duration", f"{ROBOT_SECONDS:g}"]
    # the demo folder is the demo's own output: a second run rewrites its recording like every other stage's file
    if ballbot_main([*argv, "--seed", "13", "--out", str(robot_rec), "--force"]) != 0:
        return 1
    argv = ["diagnose", str(robot_rec), "--stride", "0.3", "--json", str(out / "robot_diagnosis.json")]
    argv += ["--plots", str(out / "plots"), "--report", str(out / "robot_diagnosis.html")]
    if ballbot_main([*argv, "--write-model", str(out / "robot_improved.xml")]) != 0:
        return 1
    print(f"(concealed truth: {ROBOT_CONCEALED}); report {out / 'robot_diagnosis.json'}")
    return 0


@_stage("6. LQR station keeping on the regenerated model (3 trials, level 1)", "skip_lqr")
def _lqr_station(demo: _Demo) -> int:
    from rl.benchmark.evaluate import lqr_station_demo

    print(lqr_station_demo(demo.out / M.ROBOT_IDENTIFIED, trials=3, seed=0)["markdown"])
    return 0


@_stage("7. the robot twin as a model: LQR designed on the nominal vs the diagnosed model, on the twin", "skip_lqr")
def _lqr_on_twin(demo: _Demo) -> int:
    from rl.benchmark.evaluate import lqr_station_demo

    twin_xml, nominal_xml = demo.out / "robot_twin.xml", demo.out / "robot_nominal.xml"
    if ballbot_main(["gen", "--twin-effect", ROBOT_CONCEALED, "--out", str(twin_xml)]) != 0:
        return 1
    if ballbot_main(["gen", "--out", str(nominal_xml), "--speed-seconds", "0"]) != 0:
        return 1
    for design in (nominal_xml, demo.out / "robot_improved.xml"):
        cell = lqr_station_demo(twin_xml, trials=3, seed=0, design_path=design)
        print(cell["markdown"].splitlines()[2])
    return 0


@_stage(
    f"8. policies on a twin with {TRANSFER_TWIN}: trained on the nominal vs on the diagnosed model "
    f"({TRANSFER_TRIALS} velocity trials, level 1)",
    "skip_policies",
)
def _policies(demo: _Demo) -> int:
    latency_twin = demo.out / "latency_twin.xml"
    if ballbot_main(["gen", "--twin-effect", TRANSFER_TWIN, "--out", str(latency_twin)]) != 0:
        return 1
    common = ["--task", "velocity", "--level", "1", "--trials", str(TRANSFER_TRIALS), "--seed", "0"]
    for policy in (DATA / "policies" / "velocity", TRANSFER_POLICY):
        argv = ["eval", "--controller", str(policy), *common, "--model", str(latency_twin), "--no-progress"]
        if ballbot_main([*argv, "--json", str(demo.out / f"transfer_{policy.name}.json")]) != 0:
            return 1
    print(
        f"(the second policy: {TRANSFER_POLICY.relative_to(DATA.parent)}, imitation on the model diagnosed from "
        "that twin's recording; docs/results.md, 'Transfer to a robot with concealed physics')"
    )
    return 0


def run(args: argparse.Namespace) -> int:
    out = output_dir(args.out, "--out")
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    demo = _Demo(out, partial(warn, "ballbot demo"))
    for title, stage, skip in STAGES:
        if skip is not None and getattr(args, skip):
            continue
        print(f"\n== {title} ==", flush=True)
        if stage(demo) != 0:
            return 1
    print(f"\ndemo finished in {time.perf_counter() - t_start:.1f} s; outputs in {out}/")
    return 0
