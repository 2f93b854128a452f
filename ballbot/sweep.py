"""``ballbot sweep``: several PPO trainings and their benchmark evaluations on Ray, one results table.

The spec's ``[train]`` table takes the options of ``ballbot train`` (``_`` for ``-``); each run's
options go through the same handling as ``ballbot train`` (:func:`ballbot.train.train_config`).
The logic (spec, plan, budget, results, Ray) is :mod:`rl.training.sweep`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

from ballbot.paths import distinct_outputs, output_dir
from rl.training.config import PAPER_N_ENVS, TrainConfig
from tribology.errors import BallbotError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", metavar="SPEC.toml|SPEC.json", help="the sweep: base train options, axes, evaluation")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="sweep directory: runs/<run name>/, results.json, results.md"
    )
    p.add_argument(
        "--budget-hours",
        type=float,
        default=None,
        metavar="H",
        help="wall-time budget of the whole sweep [h] (or budget_hours in the spec); a sweep estimated "
        "over it is refused before anything runs",
    )
    p.add_argument(
        "--address", default=None, metavar="ADDR", help="Ray cluster to run on (default: a local Ray on all cores)"
    )
    p.add_argument("--dry-run", action="store_true", help="check the spec and the budget, print the plan, run nothing")


def train_options() -> dict:
    """``ballbot train``'s options as spec keys (rl.training.sweep.Option), read from its parser."""
    from ballbot import train
    from rl.training.sweep import Option

    p = argparse.ArgumentParser(add_help=False)
    train.add_arguments(p)
    out = {}
    for a in p._actions:
        if isinstance(a, argparse._StoreTrueAction):
            kind = "bool"
        elif isinstance(a, argparse._AppendAction):
            kind = "list"
        else:
            kind = {int: "int", float: "float"}.get(a.type, "str")
        out[a.dest] = Option(kind, tuple(a.choices) if a.choices else None, a.default)
    return out


def run_namespace(options: dict, out: Path) -> argparse.Namespace:
    """The ``ballbot train`` options of one run: the parser's defaults, then the run's."""
    from ballbot import train

    p = argparse.ArgumentParser(add_help=False)
    train.add_arguments(p)
    args = p.parse_args(["--task", options["task"], "--out", str(out)])
    for k, v in options.items():
        setattr(args, k, v)
    args.no_progress = True
    return args


def run_config(spec_path: str, run: Any, out: Path) -> TrainConfig:
    """The training config of one planned run (``rl.training.sweep.Run``) in ``out``/runs/<its name>, checked
    by ``ballbot train``'s own option handling; an error names the spec and the run."""
    from ballbot.train import train_config
    from rl.training.sweep import RUNS_DIR

    try:
        config = train_config(run_namespace(run.options, out / RUNS_DIR / run.name))
    except BallbotError as exc:
        raise BallbotError(f"{Path(spec_path).name}: run {run.name}: {exc}") from None
    return replace(config, env=replace(config.env, friction_ranges=run.friction or None))


def _budget(args: argparse.Namespace, spec: Any) -> tuple[float, str]:
    """(the sweep's budget [h], the option that gave it): --budget-hours, else the spec's budget_hours."""
    if args.budget_hours is not None and not (args.budget_hours > 0 and math.isfinite(args.budget_hours)):
        raise BallbotError(f"--budget-hours must be positive (got {args.budget_hours})")
    budget, where = args.budget_hours, "--budget-hours"
    if budget is None:
        budget, where = spec.budget_hours, "budget_hours"
    if budget is None:
        raise BallbotError("give --budget-hours H or budget_hours in the spec (the whole sweep's wall time)")
    return budget, where


def _slots(address: str | None, envs: int) -> tuple[int, int, str]:
    """(CPUs per run, parallel runs, where they run) on the Ray cluster at ``address`` or a local Ray."""
    from rl.training.sweep import cluster_cpus, local_slots

    if address:
        total, largest = cluster_cpus(address)
        if largest < 1:
            raise BallbotError(f"Ray cluster {address}: no node with a CPU")
        cpus = min(envs, largest)
        return cpus, max(1, total // cpus), f"Ray cluster {address}, {total} CPUs"
    ncpu = os.cpu_count() or 1
    return min(envs, ncpu), local_slots(ncpu, envs), f"local Ray, {ncpu} CPUs"


def run(args: argparse.Namespace) -> int:
    from rl.training.sweep import (
        RUNS_DIR,
        check_budget,
        check_out,
        estimate,
        finished_run,
        fmt_time,
        parse_spec,
        pending_record,
        plan,
        read_spec,
    )

    out = output_dir(args.out, "--out")
    distinct_outputs((("--out", args.out),), (("sweep spec", args.spec),))
    spec = parse_spec(read_spec(args.spec), args.spec, train_options())
    budget, where = _budget(args, spec)
    runs = plan(spec)
    jobs = [(r, run_config(args.spec, r, out)) for r in runs]  # every run checked before anything starts
    prev = check_out(out, spec)
    done_before = {x["name"]: x for x in (prev or {}).get("runs", []) if x.get("status") == "done"}
    todo = [(r, c) for r, c in jobs if not (r.name in done_before and finished_run(c.out, c.steps))]
    cpus, slots, where_run = _slots(args.address, jobs[0][1].session.n_envs or PAPER_N_ENVS)
    est = estimate([c for _, c in todo], spec.eval, slots, cpus, spec.throughput)
    check_budget(est, budget, where)

    plural = "s" if len(runs) != 1 else ""
    print(f"sweep {Path(args.spec).name}: {len(runs)} run{plural}, {len(runs) - len(todo)} done, {len(todo)} to run")
    for r, _ in jobs:
        state = "to run" if any(r is t for t, _ in todo) else "done"
        print(f"  {r.name}: {state}")
    if todo:
        print(
            f"estimate: ~{fmt_time(est.wall_s)} ({est.explain()}) of {where} {budget:g} h; "
            f"throughput {est.source}; {where_run}, {cpus} CPU{'s' if cpus != 1 else ''} per run"
        )
    if args.dry_run:
        print("dry run: nothing started")
        return 0
    records = {r.name: pending_record(r, f"{RUNS_DIR}/{r.name}") for r, _ in jobs}
    for name, rec in done_before.items():
        if name in records and not any(r.name == name for r, _ in todo):
            records[name] = rec
    results = {
        "schema": "ballbot-sysid/sweep/1",
        "spec": spec.fingerprint(),
        "spec_sha256": spec.sha256(),
        "spec_file": str(Path(args.spec).resolve()),
        "budget_hours": budget,
        "estimate": est.to_json(),
        "runs": list(records.values()),
    }
    jobs_in = [{"record": records[r.name], "train": c, "eval": spec.eval, "cpus": cpus} for r, c in todo]
    return _execute(args, out, results, records, jobs_in)


def _execute(args: argparse.Namespace, out: Path, results: dict, records: dict, jobs: list[dict]) -> int:
    """Run the ``jobs`` (rl.training.sweep.run_one's) on Ray, rewriting ``results`` (results.json and
    results.md) with ``records`` as each run ends; returns the exit status."""
    from rl.training.sweep import execute, write_results

    def record(rec: dict) -> None:
        records[rec["name"]] = rec
        results["runs"] = list(records.values())
        write_results(out, results)
        line = f"{rec['name']}: {rec['status']}"
        if rec["status"] == "failed":
            line += f" ({rec['error']})"
        elif rec.get("eval"):
            cells = rec["eval"]["cells"]
            line += ", success " + ", ".join(f"L{c['level']} {c['success_rate']:.0f} %" for c in cells.values())
        print(line, flush=True)

    write_results(out, results)
    if jobs:
        try:
            execute(jobs, args.address, record)
        except KeyboardInterrupt:
            sys.stderr.write(
                f"ballbot sweep: interrupted; Ray tasks cancelled, finished runs kept in {out}/results.json\n"
            )
            return 130
    failed = [x["name"] for x in results["runs"] if x["status"] != "done"]
    n = len(records)
    print(f"wrote {out}/results.json, {out}/results.md ({n - len(failed)} of {n} runs done)")
    return 1 if failed else 0
