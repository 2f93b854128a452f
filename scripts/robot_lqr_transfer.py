"""The diagnosed model used downstream: LQR designed on the nominal vs the improved model, evaluated on the twin.

For each concealed effect: the twin (rl.twin) is recorded balancing through the 60 s script, the recording is
diagnosed against the nominal model and the improved MJCF written (``--write-model``'s code); then the LQR is
designed on the nominal and on the improved model and both are evaluated with the benchmark protocol on the
twin's own MJCF (rl.twin.twin_benchmark_spec: the concealed change in the model; a latency as MuJoCo's
actuator delay on the wheels; an IMU tilt as the imu site's rotation, which the benchmark's reset calibration
of the controller takes out),
station keeping and velocity tracking, ``--trials`` trials each. An explanation the diagnosis reports as
indistinguishable from its finding (``evidence.indistinguishable_from``) is designed on as well, in the
finding's place: the two predict the recording alike but need not serve a controller alike.

    python scripts/robot_lqr_transfer.py --case com --trials 50 [--level 1] [--workers 2] [--out DIR]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

CASES = {
    "com": ["com_offset_x=0.03"],
    "latency": ["latency=0.025"],
    "coulomb": ["wheel_coulomb_scale_0=0.5", "wheel_coulomb_scale_1=0.5", "wheel_coulomb_scale_2=0.5"],
}


def twin_mjcf(effects, out: Path) -> Path:
    """The twin's physics as an MJCF the benchmark can run (rl.twin.twin_benchmark_spec; ballbot gen --twin-effect)."""
    from rl.twin import twin_benchmark_spec

    out.write_text(twin_benchmark_spec(None, effects).to_xml())
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(CASES), default="com")
    ap.add_argument("--trials", type=int, default=50)
    ap.add_argument("--level", type=int, default=1)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="/tmp/robot_lqr_transfer")
    args = ap.parse_args()

    import mujoco

    from model_gen.robot import build_robot_spec
    from model_gen.robot_diagnosis import RobotDiagnosisOptions, diagnose_robot
    from model_gen.robot_diagnosis.model import split_delays, write_improved
    from rl.benchmark.evaluate import evaluate, lqr_factory
    from rl.twin import BalanceScript, parse_effects, run_twin

    out = Path(args.out) / args.case
    out.mkdir(parents=True, exist_ok=True)
    effects = parse_effects(CASES[args.case])
    t0 = time.perf_counter()
    rec = run_twin(None, effects, BalanceScript(seed=args.seed, duration=60.0), seed=args.seed)
    spec = build_robot_spec()
    nominal_path = out / "nominal.xml"
    nominal_path.write_text(spec.to_xml())
    m, base = split_delays(spec)
    report, _ = diagnose_robot(rec, m, RobotDiagnosisOptions(base_path=base))
    improved_path, notes = write_improved(spec, report, out / "improved.xml", {"recording": "twin " + args.case})
    twin_path = twin_mjcf(effects, out / "twin.xml")
    found = {f["effect"]: f["params"] for f in report["findings"]}
    took = time.perf_counter() - t0
    print(f"{args.case}: twin {CASES[args.case]}; diagnosis {report['verdict']} {found} ({took:.0f} s)")
    designs = [("nominal", nominal_path), ("improved", improved_path)]
    # an explanation the diagnosis could not tell from its finding: designed on too, in its place
    first = report["findings"][0] if report["findings"] else None
    for alt in (first or {}).get("evidence", {}).get("indistinguishable_from", []):
        alt_report = {"findings": [{"effect": alt["effect"], "params": alt["params"]}, *report["findings"][1:]]}
        alt_path, _ = write_improved(spec, alt_report, out / f"alternative_{alt['effect']}.xml", {"alternative": True})
        designs.append((f"alternative {alt['effect']}", alt_path))
    rows = {}
    for label, design_path in designs:
        md = mujoco.MjModel.from_xml_path(str(design_path))
        fac = lqr_factory(md, model_path=design_path)
        res = evaluate(
            twin_path,
            fac,
            ("station", "velocity"),
            (args.level,),
            args.trials,
            seed=args.seed,
            workers=args.workers,
            progress=False,
            controller_name=f"lqr designed on {label}",
        )
        rows[label] = {k: {m_: v for m_, v in c.items() if m_ != "per_trial"} for k, c in res["cells"].items()}
        for cell, c in rows[label].items():
            keys = [k for k in ("success_rate", "range_cm", "speed_cm_s", "mae", "std") if c.get(k) is not None]
            print(f"  LQR on {label:30s} {cell:12s} " + ", ".join(f"{k} {c[k]}" for k in keys))
    (out / "result.json").write_text(
        json.dumps(
            {"case": args.case, "twin": CASES[args.case], "findings": found, "changes": notes, "results": rows},
            indent=1,
            default=str,
        )
    )


if __name__ == "__main__":
    main()
