"""The tribology -> MJCF table: native rows set the right elements and behave as the tribology model says."""

from __future__ import annotations

import math

import mujoco
import pytest

from model_gen import EFFECTS, MappingError, RobotParams, apply_model, build_bench_spec, wheel_own_inertia
from model_gen.mjcf_mapping import Target, apply_effect, delay_nsample

NOMINAL = dict(J=6e-4, Dc=0.1, Dv=0.005)


def _target():
    spec = build_bench_spec(RobotParams())
    return Target(spec, "wheel_0", "wheel_0_motor", 0.002, wheel_own_inertia(spec), NOMINAL["J"])


def test_every_tribology_effect_has_a_row():
    from tribology import effects

    names = {
        c.name
        for c in vars(effects).values()
        if isinstance(c, type) and issubclass(c, effects.Effect) and c is not effects.Effect
    }
    assert names <= set(EFFECTS), names - set(EFFECTS)
    assert "coulomb_viscous" in EFFECTS


def test_coulomb_viscous_row():
    t = _target()
    apply_model("coulomb_viscous", t, NOMINAL)
    m = t.spec.compile()
    dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "wheel_0")]
    assert m.dof_frictionloss[dof] == pytest.approx(0.1)
    assert m.dof_damping[dof] == pytest.approx(0.005)
    assert m.dof_armature[dof] == pytest.approx(6e-4 - t.own_inertia)


def test_cogging_row_matches_tribology_sign():
    t = _target()
    apply_model("coulomb_viscous+cogging", t, {**NOMINAL, "amplitude": 0.03, "harmonic": 12.0, "phase": 0.4})
    m = t.spec.compile()
    d = mujoco.MjData(m)
    jq = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "wheel_0")]
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel_0_motor")
    for q in (0.0, 0.05, 0.2, 1.0):
        d.qpos[jq] = q
        d.ctrl[aid] = 0.1
        mujoco.mj_forward(m, d)
        assert d.actuator_force[aid] == pytest.approx(0.1 + 0.03 * math.sin(12 * q + 0.4), abs=1e-9)
    with pytest.raises(MappingError, match="harmonic"):
        apply_effect("cogging", _target(), {"amplitude": 0.01, "harmonic": 2.5, "phase": 0.0})


def test_latency_row_delays_the_command():
    t = _target()
    apply_model("coulomb_viscous+latency", t, {**NOMINAL, "delay": 0.01})
    m = t.spec.compile()
    d = mujoco.MjData(m)
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel_0_motor")
    onset = None
    for k in range(20):
        d.ctrl[aid] = 0.5
        mujoco.mj_step(m, d)  # actuator_force is the one computed at the start of this step, time k * timestep
        if onset is None and abs(d.actuator_force[aid]) > 0.25:
            onset = k * m.opt.timestep
    # measured: the step acts from 0.010 s exactly (5 steps of 2 ms; 2026-12-25): the delay is held to the step
    assert onset is not None and onset == pytest.approx(0.01, abs=1e-12), onset


@pytest.mark.parametrize("delay, headroom", [(0.01, 1.0), (0.0075, 1.0), (0.026, 1.5), (0.002, 2.0)])
def test_delay_buffer_holds_the_delay_with_its_headroom(delay, headroom):
    """nsample from delay_nsample holds headroom x delay: a torque step acts after the full delay, every one."""
    dt = 0.002
    n = delay_nsample(delay, dt, headroom)
    assert (n - 1) * dt >= headroom * delay - 1e-12 and (n - 2) * dt < headroom * delay
    t = _target()
    apply_model("coulomb_viscous+latency", t, {**NOMINAL, "delay": headroom * delay})
    m = t.spec.compile()
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel_0_motor")
    assert m.actuator_history[aid, 0] == n and m.opt.timestep == dt
    d = mujoco.MjData(m)
    steps = []
    for _k in range(40):
        d.ctrl[aid] = 0.5
        mujoco.mj_step(m, d)
        steps.append(abs(d.actuator_force[aid]) > 0.25)
    assert steps.index(True) == math.ceil(headroom * delay / dt - 1e-9)


def test_stribeck_and_lugre_rows_compile_to_dcmotor():
    for model, extra in (
        ("coulomb_viscous+stribeck", {"Ds": 0.12, "ws": 1.0}),
        ("coulomb_viscous+lugre", {"sigma0": 20.0, "Fs": 0.12, "vs": 1.0}),
    ):
        t = _target()
        apply_model(model, t, {**NOMINAL, **extra})
        m = t.spec.compile()
        aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel_0_motor")
        assert m.actuator_gaintype[aid] == mujoco.mjtGain.mjGAIN_DCMOTOR
        assert m.na == 1  # the LuGre bristle state
        dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "wheel_0")]
        assert m.dof_frictionloss[dof] == 0.0


@pytest.mark.parametrize(
    "name,values",
    [
        ("coulomb_asymmetry", {"Dc_pos": 0.12, "Dc_neg": 0.08}),
        ("deadzone", {"width": 0.02}),
        ("friction_drift", {"Dc_rate": 1e-3}),
        ("position_dependent_friction", {"dDc_0": 0.01, "dDc_1": -0.01, "dDc_2": 0.0}),
    ],
)
def test_non_native_rows_say_so(name, values):
    assert not EFFECTS[name].native
    with pytest.raises(MappingError, match="no native MuJoCo element"):
        apply_effect(name, _target(), values)


def test_asymmetry_approximation_is_recorded():
    t = _target()
    apply_model("coulomb_viscous", t, NOMINAL)
    notes = apply_effect("coulomb_asymmetry", t, {"Dc_pos": 0.12, "Dc_neg": 0.08}, approximate=True)
    assert notes[0].startswith("APPROXIMATION")
    assert t.spec.joint("wheel_0").frictionloss == pytest.approx(0.10)


def test_J_smaller_than_wheel_is_an_error():
    with pytest.raises(MappingError, match="own inertia"):
        apply_model("coulomb_viscous", _target(), {**NOMINAL, "J": 1e-5})


SLIDING = dict(J=6e-4, Dc=0.1, Dv=0.05)  # viscous enough that the whole curve is stable under a held torque


def _steady_velocity(model_name: str, values: dict, tau: float, v0: float) -> float:
    """Wheel velocity [rad/s] after 4 s of the held torque ``tau`` on the bench rig with ``model_name`` applied."""
    import numpy as np

    from model_gen.replay import replay_torque

    t = _target()
    t.J = values["J"]
    apply_model(model_name, t, values)
    tt = np.arange(0.0, 4.0, 0.002)
    return float(replay_torque(t.spec.compile(), tt, np.full(tt.size, tau), 0.0, v0).qd[-1])


@pytest.mark.parametrize(
    "model_name, extra",
    [
        ("coulomb_viscous", {}),
        ("coulomb_viscous+stribeck", {"Ds": 0.14, "ws": 0.8}),
        ("coulomb_viscous+lugre", {"sigma0": 20.0, "Fs": 0.14, "vs": 0.8}),
    ],
)
def test_native_rows_slide_on_the_tribology_friction_curve(model_name, extra, record_property):
    """Hold the torque the tribology model needs to slide at v: MuJoCo's wheel must settle at that v."""
    from tribology import ComposedModel, CoulombViscous, effect_by_name

    values = {**SLIDING, **extra}
    tm = CoulombViscous() if "+" not in model_name else ComposedModel([effect_by_name(model_name.split("+")[1])])
    p = tm.nominal(**values)
    errors = []
    for v in (0.8, 1.0, 1.5, 2.0, -1.2):  # the Stribeck hump contributes 1-20 % of the torque here
        tau = float(tm.friction_torque(p, v))
        errors.append(abs(_steady_velocity(model_name, values, tau, v) - v))
    record_property("steady_velocity_error", max(errors))
    # measured 0, 3.3e-15, 2.2e-15 rad/s (coulomb_viscous, +stribeck, +lugre; 2026-12-25): v is kept exactly
    assert max(errors) < 1e-9, (model_name, errors)
    if extra:  # the comparison tells the curves apart: without the hump the wheel runs faster
        v = 1.0
        tau = float(tm.friction_torque(p, v))
        assert _steady_velocity("coulomb_viscous", SLIDING, tau, v) > v + 0.05
