"""Benchmark metrics of the paper's Table (see docs/protocol.md for the definitions).

Velocity tracking (per axis vx, vy [cm/s] and wz [1e-2 rad/s]):
- success rate [%]: trials with |roll| and |pitch| <= 20 deg over the whole horizon;
- MAE: mean of |e| over every recorded step of every successful trial, where
  e = measured - commanded, measured = true body-frame velocity of frame B
  (velocimeter x, y) and true torso yaw rate (body z);
- STD: standard deviation (population, ddof 0) of the signed e over the same samples.
- also (not in the paper): ``mean``, the signed mean of e (STD^2 + mean^2 = mean of e^2);
- also (not in the paper): ``mae_settled`` / ``std_settled``, the same over the samples from
  ``SETTLED_FROM_S`` (1 s) after the reset on, without the recovery from the random initial
  velocity that dominates the STD.

Station keeping (steady-state window = the last ``window_s`` seconds, default 10 s of 20):
- success rate [%]: as above;
- range [cm]: per trial, the diameter of the ball-centre xy trajectory in the window
  (largest distance between any two positions), averaged over successful trials;
- speed [cm/s]: per trial, the mean horizontal ball-centre speed in the window,
  averaged over successful trials.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

VEL_SCALE = np.array([100.0, 100.0, 100.0])  # m/s -> cm/s, rad/s -> 1e-2 rad/s
STATION_WINDOW_S = 10.0
SETTLED_FROM_S = 1.0


def tracking_errors(v_body: np.ndarray, wz_body: np.ndarray, command: Sequence[float]) -> np.ndarray:
    """(n, 3) signed errors [cm/s, cm/s, 1e-2 rad/s] of one trial."""
    c = np.asarray(command, float)
    e = np.column_stack(
        [
            np.asarray(v_body, float)[:, 0] - c[0],
            np.asarray(v_body, float)[:, 1] - c[1],
            np.asarray(wz_body, float) - c[2],
        ]
    )
    return e * VEL_SCALE


def xy_range(pos: np.ndarray) -> float:
    """Diameter [same units as pos] of a set of xy points: max pairwise distance."""
    p = np.asarray(pos, float).reshape(-1, 2)
    if len(p) < 2:
        return 0.0
    try:
        from scipy.spatial import ConvexHull

        hull = p[ConvexHull(p).vertices] if len(p) >= 3 else p
    except Exception:  # collinear or degenerate points: use them all
        hull = p
    diff = hull[:, None, :] - hull[None, :, :]
    return float(np.sqrt((diff**2).sum(-1)).max())


def velocity_metrics(trials: Sequence, dt: float = 0.01, settled_from_s: float = SETTLED_FROM_S) -> dict:
    """Success rate [%], MAE and STD per axis over successful trials (TrialResult-like objects,
    one sample after each control step of ``dt`` [s], as rl.tasks.CONTROL_DT); also over the
    samples from ``settled_from_s`` on (the first of them recorded at settled_from_s + dt)."""
    n = len(trials)
    ok = [t for t in trials if t.success]
    out = {
        "task": "velocity",
        "trials": n,
        "successes": len(ok),
        "success_rate": 100.0 * len(ok) / n if n else 0.0,
        "axes": ["vx [cm/s]", "vy [cm/s]", "wz [1e-2 rad/s]"],
    }
    if ok:
        per_trial = [tracking_errors(t.v_body, t.wz_body, t.spec.command) for t in ok]
        e = np.concatenate(per_trial)
        out["mae"] = np.abs(e).mean(0).tolist()
        out["std"] = e.std(0).tolist()
        out["mean"] = e.mean(0).tolist()
        out["samples"] = int(len(e))
        k0 = int(round(settled_from_s / dt))
        late = np.concatenate([x[k0:] for x in per_trial]) if any(len(x) > k0 for x in per_trial) else None
        out["settled_from_s"] = float(settled_from_s)
        out["mae_settled"] = np.abs(late).mean(0).tolist() if late is not None else None
        out["std_settled"] = late.std(0).tolist() if late is not None else None
    else:
        out["mae"] = out["std"] = out["mean"] = None
        out["samples"] = 0
        out["settled_from_s"], out["mae_settled"], out["std_settled"] = float(settled_from_s), None, None
    return out


def station_metrics(trials: Sequence, window_s: float = STATION_WINDOW_S, dt: float = 0.01) -> dict:
    """Success rate [%], steady-state range [cm] and residual speed [cm/s] over successful trials."""
    n = len(trials)
    ok = [t for t in trials if t.success]
    k = int(round(window_s / dt))
    out = {
        "task": "station",
        "trials": n,
        "successes": len(ok),
        "success_rate": 100.0 * len(ok) / n if n else 0.0,
        "window_s": window_s,
    }
    if ok:
        ranges = [100.0 * xy_range(t.pos[-k:]) for t in ok]
        speeds = [100.0 * float(np.linalg.norm(np.asarray(t.vel)[-k:], axis=1).mean()) for t in ok]
        finals = [100.0 * float(np.linalg.norm(np.asarray(t.pos)[-1] - np.asarray(t.spec.goal[:2]))) for t in ok]
        out.update(
            range_cm=float(np.mean(ranges)),
            speed_cm_s=float(np.mean(speeds)),
            range_cm_per_trial=ranges,
            speed_cm_s_per_trial=speeds,
            final_error_cm=float(np.mean(finals)),
        )
    else:
        out.update(range_cm=None, speed_cm_s=None)
    return out


def task_metrics(task: str, trials: Sequence) -> dict:
    return velocity_metrics(trials) if task == "velocity" else station_metrics(trials)
