"""Bench rig vs the reference bench simulator, frictionloss softness tuning and creep."""

from __future__ import annotations

from dataclasses import replace

import mujoco
import pytest

from ballbot.cli import main
from model_gen import RobotParams, build_bench_spec, generate, load_fits, wheel_own_inertia
from model_gen.identified import measure_breakaway, measure_creep, recording_creep
from model_gen.mjcf_mapping import Target, apply_model
from model_gen.params import SolverParams
from model_gen.replay import replay_recording, replay_torque
from sysid.experiment.profiles import RampExperiment
from sysid.experiment.synthetic import synthetic_recording
from sysid.fit.metrics import nrmse
from sysid.recording.csv_file import write_csv
from tribology import BenchSimulator, CoulombViscous

TRUTH = dict(J=6e-4, Dc=0.1, Dv=0.005)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A ramp recording and its fit report, made with the project's own tools."""
    d = tmp_path_factory.mktemp("fit")
    rec = synthetic_recording(TRUTH, RampExperiment(cycles=2), seed=1)
    csv = write_csv(d / "ramp.csv", rec)
    report = d / "fit.json"
    assert main(["fit", str(csv), "--json", str(report)]) == 0
    return csv, report, rec


@pytest.fixture(scope="module")
def bench(fitted, tmp_path_factory):
    _, report, _ = fitted
    path, info = generate(report, kind="bench", out=tmp_path_factory.mktemp("gen") / "bench.xml", speed_seconds=0)
    return mujoco.MjModel.from_xml_path(str(path)), info


def test_bench_replay_matches_reference_simulator(fitted, bench, record_property):
    _, _, rec = fitted
    model, info = bench
    fit = load_fits([fitted[1]])[0].values
    ref = BenchSimulator(CoulombViscous(), fit).simulate(rec.tau_cmd, 0)
    sim = replay_torque(model, ref.t, rec.tau_cmd)
    e = nrmse(ref.qd_true, sim.qd)
    record_property("velocity_nrmse_vs_reference", e)
    assert e < 6e-3, f"velocity NRMSE {e:.4f}"  # measured 1.52e-3 on this case (2026-12-25); tolerance 3.9x
    # and against the recording itself (noise included)
    e_rec = nrmse(rec.qd, replay_recording(model, rec).qd)
    record_property("velocity_nrmse_vs_recording", e_rec)
    assert e_rec < 0.012  # measured 3.20e-3 (2026-12-25); tolerance 3.75x


def test_wrong_mapping_would_fail(fitted):
    """Dc on damping and Dv on frictionloss (a swapped mapping) misses the reference by far."""
    _, _, rec = fitted
    spec = build_bench_spec(RobotParams())
    j = spec.joint("wheel_0")
    j.armature, j.frictionloss, j.damping[0] = 6e-4 - wheel_own_inertia(spec), TRUTH["Dv"], TRUTH["Dc"]
    ref = BenchSimulator(CoulombViscous(), TRUTH).simulate(rec.tau_cmd, 0)
    assert nrmse(ref.qd_true, replay_torque(spec.compile(), ref.t, rec.tau_cmd).qd) > 0.2


def test_armature_is_J_minus_wheel_inertia(bench):
    model, info = bench
    own = wheel_own_inertia(model)
    dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "wheel_0")]
    J = info["identified"]["wheels"]["wheel_0"]["values"]["J"]
    assert 1e-4 < own < J
    assert abs(model.dof_armature[dof] + own - J) < 1e-5 * J  # MJCF text keeps about 6 significant digits


def test_tuned_softness_shows_fitted_breakaway_and_no_more_creep(fitted, bench, record_property):
    model, info = bench
    t = info["identified"]["wheels"]["wheel_0"]["friction_softness"]
    assert t["ok"]
    creep = measure_creep(model, 0.8 * TRUTH["Dc"])
    limit = recording_creep([fitted[2]], t["breakaway_target"])
    assert creep <= max(limit["creep"], limit["resolution"])
    b = measure_breakaway(model, peak=0.2)
    for side in ("pos", "neg"):
        record_property(f"breakaway_{side}_rel_error", abs(b[side] / t["breakaway_target"] - 1.0))
    # measured rel 8.64e-3 on both sides (2026-12-25); tolerance 4.05x
    assert abs(b["pos"] - t["breakaway_target"]) <= 0.035 * t["breakaway_target"]
    assert abs(b["neg"] - t["breakaway_target"]) <= 0.035 * t["breakaway_target"]


def test_creep_measurement_detects_soft_frictionloss():
    """Without noslip and with MuJoCo's default softness the frictionloss creeps well above the encoder's resolution."""
    p = RobotParams(solver=replace(SolverParams(), noslip_iterations=0))
    spec = build_bench_spec(p)
    apply_model("coulomb_viscous", Target(spec, "wheel_0", "wheel_0_motor", 0.002, wheel_own_inertia(spec)), TRUTH)
    assert measure_creep(spec.compile(), 0.08) > 0.01
