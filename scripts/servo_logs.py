"""Write a family of emulated BAM-format servo + pendulum logs (python scripts/servo_logs.py --out DIR).

Every combination of trajectory x firmware kp x seed is run on the servo bench
(sysid.experiment.servo.emulated_servo_log) with the chosen concealed effects and written as
``<family>_<trajectory>_kp<kp>_s<seed>.json``, each carrying its true parameters under ``truth``.
Example: ``--effect stribeck:Ds=0.09,ws=0.3 --effect latency:delay=0.004``; concealable: every
effect of ``tribology.effect_by_name`` (``backdrive_asymmetry:Db=0.05`` among them).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from sysid.experiment.servo import TRAJECTORIES, emulated_servo_log
from sysid.recording.bam_json import write_bam_json
from tribology.rig import BenchRig
from tribology.servo import SERVO_FAMILIES


def _effect(text: str) -> tuple[str, dict[str, float]]:
    """``name:key=value,key=value`` -> (name, values)."""
    name, _, rest = text.partition(":")
    values = {}
    for item in filter(None, rest.split(",")):
        key, _, value = item.partition("=")
        values[key.strip()] = float(value)
    return name.strip(), values


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True, type=Path, help="directory for the JSON logs")
    ap.add_argument("--family", default="mx64", choices=sorted(SERVO_FAMILIES))
    ap.add_argument("--trajectories", default="lift_and_drop,up_and_down,sin_sin,sin_time_square")
    ap.add_argument("--kps", default="4,8,16,32", help="firmware P gains (BAM records 4, 8, 16, 32 for the MX)")
    ap.add_argument("--seeds", default="0", help="noise seeds, comma-separated")
    ap.add_argument("--mass", type=float, default=0.5, help="pendulum mass [kg]")
    ap.add_argument("--length", type=float, default=0.15, help="pendulum length [m]")
    ap.add_argument("--effect", action="append", default=[], metavar="NAME:K=V,...", help="concealed effect")
    ap.add_argument("--duration", type=float, default=6.0, help="seconds per run (BAM records 6 s)")
    ap.add_argument("--firmware-hz", type=float, default=1000.0, help="the emulated firmware's control rate [Hz]")
    args = ap.parse_args(argv)
    trajectories = [t for t in args.trajectories.split(",") if t]
    unknown = [t for t in trajectories if t not in TRAJECTORIES]
    if unknown:
        ap.error(f"unknown trajectory {unknown[0]!r}; choose from {', '.join(TRAJECTORIES)}")
    rig = BenchRig("pendulum", mass=args.mass, length=args.length)
    effects = dict(_effect(e) for e in args.effect)
    args.out.mkdir(parents=True, exist_ok=True)
    for seed in (int(s) for s in args.seeds.split(",")):
        for kp in (float(k) for k in args.kps.split(",")):
            for trajectory in trajectories:
                rec, load = emulated_servo_log(
                    args.family,
                    kp,
                    trajectory,
                    rig,
                    effects=effects,
                    seed=seed,
                    firmware_hz=args.firmware_hz,
                    duration=args.duration,
                )
                path = args.out / f"{args.family}_{trajectory}_kp{kp:g}_s{seed}.json"
                write_bam_json(path, rec, load)
                print(f"{path}: {rec.n} entries, {rec.duration:.2f} s")


if __name__ == "__main__":
    main()
