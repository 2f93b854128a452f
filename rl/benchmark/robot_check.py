"""Is a described robot sound? Settling, contact forces, the LQR's controllability and a short LQR balance.

``ballbot gen --robot-config FILE --check`` runs :func:`check_robot` on the generated model and prints one
line per result (:func:`format_check`); the command exits 2 naming the items that fail. The items:

- ``settle``: held upright with zero wheel command (``model_gen.state.upright_data``, the settle helper
  of ``model_gen/settle.py``), the contacts come to rest: over a further :data:`SETTLE_EXTRA_S` of holding,
  the torso moves less than :data:`SETTLE_DRIFT_M` vertically.
- ``wheel_ball_force``: the wheel-ball normal forces carry the weight of everything above the ball along the
  contact normals, ``(M - m_ball) g / cos(zenith)`` in total, within :data:`FORCE_TOLERANCE`, and every wheel
  carries at least :data:`WHEEL_SHARE_MIN` of the mean (a wheel off the ball cannot drive it).
- ``ball_floor_force``: the ball-floor normal force is the whole weight ``M g`` within :data:`FORCE_TOLERANCE`.
- ``lqr_controllable``: the reduced model linearized around upright (``rl.control.linearize``) passes the
  PBH test, and the LQR's closed loop is stable (spectral radius below 1).
- ``lqr_balance``: the LQR designed on the model keeps it upright (tilt below ``rl.tasks.TILT_LIMIT``) for
  :data:`BALANCE_S` from the first station-keeping trial of level 1 (seed 0: a rolling start, no tilt).

Units: SI (N, m, s, rad).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.index import RobotIndex
from model_gen.robot import wheel_ball_normal_force
from model_gen.state import upright_data
from rl.tasks import CONTROL_DT, TILT_LIMIT

SETTLE_S = 1.0  # s held upright before the forces are read
SETTLE_EXTRA_S = 0.5  # s of further holding over which the torso must stay still
SETTLE_DRIFT_M = 1e-4  # m, vertical torso motion over SETTLE_EXTRA_S that still counts as settled
FORCE_TOLERANCE = 0.10  # relative error of a summed normal force against the weight it carries
WHEEL_SHARE_MIN = 0.5  # least normal force of one wheel over the wheels' mean
BALANCE_S = 3.0  # s of LQR balance
GRAVITY = 9.81  # m/s^2 (the generated models use MuJoCo's default gravity)


@dataclass(frozen=True)
class CheckItem:
    """One result: its name, whether it passes, and one line of what was measured."""

    name: str
    ok: bool
    detail: str


def check_robot(m: mujoco.MjModel) -> list[CheckItem]:
    """The checks of the module docstring on the free-ball robot ``m``, in order."""
    idx = RobotIndex.from_model(m).require_free_ball()
    items = _settle_items(m, idx)
    items.extend(_lqr_items(m))
    return items


def format_check(items: list[CheckItem]) -> list[str]:
    """One line per item (``ok``/``FAIL``, name, measurement) and a last line naming the failures."""
    lines = [f"  check {'ok  ' if it.ok else 'FAIL'} {it.name}: {it.detail}" for it in items]
    failed = [it.name for it in items if not it.ok]
    lines.append(f"check: {'all passed' if not failed else 'failed: ' + ', '.join(failed)}")
    return lines


def _settle_items(m: mujoco.MjModel, idx: RobotIndex) -> list[CheckItem]:
    """settle, wheel_ball_force and ball_floor_force."""
    h = float(m.opt.timestep)
    d = upright_data(m, idx, settle_steps=int(round(SETTLE_S / h)))
    z0 = float(d.xpos[idx.torso][2])
    d2 = upright_data(m, idx, settle_steps=int(round((SETTLE_S + SETTLE_EXTRA_S) / h)))
    drift = abs(float(d2.xpos[idx.torso][2]) - z0)
    settle = CheckItem(
        "settle",
        drift < SETTLE_DRIFT_M and bool(np.isfinite(d.qpos).all()),
        f"held upright {SETTLE_S:g} s, then the torso moves {drift * 1e3:.3g} mm vertically in {SETTLE_EXTRA_S:g} s "
        f"(limit {SETTLE_DRIFT_M * 1e3:g} mm)",
    )
    mass = float(m.body_subtreemass[0])
    m_ball = float(m.body_subtreemass[idx.ball])
    wheels = per_wheel_normal_forces(m, d, idx)
    expected = (mass - m_ball) * GRAVITY / math.cos(_zenith(d, idx))
    total = float(sum(wheels))
    share = min(wheels) / max(np.mean(wheels), 1e-12)
    wheel_ok = abs(total - expected) <= FORCE_TOLERANCE * expected and share >= WHEEL_SHARE_MIN
    wheel = CheckItem(
        "wheel_ball_force",
        bool(wheel_ok),
        f"{total:.1f} N in all ({', '.join(f'{f:.1f}' for f in wheels)} N per wheel) against {expected:.1f} N from "
        f"the weight above the ball along the contact normals (tolerance {FORCE_TOLERANCE:.0%}, each wheel at least "
        f"{WHEEL_SHARE_MIN:.0%} of the mean)",
    )
    floor = ball_floor_normal_force(m, d, idx)
    floor_item = CheckItem(
        "ball_floor_force",
        abs(floor - mass * GRAVITY) <= FORCE_TOLERANCE * mass * GRAVITY,
        f"{floor:.1f} N against the weight {mass * GRAVITY:.1f} N ({mass:.3f} kg; tolerance {FORCE_TOLERANCE:.0%})",
    )
    return [settle, wheel, floor_item]


def per_wheel_normal_forces(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> list[float]:
    """Normal force [N] of the ball's contacts with each wheel (its rollers and hub), after mj_forward."""
    wheel_of = {int(m.jnt_bodyid[j]): w for w, j in enumerate(idx.wheel_joints)}
    out = [0.0] * N.N_WHEELS
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        bodies = (int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2]))
        if idx.ball not in bodies or 0 in bodies:
            continue
        other = bodies[1] if bodies[0] == idx.ball else bodies[0]
        while other not in wheel_of and other > 0:  # a roller: up to its wheel body
            other = int(m.body_parentid[other])
        if other in wheel_of:
            mujoco.mj_contactForce(m, d, i, f6)
            out[wheel_of[other]] += float(f6[0])
    if abs(sum(out) - wheel_ball_normal_force(m, d)) > 1e-6 * max(1.0, sum(out)):
        raise AssertionError("a ball contact belongs to no wheel")  # pragma: no cover (name contract)
    return out


def ball_floor_normal_force(m: mujoco.MjModel, d: mujoco.MjData, idx: RobotIndex) -> float:
    """Normal force [N] of the ball's contacts with the floor (the world body), after mj_forward."""
    f6 = np.zeros(6)
    total = 0.0
    for i in range(d.ncon):
        c = d.contact[i]
        bodies = (int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2]))
        if idx.ball in bodies and 0 in bodies:
            mujoco.mj_contactForce(m, d, i, f6)
            total += float(f6[0])
    return total


def _zenith(d: mujoco.MjData, idx: RobotIndex) -> float:
    """Mean angle [rad] of the wheel contacts from the ball's top: the wheel centres seen from the ball centre."""
    c = d.xpos[idx.ball]
    angles = []
    for j in idx.wheel_joints:
        v = d.xanchor[j] - c
        angles.append(math.acos(float(v[2] / np.linalg.norm(v))))
    return float(np.mean(angles))


def _lqr_items(m: mujoco.MjModel) -> list[CheckItem]:
    """lqr_controllable and lqr_balance."""
    from rl.benchmark.evaluate import LQRFactory
    from rl.control.linearize import linearize
    from rl.control.lqr import LQRError, design, design_model

    lin = linearize(design_model(m), check=False)
    ok, bad = lin.controllability()
    try:
        des = design(m, lin=lin)
    except LQRError as exc:
        detail = f"{'controllable' if ok else 'not controllable (' + '; '.join(bad) + ')'}; no LQR: {exc}"
        return [
            CheckItem("lqr_controllable", False, detail),
            CheckItem("lqr_balance", False, "not run: no LQR"),
        ]
    rho = float(np.abs(des.eig_closed).max())
    ctrl = CheckItem(
        "lqr_controllable",
        ok and rho < 1.0,
        ("controllable" if ok else "not controllable (" + "; ".join(bad) + ")")
        + f", closed-loop spectral radius {rho:.4f} at {lin.dt * 1e3:g} ms",
    )
    gains = {k: tuple(map(tuple, v.tolist())) for k, v in des.controller_gains().items()}
    factory = LQRFactory(tilt_ref=(float(des.z_eq[2]), float(des.z_eq[3])), **gains)
    return [ctrl, _balance_item(m, factory)]


def _balance_item(m: mujoco.MjModel, factory) -> CheckItem:
    """lqr_balance: the first level-1 station trial (seed 0), cut to BALANCE_S."""
    from rl.benchmark.trials import make_trials, run_trial

    spec = make_trials("station", 1, 1, 0, m)[0]
    spec = dataclasses.replace(spec, horizon=int(round(BALANCE_S / CONTROL_DT)))
    res = run_trial(m, spec, factory(m))
    tilt = float(np.degrees(np.abs(res.tilt).max())) if len(res.tilt) else float("nan")
    held = res.steps * CONTROL_DT
    return CheckItem(
        "lqr_balance",
        bool(res.success),
        f"upright for {held:.2f} of {BALANCE_S:g} s from a {math.hypot(*spec.v):.2f} m/s rolling start, largest "
        f"tilt {tilt:.2f} deg (limit {math.degrees(TILT_LIMIT):g} deg)",
    )
