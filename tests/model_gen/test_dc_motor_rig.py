"""A dc_motor fit lands on MuJoCo's native dcmotor with voltage input and reproduces the bench simulator."""

from __future__ import annotations

import math

import mujoco
import pytest

from ballbot.cli import main
from model_gen import RobotParams, build_bench_spec, generate, load_fits, wheel_own_inertia
from model_gen.mjcf_mapping import Target, apply_model
from model_gen.replay import replay_torque
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_voltage_recording
from sysid.fit.metrics import nrmse
from sysid.recording.csv_file import write_csv
from tribology import BenchSimulator, ComposedModel, DCMotor, SensorSpec

TRUTH = dict(J=2e-3, Dc=0.03, Dv=0.002, kt=0.3, R=3.0)
RATE = 250.0  # 2 MuJoCo steps of 2 ms per sample


def _duty():
    import numpy as np

    up = RampExperiment(rate=0.05, peak=0.15, rest=0.0, directions="pos", lead=0.0).profile(RATE)
    rest = np.zeros(int(0.8 * RATE))
    steps = [np.full(int(0.6 * RATE), d) for d in (0.3, 0.7, 0.95, 0.2, -0.3, -0.7, -0.95, -0.2)]
    return np.concatenate([rest, up[: up.size // 2], *steps, rest, -up, rest])


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    d = tmp_path_factory.mktemp("dc")
    rec = synthetic_voltage_recording(TRUTH, _duty(), 12.0, sensor=SensorSpec(rate_hz=RATE, qd_noise=0.05), seed=0)
    report = d / "fit.json"
    assert main(["fit", str(write_csv(d / "duty.csv", rec)), "--json", str(report)]) == 0
    path, info = generate(report, kind="bench", out=d / "bench.xml", speed_seconds=0)
    return rec, report, mujoco.MjModel.from_xml_path(str(path)), info


def test_generated_rig_driven_with_the_voltage_reproduces_the_bench_simulator(fitted, record_property):
    rec, report, model, info = fitted
    fit = load_fits([report])[0]
    assert fit.model == "coulomb_viscous+dc_motor"
    aid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel_0_motor")
    assert model.actuator_gaintype[aid] == mujoco.mjtGain.mjGAIN_DCMOTOR
    assert list(model.actuator_gainprm[aid][:2]) == pytest.approx([fit.values["R"], fit.values["kt"]])
    ref = BenchSimulator(ComposedModel([DCMotor()]), fit.values, sensor=SensorSpec(rate_hz=RATE)).simulate(rec.tau_cmd)
    sim = replay_torque(model, ref.t, rec.tau_cmd)  # ctrl = the same voltage sequence [V]
    e = nrmse(ref.qd_true, sim.qd)
    record_property("velocity_nrmse_vs_reference", e)
    assert e < 0.01, f"velocity NRMSE {e:.4f}"  # measured 2.44e-3 on this case (2026-12-25); tolerance 4.1x
    e_rec = nrmse(rec.qd, sim.qd)
    record_property("velocity_nrmse_vs_recording", e_rec)
    assert e_rec < 0.02  # measured 4.79e-3 (2026-12-25); tolerance 4.2x
    assert info["identified"]["wheels"]["wheel_0"]["friction_softness"]["ok"]


def test_without_the_back_emf_the_rig_would_miss(fitted):
    """The voltage as a torque kt/R*V on a plain motor (no back-EMF damping) runs far off the reference."""
    rec, report, _, _ = fitted
    v = load_fits([report])[0].values
    spec = build_bench_spec(RobotParams())
    apply_model("coulomb_viscous", Target(spec, "wheel_0", "wheel_0_motor", 0.002, wheel_own_inertia(spec)), v)
    spec.actuator("wheel_0_motor").ctrlrange = [-100, 100]
    ref = BenchSimulator(ComposedModel([DCMotor()]), v, sensor=SensorSpec(rate_hz=RATE)).simulate(rec.tau_cmd)
    sim = replay_torque(spec.compile(), ref.t, rec.tau_cmd * v["kt"] / v["R"])
    assert nrmse(ref.qd_true, sim.qd) > 0.2


@pytest.mark.parametrize("model_name", ["coulomb_viscous+cogging+dc_motor", "coulomb_viscous+dc_motor+cogging"])
def test_dc_motor_keeps_other_dcmotor_attributes_in_any_order(model_name):
    spec = build_bench_spec(RobotParams())
    values = {**TRUTH, "amplitude": 0.01, "harmonic": 12.0, "phase": 0.3}
    apply_model(
        model_name, Target(spec, "wheel_0", "wheel_0_motor", 0.002, wheel_own_inertia(spec), TRUTH["J"]), values
    )
    m = spec.compile()
    d = mujoco.MjData(m)
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, "wheel_0_motor")
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "wheel_0")
    d.qpos[m.jnt_qposadr[jid]], d.qvel[m.jnt_dofadr[jid]], d.ctrl[aid] = 0.2, 5.0, 6.0
    mujoco.mj_forward(m, d)
    kt, R = TRUTH["kt"], TRUTH["R"]
    expected = kt / R * (6.0 - kt * 5.0) + 0.01 * math.sin(12 * 0.2 + 0.3)
    assert d.actuator_force[aid] == pytest.approx(expected, rel=1e-9)
