"""Held-out benchmark on BAM's real XL330 pendulum logs: our servo models against BAM's six, each by its own code.

Splits (held out by condition): leave-one-gain-out (kp 100, 200, 400, 800), the fixed split "fit on
kp 100/200, predict kp 400/800", and leave-one-trajectory-out. Per split, ours: the servo diagnosis
(:func:`sysid.diagnosis.servo.diagnose_servo`) fits on the training logs only the Coulomb-viscous
baseline, each single effect of the vocabulary added to it, and its final model; each is then
simulated in closed loop on the held-out logs from its training values. BAM's: with ``--bam-src``
(a BAM source checkout), the held-out logs are resampled by ``python -m bam.process`` (dt 5 ms)
and scored by ``python -m bam.mae`` with BAM's shipped ``bam/params/xl330/m1..m6.json``.

The score on both sides: the mean over held-out logs of each log's mean absolute angle error [mrad]
of a full closed-loop simulation from the log's first sample (BAM's ``bam.mae`` metric; ours on the
logged samples, BAM's on its 5 ms resampled grid of the same logs).

    python3 scripts/bam_xl330_benchmark.py --bam-src /path/to/bam --json out.json --markdown out.md
"""

from __future__ import annotations

import argparse
import gzip
import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sysid.diagnosis.servo import diagnose_servo
from sysid.fit.servo import SERVO_EFFECTS, servo_models
from sysid.fit.servo_sim import servo_run, simulate_batch
from sysid.recording.base import Recording
from sysid.recording.load import load_recordings

DATA = Path(__file__).resolve().parents[1] / "data" / "recordings" / "bam_xl330"
BAM_MODELS = ("m1", "m2", "m3", "m4", "m5", "m6")
KPS = ("100", "200", "400", "800")
TRAJECTORIES = ("lift_and_drop", "sin_sin", "sin_time_square", "up_and_down")


def splits(only: Sequence[str] = ()) -> list[tuple[str, str, str]]:
    """(name, holdout_by, holdout_value) of every split, or of those named in ``only``."""
    out = [("kp 100/200 -> 400/800", "kp", "400,800")]
    out += [(f"kp {k} out", "kp", k) for k in KPS]
    out += [(f"{t} out", "trajectory", t) for t in TRAJECTORIES]
    return [s for s in out if not only or s[0] in only or s[2] in only]


def held_out(recs: Sequence[Recording], by: str, value: str) -> list[Recording]:
    """The recordings at the held-out condition(s) ``value`` (``,``-joined)."""
    values = value.split(",")
    key = (lambda r: f"{r.meta['servo']['kp']:g}") if by == "kp" else (lambda r: str(r.meta["trajectory"]))
    return [r for r in recs if key(r) in values]


def per_log_mae(effects: Sequence[str], values: dict[str, float], test: Sequence[Recording]) -> list[float]:
    """Each held-out log's mean |q_sim - q| [mrad], simulated in closed loop with training values ``values``."""
    friction, _ = servo_models(effects)
    runs = [servo_run(r) for r in test]
    sims = simulate_batch(friction, runs, [values])[0]
    return [1000.0 * float(np.mean(np.abs(s - run.q))) for s, run in zip(sims, runs)]


def ours(recs: Sequence[Recording], by: str, value: str, effects: Sequence[str]) -> dict:
    """The diagnosis on one split, and the held-out per-log MAE of its baseline, single effects and final model."""
    t0 = time.perf_counter()
    report = diagnose_servo(recs, holdout_by=by, holdout_value=value, effects=effects)
    test = held_out(recs, by, value)
    rows = {"baseline": per_log_mae((), report["baseline"]["params"], test)}
    for row in report["candidates"]:
        rows[row["effect"]] = per_log_mae(row["effect"].split("+"), row["params"], test)
    final = report["final_model"]["model"].split("+")[2:]
    rows["final"] = per_log_mae(final, report["final_model"]["train_params"], test)
    return {
        "mae_mrad": {k: float(np.mean(v)) for k, v in rows.items()},
        "per_log_mrad": rows,
        "final_model": report["final_model"]["model"],
        "verdict": report["verdict"],
        "accepted": [r["effect"] for r in report["candidates"] if r["accepted"]],
        "not_tested": [n["effect"] for n in report["not_tested"]],
        "test": [Path(r.source).name for r in test],
        "time_s": time.perf_counter() - t0,
    }


def bam_processed(bam_src: Path, logs: Sequence[Path], out: Path) -> Path:
    """BAM's ``bam.process`` (dt 5 ms) of the logs, decompressed first; the directory of processed logs."""
    raw = out / "raw"
    raw.mkdir(parents=True, exist_ok=True)
    for path in logs:
        (raw / path.name.removesuffix(".gz")).write_bytes(gzip.decompress(path.read_bytes()))
    processed = out / "processed"
    processed.mkdir()  # bam.process writes into an existing directory
    _bam(bam_src, ["bam.process", "--raw", str(raw), "--logdir", str(processed), "--dt", "0.005"])
    return processed


def _bam(bam_src: Path, args: list[str]) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONPATH": str(bam_src)}
    done = subprocess.run([sys.executable, "-m", *args], cwd=bam_src, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"bam_xl330_benchmark: python -m {args[0]} failed: {done.stderr.strip().splitlines()[-1:]}")


def bam_mae(
    bam_src: Path, processed: Path, test: Sequence[str], out: Path, params: Path | None = None, prefix: str = "bam_"
) -> dict[str, float]:
    """BAM's ``bam.mae`` of the models in ``params`` (default BAM's shipped ``bam/params/xl330``) on the held-out
    logs alone: mean over the logs of each log's MAE [mrad], keyed ``prefix`` + model name."""
    logdir = out / f"test_{len(list(out.glob('test_*')))}"
    logdir.mkdir()
    for name in test:
        (logdir / name.removesuffix(".gz")).symlink_to(processed / name.removesuffix(".gz"))
    files = sorted((params or bam_src / "bam" / "params" / "xl330").glob("*.json"))
    result = out / f"{logdir.name}.json"
    _bam(bam_src, ["bam.mae", "--params", *map(str, files), "--logdir", str(logdir), "--json", str(result)])
    scores = json.loads(result.read_text())
    return {f"{prefix}{m}": 1000.0 * float(v["mean"]) for m, v in scores.items()}


def markdown(results: list[dict], effects: Sequence[str], with_bam: bool) -> str:
    """The table: one row per split, held-out MAE [mrad] per model; the diagnosis's final model against BAM's best."""
    ours_cols = ["baseline", *effects, "final"] if "final" in results[0]["mae_mrad"] else []
    bam_cols = [k for k in results[0]["mae_mrad"] if k.startswith("bam_")]
    cols = ours_cols + bam_cols
    head = "| split | " + " | ".join(cols) + (" | final model | final vs BAM's best |" if ours_cols else " |")
    lines = [head, "|---" * (len(cols) + (3 if ours_cols else 1)) + "|"]
    for r in results:
        m = r["mae_mrad"]
        cells = [f"{m[c]:.1f}" if c in m else "-" for c in cols]
        tail = ""
        if ours_cols:
            tail = f" | {r['final_model']} |"
            shipped = [k for k in bam_cols if k in {f"bam_{x}" for x in BAM_MODELS}]
            if with_bam and shipped:
                best = min(shipped, key=lambda k: m[k])
                lower = "ours" if m["final"] < m[best] else "BAM"
                tail += f" {m['final']:.1f} vs {m[best]:.1f} ({best[4:]}): {lower} lower |"
        lines.append(f"| {r['split']} | " + " | ".join(cells) + (tail or " |"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA, help="directory of the logs (*.json.gz)")
    ap.add_argument("--bam-src", type=Path, help="a BAM source checkout (its bam/ package and bam/params/xl330)")
    ap.add_argument(
        "--splits", default="", help="only these splits (names or held-out values, ';' between: 'kp 100 out;400,800')"
    )
    ap.add_argument("--bam-params", type=Path, help="also score this BAM parameter directory (*.json), as bam_alt_*")
    ap.add_argument("--bam-only", action="store_true", help="score only BAM's models (no fit of ours)")
    ap.add_argument("--effects", default=",".join(SERVO_EFFECTS), help="the single effects tried")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--markdown", type=Path, help="write the table here")
    args = ap.parse_args(argv)
    logs = sorted(args.data.glob("*.json.gz"))
    if not logs:
        sys.exit(f"bam_xl330_benchmark: no *.json.gz logs in {args.data}")
    if args.bam_only and not args.bam_src:
        sys.exit("bam_xl330_benchmark: --bam-only needs --bam-src")
    recs = [r for p in logs for r in load_recordings(p)]
    effects = [e for e in args.effects.split(",") if e]
    chosen = splits([s for s in args.splits.split(";") if s])
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        processed = bam_processed(args.bam_src, logs, Path(tmp)) if args.bam_src else None
        for name, by, value in chosen:
            test = [Path(x.source).name for x in held_out(recs, by, value)]
            mine = {"mae_mrad": {}, "test": test} if args.bam_only else ours(recs, by, value, effects)
            r = {"split": name, "by": by, "value": value, **mine}
            if processed is not None:
                r["mae_mrad"].update(bam_mae(args.bam_src, processed, test, Path(tmp)))
                if args.bam_params:
                    r["mae_mrad"].update(bam_mae(args.bam_src, processed, test, Path(tmp), args.bam_params, "bam_alt_"))
            results.append(r)
            print(f"{name}: " + ", ".join(f"{k} {v:.1f}" for k, v in r["mae_mrad"].items()), flush=True)
            table = markdown(results, effects, processed is not None)  # written after every split
            if args.json:
                args.json.write_text(json.dumps(results, indent=1) + "\n")
            if args.markdown:
                args.markdown.write_text(table + "\n")
    print(table)


if __name__ == "__main__":
    main()
