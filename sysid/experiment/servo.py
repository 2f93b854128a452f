"""Emulated servo + pendulum logs: the goal trajectories BAM records with, run on the servo bench.

Trajectories (6 s each, t in s, angles in rad, 0 = arm hanging down), as BAM's recorder
defines them (bam/trajectory.py): ``lift_and_drop`` a smooth (cubic, zero end speeds) move
0 -> -pi/2 over 2 s, then torque off and the arm falls and swings freely; ``up_and_down``
0 -> pi/2 at 3 s -> 0.8*pi/2 at 6 s; ``sin_sin`` pi/2*sin(t) + 0.5*sin(5t)*sin(2t);
``sin_time_square`` sin(t^2); ``nothing`` torque off throughout (the arm swings from ``q0``).

:func:`emulated_servo_log` runs one on :class:`tribology.servo_bench.ServoBench` with a
friction model from the effect vocabulary (concealed physics: stribeck, load-dependent
friction, backdrive_asymmetry, coulomb_asymmetry, latency, ...) and returns the recording the JSON reader would
give, labelled with its truth, plus the ``load`` register values a BAM log carries.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from sysid.recording.base import Recording
from sysid.recording.servo import servo_columns
from tribology import ComposedModel, effect_by_name
from tribology.rig import BenchRig
from tribology.servo import ServoInput, servo_family
from tribology.servo_bench import ServoBench, ServoSensor

DURATION = 6.0  # s, every BAM trajectory
DEFAULT_RIG = BenchRig("pendulum", mass=0.5, length=0.15)  # kg, m
DEFAULT_FRICTION = {"Dc": 0.05, "Dv": 0.01}  # N m, N m s/rad (an emulator choice, not a measured servo)


def _smooth(t: float, t0: float, t1: float, x0: float, x1: float) -> float:
    """Cubic from x0 at t0 to x1 at t1 with zero slope at both ends; held outside [t0, t1]."""
    s = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
    return x0 + (x1 - x0) * s * s * (3.0 - 2.0 * s)


def lift_and_drop(t: float) -> tuple[float, bool]:
    return _smooth(t, 0.0, 2.0, 0.0, -math.pi / 2), t < 2.0


def up_and_down(t: float) -> tuple[float, bool]:
    if t < 3.0:
        return _smooth(t, 0.0, 3.0, 0.0, math.pi / 2), True
    return _smooth(t, 3.0, 6.0, math.pi / 2, 0.8 * math.pi / 2), True


def sin_sin(t: float) -> tuple[float, bool]:
    return math.sin(t) * math.pi / 2 + 0.5 * math.sin(5.0 * t) * math.sin(2.0 * t), True


def sin_time_square(t: float) -> tuple[float, bool]:
    return math.sin(t * t), True


def nothing(t: float) -> tuple[float, bool]:
    return 0.0, False


TRAJECTORIES: dict[str, Callable[[float], tuple[float, bool]]] = {
    "lift_and_drop": lift_and_drop,
    "up_and_down": up_and_down,
    "sin_sin": sin_sin,
    "sin_time_square": sin_time_square,
    "nothing": nothing,
}


def emulated_servo_log(
    family: str = "mx64",
    kp: float = 32.0,
    trajectory: str = "lift_and_drop",
    rig: BenchRig = DEFAULT_RIG,
    friction: Mapping[str, float] | None = None,
    effects: Mapping[str, Mapping[str, float]] | None = None,
    motor: Mapping[str, float] | None = None,
    supply_voltage: float | None = None,
    seed: int = 0,
    host_dt: float = 0.005,
    host_jitter: float = 0.0005,
    firmware_hz: float = 1000.0,
    duration: float = DURATION,
    q0: float | None = None,
    kd_duty: float = 0.0,
    torque_off: str | None = None,
) -> tuple[Recording, np.ndarray]:
    """(recording as the JSON reader gives it, ``load`` register values) of one emulated BAM run.

    ``friction``: J [kg m^2, motor side], Dc [N m], Dv [N m s/rad] (J, kt, R default to BAM's starting values
    for the family, or those of the mx64); ``effects``: effect name -> its parameter values (tribology.effects);
    ``motor``: kt [N m/A], R [ohm].
    """
    if trajectory not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {trajectory!r}; choose from {', '.join(TRAJECTORIES)}")
    spec = servo_family(family)
    nominal = dict(spec.nominal or servo_family("mx64").nominal)
    servo = ServoInput(spec.name, float(kp), kd_duty, torque_off)
    effects = dict(effects or {})
    model = ComposedModel([effect_by_name(name) for name in effects])
    values = {"J": nominal["J"], **DEFAULT_FRICTION, **(friction or {})}
    for name, p in effects.items():
        values.update(model.effect(name).null(values))
        values.update(p)
    electrical = {"kt": nominal["kt"], "R": nominal["R"], **(motor or {})}
    supply = float(spec.supply_voltage if supply_voltage is None else supply_voltage)
    bench = ServoBench(
        model, values, electrical, servo, rig, supply, firmware_hz=firmware_hz, sensor=ServoSensor(speed_noise=0.01)
    )
    rng = np.random.default_rng(seed)
    trace = bench.run(TRAJECTORIES[trajectory], duration, host_dt, host_jitter, rng, q0=q0)
    truth = {**{k: float(v) for k, v in model.check(values).items()}, **{k: float(v) for k, v in electrical.items()}}
    meta: dict[str, Any] = {
        "synthetic": True,
        "generator": "tribology.ServoBench",
        "truth": truth,
        "effects": list(effects),
        "seed": seed,
        "format": "bam-json",
        "input": "servo",
        "servo": {"family": spec.name, "kp": float(kp), **({"kd_duty": kd_duty} if kd_duty else {})},
        "supply_voltage": supply,
        "rig": rig.to_json(),
        "trajectory": trajectory,
        "firmware_hz": firmware_hz,
    }
    if torque_off:
        meta["servo"]["torque_off"] = torque_off
    fields = servo_columns(
        trace.t, trace.q, trace.qd, trace.goal, trace.enable, trace.supply, meta, "<emulated servo>", str
    )
    rec = Recording(
        t=trace.t,
        q=trace.q,
        qd=trace.qd,
        temp_c=trace.temp_c,
        meta=meta,
        source=f"<emulated servo {spec.name} {trajectory} kp={kp:g} seed={seed}>",
        **fields,
    )
    load = np.round(1000.0 * trace.duty).astype(int)  # 0.1 % units of the output, as the MX load register
    return rec, load
