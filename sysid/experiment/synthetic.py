"""Synthetic recordings from the project's bench simulator, labelled with their true parameters."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from sysid.experiment.profiles import RampExperiment
from sysid.recording.base import Recording
from tribology import BenchSimulator, CoulombViscous, RotorModel, SensorSpec


def synthetic_recording(
    params: Mapping[str, float],
    experiment=None,
    model: RotorModel | None = None,
    sensor: SensorSpec | None = None,
    seed: int = 0,
    motor: str = "1",
    substeps: int = 10,
) -> Recording:
    """Simulate ``experiment`` (default: the paper's ramp) on the bench and sample it like a RobStride 05."""
    model = model or CoulombViscous()
    experiment = experiment or RampExperiment()
    sensor = sensor or SensorSpec()
    sim = BenchSimulator(model, dict(params), sensor=sensor, substeps=substeps)
    tau = experiment.profile(sensor.rate_hz)
    trace = sim.simulate(tau, np.random.default_rng(seed))
    meta = {
        "synthetic": True,
        "generator": "tribology.BenchSimulator",
        "model": model.name,
        "truth": {k: float(v) for k, v in sim.params.items()},
        "experiment": experiment.describe(),
        "sensor": {
            "rate_hz": sensor.rate_hz,
            "qd_noise": sensor.qd_noise,
            "q_noise": sensor.q_noise,
            "tau_noise": sensor.tau_noise,
        },
        "seed": seed,
        "motor_model": "rs05",
    }
    return Recording(
        t=trace.t,
        tau_cmd=trace.tau_cmd,
        q=trace.q,
        qd=trace.qd,
        tau_meas=trace.tau_meas,
        temp_c=trace.temp_c,
        motor=motor,
        meta=meta,
        source=f"<synthetic seed={seed}>",
    )


def synthetic_voltage_recording(
    params: Mapping[str, float],
    duty: np.ndarray,
    supply_voltage: float = 12.0,
    known: tuple[str, ...] = ("kt", "R"),
    sensor: SensorSpec | None = None,
    seed: int = 0,
    motor: str = "1",
    substeps: int = 10,
) -> Recording:
    """A PWM-driven DC motor (``ComposedModel([DCMotor()])``) under ``duty`` [-1, 1] per sample, held as the
    loader holds a duty recording: ``tau_cmd`` = duty * supply_voltage [V], ``duty`` kept, metadata ``input: duty``,
    ``supply_voltage`` and the ``known`` values (kt, R, J) as ``torque_constant``, ``resistance``, ``inertia``."""
    from tribology import ComposedModel, DCMotor

    model = ComposedModel([DCMotor()])
    sensor = sensor or SensorSpec()
    sim = BenchSimulator(model, dict(params), sensor=sensor, substeps=substeps)
    duty = np.asarray(duty, dtype=float)
    trace = sim.simulate(duty * supply_voltage, np.random.default_rng(seed))
    keys = {"kt": "torque_constant", "R": "resistance", "J": "inertia"}
    meta = {
        "synthetic": True,
        "generator": "tribology.BenchSimulator",
        "model": model.name,
        "truth": {k: float(v) for k, v in sim.params.items()},
        "sensor": {"rate_hz": sensor.rate_hz, "qd_noise": sensor.qd_noise, "q_noise": sensor.q_noise},
        "seed": seed,
        "motor_model": "dc_motor",
        "input": "duty",
        "supply_voltage": float(supply_voltage),
        **{keys[k]: float(sim.params[k]) for k in known},
    }
    return Recording(
        t=trace.t,
        tau_cmd=trace.tau_cmd,
        q=trace.q,
        qd=trace.qd,
        duty=duty.copy(),
        motor=motor,
        meta=meta,
        source=f"<synthetic dc motor seed={seed}>",
    )
