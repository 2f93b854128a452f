"""Mutation check: apply small plausible bugs to a copy of the tree and report which tests catch each.

Each mutation replaces one exact piece of text in one file (it must occur exactly once in the tree,
else the mutation is reported as stale and nothing runs for it) and runs the tests named for it with
``pytest -x -q``; the mutation is caught when they fail. The copy is ``git archive HEAD`` (the
committed tree; ``--worktree`` copies the working tree instead, without .git and caches), so the
checkout is never touched. Before the mutations, the named tests run once on the unmutated copy: a
test that fails there would make every mutation look caught, so the check stops.

    nice -n 10 python scripts/mutation_check.py                  # every mutation, a Markdown table
    python scripts/mutation_check.py --only coulomb_asymmetry_swapped --worktree
    python scripts/mutation_check.py --list                      # the mutations and whether each is stale

Exit 0 when every mutation is caught, 1 when one is missed, stale or timed out, 2 on bad options.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
INDEPENDENT = "tests/sysid/diagnosis/test_independent_effects.py"
DIAGNOSE = "tests/sysid/diagnosis/test_diagnose.py"
COPY_IGNORE = shutil.ignore_patterns(".git", "__pycache__", ".pytest_cache", ".hypothesis", ".ruff_cache", "*.egg-info")


@dataclass(frozen=True)
class Mutation:
    """A plausible bug: ``old`` -> ``new`` in ``path`` (repository-relative), and the tests that should catch it."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]
    what: str


MUTATIONS = (
    Mutation(
        "coulomb_asymmetry_swapped",
        "tribology/effects.py",
        '        return p["Dc_pos"], p["Dc_neg"]\n',
        '        return p["Dc_neg"], p["Dc_pos"]\n',
        (f"{INDEPENDENT}::test_coulomb_asymmetry_levels_each_in_its_direction",),
        "the asymmetric Coulomb levels swapped (Dc_pos opposes negative motion)",
    ),
    Mutation(
        "delayed_hold_half_step_dropped",
        "tribology/simulator.py",
        "self._command_at(t_mid - delay)",
        "self._command_at(self.t - delay)",
        (f"{DIAGNOSE}::test_latency",),
        "the bench simulator reads the delayed command at the start of each substep, not at its middle",
    ),
    Mutation(
        "stribeck_sign_flipped",
        "tribology/effects.py",
        '        return F_pos + (p["Ds"] - F_pos) * e, F_neg + (p["Ds"] - F_neg) * e\n',
        '        return F_pos - (p["Ds"] - F_pos) * e, F_neg - (p["Ds"] - F_neg) * e\n',
        (f"{INDEPENDENT}::test_stribeck",),
        "the Stribeck excess subtracted from the Coulomb level instead of added",
    ),
    Mutation(
        "motor_verdict_explained_with_any_effect",
        "sysid/diagnosis/selection.py",
        '        verdict = "explained" if ex1 < max(EXPLAINED_EXCESS, 0.3 * ex0) else "unexplained"\n',
        '        verdict = "explained"\n',
        (f"{DIAGNOSE}::test_effect_outside_the_candidates_is_unexplained_and_located",),
        "the motor verdict `explained` whenever an effect was accepted, whatever residual remains",
    ),
    Mutation(
        "motor_verdict_always_explained",
        "sysid/diagnosis/selection.py",
        "    return verdict, ex0, ex1, proposals, remaining\n",
        '    return "explained", ex0, ex1, proposals, remaining\n',
        (f"{DIAGNOSE}::test_clean_recording_has_no_finding",),
        "the motor verdict always `explained`",
    ),
    Mutation(
        "robot_verdict_always_explained",
        "robot_sysid/diagnosis/verdict.py",
        '    return Verdict("unexplained", ex0, ex1, ex1_nom, floor_after, reason, warnings)\n',
        '    return Verdict("explained", ex0, ex1, ex1_nom, floor_after, reason, warnings)\n',
        ("tests/robot_sysid/diagnosis/test_verdict_rule.py",),
        "the robot verdict `explained` whenever an effect was accepted",
    ),
    Mutation(
        "lugre_viscous_sign",
        "tribology/effects.py",
        "            J + h * Dv + alpha * h * (h * s0 + s1)\n",
        "            J - h * Dv + alpha * h * (h * s0 + s1)\n",
        (f"{INDEPENDENT}::test_lugre",),
        "a sign error in the viscous term of the LuGre step",
    ),
    Mutation(
        "lugre_stiffness_ignored_in_bristles",
        "tribology/effects.py",
        "        alpha = 1.0 / (1.0 + h * s0 * xp.fabs(v) / g)\n",
        "        alpha = 1.0 / (1.0 + h * xp.fabs(v) / g)\n",
        (f"{INDEPENDENT}::test_lugre",),
        "the bristle stiffness left out of the bristle relaxation dz/dt = v - sigma0*abs(v)*z/g",
    ),
    Mutation(
        "back_emf_dropped",
        "tribology/dc_motor.py",
        '        return p["kt"] * p["kt"] / p["R"]\n',
        '        return 0.0 * p["kt"]\n',
        (f"{INDEPENDENT}::test_dc_motor_fit_on_duty_splits_the_back_emf_from_the_friction",),
        "the back-EMF damping kt^2/R dropped from the DC-motor model",
    ),
    Mutation(
        "cogging_period_off_by_one",
        "tribology/effects.py",
        'xp.sin(p["harmonic"] * q + p["phase"])',
        'xp.sin((p["harmonic"] + 1.0) * q + p["phase"])',
        (f"{INDEPENDENT}::test_cogging_with_encoder_counts",),
        "the cogging torque one cycle per revolution off its harmonic",
    ),
    Mutation(
        "load_friction_signed_torque",
        "tribology/effects.py",
        '        load = p["Kl"] * xp.fabs(tau)\n',
        '        load = p["Kl"] * tau\n',
        (f"{INDEPENDENT}::test_load_dependent_friction",),
        "load-dependent friction from the signed torque instead of abs(tau) (it falls while driving backwards)",
    ),
    Mutation(
        "deadzone_one_sided",
        "tribology/effects.py",
        '        return shrink(tau, p["width"], p["width"], xp)\n',
        '        return shrink(tau, p["width"], 0.0, xp)\n',
        (f"{INDEPENDENT}::test_deadzone",),
        "the dead band applied to positive commands only",
    ),
    Mutation(
        "friction_drift_sign",
        "tribology/effects.py",
        '        d = p["Dc_rate"] * t if self.driver == "time"',
        '        d = -p["Dc_rate"] * t if self.driver == "time"',
        (f"{INDEPENDENT}::test_friction_drift",),
        "the friction drift's sign flipped (friction falls when Dc_rate > 0)",
    ),
    Mutation(
        "fit_delay_window_sign",
        "tribology/_model.py",
        "xp.fmin(end_j, h - d) - xp.fmax(start_j, -d)",
        "xp.fmin(end_j, h + d) - xp.fmax(start_j, d)",
        (f"{INDEPENDENT}::test_latency",),
        "the fit's delayed zero-order hold looks ahead by the delay instead of back",
    ),
    Mutation(
        "friction_drift_temperature_sign",
        "tribology/effects.py",
        'p["Dc_temp"] * (temp - 25.0)',
        'p["Dc_temp"] * (25.0 - temp)',
        (f"{INDEPENDENT}::test_temperature_driven_friction_drift",),
        "the temperature form of the friction drift with its sign flipped",
    ),
)


def stale(root: Path = ROOT, mutations=MUTATIONS) -> dict[str, str]:
    """Mutation name -> why it cannot be applied to the tree at ``root`` (its text is not there exactly once)."""
    out = {}
    for m in mutations:
        path = root / m.path
        if not path.is_file():
            out[m.name] = f"{m.path} does not exist"
            continue
        n = path.read_text().count(m.old)
        if n != 1:
            out[m.name] = f"its text occurs {n} times in {m.path} (needs exactly 1)"
    return out


def copy_tree(dest: Path, worktree: bool) -> None:
    """The tree to mutate: the committed HEAD (``git archive``) or the working tree without .git and caches."""
    if worktree:
        shutil.copytree(ROOT, dest, ignore=COPY_IGNORE, dirs_exist_ok=True)
        return
    dest.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", "HEAD"], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)


def run_tests(tree: Path, tests: tuple[str, ...], workers: int, timeout: float) -> tuple[str, str, float, str]:
    """(outcome, first failing test, seconds, its first ``E`` line) of ``pytest -x -q`` on ``tests`` in ``tree``.

    outcome: ``passed``, ``failed`` (a test failed or did not collect: the mutation is caught),
    ``timeout``; a run whose tests were not found is ``error``.
    """
    cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-n", str(workers), "-p", "no:cacheprovider"]
    cmd += ["-o", "addopts=--import-mode=importlib", *tests]
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout", "", time.perf_counter() - start, ""
    seconds = time.perf_counter() - start
    out = proc.stdout + proc.stderr
    failing = re.findall(r"^(?:FAILED|ERROR) (\S+)", out, flags=re.M)
    detail = next(iter(re.findall(r"^E +(.+)$", out, flags=re.M)), "")[:200]
    if proc.returncode == 0:
        return "passed", "", seconds, ""
    if proc.returncode in (1, 2) and (failing or "error" in out.lower()):
        return "failed", failing[0] if failing else out.strip().splitlines()[-1][:80], seconds, detail
    return "error", out.strip().splitlines()[-1][:120] if out.strip() else f"exit {proc.returncode}", seconds, detail


def check(mutations, worktree: bool, workers: int, timeout: float, baseline: bool) -> list[dict]:
    """Apply each mutation in turn to one copy of the tree, run its tests, restore the file."""
    rows = []
    with tempfile.TemporaryDirectory(prefix="mutation-check-") as tmp:
        tree = Path(tmp) / "tree"
        copy_tree(tree, worktree)
        missing = stale(tree, mutations)
        if baseline:
            tests = tuple(dict.fromkeys(t for m in mutations if m.name not in missing for t in m.tests))
            outcome, failing, seconds, _ = run_tests(tree, tests, workers, timeout * 2)
            print(f"baseline (no mutation): {outcome} in {seconds:.0f} s {failing}", flush=True)
            if outcome != "passed":
                raise SystemExit(f"mutation_check: the tests fail without a mutation ({failing}); fix them first")
        for m in mutations:
            if m.name in missing:
                rows.append({"mutation": m, "result": "stale", "test": missing[m.name], "seconds": 0.0})
                continue
            path = tree / m.path
            original = path.read_text()
            path.write_text(original.replace(m.old, m.new, 1))
            try:
                outcome, failing, seconds, detail = run_tests(tree, m.tests, workers, timeout)
            finally:
                path.write_text(original)
            result = {"failed": "caught", "passed": "missed"}.get(outcome, outcome)
            rows.append({"mutation": m, "result": result, "test": failing, "seconds": seconds})
            print(f"{m.name}: {result} in {seconds:.0f} s {failing}\n    {detail}", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    """The result as a Markdown table."""
    lines = ["| mutation | file | what | result | caught by | time [s] |", "|---|---|---|---|---|---|"]
    for r in rows:
        m = r["mutation"]
        test = r["test"].split("::", 1)[-1] if r["result"] == "caught" else r["test"]
        what = m.what.replace("|", "/")  # a pipe would end the Markdown cell
        lines.append(f"| `{m.name}` | `{m.path}` | {what} | {r['result']} | `{test}` | {r['seconds']:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", help="comma-separated mutation names (default: all)")
    ap.add_argument("--worktree", action="store_true", help="mutate a copy of the working tree instead of HEAD")
    ap.add_argument("--workers", type=int, default=0, help="pytest-xdist workers per run (default 0)")
    ap.add_argument("--timeout", type=float, default=1200.0, help="seconds per mutation's test run (default 1200)")
    ap.add_argument("--no-baseline", action="store_true", help="skip the run of the tests on the unmutated copy")
    ap.add_argument("--list", action="store_true", help="list the mutations and whether each is stale, run nothing")
    args = ap.parse_args(argv)
    chosen = list(MUTATIONS)
    if args.only:
        names = [n.strip() for n in args.only.split(",") if n.strip()]
        unknown = sorted(set(names) - {m.name for m in MUTATIONS})
        if unknown:
            print(f"mutation_check: unknown mutation {', '.join(unknown)}", file=sys.stderr)
            return 2
        chosen = [m for m in MUTATIONS if m.name in names]
    if args.workers < 0 or args.timeout <= 0:
        print("mutation_check: --workers must be >= 0 and --timeout positive", file=sys.stderr)
        return 2
    if args.list:
        missing = stale(ROOT, chosen)
        for m in chosen:
            print(f"{m.name:40s} {m.path:35s} {missing.get(m.name, 'applies')}")
        return 1 if missing else 0
    rows = check(chosen, args.worktree, args.workers, args.timeout, not args.no_baseline)
    print(table(rows))
    return 0 if all(r["result"] == "caught" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
