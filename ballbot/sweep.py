"""``ballbot sweep``: several PPO trainings and their benchmark evaluations on Ray, one results table.

The spec's ``[train]`` table takes the options of ``ballbot train`` (``_`` for ``-``); each run's
options go through the same handling as ``ballbot train`` (:func:`ballbot.train.train_kwargs`).
The logic (spec, plan, budget, results, Ray) is :mod:`rl.training.sweep`.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from ballbot.paths import output_dir
from sysid.errors import BallbotError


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


def run(args: argparse.Namespace) -> int:
    from ballbot.train import check_options, train_kwargs
    from rl.training.sweep import (
        RUNS_DIR,
        check_budget,
        check_out,
        cluster_cpus,
        estimate,
        execute,
        finished_run,
        fmt_time,
        local_slots,
        parse_spec,
        pending_record,
        plan,
        read_spec,
        write_results,
    )

    out = output_dir(args.out, "--out")
    spec = parse_spec(read_spec(args.spec), args.spec, train_options())
    if args.budget_hours is not None and not (args.budget_hours > 0 and math.isfinite(args.budget_hours)):
        raise BallbotError(f"--budget-hours must be positive (got {args.budget_hours})")
    budget, where = args.budget_hours, "--budget-hours"
    if budget is None:
        budget, where = spec.budget_hours, "budget_hours"
    if budget is None:
        raise BallbotError("give --budget-hours H or budget_hours in the spec (the whole sweep's wall time)")
    runs = plan(spec)
    jobs = []
    for r in runs:  # the train option handling of ballbot train, checked for every run before anything starts
        a = run_namespace(r.options, out / RUNS_DIR / r.name)
        try:
            check_options(a)
            kw = train_kwargs(a)
        except BallbotError as exc:
            raise BallbotError(f"{Path(args.spec).name}: run {r.name}: {exc}") from None
        kw["friction_ranges"] = r.friction or None
        jobs.append((r, kw))
    prev = check_out(out, spec)
    done_before = {x["name"]: x for x in (prev or {}).get("runs", []) if x.get("status") == "done"}
    todo = [(r, kw) for r, kw in jobs if not (r.name in done_before and finished_run(Path(kw["out"]), kw["steps"]))]

    envs = int(jobs[0][1]["n_envs"] or 8)
    if args.address:
        total, largest = cluster_cpus(args.address)
        if largest < 1:
            raise BallbotError(f"Ray cluster {args.address}: no node with a CPU")
        cpus = min(envs, largest)
        slots, where_run = max(1, total // cpus), f"Ray cluster {args.address}, {total} CPUs"
    else:
        ncpu = os.cpu_count() or 1
        cpus = min(envs, ncpu)
        slots, where_run = local_slots(ncpu, envs), f"local Ray, {ncpu} CPUs"
    est = estimate([kw for _, kw in todo], spec.eval, slots, cpus, spec.throughput)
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
    if todo:
        jobs_in = [{"record": records[r.name], "train": kw, "eval": spec.eval, "cpus": cpus} for r, kw in todo]
        try:
            execute(jobs_in, args.address, record)
        except KeyboardInterrupt:
            sys.stderr.write(
                f"ballbot sweep: interrupted; Ray tasks cancelled, finished runs kept in {out}/results.json\n"
            )
            return 130
    failed = [x["name"] for x in results["runs"] if x["status"] != "done"]
    print(f"wrote {out}/results.json, {out}/results.md ({len(runs) - len(failed)} of {len(runs)} runs done)")
    return 1 if failed else 0
