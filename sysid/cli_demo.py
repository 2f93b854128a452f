"""``ballbot demo``: the whole pipeline on bundled / emulated data, start to finish."""

from __future__ import annotations

import argparse
import time
from functools import partial
from pathlib import Path

from .cli import warn

DATA = Path(__file__).resolve().parents[1] / "data"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="ballbot-demo", metavar="DIR", help="where reports, plots and models go (default ./ballbot-demo)")


def _stage(title: str) -> None:
    print(f"\n== {title} ==", flush=True)


def run(args: argparse.Namespace) -> int:
    from .fitting import fit_files, tables
    from .plots import fit_plots
    from .report import write_report
    from tribology import CoulombViscous

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()

    _stage("1. fit the bundled example recordings (synthetic, truth in data/recordings/README.md)")
    recordings = sorted((DATA / "recordings").glob("ramp_synthetic_*.csv"))
    results, report = fit_files(recordings, warn=partial(warn, "ballbot demo"))
    print(tables(results))
    fit_json = write_report(report, out / "fit_examples.json")
    plots = []
    for motor, (result, _) in results.items():
        plots += fit_plots(result, CoulombViscous(), out / "plots", prefix=f"fit_motor{motor}")
    print(f"\nfit report: {fit_json}")
    print(f"plots ({len(plots)} PNG): {out / 'plots'}")
    print(f"\ndemo finished in {time.perf_counter() - t_start:.1f} s; outputs in {out}/")
    return 0
