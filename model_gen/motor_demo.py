"""The motor stages of ``ballbot demo``: fit the bundled recordings, an emulated ramp over virtual CAN fitted,
the robot regenerated from that fit, and the diagnosis of an emulated motor with a concealed effect.

Each stage writes its files into the demo folder ``out`` and yields the lines the demo prints, one at a time
as the work gets there (README.md, "What ``ballbot demo`` does").
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from sysid.experiment.runner import Limits

DATA = Path(__file__).resolve().parents[1] / "data"
EMULATED_TRUTH = {"J": 5.5e-4, "Dc": 0.095, "Dv": 0.006}
CONCEALED_COGGING = {"amplitude": 0.015, "harmonic": 12.0, "phase": 0.7}
FIT_EMULATED = "fit_emulated.json"  # the emulated ramp's fit report in the demo folder
ROBOT_IDENTIFIED = "robot_identified.xml"  # the robot regenerated from it


def _emulated_limits() -> Limits:
    """The emulated motors' limits: the emulator shares this process and CPU with the logger (a real bus keeps
    20 ms)."""
    from sysid.experiment.runner import EMULATED_WATCHDOG_S, Limits

    return Limits(watchdog_s=EMULATED_WATCHDOG_S)


def fit_examples(out: Path, warn: Callable[[str], None]) -> Iterator[str]:
    """Fit the bundled synthetic ramps (truth in data/recordings/README.md): tables, report, plots, HTML page."""
    from sysid.fit.batch import fit_files, tables
    from sysid.fit.html import fit_page
    from sysid.fit.plots import fit_plots
    from sysid.fit.report import write_report
    from sysid.output import jsonable
    from tribology import CoulombViscous

    recordings = sorted((DATA / "recordings").glob("ramp_synthetic_*.csv"))
    results, report = fit_files(recordings, warn=warn)
    yield tables(results)
    fit_json = write_report(report, out / "fit_examples.json")
    plots = []
    for motor, (result, _) in results.items():
        plots += fit_plots(result, CoulombViscous(), out / "plots", prefix=f"fit_motor{motor}")
    yield f"fit report: {fit_json}; {len(plots)} plots in {out / 'plots'}"
    yield f"HTML report: {fit_page(jsonable(report), results).write(out / 'fit_examples.html')}"


def emulated_ramp(out: Path, warn: Callable[[str], None]) -> Iterator[str]:
    """A ramp on one emulated motor (truth :data:`EMULATED_TRUTH`) over virtual CAN into MCAP, then its fit
    (report :data:`FIT_EMULATED`, its Dc against the truth, HTML page)."""
    from sysid.experiment.profiles import RampExperiment
    from sysid.experiment.runner import run_emulated_experiment
    from sysid.fit.batch import fit_files, tables
    from sysid.fit.html import fit_page
    from sysid.fit.report import write_report
    from sysid.output import jsonable

    mcap = out / "emulated_ramp.mcap"
    t0 = time.perf_counter()
    run_emulated_experiment(
        mcap,
        motors=(1,),
        emulate_params=EMULATED_TRUTH,
        experiment=RampExperiment(rate=0.1, peak=0.2, cycles=1),
        seed=1,
        limits=_emulated_limits(),
    )
    yield f"recorded {mcap} in {time.perf_counter() - t0:.1f} s (emulator truth {EMULATED_TRUTH})"
    results, report = fit_files([mcap], warn=warn)
    yield tables(results)
    fit_json = write_report(report, out / FIT_EMULATED)
    dc = report["params"]["Dc"]["value"]
    yield (
        f"fit report: {fit_json}; Dc {dc:.5f} N m vs emulated {EMULATED_TRUTH['Dc']} "
        f"({100 * (dc / EMULATED_TRUTH['Dc'] - 1):+.2f} %)"
    )
    yield f"HTML report: {fit_page(jsonable(report), results).write(out / 'fit_emulated.html')}"


def regenerate(out: Path) -> Iterator[str]:
    """The roller-level robot generated from :data:`FIT_EMULATED` into :data:`ROBOT_IDENTIFIED`: size, mass, speed."""
    from model_gen.identified import generate

    model_xml, info = generate(out / FIT_EMULATED, kind="robot", out=out / ROBOT_IDENTIFIED, speed_seconds=1.0)
    yield (
        f"model {model_xml}: nq {info['nq']}, nv {info['nv']}, nu {info['nu']}, bodies {info['n_bodies']}, "
        f"hinges {info['n_hinges']}, mass {info['mass']:.2f} kg"
    )
    yield f"physics speed: {info['steps_per_s']:.0f} steps/s on one core = {info['realtime_factor']:.1f}x real time"


def motor_diagnosis(out: Path) -> Iterator[str]:
    """An emulated motor with concealed cogging (:data:`CONCEALED_COGGING`, the diagnosis is not told), diagnosed
    and confirmed on the MuJoCo bench rig: the report's text, JSON, plots and HTML page."""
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

    hidden = out / "emulated_concealed.mcap"
    run_emulated_experiment(
        hidden,
        motors=(1,),
        emulate_params={**EMULATED_TRUTH, **CONCEALED_COGGING},
        model=ComposedModel([Cogging()]),
        experiment=RampExperiment(rate=0.05, peak=0.15, cycles=1, rest=0.8),
        seed=2,
        limits=_emulated_limits(),
    )
    recs = load_recordings([hidden])
    diag = diagnose(recs)
    diag.report["mujoco"] = mujoco_confirmation(diag, recs, out / "bench_improved.xml")
    yield format_report(diag.report)
    (out / "diagnosis.json").write_text(json.dumps(jsonable(diag.report), indent=2) + "\n")
    paths = diagnosis_plots(diag, out / "plots", recs[0].dt)
    yield (
        f"(concealed truth: cogging {CONCEALED_COGGING}); report {out / 'diagnosis.json'}; "
        f"plots {', '.join(p.name for p in paths)}"
    )
    page = motor_diagnosis_page(jsonable(diag.report), diag, recs[0].dt).write(out / "diagnosis.html")
    yield f"HTML report: {page}"
