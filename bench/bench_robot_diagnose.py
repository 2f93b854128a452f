"""Robot diagnosis speed and memory on a 60 s balancing recording of the emulated robot.

    python bench/bench_robot_diagnose.py [--rate 100|200|500] [--effect latency=0.015 ...] [--duration 60]
        [--script mixed|spin]

Runs the robot twin (concealed effect, default a 15 ms actuation latency) through the seeded balance
script at the given control rate, then times ``robot_sysid.diagnosis.diagnose_robot`` against the
nominal model (target < 5 min on 2 cores) and prints the peak resident memory of the process (target
< 4 GB; MuJoCo's rollout threads live in it), and the ratio against one nominal prediction pass over
the same restarts in the same process (the unit of work every fit step repeats).
"""

from __future__ import annotations

import argparse
import os
import resource
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rate", type=float, default=100.0, help="control (recording) rate [Hz]")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--effect", action="append", default=None, help="twin effect NAME=VALUE (default latency=0.015)")
    ap.add_argument("--seed", type=int, default=0)
    from rl.twin.script import SCRIPTS

    ap.add_argument("--script", default="mixed", choices=sorted(SCRIPTS), help="the twin's balance script")
    args = ap.parse_args()

    from model_gen.robot import build_robot_spec
    from rl.twin import BalanceScript, TwinRunOptions, parse_effects, run_twin
    from robot_sysid.diagnosis import CommandSensorPath, RestModel, diagnose_robot, predict
    from robot_sysid.diagnosis.diagnose import RobotDiagnosisOptions, restart_windows

    effects = args.effect or ["latency=0.015"]
    t0 = time.perf_counter()
    rec = run_twin(
        None,
        parse_effects(effects),
        BalanceScript.named(args.script, seed=args.seed, duration=args.duration),
        TwinRunOptions(rate_hz=args.rate, seed=args.seed),
    )
    t_twin = time.perf_counter() - t0
    m = build_robot_spec().compile()

    rm = RestModel.build(m)
    w, n_onsets, _ = restart_windows(rm, rec, RobotDiagnosisOptions())
    t0 = time.perf_counter()
    predict(rm, [m], [CommandSensorPath()], rec, w)
    t_pass = time.perf_counter() - t0

    t0 = time.perf_counter()
    report, _ = diagnose_robot(rec, m)
    t_diag = time.perf_counter() - t0
    peak_gb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    load = os.getloadavg()[0]
    names = [f["effect"] for f in report["findings"]] or [report["verdict"]]
    print(
        f"recording: {args.duration:g} s at {args.rate:g} Hz ({rec.n} samples), "
        f"twin {' '.join(effects)}: {t_twin:.1f} s"
    )
    print(
        f"one nominal prediction pass ({len(w.start)} restarts, {n_onsets} of them at turn onsets, "
        f"x {w.horizon_s:g} s): {t_pass:.2f} s"
    )
    print(f"diagnosis: {t_diag:.1f} s = {t_diag / t_pass:.0f} prediction passes; verdict {report['verdict']} {names}")
    print(f"peak resident memory {peak_gb:.2f} GB; load average {load:.1f} (2 cores)")


if __name__ == "__main__":
    main()
