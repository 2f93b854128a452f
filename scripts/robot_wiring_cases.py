"""The robot wiring check on twin balance logs: as recorded, mis-wired, and against a wrongly placed model.

Validation harness behind docs/diagnosis.md, "Wiring check and log sanity (robot)". Each case is a twin
balance log (the nominal robot, or one with a concealed effect, or wheels placed at another azimuth, or
the small duty-driven robot of data/robots/duty_ballbot.toml) read through a wrong wheel mapping (or
none) and checked against the generated robot (its own model for the duty robot); a row says what
the check found against what it should find (the mapping that undoes the mis-wiring, or the wheel order
a rotated placement amounts to).

    python scripts/robot_wiring_cases.py [--duration 20] [--json docs/results/robot_wiring_cases.json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import time

from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from model_gen.robot_config import load_robot_config
from rl.twin import BalanceScript, TwinRunOptions, nominal_setup, parse_effects, run_twin
from robot_sysid.diagnosis.model import split_delays
from robot_sysid.diagnosis.wiring import WheelMapping, mapping_from_json, wiring_check
from robot_sysid.recording.derive import HOW_GYRO, body_rates

IDENT = WheelMapping.identity(3)
SWAP_MIRROR = WheelMapping((1, 0, 2), (1, 1, -1), (1, 1, -1))
# name, twin effects, seed, wheel azimuth0 [deg] of the twin, the mis-wiring applied to the log; a name starting
# "no gyro" has the gyro replaced by the derivative of the orientation (as a column map's derive makes it)
CASES = [
    ("nominal", [], 11, 0.0, IDENT),
    ("latency 15 ms", ["latency=0.015"], 12, 0.0, IDENT),
    ("wheel 1 torque x0.8", ["wheel_torque_scale_1=0.8"], 13, 0.0, IDENT),
    ("1 N m torso disturbance", ["disturbance_amplitude=1.0", "disturbance_frequency=1.5"], 14, 0.0, IDENT),
    ("wheels 0, 1 swapped", [], 11, 0.0, WheelMapping((1, 0, 2), (1, 1, 1), (1, 1, 1))),
    ("wheel 2 mirrored", [], 11, 0.0, WheelMapping((0, 1, 2), (1, 1, -1), (1, 1, -1))),
    ("wheel 1 torque negated", [], 11, 0.0, WheelMapping((0, 1, 2), (1, -1, 1), (1, 1, 1))),
    ("cyclic order", [], 11, 0.0, WheelMapping((2, 0, 1), (1, 1, 1), (1, 1, 1))),
    ("cyclic order, a torque negated", [], 11, 0.0, WheelMapping((2, 0, 1), (-1, 1, 1), (1, 1, 1))),
    ("twin wheels at 240 deg", [], 21, 240.0, IDENT),
    ("no gyro, as recorded", [], 11, 0.0, IDENT),
    ("no gyro, wheels 0, 1 swapped and wheel 2 mirrored", [], 11, 0.0, SWAP_MIRROR),
]
# the small duty-driven robot (tau_cmd is the PWM duty), its pushes scaled to its 3 kg, against its own model
DUTY = "data/robots/duty_ballbot.toml"
DUTY_CASES = [
    ("duty robot, as recorded", [], 5, 0.0, IDENT),
    ("duty robot, wheels 0, 1 swapped and wheel 2 mirrored", [], 5, 0.0, SWAP_MIRROR),
    ("duty robot, wheel 1 duty negated", [], 5, 0.0, WheelMapping((0, 1, 2), (1, -1, 1), (1, 1, 1))),
]
# the twin at azimuth0 = 240 deg has its wheel 1 where the model's wheel 0 is, wheel 2 at the model's wheel 1
PLACED = {240.0: WheelMapping((1, 2, 0), (1, 1, 1), (1, 1, 1))}


def run(duration: float) -> list[dict]:
    rows, logs = [], {}
    models = {None: split_delays(build_robot_spec())}
    for robot, cases in ((None, CASES), (DUTY, DUTY_CASES)):
        base = load_robot_config(robot) if robot else RobotParams()
        if robot not in models:
            models[robot] = split_delays(build_robot_spec(base))
        m, path = models[robot]
        for name, effects, seed, azimuth, wiring in cases:
            key = (robot, tuple(effects), seed, azimuth)
            if key not in logs:
                p = dataclasses.replace(base, wheel=dataclasses.replace(base.wheel, azimuth0=math.radians(azimuth)))
                pushes = {"push_force": (4.0, 7.0)} if robot else {}
                script = BalanceScript(seed=seed, duration=duration, **pushes)
                setup = nominal_setup(p, 100.0)
                logs[key] = run_twin(p, parse_effects(effects), script, TwinRunOptions(seed=seed), setup=setup)
            expect = PLACED.get(azimuth, wiring.inverse())
            rec = wiring.apply(logs[key])
            if name.startswith("no gyro"):
                rec.gyro = body_rates(rec.t, rec.quat)
                rec.derived = {f"gyro_{a}": HOW_GYRO for a in "xyz"}
            t0 = time.time()
            r = wiring_check(rec, m, path)
            best = mapping_from_json(r["best"])
            rows.append(
                {
                    "case": name,
                    "robot": robot or "generated asRoBallet",
                    "seed": seed,
                    "expected": expect.to_json(),
                    "found": best.to_json(),
                    "correct": best == expect and r["consistent"] == expect.is_identity,
                    "consistent": r["consistent"],
                    "gain": r["gain"],
                    "runner_up_score": r["runner_up"]["score"] if r["runner_up"] else None,
                    "restarts": r["restarts"],
                    "candidates": r["candidates"],
                    "seconds": round(time.time() - t0, 1),
                }
            )
            print(json.dumps(rows[-1]), flush=True)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="s of balance script per twin log")
    ap.add_argument("--json", help="write the rows here")
    args = ap.parse_args()
    rows = run(args.duration)
    print(f"{sum(r['correct'] for r in rows)} of {len(rows)} correct")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"duration_s": args.duration, "rows": rows}, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
