"""Transfer to a robot with concealed physics: controllers made on the nominal vs the diagnosed model, run on the twin.

For each case (a twin with concealed physics, rl.twin) and each task, through the commands a user runs:
  1. ``ballbot gen --twin-effect ...``: the twin's MJCF (the benchmark runs it); ``ballbot gen``: the nominal model;
  2. ``ballbot log --experiment balance --twin-effect ...``: 60 s of the twin balancing under its LQR;
  3. ``ballbot diagnose REC --write-model improved.xml``: the identified model (the nominal one when nothing is
     found: then the identified controllers are the nominal ones, and the table says so);
  4. ``ballbot train --model improved.xml --warm-start lqr`` with the shipped policies' recipe (imitation of the
     friction-compensated teacher designed on that model; the shipped policies are that imitation too), once as
     it is and once with ``--randomize-from`` the diagnosis (every imitation trial's wheel Coulomb friction,
     floor friction and wheel delay drawn from the findings' ci95, the prior ranges for the rest; ``--free-ball``
     so that the PPO stage's model has the delay buffer too; the recipe's PPO stage leaves the actor as imitated);
     with ``--ppo-tasks``, also PPO from that imitation on the identified model (``PPO_RECIPE``, the paper's
     reward, ``--ppo-steps``), its checkpoints validated on the identified model (seed 1) and the one with the
     highest success chosen (scripts/choose_checkpoint.py ``--most-success``);
  5. ``ballbot eval --model twin.xml``: the LQR designed on each model (and on the explanation the diagnosis
     reports as indistinguishable from its finding, when there is one), optionally the policies' teacher
     (``--controllers ...,teacher``: ``lqr-teacher`` designed on each model) and the policies (the shipped nominal one,
     ``data/policies/TASK``, and the identified one), ``--trials`` trials at ``--level``. Every controller's x_COM
     comes from its own model (``--known-model``), never from the twin's concealed masses.
Every stage's output is kept in ``--out``/CASE and reused when present; the table is printed and written to
``--out``/table.md and ``--out``/table.json.

    python scripts/robot_transfer.py [--cases latency,com,...] [--tasks velocity,station] [--trials 50] [--out DIR]
        [--ppo-tasks velocity [--ppo-steps 3000000] [--ppo-seeds 0,1]]
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

from rl.policy.artefacts import (
    CHECKPOINT_DIR,
    CONFIG_FILE,
    NORM_FILE,
    POLICY_FILE,
    VALIDATION_DIR,
    WARM_START_DIR,
    checkpoint_files,
    checkpoint_steps,
)
from rl.policy.selection import choose

CASES = {
    "latency": ["latency=0.025"],
    "com": ["com_offset_x=0.03"],
    "coulomb": ["wheel_coulomb_scale=0.5"],
    "slide": ["slide_friction=0.3"],
    "com+latency": ["com_offset_x=0.03", "latency=0.025"],
}
# the shipped policies' training commands (docs/rl.md, "Shipped policies and how they were trained")
RECIPE = {
    "velocity": ["--torque-limit", "2.2", "--steps", "16384"],
    "station": ["--critic-warmup-rollouts", "1", "--steps", "16384", "--log-std-init", "-3.5"],
}
# PPO from that imitation on the identified model itself (free ball: its wheel delay included), the paper's reward;
# checkpoints validated on the identified model (seed 1), never on the twin
PPO_RECIPE = ["--free-ball", "--log-std-init", "-3.0", "--learning-rate", "5e-5", "--target-kl", "0.01",
              "--critic-warmup-rollouts", "5", "--checkpoint-every", "327680", "--time-limit", "3000"]  # fmt: skip
VALIDATION_SEED = 1
SHIPPED = Path(__file__).resolve().parents[1] / "data" / "policies"


def ballbot(*args: str, log: Path, fatal: bool = True) -> str | None:
    """Run one ``ballbot`` command, its output appended to ``log``; a failure ends the script with its last line
    (``fatal``) or returns that line."""
    t0 = time.perf_counter()
    with log.open("a") as f:
        f.write("$ ballbot " + " ".join(args) + "\n")
        f.flush()
        rc = subprocess.call(["ballbot", *args], stdout=f, stderr=subprocess.STDOUT)
        f.write(f"# rc {rc}, {time.perf_counter() - t0:.1f} s\n")
    if rc == 0:
        return None
    last = log.read_text().strip().splitlines()[-2]
    if fatal:
        sys.exit(f"ballbot {args[0]} failed (rc {rc}): {last}")
    return last


def twin_effect_args(effects: list[str]) -> list[str]:
    return [a for e in effects for a in ("--twin-effect", e)]


def identify(case: str, out: Path, seed: int) -> dict:
    """Twin and nominal MJCF, the twin's balancing recording, its diagnosis and the identified model."""
    log = out / "log.txt"
    eff = twin_effect_args(CASES[case])
    if not (out / "twin.xml").exists():
        ballbot("gen", *eff, "--out", str(out / "twin.xml"), log=log)
    if not (out / "nominal.xml").exists():
        ballbot("gen", "--out", str(out / "nominal.xml"), log=log)
    if not (out / "recording.mcap").exists():
        ballbot("log", "--experiment", "balance", *eff, "--duration", "60", "--seed", str(seed), "--quiet",
                "--out", str(out / "recording.mcap"), log=log)  # fmt: skip
    if not (out / "diagnosis.json").exists():
        ballbot("diagnose", str(out / "recording.mcap"), "--model", str(out / "nominal.xml"),
                "--json", str(out / "diagnosis.json"), "--write-model", str(out / "improved.xml"), log=log)  # fmt: skip
    report = json.loads((out / "diagnosis.json").read_text())
    if not (out / "improved.xml").exists():  # nothing found: the identified model is the nominal one
        shutil.copy(out / "nominal.xml", out / "improved.xml")
    return report


def alternatives(report: dict, out: Path) -> dict[str, Path]:
    """Models with an explanation the diagnosis could not tell from its first finding
    (``evidence.indistinguishable_from``; the first finding is the one ranked first) in that finding's place:
    {effect: MJCF path}; an alternative with no MJCF form (a gyro bias) is skipped with a line. The two predict the
    recording alike but need not serve a controller alike."""
    import mujoco

    from robot_sysid.diagnosis.effects import EFFECT_BY_NAME
    from robot_sysid.diagnosis.model import write_improved

    findings = report.get("findings") or []
    paths = {}
    for alt in findings[0].get("evidence", {}).get("indistinguishable_from", []) if findings else []:
        if EFFECT_BY_NAME[alt["effect"]].on_spec is None:  # not an MJCF change: a controller's model is the same
            print(f"  {alt['effect']} (indistinguishable from the finding) has no MJCF form: not designed on")
            continue
        path = out / f"alternative_{alt['effect']}.xml"
        if not path.exists():
            alt_report = {"findings": [{"effect": alt["effect"], "params": alt["params"]}, *findings[1:]]}
            spec = mujoco.MjSpec.from_file(str(out / "nominal.xml"))
            write_improved(spec, alt_report, path, {"alternative_to": findings[0]["effect"]})
        paths[alt["effect"]] = path
    return paths


def train(task: str, model: Path, run: Path, log: Path, *extra: str) -> tuple[Path | None, str | None]:
    """The imitation-only policy (``DIR/warm_start``) of ``ballbot train --warm-start lqr`` on ``model``, or
    (None, the error line) when the training is refused or fails."""
    if (run / "warm_start" / "policy.zip").exists():
        return run / "warm_start", None
    err = ballbot("train", "--task", task, "--model", str(model), "--warm-start", "lqr", *RECIPE[task], *extra,
                  "--out", str(run), "--force", "--no-progress", log=log, fatal=False)  # fmt: skip
    return (None, err) if err else (run / "warm_start", None)


def step_files(run: Path, step: str) -> list[Path]:
    """Policy, normalization and config of a run's step (``ws`` the imitation, ``final`` the last policy)."""
    if step in ("ws", "final"):
        base = run / WARM_START_DIR if step == "ws" else run
        return [base / POLICY_FILE, base / NORM_FILE, base / CONFIG_FILE]
    return [*(run / CHECKPOINT_DIR / f for f in checkpoint_files(int(step))), run / CONFIG_FILE]


def train_ppo(
    args: argparse.Namespace, task: str, model: Path, run: Path, seed: int, log: Path
) -> tuple[Path | None, str]:
    """PPO from the imitation on ``model`` (``PPO_RECIPE``, ``--ppo-steps``), every checkpoint validated on
    ``model`` (seed 1, ``--trials`` at ``--level``) and the one with the highest success, then the lowest MAE
    score, chosen (scripts/choose_checkpoint.py --most-success): (its folder, why) or (None, the error line)."""
    if not (run / POLICY_FILE).exists():
        err = ballbot("train", "--task", task, "--model", str(model), "--warm-start", "lqr", *RECIPE[task],
                      *PPO_RECIPE, "--steps", str(args.ppo_steps), "--seed", str(seed), "--out", str(run),
                      "--force", "--no-progress", log=log, fatal=False)  # fmt: skip
        if err:
            return None, err
    for step in ["ws", *map(str, checkpoint_steps(run)), "final"]:
        d = run / VALIDATION_DIR / step
        val = d / f"val_L{args.level}.json"
        cached = json.loads(val.read_text()) if val.exists() else {}
        fresh = cached.get("trials") == args.trials and cached.get("seed") == VALIDATION_SEED
        if not (fresh and cached.get("model") == str(model) and val.stat().st_mtime >= model.stat().st_mtime):
            d.mkdir(parents=True, exist_ok=True)
            for f, name in zip(step_files(run, step), (POLICY_FILE, NORM_FILE, CONFIG_FILE)):
                shutil.copy(f, d / name)
            ballbot("eval", "--controller", str(d), "--task", task, "--level", str(args.level), "--trials",
                    str(args.trials), "--seed", str(VALIDATION_SEED), "--model", str(model), "--workers",
                    str(args.workers), "--json", str(val), "--no-progress", log=log)  # fmt: skip
    rows, best = choose(run, task, (args.level,), most_success=True)
    if best is None:
        return None, "no step validated: " + "; ".join(f"{r['step']} {r['why']}" for r in rows)
    chosen = next(r for r in rows if r["step"] == best)
    done = json.loads((run / CONFIG_FILE).read_text()).get("steps_done")
    why = (f"step {best} of the {done} PPO steps done (--ppo-steps {args.ppo_steps}): {chosen['success']:.0f} % on "
           f"the identified model (validation seed {VALIDATION_SEED})")  # fmt: skip
    return run / VALIDATION_DIR / best, why


def evaluate(args: argparse.Namespace, out: Path, task: str, label: str, controller: list[str]) -> dict:
    """One benchmark cell on the twin, cached as ``out/eval/TASK_LABEL.json`` (rerun when its level, trials or
    seed differ from ``args``)."""
    path = out / "eval" / f"{task}_{label}.json"
    cell_key = f"{task}/{args.level}"
    cached = json.loads(path.read_text()) if path.exists() else {}
    fresh = cached.get("trials") == args.trials and cached.get("seed") == args.seed
    if not (fresh and cell_key in cached.get("cells", {})):
        path.parent.mkdir(exist_ok=True)
        ballbot("eval", *controller, "--task", task, "--level", str(args.level), "--trials", str(args.trials),
                "--seed", str(args.seed), "--model", str(out / "twin.xml"), "--workers", str(args.workers),
                "--json", str(path), "--no-progress", log=out / "log.txt")  # fmt: skip
        cached = json.loads(path.read_text())
    return {k: v for k, v in cached["cells"][cell_key].items() if k != "per_trial"}


def row(case: str, task: str, label: str, c: dict) -> str:
    """A table row: success, and the velocity MAE / STD (x / y) or the station range."""
    pair = lambda xs: " / ".join(f"{x:.1f}" for x in xs[:2]) if xs is not None else "/"  # noqa: E731
    if task == "velocity":
        cols = [pair(c["mae"]), pair(c["std"]), "-"]
    else:
        rng = c.get("range_cm")
        cols = ["-", "-", f"{rng:.1f}" if rng is not None else "/"]
    return f"| {case} | {task} | {label} | {c['success_rate']:.0f} % | " + " | ".join(cols) + " |"


def ship(case: str, task: str, name: str, root: Path, dest: Path) -> None:
    """Copy the imitation policy ``policy_TASK_NAME`` of ``case`` (with both its models, the diagnosis it came
    from and the twin's effects) into ``dest`` inside the repository with repository-relative paths, for
    ``ballbot eval --controller DEST``."""
    repo = SHIPPED.parents[1]
    out = root / case.replace("+", "_")
    src = out / f"policy_{task}_{name}" / "warm_start"
    if not (src / "policy.zip").exists():
        sys.exit(f"{src}: no trained policy to ship (run the case first)")
    if not dest.resolve().is_relative_to(repo):
        sys.exit(f"{dest}: ship into the repository ({repo}), its paths are written relative to it")
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("policy.zip", "vecnormalize.pkl"):
        shutil.copy(src / f, dest / f)
    cfg = json.loads((src / "config.json").read_text())
    rel = dest.resolve().relative_to(repo)
    prov = cfg["provenance"]
    for key, file in (("eval_model", "eval_model.xml"), ("train_model", "train_model.xml")):
        shutil.copy(prov[key]["path"], dest / file)
        prov[key]["path"] = str(rel / file)
    shutil.copy(out / "diagnosis.json", dest / "diagnosis.json")
    cfg["env"]["model_path"] = prov["train_model"]["path"]
    if cfg.get("warm_start"):
        cfg["warm_start"]["model"] = prov["eval_model"]["path"]
    variant = f" --randomized-tasks {'none' if name == 'identified' else task}"
    cfg["transfer"] = {
        "twin_effects": CASES[case],
        "trained_on": "the model diagnosed from the twin's 60 s balancing recording (diagnosis.json)",
        "run_dir": str(src),
        "commands": [
            f"python scripts/robot_transfer.py --out {root} --cases {case} --tasks {task} --controllers policy"
            + variant,
            f"python scripts/robot_transfer.py --out {root} --ship {case} {task} {name} {rel}",
        ],
    }
    (dest / "config.json").write_text(json.dumps(cfg, indent=1))
    print(f"shipped {src} -> {dest}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default=",".join(CASES), help=f"comma-separated, of {', '.join(CASES)}")
    ap.add_argument("--tasks", default="velocity,station")
    ap.add_argument("--controllers", default="lqr,policy", help="of lqr, teacher (the policies' LQR teacher), policy")
    ap.add_argument("--randomized-tasks", default="velocity,station", help="tasks that get the randomized policy")
    ap.add_argument("--no-train", action="store_true", help="leave out the policies not trained yet (table only)")
    ap.add_argument("--alternative-tasks", default="", help="tasks that get a policy trained on the explanation "
                    "the diagnosis could not tell from its finding (when there is one)")  # fmt: skip
    ap.add_argument("--ppo-tasks", default="", help="tasks that also get PPO from the identified-model imitation "
                    "on the identified model (about 45 min per case and task on 2 cores)")  # fmt: skip
    ap.add_argument("--ppo-steps", type=int, default=3_000_000)
    ap.add_argument("--ppo-seeds", default="0", help="comma-separated PPO seeds, one run and table row each")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--level", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", default="runs/robot_transfer")
    ap.add_argument("--ship", nargs=4, metavar=("CASE", "TASK", "VARIANT", "DEST"), help="copy a trained policy "
                    "(VARIANT identified or randomized) to DEST, e.g. latency velocity identified "
                    "data/policies/transfer/latency_velocity")  # fmt: skip
    args = ap.parse_args()
    if args.ship:
        case, task, name, dest = args.ship
        ship(case, task, name, Path(args.out), Path(dest))
        return
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        sys.exit(f"unknown case(s) {', '.join(unknown)}; choose from {', '.join(CASES)}")
    tasks = [t for t in args.tasks.split(",") if t]
    try:
        ppo_seeds = [int(v) for v in args.ppo_seeds.split(",") if v]
    except ValueError:
        sys.exit(f"--ppo-seeds {args.ppo_seeds!r}: give comma-separated integers")
    kinds = set(args.controllers.split(","))
    root = Path(args.out)
    table, lines = {}, []
    for case in cases:
        out = root / case.replace("+", "_")
        out.mkdir(parents=True, exist_ok=True)
        report = identify(case, out, args.seed)
        report_path = out / "diagnosis.json"
        found = {f["effect"]: f["params"] for f in report.get("findings", [])}
        print(f"{case}: twin {CASES[case]}; diagnosis {report['verdict']} {found}", flush=True)
        same = not found
        alts = alternatives(report, out)
        for task in tasks:
            cells = {}
            if "lqr" in kinds:
                lqr = ["--controller", "lqr", "--design-model"]
                cells["LQR, nominal model"] = [*lqr, str(out / "nominal.xml")]
                if not same:
                    cells["LQR, identified model"] = [*lqr, str(out / "improved.xml")]
                for effect, path in alts.items():
                    cells[f"LQR, the indistinguishable alternative ({effect})"] = [*lqr, str(path)]
            if "teacher" in kinds:  # the policies' teacher (memoryless, friction-compensated, x_COM balance tilt)
                teacher = ["--controller", "lqr-teacher", "--design-model"]
                cells["LQR teacher, nominal model"] = [*teacher, str(out / "nominal.xml")]
                if not same:
                    cells["LQR teacher, identified model"] = [*teacher, str(out / "improved.xml")]
            if "policy" in kinds:
                cells["policy, nominal model (shipped)"] = ["--controller", str(SHIPPED / task)]
                variants = {  # label: (run folder, extra ballbot train options)
                    "policy, identified model": ("identified", ()),
                    "policy, identified model, randomized from its ci95": (
                        "randomized",
                        ("--randomize-from", str(report_path), "--free-ball"),
                    ),
                }
                if task not in args.randomized_tasks.split(","):
                    variants.pop("policy, identified model, randomized from its ci95")
                if task in args.alternative_tasks.split(","):
                    for effect in alts:
                        variants[f"policy, the indistinguishable alternative ({effect})"] = (f"alt_{effect}", ())
                for label, (name, extra) in variants.items() if not same else ():
                    if args.no_train and not (out / f"policy_{task}_{name}" / "warm_start" / "policy.zip").exists():
                        continue
                    model = alts[name[4:]] if name.startswith("alt_") else out / "improved.xml"
                    ws, err = train(task, model, out / f"policy_{task}_{name}", out / "log.txt", *extra)
                    if ws is None:
                        lines.append(f"| {case} | {task} | {label} | training failed: {err} | | | |")
                        print(lines[-1], flush=True)
                    else:
                        cells[label] = ["--controller", str(ws)]
                for seed in ppo_seeds if task in args.ppo_tasks.split(",") and not same else ():
                    run = out / (f"policy_{task}_ppo" + ("" if seed == 0 else f"_s{seed}"))
                    if args.no_train and not (run / POLICY_FILE).exists():
                        continue
                    chosen, why = train_ppo(args, task, out / "improved.xml", run, seed, out / "log.txt")
                    label = f"policy, identified model, then PPO on it (seed {seed})"
                    if chosen is None:
                        lines.append(f"| {case} | {task} | {label} | training failed: {why} | | | |")
                        print(lines[-1], flush=True)
                    else:
                        print(f"{case} {task} PPO seed {seed}: {why}", flush=True)
                        cells[label] = ["--controller", str(chosen)]
            for label, controller in cells.items():
                c = evaluate(args, out, task, re.sub(r"[^a-z0-9]+", "_", label.lower()).strip("_"), controller)
                table.setdefault(case, {"twin": CASES[case], "findings": found, "verdict": report["verdict"]})
                table[case].setdefault(task, {})[label] = c
                lines.append(row(case, task, label, c))
                print(lines[-1], flush=True)
    head = "| twin | task | controller | success | MAE x / y [cm/s] | STD x / y [cm/s] | station range [cm] |"
    md = "\n".join([head, "|---|---|---|---|---|---|---|", *lines])
    (root / "table.md").write_text(md + "\n")
    (root / "table.json").write_text(json.dumps(table, indent=1))
    print(md)


if __name__ == "__main__":
    main()
