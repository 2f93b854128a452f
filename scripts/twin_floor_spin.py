"""How close the twin's ball comes to spinning on the floor: the torsional friction it uses, from the contact forces.

Runs the robot twin (rl.twin) through the seeded balance script and reads, after every physics step,
the ball-floor contact's torsional force over its limit (mu_torsion x normal force) and the ball's spin
rate about the vertical. A ratio that stays well below 1 means the ball never spins on the floor, so a
higher torsional coefficient cannot show in the recording (the robot diagnosis reports it in
``tested_one_way``); the share of steps at the limit is how often a lower one slips.

    python scripts/twin_floor_spin.py [--twin-effect torsion_scale=0.2 ...] [--seed 20] [--duration 30]
"""

from __future__ import annotations

import argparse

import mujoco
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--twin-effect", action="append", default=[], metavar="NAME=VALUE")
    ap.add_argument("--seed", type=int, default=20)
    ap.add_argument("--duration", type=float, default=30.0)
    args = ap.parse_args()

    from model_gen import names as N
    from rl.twin import BalanceScript, TwinRunOptions, parse_effects, run_twin

    use, spin = [], []
    force = np.zeros(6)

    def probe(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        p = m.pair(N.BALL_FLOOR_PAIR).id
        pair = {int(m.pair_geom1[p]), int(m.pair_geom2[p])}
        for i in range(d.ncon):
            c = d.contact[i]
            if {int(c.geom1), int(c.geom2)} == pair:
                mujoco.mj_contactForce(m, d, i, force)  # contact frame: normal, 2 tangential, torsion, 2 rolling
                use.append(abs(force[3]) / max(c.friction[2] * force[0], 1e-9))
                spin.append(abs(d.cvel[m.body(N.BALL).id][2]))  # world angular velocity about z [rad/s]

    effects = parse_effects(args.twin_effect)
    run_twin(
        None,
        effects,
        BalanceScript(seed=args.seed, duration=args.duration),
        TwinRunOptions(seed=args.seed),
        probe=probe,
    )
    u, s = np.array(use), np.array(spin)
    print(f"twin {' '.join(args.twin_effect) or 'nominal'}, seed {args.seed}, {args.duration:g} s, {u.size} steps")
    print(
        f"torsional friction used / limit: median {np.median(u):.3f}, 99th percentile {np.percentile(u, 99):.3f}, "
        f"max {u.max():.3f}; steps at the limit (> 0.95): {100 * np.mean(u > 0.95):.1f} %"
    )
    q50, q95 = np.median(s), np.percentile(s, 95)
    print(f"ball spin |w_z| [rad/s]: median {q50:.4f}, 95th percentile {q95:.4f}, max {s.max():.3f}")


if __name__ == "__main__":
    main()
