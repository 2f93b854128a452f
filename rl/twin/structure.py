"""The twin's structural differences from the model a diagnosis predicts with: numerics, geometry, contact and mass
distribution that no effect of the robot vocabulary names (a real robot is never its model with one parameter
changed).

Each is a field of :class:`rl.twin.effects.ConcealedEffects` (``ballbot log --experiment balance --twin-effect``,
``ballbot gen --twin-effect``), written here on the generated robot independently of any diagnosis code:
through the generator's own parameters where it has one (``RobotParams``: integrator, solver and noslip
iterations, roller count and radii, wheel and ball radius, wheel zenith angle; the robot is rebuilt with
``build_robot_spec``), else on the MjSpec (the physics step, the solver tolerance, each wheel's azimuth, the
roller primitive, the ball-floor contact's solref/solimp, rolling friction at the roller-ball contacts, the
torso's full inertia tensor, the arms' mounting). All values SI: m, kg, rad, s.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import mujoco
import numpy as np

from model_gen import names as N
from model_gen.omniwheel import PRIMITIVES
from model_gen.params import ModelGenError, RobotParams

Effects = Any  # rl.twin.effects.ConcealedEffects (which imports this module): the fields named in STRUCTURAL

INTEGRATORS = ("euler", "implicit", "implicitfast", "rk4")  # MuJoCo's, as model_gen's SolverParams names them
CHOICES: dict[str, tuple[str, ...]] = {"integrator": INTEGRATORS, "roller_primitive": PRIMITIVES}
INTEGER_FIELDS = ("solver_iterations", "noslip_iterations", "n_rollers")
STRUCTURAL = (
    "integrator",
    "timestep",
    "solver_iterations",
    "solver_tolerance",
    "noslip_iterations",
    "roller_primitive",
    "n_rollers",
    "roller_radius_scale",
    "wheel_radius_scale",
    "ball_radius_scale",
    "wheel_zenith_offset",
    "wheel_azimuth_offset",
    "floor_contact_timeconst",
    "floor_contact_dampratio",
    "floor_contact_dmin",
    "floor_contact_dmax",
    "floor_contact_width",
    "wheel_rolling_friction",
    "torso_inertia_offdiag",
    "arm_offset",
)
ROLLER_TORSION = 1e-5  # m, the roller-ball pairs' torsional friction once rolling friction makes them condim 6
_STRUCTURE_ANGLE_MAX = math.radians(10.0)  # rad: a mounting error, not another robot
_RADIUS_SCALE = (0.5, 2.0)


class StructureError(ValueError):
    """A structural value out of range (the effects module turns it into a TwinEffectError)."""


def check_structure(e: Effects) -> None:
    """ValueError (one line) for a structural field out of its range; the units guards (degrees for radians,
    ms for s, mm for m)."""
    if e.timestep is not None and not 1e-4 <= e.timestep <= 0.005:
        raise StructureError(f"timestep={e.timestep:g} s outside 0.0001..0.005 s (is it in ms? timestep_ms takes ms)")
    if e.solver_iterations is not None and not 1 <= e.solver_iterations <= 1000:
        raise StructureError(f"solver_iterations={e.solver_iterations} outside 1..1000")
    if e.noslip_iterations is not None and not 0 <= e.noslip_iterations <= 100:
        raise StructureError(f"noslip_iterations={e.noslip_iterations} outside 0..100")
    if e.solver_tolerance is not None and not 0.0 <= e.solver_tolerance <= 1e-2:
        raise StructureError(f"solver_tolerance={e.solver_tolerance:g} outside 0..0.01")
    if e.n_rollers is not None and not (4 <= e.n_rollers <= 64 and e.n_rollers % 2 == 0):
        raise StructureError(f"n_rollers={e.n_rollers}: alternating fat/thin rollers need an even count in 4..64")
    lo, hi = _RADIUS_SCALE
    for name in ("roller_radius_scale", "wheel_radius_scale", "ball_radius_scale"):
        v = getattr(e, name)
        if not lo <= v <= hi:
            raise StructureError(f"{name}={v:g} outside {lo:g}..{hi:g} (a factor: 1.01 for 1 % larger)")
    for name in ("wheel_zenith_offset", "wheel_azimuth_offset"):
        v = getattr(e, name)
        if max(abs(x) for x in np.atleast_1d(v)) > _STRUCTURE_ANGLE_MAX:
            raise StructureError(f"{name}={v} rad: more than 10 deg (is it in degrees? {name}_deg takes degrees)")
    if e.wheel_rolling_friction is not None and not 0.0 <= e.wheel_rolling_friction <= 0.01:
        raise StructureError(f"wheel_rolling_friction={e.wheel_rolling_friction:g} m outside 0..0.01 m (is it in mm?)")
    if max(abs(x) for x in e.torso_inertia_offdiag) > 1.0:
        raise StructureError(
            f"torso_inertia_offdiag={e.torso_inertia_offdiag} kg m^2: more than 1 kg m^2 (is it g m^2?)"
        )
    if np.linalg.norm(e.arm_offset) > 0.1:
        raise StructureError(f"arm_offset={e.arm_offset} m: more than 0.1 m (is it in mm?)")
    for name in ("floor_contact_timeconst", "floor_contact_dampratio", "floor_contact_width"):
        v = getattr(e, name)
        if v is not None and v <= 0:
            raise StructureError(f"{name}={v:g} must be positive")
    for name in ("floor_contact_dmin", "floor_contact_dmax"):
        v = getattr(e, name)
        if v is not None and not 0 < v < 1:
            raise StructureError(f"{name}={v:g} must be in (0, 1)")


def structural_params(params: RobotParams, e: Effects) -> RobotParams:
    """``params`` with the structural differences the generator has a parameter for (solver, rollers, radii,
    zenith); ValueError (one line) when the generator refuses the result."""
    s, w, r, b = params.solver, params.wheel, params.roller, params.ball
    solver = {
        k: v
        for k, v in (
            ("integrator", e.integrator),
            ("iterations", e.solver_iterations),
            ("noslip_iterations", e.noslip_iterations),
        )
        if v is not None
    }
    wheel: dict[str, Any] = {}
    if e.n_rollers is not None:
        wheel["n_rollers"] = int(e.n_rollers)
    if e.wheel_radius_scale != 1.0:
        wheel["radius"] = w.radius * e.wheel_radius_scale
    if e.wheel_zenith_offset != 0.0:
        wheel["zenith"] = w.zenith + e.wheel_zenith_offset
    k = e.roller_radius_scale
    try:
        return dataclasses.replace(
            params,
            solver=dataclasses.replace(s, **solver),
            wheel=dataclasses.replace(w, **wheel),
            roller=dataclasses.replace(r, fat_radius=r.fat_radius * k, thin_radius=r.thin_radius * k),
            ball=dataclasses.replace(b, radius=b.radius * e.ball_radius_scale),
        )
    except ModelGenError as exc:
        raise StructureError(f"the generator refuses the structural twin: {exc}") from None


def apply_structure(spec: mujoco.MjSpec, e: Effects) -> None:
    """The structural differences the generator has no parameter for, written on ``spec`` (the rebuilt robot)."""
    if e.timestep is not None:
        spec.option.timestep = float(e.timestep)
    if e.solver_tolerance is not None:
        spec.option.tolerance = float(e.solver_tolerance)
    for k, delta in enumerate(e.wheel_azimuth_offset):
        if delta != 0.0:
            _turn_about_torso_z(spec.body(N.wheel_joint(k)), delta)
    _floor_softness(spec, e)
    if e.wheel_rolling_friction is not None:
        for name in _wheel_ball_pair_names(spec):
            p = spec.pair(name)
            fr = list(p.friction)
            p.condim = 6
            p.friction = [fr[0], fr[1], ROLLER_TORSION, e.wheel_rolling_friction, e.wheel_rolling_friction]
    if any(e.torso_inertia_offdiag):
        torso = spec.body(N.TORSO)
        diag = np.array(torso.inertia, float)  # a copy: the spec's array is cleared below
        full = np.diag(diag)
        (ixy, ixz, iyz) = e.torso_inertia_offdiag
        full[0, 1] = full[1, 0] = ixy
        full[0, 2] = full[2, 0] = ixz
        full[1, 2] = full[2, 1] = iyz
        ev = np.linalg.eigvalsh(full)
        if ev.min() <= 0 or ev.sum() - 2 * ev.max() < 0:
            raise StructureError(
                f"torso_inertia_offdiag={e.torso_inertia_offdiag} kg m^2: the torso's inertia tensor (diagonal "
                f"{[round(float(x), 4) for x in diag]}) would not be a rigid body's (positive, triangle inequality)"
            )
        torso.inertia = [0.0, 0.0, 0.0]  # MuJoCo takes one of the diagonal and the full tensor
        torso.fullinertia = [*diag, ixy, ixz, iyz]
    if any(e.arm_offset):
        for side in N.ARM_SIDES:
            shoulder = spec.body(f"arm_{side}_1")
            shoulder.pos = list(np.asarray(shoulder.pos, float) + np.asarray(e.arm_offset, float))


def _turn_about_torso_z(body: mujoco.MjsBody, angle: float) -> None:
    """Turn a torso child ``body`` about the torso's z axis through its origin (the ball centre) by ``angle`` [rad]."""
    c, s = math.cos(angle), math.sin(angle)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    body.pos = list(Rz @ np.asarray(body.pos, float))
    qz = np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])
    q = np.zeros(4)
    mujoco.mju_mulQuat(q, qz, np.asarray(body.quat, float))
    body.quat = list(q)


def _floor_softness(spec: mujoco.MjSpec, e: Effects) -> None:
    """The ball-floor pair's solref (time constant, damping ratio) and solimp (dmin, dmax, width)."""
    soft = (
        e.floor_contact_timeconst,
        e.floor_contact_dampratio,
        e.floor_contact_dmin,
        e.floor_contact_dmax,
        e.floor_contact_width,
    )
    if all(v is None for v in soft):
        return
    set_softness(spec.pair(N.BALL_FLOOR_PAIR), soft)


def set_softness(pair, soft: tuple[float | None, ...]) -> None:
    """Override a contact pair's solref (time constant [s], damping ratio) and solimp (dmin, dmax, width [m]),
    ``soft`` in that order; None keeps the pair's value."""
    solref, solimp = np.asarray(pair.solref, float).copy(), np.asarray(pair.solimp, float).copy()
    for arr, i, v in ((solref, 0, soft[0]), (solref, 1, soft[1]), (solimp, 0, soft[2]), (solimp, 1, soft[3])):
        if v is not None:
            arr[i] = v
    if soft[4] is not None:
        solimp[2] = soft[4]
    pair.solref, pair.solimp = list(solref), list(solimp)


def _wheel_ball_pair_names(spec: mujoco.MjSpec) -> list[str]:
    return [p.name for p in spec.pairs if N.is_wheel_ball_pair(p.name)]


def structure_values(m: mujoco.MjModel) -> dict[str, Any]:
    """The model fields the structural differences touch, read back from a compiled robot (SI units)."""
    ball = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, N.BALL)
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_PAIR, N.BALL_FLOOR_PAIR)
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, N.TORSO)
    wheels = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, N.wheel_joint(k)) for k in range(N.N_WHEELS)]
    rollers = [
        g
        for g in range(m.ngeom)
        if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").startswith(N.ROLLER_PREFIX + "0_")
    ]
    pos = [np.asarray(m.body_pos[w], float) for w in wheels]
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.body_iquat[torso])
    R = R.reshape(3, 3)
    out: dict[str, Any] = {
        "integrator": mujoco.mjtIntegrator(int(m.opt.integrator)).name.removeprefix("mjINT_").lower(),
        "solver_iterations": int(m.opt.iterations),
        "solver_tolerance": float(m.opt.tolerance),
        "noslip_iterations": int(m.opt.noslip_iterations),
        "ball_radius_m": float(m.geom_size[ball, 0]),
        "wheel_azimuth_rad": [math.atan2(p[1], p[0]) for p in pos],
        "wheel_zenith_rad": [math.atan2(math.hypot(p[0], p[1]), p[2]) for p in pos],
        "wheel_centre_distance_m": [float(np.linalg.norm(p)) for p in pos],
        "rollers_per_wheel": len(rollers),
        "roller_geom_types": sorted(
            {mujoco.mjtGeom(int(m.geom_type[g])).name.removeprefix("mjGEOM_").lower() for g in rollers}
        ),
        "roller_max_radius_m": float(max(m.geom_size[g, 0] for g in rollers)) if rollers else 0.0,
        "torso_inertia_kgm2": (R @ np.diag(m.body_inertia[torso]) @ R.T).tolist(),
        "arm_shoulder_pos_m": {
            side: [float(x) for x in m.body_pos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"arm_{side}_1")]]
            for side in N.ARM_SIDES
        },
    }
    if floor >= 0:
        out["ball_floor_solref"] = [float(x) for x in m.pair_solref[floor]]
        out["ball_floor_solimp"] = [float(x) for x in m.pair_solimp[floor]]
    wb = [i for i in range(m.npair) if N.is_wheel_ball_pair(mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_PAIR, i) or "")]
    if wb:
        out["wheel_ball_condim"] = int(m.pair_dim[wb[0]])
    return out
