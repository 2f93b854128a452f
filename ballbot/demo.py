"""``ballbot demo``: the whole pipeline on bundled and emulated data, start to finish, as eight stages
(fit, CAN log and fit, model generation, motor diagnosis, robot log and diagnosis, LQR, LQR on the twin,
policies on a latency twin; README.md "What ``ballbot demo`` does" describes each)."""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING

from ballbot.cli import main as ballbot_main
from ballbot.cli import warn
from ballbot.paths import output_dir

if TYPE_CHECKING:
    from sysid.experiment.runner import Limits

DATA = Path(__file__).resolve().parents[1] / "data"
EMULATED_TRUTH = {"J": 5.5e-4, "Dc": 0.095, "Dv": 0.006}
CONCEALED_COGGING = {"amplitude": 0.015, "harmonic": 12.0, "phase": 0.7}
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
    """What the stages share: the output folder, the warning printer, the emulated motors' limits, and what
    earlier stages made (stage 2's fit report, stage 3's model)."""

    out: Path
    say: Callable[[str], None]
    limits: Limits | None = None
    fit_mcap: Path | None = None
    model_xml: Path | None = None


STAGES: list[tuple[str, Callable[[_Demo], int], str | None]] = []  # (title, stage, the option leaving it out)


def _stage(title: str, skip: str | None = None) -> Callable[[Callable[[_Demo], int]], Callable[[_Demo], int]]:
    """Register the decorated function as the next stage: printed under ``title``, left out by option ``skip``;
    it returns 0, or 1 to end the demo (a command it ran failed)."""

    def register(stage: Callable[[_Demo], int]) -> Callable[[_Demo], int]:
        STAGES.append((title, stage, skip))
        return stage

    return register


@_stage("1. fit the bundled example recordings (synthetic; truth in data/recordings/README.md)")
def _fit_examples(demo: _Demo) -> int:
    from ballbot.report import write_fit_page
    from sysid.fit.batch import fit_files, tables
    from sysid.fit.plots import fit_plots
    from sysid.fit.report import write_report
    from tribology import CoulombViscous

    out = demo.out
    recordings = sorted((DATA / "recordings").glob("ramp_synthetic_*.csv"))
    results, report = fit_files(recordings, warn=demo.say)
    print(tables(results))
    fit_json = write_report(report, out / "fit_examples.json")
    plots = []
    for motor, (result, _) in results.items():
        plots += fit_plots(result, CoulombViscous(), out / "plots", prefix=f"fit_motor{motor}")
    print(f"fit report: {fit_json}; {len(plots)} plots in {out / 'plots'}")
    print(f"HTML report: {write_fit_page(out / 'fit_examples.html', report, results)}")
    return 0


@_stage("2. emulated ramp experiment over virtual CAN -> MCAP -> fit")
def _emulated_ramp(demo: _Demo) -> int:
    from ballbot.report import write_fit_page
    from sysid.experiment.profiles import RampExperiment
    from sysid.experiment.runner import EMULATED_WATCHDOG_S, Limits, run_emulated_experiment
    from sysid.fit.batch import fit_files, tables
    from sysid.fit.report import write_report

    # the emulator shares this process and CPU with the logger (a real bus keeps 20 ms)
    demo.limits = Limits(watchdog_s=EMULATED_WATCHDOG_S)
    mcap = demo.out / "emulated_ramp.mcap"
    t0 = time.perf_counter()
    run_emulated_experiment(
        mcap,
        motors=(1,),
        emulate_params=EMULATED_TRUTH,
        experiment=RampExperiment(rate=0.1, peak=0.2, cycles=1),
        seed=1,
        limits=demo.limits,
    )
    print(f"recorded {mcap} in {time.perf_counter() - t0:.1f} s (emulator truth {EMULATED_TRUTH})")
    results, report = fit_files([mcap], warn=demo.say)
    print(tables(results))
    demo.fit_mcap = write_report(report, demo.out / "fit_emulated.json")
    dc = report["params"]["Dc"]["value"]
    print(
        f"fit report: {demo.fit_mcap}; Dc {dc:.5f} N m vs emulated {EMULATED_TRUTH['Dc']} "
        f"({100 * (dc / EMULATED_TRUTH['Dc'] - 1):+.2f} %)"
    )
    print(f"HTML report: {write_fit_page(demo.out / 'fit_emulated.html', report, results)}")
    return 0


@_stage("3. regenerate the roller-level robot from the fit")
def _regenerate(demo: _Demo) -> int:
    from model_gen import generate

    out = demo.out / "robot_identified.xml"
    demo.model_xml, info = generate(demo.fit_mcap, kind="robot", out=out, speed_seconds=1.0)
    print(
        f"model {demo.model_xml}: nq {info['nq']}, nv {info['nv']}, nu {info['nu']}, bodies {info['n_bodies']}, "
        f"hinges {info['n_hinges']}, mass {info['mass']:.2f} kg"
    )
    print(f"physics speed: {info['steps_per_s']:.0f} steps/s on one core = {info['realtime_factor']:.1f}x real time")
    return 0


@_stage("4. diagnosis: an emulated motor with a concealed effect (the tool is not told which)")
def _motor_diagnosis(demo: _Demo) -> int:
    from model_gen.confirm import mujoco_confirmation
    from model_gen.motor_diagnosis import format_report
    from sysid.diagnosis.html import motor_diagnosis_page
    from sysid.diagnosis.plots import diagnosis_plots
    from sysid.diagnosis.selection import diagnose
    from sysid.experiment.profiles import RampExperiment
    from sysid.experiment.runner import run_emulated_experiment
    from sysid.output import jsonable
    from sysid.recording.load import load_recordings
    from tribology import Cogging, ComposedModel

    out, hidden = demo.out, demo.out / "emulated_concealed.mcap"
    run_emulated_experiment(
        hidden,
        motors=(1,),
        emulate_params={**EMULATED_TRUTH, **CONCEALED_COGGING},
        model=ComposedModel([Cogging()]),
        experiment=RampExperiment(rate=0.05, peak=0.15, cycles=1, rest=0.8),
        seed=2,
        limits=demo.limits,
    )
    recs = load_recordings([hidden])
    diag = diagnose(recs)
    diag.report["mujoco"] = mujoco_confirmation(diag, recs, out / "bench_improved.xml")
    print(format_report(diag.report))
    (out / "diagnosis.json").write_text(json.dumps(jsonable(diag.report), indent=2) + "\n")
    paths = diagnosis_plots(diag, out / "plots", recs[0].dt)
    print(
        f"(concealed truth: cogging {CONCEALED_COGGING}); report {out / 'diagnosis.json'}; "
        f"plots {', '.join(p.name for p in paths)}"
    )
    page = motor_diagnosis_page(jsonable(diag.report), diag, recs[0].dt).write(out / "diagnosis.html")
    print(f"HTML report: {page}")
    return 0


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

    print(lqr_station_demo(demo.model_xml, trials=3, seed=0)["markdown"])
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
