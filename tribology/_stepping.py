"""Time stepping of a rotor with set-valued (Coulomb) friction.

Over one step of length ``h`` with a constant drive torque ``tau`` the sliding
rotor obeys ``J*dv/dt = tau - Dv*v - F*sign(v)``. Its exact solution, with the
sign fixed at the value it has at the end of the step, is

    v+ = a*v + b*(tau - F*s),   a = exp(-h*Dv/J),  b = (1 - a)/Dv,   s in Sign(v+)

Solving the inclusion for ``v+`` gives a shrinkage: the rotor stays stuck
(``v+ = 0``) while ``|a*v + b*tau| <= b*F``, i.e. while the torque is below
breakaway; otherwise it slides with the friction opposing motion. This is the
exponential-integrator form of Moreau's time-stepping: stick-slip is resolved
physically (no regularising velocity), it is exact for constant-sign sliding,
and it is explicit, so the same expression serves numpy and CasADi.
"""

from __future__ import annotations

from typing import Any


def decay_gain(h: float, J: Any, Dv: Any, xp) -> tuple[Any, Any]:
    """Return (a, b) of the exact viscous decay over a step of ``h`` seconds.

    ``a = exp(-h*Dv/J)`` and ``b = (1 - a)/Dv`` [rad/s per N m]; ``b -> h/J``
    as ``Dv -> 0`` and is computed with expm1 to stay accurate there.
    """
    x = h * Dv / J
    a = xp.exp(-x)
    b = -xp.expm1(-x) / Dv
    return a, b


def shrink(p: Any, c_pos: Any, c_neg: Any, xp) -> Any:
    """Set-valued friction projection: p - c_pos if p > c_pos, p + c_neg if p < -c_neg, else 0."""
    return xp.fmax(p - c_pos, 0.0) + xp.fmin(p + c_neg, 0.0)


def friction_step(v: Any, tau: Any, h: float, J: Any, Dv: Any, F_pos: Any, F_neg: Any, xp) -> Any:
    """Velocity after one step [rad/s] under drive torque ``tau`` [N m].

    ``F_pos``/``F_neg`` are the dry-friction magnitudes [N m] opposing positive
    and negative motion (equal for symmetric Coulomb friction).

    When the wheel would come to rest inside the step (a reversal or a stop), the
    stopping time ``t_s = J/Dv * log1p(Dv*|v| / (F - s*tau))`` is solved exactly
    and the rest of the step restarts from rest, so stick-slip events are resolved
    within the step instead of at its end.
    """
    a, b = decay_gain(h, J, Dv, xp)
    plain = shrink(a * v + b * tau, b * F_pos, b * F_neg, xp)
    s = xp.sign(v)
    F_dir = xp.where(v > 0, F_pos, F_neg)  # friction opposing the current motion
    slide = a * v + b * (tau - s * F_dir)  # solution if the direction were kept
    crosses = (s * slide) < 0  # the wheel stops inside the step (false when v = 0)
    den = xp.where(crosses, F_dir - s * tau, 1.0)  # > 0 whenever crosses
    arg = xp.fmax(Dv * s * v / den, 0.0)
    t_stop = xp.fmin(J / Dv * xp.log1p(arg), h)
    a2, b2 = decay_gain(xp.fmax(h - t_stop, 1e-12), J, Dv, xp)
    restart = shrink(b2 * tau, b2 * F_pos, b2 * F_neg, xp)
    return xp.where(crosses, restart, plain)
