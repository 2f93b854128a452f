"""Robot diagnosis on families of emulated robots with concealed physics: did it name the right effect?

Each case runs the robot twin (rl.twin: the generated robot with a concealed change, balanced by the
nominal LQR through a seeded 60 s script) and diagnoses the recording against the nominal model. A case
passes when the verdict and the effect named match the truth and the parameter is within tolerance
(CoM offset 5 mm, IMU tilt 0.3 deg, latency 3 ms, torso mass 5 %, torque scale, friction and contact
time constant 20 %); with no concealed effect it must say ``no_missing_physics``, with an effect outside
the vocabulary ``unexplained`` with no named finding (cases marked ``script: spin`` run the twin's spin
script instead of the mixed one); an effect the recording cannot show must be listed
in ``not_tested`` or ``tested_one_way``. A finding with an indistinguishable alternative
(``evidence.indistinguishable_from``) passes as "tie" when the truth is the alternative; a value the
recording bounds from one side only (``one_sided``) passes when the truth is on that side.

    python scripts/robot_diagnosis_families.py --seeds 2 [--only com,latency] [--script spin] [--duration 60]
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

CASES: dict[str, list[tuple[list[str], dict]]] = {
    # name: [(twin effects, expectation)]
    "nominal": [([], {"verdict": "no_missing_physics"}), ([], {"verdict": "no_missing_physics", "script": "spin"})],
    "com": [
        ([f"com_offset_x={v}"], {"effect": "torso_com_offset", "param": ("dx", v), "tol": 0.005})
        for v in (0.01, 0.02, 0.03)
    ]
    + [(["com_offset_y=-0.02"], {"effect": "torso_com_offset", "param": ("dy", -0.02), "tol": 0.005})],
    "imu": [
        (
            [f"imu_pitch_deg={v}"],
            {"effect": "imu_mount_tilt", "param": ("pitch", math.radians(v)), "tol": math.radians(0.3)},
        )
        for v in (1.0, 2.0)
    ],
    "latency": [
        ([f"latency={v}"], {"effect": "actuation_latency", "param": ("delay", v), "tol": 0.003}) for v in (0.01, 0.02)
    ],
    "scale": [(["wheel_torque_scale_1=0.8"], {"effect": "wheel_torque_scale", "param": ("scale_1", 0.8), "tol": 0.16})],
    "torsion": [
        (
            ["torsion_scale=0.2"],
            {"effect": "ball_floor_torsional_friction", "param": ("mu_torsion", 0.002), "rel": 0.2},
        ),
        (
            ["torsion_scale=5"],
            {
                "verdict_any": ("no_missing_physics", "explained"),
                "effect_opt": "ball_floor_torsional_friction",
                "one_way": "ball_floor_torsional_friction",
            },
        ),
        # the spin script's hard turns take the spin torque past the nominal limit: both directions show
        (
            ["torsion_scale=0.2"],
            {"effect": "ball_floor_torsional_friction", "param": ("mu_torsion", 0.002), "rel": 0.2, "script": "spin"},
        ),
        (
            ["torsion_scale=5"],
            {"effect": "ball_floor_torsional_friction", "param": ("mu_torsion", 0.05), "rel": 0.2, "script": "spin"},
        ),
    ],
    "mass": [
        ([f"torso_mass_scale={v}"], {"effect": "torso_mass", "param": ("mass_scale", v), "rel": 0.05})
        for v in (1.2, 0.8)
    ],
    "softness": [
        (
            [f"wheel_contact_timeconst={v}"],
            {"effect": "wheel_contact_softness", "param": ("timeconst", v), "rel": 0.2},
        )
        for v in (0.005, 0.05)
    ],
    "traction": [
        (["wheel_ball_friction=0.4"], {"verdict_any": ("no_missing_physics",), "not_tested": "wheel_ball_friction"})
    ],
    "slide": [
        (["slide_friction=0.6"], {"verdict_any": ("no_missing_physics",), "not_tested": "ball_floor_sliding_friction"})
    ],
    "outside": [
        (["disturbance_amplitude=1.0", "disturbance_frequency=1.5"], {"verdict": "unexplained"}),
        (["disturbance_amplitude=1.0", "disturbance_frequency=1.5"], {"verdict": "unexplained", "script": "spin"}),
    ],
}


def judge(report: dict, exp: dict) -> tuple[str, str]:
    """('pass' | 'tie' | 'FAIL', detail)."""
    v = report["verdict"]
    found = report["findings"]
    names = [f["effect"] for f in found]
    if "verdict" in exp and v != exp["verdict"]:
        return "FAIL", f"verdict {v}, findings {names}"
    if "verdict_any" in exp and v not in exp["verdict_any"]:
        return "FAIL", f"verdict {v}, findings {names}"
    if exp.get("verdict") in ("no_missing_physics", "unexplained") and found:
        return "FAIL", f"named {names}"
    if "not_tested" in exp and exp["not_tested"] not in [n["effect"] for n in report["not_tested"]]:
        return "FAIL", f"{exp['not_tested']} was tested"
    if "one_way" in exp and exp["one_way"] not in [n["effect"] for n in report.get("tested_one_way", [])]:
        return "FAIL", f"{exp['one_way']} not reported as tested one way only"
    if "effect_opt" in exp and found and names != [exp["effect_opt"]]:
        return "FAIL", f"named {names}"
    if "effect" not in exp:
        return "pass", f"verdict {v} {names}"
    if v != "explained" or not found:
        return "FAIL", f"verdict {v}, findings {names}"
    first = found[0]
    key, truth = exp["param"]
    tol = exp.get("tol", abs(truth) * exp.get("rel", 0.2))
    if first["effect"] == exp["effect"]:
        got = first["params"][key]
        bound = first.get("one_sided", {}).get(key)
        if bound:  # the recording bounds it from one side: the claim holds when the truth is on that side
            b = bound["value"]
            ok = truth >= b - tol if bound["bound"] == "lower" else truth <= b + tol
            side = ">=" if bound["bound"] == "lower" else "<="
            return (
                "pass" if ok else "FAIL"
            ), f"{first['effect']} {key} {side} {b:.5g} (fit {got:.5g}, truth {truth:.5g})"
        ok = abs(got - truth) <= tol
        return ("pass" if ok else "FAIL"), f"{first['effect']} {key}={got:.5g} (truth {truth:.5g}, tol {tol:.3g})"
    for alt in first["evidence"].get("indistinguishable_from", []):
        if alt["effect"] == exp["effect"]:
            got = alt["params"][key]
            return ("tie" if abs(got - truth) <= tol else "FAIL"), (
                f"{first['effect']} first, {alt['effect']} indistinguishable {key}={got:.5g} (truth {truth:.5g})"
            )
    return "FAIL", f"named {names}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--only", default="", help="comma-separated case families")
    ap.add_argument("--script", default="", choices=("", "mixed", "spin"), help="only the cases of this twin script")
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    unknown = sorted(set(filter(None, args.only.split(","))) - set(CASES))
    if unknown:
        ap.exit(2, f"unknown case families {', '.join(unknown)}; choose from {', '.join(CASES)}\n")

    from model_gen.robot import build_robot_spec
    from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
    from robot_sysid.diagnosis import diagnose_robot

    m = build_robot_spec().compile()
    setup = nominal_setup(None, args.rate)
    fams = [f for f in CASES if not args.only or f in args.only.split(",")]
    rows = []
    for fam in fams:
        for effects, exp in CASES[fam]:
            if args.script and exp.get("script", "mixed") != args.script:
                continue
            for seed in range(args.seed0, args.seed0 + args.seeds):
                rec = run_twin(
                    None,
                    parse_effects(effects),
                    BalanceScript.named(exp.get("script", "mixed"), seed=seed, duration=args.duration),
                    TwinRunOptions(rate_hz=args.rate, seed=seed),
                    setup=setup,
                )
                t0 = time.perf_counter()
                report, _ = diagnose_robot(rec, m)
                wall = time.perf_counter() - t0
                status, detail = judge(report, exp)
                row = {
                    "family": fam,
                    "twin": effects,
                    "script": exp.get("script", "mixed"),
                    "seed": seed,
                    "status": status,
                    "detail": detail,
                    "verdict": report["verdict"],
                    "excess": [report["baseline"]["excess"], report["improved"]["excess"]],
                    "wall_s": round(wall, 1),
                    "turn_onset_restarts": report["prediction"]["turn_onset_restarts"],
                }
                rows.append(row)
                print(
                    f"{status:4s} {fam:8s} {' '.join(effects) or 'nominal':40s} {row['script']:5s} seed {seed}  "
                    f"{detail}  "
                    f"(excess {row['excess'][0]:.2f}->{row['excess'][1]:.2f}, "
                    f"{row['turn_onset_restarts']} turn-onset restarts, {wall:.0f} s)",
                    flush=True,
                )
    n_ok = sum(r["status"] in ("pass", "tie") for r in rows)
    print(
        f"{n_ok}/{len(rows)} pass or tie ({sum(r['status'] == 'tie' for r in rows)} ties); "
        f"median {np.median([r['wall_s'] for r in rows]):.0f} s per diagnosis"
    )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
