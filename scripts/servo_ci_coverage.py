"""Coverage of the servo fit's 95 % intervals on a family of emulated logs (docs/fitting.md, "Estimator").

Family k: the Coulomb-viscous case of tests/sysid/fit/test_servo_fit.py (mx64, kp 8 and 32, lift_and_drop and
sin_sin, 500 Hz firmware, 4 s) at seeds 2k and 2k+1. Prints per fit |estimate - truth| in ci95 half-widths, then
per parameter the share of fits whose ci95 holds the truth, the RMS relative error and the median half-width.

    nice -n 10 python3 scripts/servo_ci_coverage.py 40      # 40 families, about 4 s each on an idle core
"""

from __future__ import annotations

import sys

import numpy as np

from sysid.experiment.servo import emulated_servo_log
from sysid.fit.servo import fit_servo_recordings

FRICTION = {"J": 0.004, "Dc": 0.08, "Dv": 0.02}  # kg m^2, N m, N m s/rad
MOTOR = {"kt": 1.3, "R": 2.4}  # N m/A, ohm


def family(k: int) -> list:
    return [
        emulated_servo_log("mx64", kp, tr, friction=FRICTION, motor=MOTOR, seed=s, firmware_hz=500.0, duration=4.0)[0]
        for kp in (8.0, 32.0)
        for tr in ("lift_and_drop", "sin_sin")
        for s in (2 * k, 2 * k + 1)
    ]


def main(n: int) -> None:
    inside, err, half = [], [], []
    for k in range(n):
        logs = family(k)
        res, setup = fit_servo_recordings(logs, holdout_fraction=0.0)
        truth = logs[0].meta["truth"]
        names = setup.free
        e = np.array([res.params[m].value / truth[m] - 1.0 for m in names])
        h = np.array([(res.params[m].ci95[1] - res.params[m].ci95[0]) / 2.0 / truth[m] for m in names])
        inside.append(np.abs(e) < h), err.append(e), half.append(h)
        print(k, "miss/half-width", " ".join(f"{m}={a:.2f}" for m, a in zip(names, np.abs(e) / h)), flush=True)
    rms = np.sqrt(np.mean(np.square(err), axis=0))
    print(f"{n} families; parameters {names}")
    print("coverage      ", " ".join(f"{c:6.0%}" for c in np.mean(inside, axis=0)))
    print("rms rel error ", " ".join(f"{a:6.1e}" for a in rms))
    print("median half/rms", " ".join(f"{a:6.2f}" for a in np.median(half, axis=0) / rms))


if __name__ == "__main__":
    arg = sys.argv[1] if len(sys.argv) > 1 else "10"
    if not arg.isdigit() or int(arg) < 1:
        print(
            f"servo_ci_coverage.py: the number of families must be a positive whole number, not {arg!r}",
            file=sys.stderr,
        )
        sys.exit(2)
    main(int(arg))
