"""Wheel-ball normal forces of the LQR teacher, sampled at every physics step (docs/results.md, "The STD gap").

    python scripts/wheel_contact.py --command 0.5 [OPTIONS] [--q Q]            # from rest, constant vx command
    python scripts/wheel_contact.py --trial 17 [--level 1 --seed 1] [OPTIONS] [--q Q]   # a benchmark trial

OPTIONS is a JSON object of LQRController fields to replace (as in teacher_sweep.py), e.g.
'{"vel_clamp": 0.8, "torque_limit": 3.0}'; --q replaces the teacher's Q overrides
(rl.lqr.teacher_q("velocity")). The torques are clipped to the wheel ctrlrange and held for the
control period, as in rl.benchmark.trials.run_trial. With --command, the first 1.5 s are skipped and
the next 1.5 s recorded; with --trial, the first 1 s (or up to the fall). Prints, per wheel, the
mean / min / max normal force [N] over the ball's contacts with that wheel's rollers, the share
of physics steps in which that wheel does not touch the ball (zero normal force), the wheel
torques over the same window, and the mean downward force the wheels put on the ball against
the torso's weight.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.rotations import euler_zyx
from rl.benchmark.evaluate import teacher_factory
from rl.benchmark.trials import calibrate, make_trials, observe, reset_trial, trial_model
from rl.tasks import CONTROL_DT, TILT_LIMIT
from tribology.errors import BallbotError


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--command", type=float, help="constant vx command [m/s], start at rest, level 1")
    g.add_argument("--trial", type=int, help="index of a velocity-tracking benchmark trial")
    p.add_argument("options", nargs="?", default="{}")
    p.add_argument("--level", type=int, default=1, choices=(1, 2, 3, 4))
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--model", default="data/policies/velocity/eval_model.xml")
    p.add_argument("--q", default=None, help="teacher Q overrides (default rl.lqr.teacher_q('velocity'))")
    a = p.parse_args()
    try:
        opts = json.loads(a.options)
        assert isinstance(opts, dict)
        m = mujoco.MjModel.from_xml_path(a.model)
        c = dataclasses.replace(teacher_factory(m, "velocity", a.q, model_path=a.model)(m), **opts)
    except (json.JSONDecodeError, AssertionError):
        print(f"wheel_contact.py: options must be a JSON object, got {a.options!r}", file=sys.stderr)
        return 2
    except (TypeError, ValueError, BallbotError) as exc:
        print(f"wheel_contact.py: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 2
    if a.trial is not None and a.trial < 0:
        print("wheel_contact.py: --trial must be 0 or more", file=sys.stderr)
        return 2
    idx = RobotIndex.from_model(m)
    if a.command is not None:
        base = make_trials("velocity", 1, 1, 0, m, velocity_reset="rest")[0]
        spec, skip, steps = dataclasses.replace(base, yaw=0.0, command=(a.command, 0.0, 0.0)), 150, 300
    else:
        spec, skip, steps = make_trials("velocity", a.level, a.trial + 1, a.seed, m)[a.trial], 0, 100
    ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, N.BALL)
    wheel_of = {}
    for gid in range(m.ngeom):
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, gid) or ""
        if name.startswith(N.ROLLER_PREFIX):
            wheel_of[gid] = int(name.split("_")[1])
    if ball < 0 or not wheel_of:
        print("wheel_contact.py: the model has no 'ball' geom or no 'roller_*' geoms", file=sys.stderr)
        return 2
    mt = trial_model(m, spec)
    d = reset_trial(mt, spec, idx)
    calib = calibrate(mt, d, idx)
    c.reset(spec, calib)
    lo, hi = calib.wheel_ctrlrange[:, 0], calib.wheel_ctrlrange[:, 1]
    nsub = max(1, int(round(CONTROL_DT / mt.opt.timestep)))
    rng, prev, frc = np.random.default_rng(spec.seed), np.zeros(3), np.zeros(6)
    normal, down, torque, fell = [], [], [], None
    for k in range(steps):
        u = np.clip(np.asarray(c.act(observe(mt, d, idx, spec, rng, prev)), float).reshape(3), lo, hi)
        d.ctrl[list(idx.wheel_actuators)] = u
        prev = u
        if k >= skip:
            torque.append(u)
        for _ in range(nsub):
            mujoco.mj_step(mt, d)
            if k < skip:
                continue
            f, fz = np.zeros(3), 0.0
            for i in range(d.ncon):
                con = d.contact[i]
                if ball not in (con.geom1, con.geom2):
                    continue
                other = con.geom2 if con.geom1 == ball else con.geom1
                if other in wheel_of:
                    mujoco.mj_contactForce(mt, d, i, frc)
                    f[wheel_of[other]] += frc[0]
                    # contact-frame force of geom1 on geom2, in world axes; the ball's share by its side
                    on_ball = (con.frame.reshape(3, 3).T @ frc[:3]) * (1.0 if con.geom2 == ball else -1.0)
                    fz -= on_ball[2]
            normal.append(f)
            down.append(fz)
        roll, pitch, _ = euler_zyx(d.xmat[idx.torso].reshape(3, 3))
        if abs(roll) > TILT_LIMIT or abs(pitch) > TILT_LIMIT:
            fell = k + 1
            break
    if not normal:
        print(
            f"wheel_contact.py: the robot fell after {fell} control steps, before the recorded window", file=sys.stderr
        )
        return 1
    F = np.asarray(normal)
    what = (
        f"command vx {a.command} m/s from rest"
        if a.command is not None
        else f"trial {a.trial} (level {a.level}, seed {a.seed})"
    )
    print(
        f"{what}, teacher {opts or 'as shipped'}{f', Q {a.q}' if a.q else ''}: {len(F)} physics steps recorded"
        + (f", fell after {fell} control steps" if fell else "")
    )
    print(f"  normal force per wheel [N]: mean {F.mean(0).round(1)}, min {F.min(0).round(1)}, max {F.max(0).round(0)}")
    print(f"  share of physics steps without contact, per wheel: {(F <= 0).mean(0).round(3)}")
    U = np.asarray(torque)
    print(
        f"  wheel torque [N m]: mean {U.mean(0).round(3)}, mean |u| {np.abs(U).mean():.3f}, "
        f"max |u| {np.abs(U).max():.2f}"
    )
    print(
        f"  mean downward wheel force on the ball {np.mean(down):.1f} N "
        f"(torso and arms weigh {m.body_subtreemass[idx.torso] * 9.81:.1f} N)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
