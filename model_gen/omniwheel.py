"""Roller-level omni-wheel built from collision primitives (no meshes).

An ETH-type omni-wheel carries ``N`` rollers in one plane, alternating
load-bearing (fat) and spacer (thin), each on its own hinge about the tangent
of the wheel circle. For the wheel to roll with a constant radius, the outer
envelope of the rollers must be the circle of radius ``R`` (the wheel radius).

Against a convex ball the contact follows the wheel's *support function*: the
distance from the wheel centre to the ball surface along the centre line is
``h(phi) = max_k h_k(phi)``. For a roller whose axis lies ``d = R - b`` from the
centre, at angle ``phi`` from the roller's own direction,

* sphere (radius b):            h = d cos(phi) + b
* capsule (radius b, half L):   h = d cos(phi) + b + L |sin(phi)|   (kinks at phi = 0)
* ellipsoid (b, b, a):          h = d cos(phi) + sqrt(b^2 cos^2(phi) + a^2 sin^2(phi))

The ellipsoid is smooth and its axial semi-axis ``a`` is a free parameter that
is chosen here (per wheel geometry) to minimise the ripple of ``h``; it is also
rotationally symmetric about the roller axis, so roller spin does not change
the collision shape. :func:`rolling_radius_profile` *measures* the rolling
radius with MuJoCo's own collision code (``mj_geomDistance``) over one roller
pitch; docs/model-gen.md quotes the figures that justify the choice.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.optimize import minimize

from model_gen import names
from model_gen.params import ModelGenError, RollerParams, WheelParams
from model_gen.rotations import quat_from_axes

PRIMITIVES = ("ellipsoid", "capsule", "sphere")


@dataclass(frozen=True)
class RollerShape:
    """One roller: distance of its axis from the wheel centre [m], max radius [m], axial size [m], mass [kg]."""

    fat: bool
    d: float
    b: float
    a: float  # ellipsoid axial semi-axis / capsule half-length / 0 for a sphere
    mass: float


def _support(primitive: str, d: float, b: float, a: float, phi: np.ndarray) -> np.ndarray:
    c, s = np.cos(phi), np.sin(phi)
    if primitive == "sphere":
        h = d * c + b
    elif primitive == "capsule":
        h = d * c + b + a * np.abs(s)
    else:
        h = d * c + np.sqrt(b * b * c * c + a * a * s * s)
    return np.where(c > 0.0, h, -np.inf)


def envelope(
    primitive: str, wheel: WheelParams, roller: RollerParams, a_fat: float, a_thin: float, n: int = 1201
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic support function of the roller ring over two roller pitches: (angles [rad], radius [m])."""
    N = wheel.n_rollers
    phi = np.linspace(0.0, 4.0 * math.pi / N, n)
    hs = []
    for k in range(-2, 6):
        fat = (k % 2 == 0) or not wheel.alternating
        b = roller.fat_radius if fat else roller.thin_radius
        a = a_fat if fat else a_thin
        hs.append(_support(primitive, wheel.radius - b, b, a, phi - 2.0 * math.pi * k / N))
    return phi, np.max(hs, axis=0)


def design_rollers(wheel: WheelParams, roller: RollerParams, primitive: str = "ellipsoid") -> list[RollerShape]:
    """Roller shapes for ``primitive`` with the axial size that minimises the rolling-radius ripple."""
    if primitive not in PRIMITIVES:
        raise ModelGenError(f"roller primitive {primitive!r} must be one of {', '.join(PRIMITIVES)}")
    R, N = wheel.radius, wheel.n_rollers
    if primitive == "sphere":
        a_fat = a_thin = 0.0
    else:

        def ripple(x: np.ndarray) -> float:
            _, h = envelope(primitive, wheel, roller, abs(x[0]), abs(x[-1]), n=601)
            return float(h.max() - h.min()) / R

        half = R * math.sin(math.pi / N)  # half a roller pitch along the tangent
        if primitive == "ellipsoid":
            x0 = [math.sqrt(roller.fat_radius * R), math.sqrt(roller.thin_radius * R)]
        else:
            x0 = [0.4 * half, 0.4 * half]
        if not wheel.alternating:
            x0 = x0[:1]
        best = minimize(
            ripple, np.array(x0), method="Nelder-Mead", options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 400}
        )
        a_fat, a_thin = abs(float(best.x[0])), abs(float(best.x[-1]))
    shapes = []
    for k in range(N):
        fat = (k % 2 == 0) or not wheel.alternating
        b = roller.fat_radius if fat else roller.thin_radius
        m = roller.fat_mass if fat else roller.thin_mass
        shapes.append(RollerShape(fat, R - b, b, a_fat if fat else a_thin, m))
    return shapes


def add_omniwheel(
    parent: mujoco.MjsBody,
    index: int,
    pos: np.ndarray,
    quat: np.ndarray,
    wheel: WheelParams,
    roller: RollerParams,
    primitive: str = "ellipsoid",
    smooth: bool = False,
) -> mujoco.MjsBody:
    """Add body ``wheel_{index}`` (hinge ``wheel_{index}`` about its local z) with rollers ``roller_{index}_{r}``.

    In the wheel frame, z is the drive axis and roller 0 sits on +x. With
    ``smooth=True`` the rollers are replaced by one cylinder of radius R carrying
    their mass (the speed benchmark's reference; it cannot roll sideways).
    Collision filtering is left to explicit contact pairs: every geom here has
    contype = conaffinity = 0.
    """
    body = parent.add_body(name=names.wheel_joint(index), pos=list(pos), quat=list(quat))
    body.add_joint(name=names.wheel_joint(index), type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 0, 1])
    body.add_geom(
        name=names.wheel_hub(index),
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[wheel.hub_radius, wheel.hub_halfwidth, 0],
        mass=wheel.hub_mass,
        contype=0,
        conaffinity=0,
        group=1,
        rgba=list(wheel.rgba),
    )
    shapes = design_rollers(wheel, roller, primitive)
    if smooth:
        total = sum(s.mass for s in shapes)
        body.add_geom(
            name=names.wheel_rim(index),
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[wheel.radius, roller.fat_radius, 0],
            mass=total,
            contype=0,
            conaffinity=0,
            rgba=[0.9, 0.5, 0.1, 1],
        )
        return body
    N = wheel.n_rollers
    for r, s in enumerate(shapes):
        th = 2.0 * math.pi * r / N
        radial = np.array([math.cos(th), math.sin(th), 0.0])
        tangent = np.array([-math.sin(th), math.cos(th), 0.0])
        q = quat_from_axes(radial, np.cross(tangent, radial), tangent)  # local z = roller axis
        rb = body.add_body(name=names.roller(index, r), pos=list(s.d * radial), quat=list(q))
        rb.add_joint(
            name=names.roller(index, r),
            type=mujoco.mjtJoint.mjJNT_HINGE,
            axis=[0, 0, 1],
            damping=roller.damping,
            armature=roller.armature,
        )
        rgba = [0.85, 0.2, 0.1, 1] if s.fat else [0.2, 0.3, 0.85, 1]
        if primitive == "ellipsoid":
            rb.add_geom(
                name=names.roller(index, r),
                type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
                size=[s.b, s.b, s.a],
                mass=s.mass,
                contype=0,
                conaffinity=0,
                rgba=rgba,
            )
        elif primitive == "capsule":
            rb.add_geom(
                name=names.roller(index, r),
                type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                size=[s.b, max(s.a, 1e-4), 0],
                mass=s.mass,
                contype=0,
                conaffinity=0,
                rgba=rgba,
            )
        else:
            rb.add_geom(
                name=names.roller(index, r),
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[s.b, 0, 0],
                mass=s.mass,
                contype=0,
                conaffinity=0,
                rgba=rgba,
            )
    return body


def roller_geom_names(index: int, wheel: WheelParams) -> list[str]:
    return [names.roller(index, r) for r in range(wheel.n_rollers)]


def rolling_radius_profile(
    wheel: WheelParams | None = None,
    roller: RollerParams | None = None,
    primitive: str = "ellipsoid",
    ball_radius: float = 0.110,
    n: int = 721,
) -> dict[str, float | np.ndarray]:
    """Measure the rolling radius [m] over two roller pitches with MuJoCo's collision code.

    A wheel (hinge angle set directly) faces a sphere of ``ball_radius``; for
    each wheel angle the signed distance of every roller to the sphere comes
    from ``mj_geomDistance`` and the rolling radius is
    ``D - ball_radius - min(distance)`` (D = centre distance). Returns the
    angles, radii, ripple (max - min) [m] and the largest slope jump between
    neighbouring samples [m/rad] (a kink at handover shows up there).
    """
    wheel = wheel or WheelParams()
    roller = roller or RollerParams()
    spec = mujoco.MjSpec()
    D = ball_radius + wheel.radius + 0.01
    add_omniwheel(spec.worldbody, 0, np.zeros(3), np.array([1.0, 0, 0, 0]), wheel, roller, primitive)
    spec.worldbody.add_geom(
        name="probe",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[ball_radius, 0, 0],
        pos=[D, 0, 0],
        contype=0,
        conaffinity=0,
    )
    m = spec.compile()
    d = mujoco.MjData(m)
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, names.wheel_joint(0))
    probe = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "probe")
    rollers = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g) for g in roller_geom_names(0, wheel)]
    angles = np.linspace(0.0, 4.0 * math.pi / wheel.n_rollers, n)
    radius = np.empty(n)
    fromto = np.zeros(6)
    for i, th in enumerate(angles):
        d.qpos[m.jnt_qposadr[jid]] = th
        mujoco.mj_kinematics(m, d)
        dist = min(mujoco.mj_geomDistance(m, d, g, probe, 0.05, fromto) for g in rollers)
        radius[i] = D - ball_radius - dist
    slope = np.diff(radius) / np.diff(angles)
    return {
        "angles": angles,
        "radius": radius,
        "mean": float(radius.mean()),
        "ripple": float(radius.max() - radius.min()),
        "max_slope_jump": float(np.max(np.abs(np.diff(slope)))) if slope.size > 1 else 0.0,
    }
