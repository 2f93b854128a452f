"""Check the XL330 firmware law on BAM's pendulum logs: Present PWM = kp * error counts / divisor, saturating at 885.

The logs' ``load`` is the raw Present PWM register as an unsigned 16-bit integer (signed here: values
above 32767 are x - 65536). On quasi-static samples (|speed| < 0.05 rad/s, |PWM| < 880 counts, torque
on) a least-squares line through the origin gives PWM counts per (kp * error counts), whose inverse
is the kp divisor; the script also prints, per log, the fraction of driven samples at the 885 limit.

    python3 scripts/bam_xl330_law.py data/recordings/bam_xl330/*.json.gz
"""

from __future__ import annotations

import argparse
import gzip
import json
import math
from pathlib import Path

import numpy as np

from tribology.servo import XL330_COUNTS_PER_REV, XL330_PWM_LIMIT


def signed_pwm(raw: np.ndarray) -> np.ndarray:
    """The Present PWM register [counts], uint16 as logged, as a signed value."""
    raw = np.asarray(raw, float)
    return np.where(raw > 32767, raw - 65536.0, raw)


def law_samples(path: Path) -> tuple[dict, np.ndarray, np.ndarray, np.ndarray]:
    """(log, kp * error [counts], signed PWM [counts], quasi-static mask) of one log (.json or .json.gz)."""
    raw = path.read_bytes()
    log = json.loads(gzip.decompress(raw) if path.name.endswith(".gz") else raw)
    e = log["entries"]
    pwm = signed_pwm(np.array([x["load"] for x in e]))
    err = np.array([x["goal_position"] - x["position"] for x in e]) * XL330_COUNTS_PER_REV / (2.0 * math.pi)
    on = np.array([bool(x["torque_enable"]) for x in e])
    still = on & (np.abs(np.array([x["speed"] for x in e])) < 0.05) & (np.abs(pwm) < XL330_PWM_LIMIT - 5)
    return log, log["kp"] * err, pwm, still


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="+", type=Path)
    args = ap.parse_args()
    xs, ys = [], []
    for path in args.logs:
        log, x, pwm, still = law_samples(path)
        xs.append(x[still])
        ys.append(pwm[still])
        on = np.array([bool(e["torque_enable"]) for e in log["entries"]])
        sat = float(np.mean(np.abs(pwm[on]) >= XL330_PWM_LIMIT))
        print(f"{path.name}: kp {log['kp']} {log['trajectory']}: max |PWM| {np.abs(pwm).max():.0f}, at 885: {sat:.1%}")
    x, y = np.concatenate(xs), np.concatenate(ys)
    g = float(x @ y / (x @ x))
    rms = float(np.sqrt(np.mean((y - g * x) ** 2)))
    print(f"{x.size} quasi-static samples: PWM = kp*error_counts/{1.0 / g:.1f}, residual {rms:.2f} counts rms")


if __name__ == "__main__":
    main()
