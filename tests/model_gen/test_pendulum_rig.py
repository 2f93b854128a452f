"""The pendulum bench rig in MuJoCo: the arm's inertia and gravity, the identified DC motor on it, and ballbot gen."""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from model_gen import build_bench_spec, wheel_own_inertia
from model_gen.bench_rig import build_pendulum_spec
from model_gen.mjcf_mapping import Target, apply_model
from sysid.experiment.servo import emulated_servo_log
from sysid.recording.bam_json import write_bam_json
from tribology import CoulombViscous
from tribology.rig import BenchRig
from tribology.servo import ServoInput
from tribology.servo_bench import ServoBench

RIG = BenchRig("pendulum", mass=0.5, length=0.15, arm_mass=0.04)
VALUES = {"J": 0.005, "Dc": 1e-4, "Dv": 1e-4, "kt": 1.6, "R": 2.0}  # motor side; kt [N m/A], R [ohm]


def pendulum_model(model_name: str = "coulomb_viscous+dc_motor") -> mujoco.MjModel:
    spec = build_pendulum_spec(RIG)
    apply_model(model_name, Target(spec, "wheel_0", "wheel_0_motor", 0.002, 0.0, VALUES["J"]), VALUES)
    return spec.compile()


def test_free_swing_period_matches_the_small_angle_formula(record_property):
    m = pendulum_model("coulomb_viscous")
    d = mujoco.MjData(m)
    d.qpos[0] = 0.05
    q = np.empty(int(3.0 / m.opt.timestep))
    for k in range(q.size):
        q[k] = d.qpos[0]
        mujoco.mj_step(m, d)
    z = np.flatnonzero((q[:-1] < 0) & (q[1:] >= 0))
    tz = (z - q[z] / (q[z + 1] - q[z])) * m.opt.timestep
    error = abs(np.mean(np.diff(tz)) / RIG.small_angle_period(VALUES["J"]) - 1.0)
    record_property("period_relative_error", error)
    assert error < 0.001  # measured 2.5e-4 on this case (2026-12-25); tolerance 4x
    full = np.zeros((1, 1))
    mujoco.mj_fullM(m, d, full)
    assert full[0, 0] == pytest.approx(RIG.inertia + VALUES["J"], rel=1e-9)


def test_servo_loop_on_the_mujoco_rig_settles_where_the_bench_simulator_does(record_property):
    """ctrl = the firmware's voltage from MuJoCo's angle: the dcmotor actuator gives the same gravity sag."""
    m = pendulum_model()
    d = mujoco.MjData(m)
    servo, goal = ServoInput("mx64", 8.0), 0.6
    step = 2 * math.pi / 4096
    for _ in range(int(1.5 / m.opt.timestep)):
        q_enc = round(d.qpos[0] / step) * step
        d.ctrl[0] = servo.voltage(goal, q_enc, d.qvel[0], 15.0, True)
        mujoco.mj_step(m, d)
    friction = {k: VALUES[k] for k in ("J", "Dc", "Dv")}
    bench = ServoBench(CoulombViscous(), friction, VALUES, servo, RIG, supply_voltage=15.0)
    tr = bench.run(lambda t: (goal, True), 1.5, rng=0, q0=0.0)
    error = abs(d.qpos[0] - float(np.mean(tr.q_true[-50:])))  # rad
    record_property("settled_angle_error", error)
    assert error < 1.3e-5  # measured 3.2e-6 rad (2026-12-25, deterministic); tolerance 4x (the step is 1.5e-3)
    assert goal - d.qpos[0] > 10 * step  # gravity sag well above the encoder step


def test_gen_bench_pendulum_from_options_and_from_a_servo_log(capsys, tmp_path):
    out = tmp_path / "pendulum.xml"
    assert main(["gen", "--bench", "--rig", "pendulum", "--rig-mass", "0.5", "--rig-length", "0.15",
                 "--rig-arm-mass", "0.04", "--out", str(out), "--speed-seconds", "0"]) == 0  # fmt: skip
    assert "rig pendulum" in capsys.readouterr().out
    m = mujoco.MjModel.from_xml_path(str(out))
    assert m.body("pendulum_arm").mass[0] == pytest.approx(0.54)
    assert m.opt.gravity[2] == pytest.approx(-9.80665)
    log = write_bam_json(tmp_path / "log.json", *emulated_servo_log("mx64", 16, "sin_sin", rig=RIG))
    argv = ["gen", "--bench", "--rig-from", str(log), "--out", str(tmp_path / "b.xml"), "--speed-seconds", "0"]
    assert main(argv) == 0
    from_log = mujoco.MjModel.from_xml_path(str(tmp_path / "b.xml"))
    assert from_log.body_inertia[1][0] == pytest.approx(m.body_inertia[1][0])


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["--rig", "pendulum", "--rig-mass", "0.5"], "add --bench"),
        (["--bench", "--rig", "pendulum", "--rig-mass", "0.5"], "positive length"),
        (["--bench", "--rig-mass", "500", "--rig-length", "0.1"], "in g or mm?"),
        (["--bench", "--rig", "wheel", "--rig-mass", "0.5"], "use kind 'pendulum'"),
    ],
)
def test_bad_rig_options_are_one_line(capsys, tmp_path, argv, needle):
    assert main(["gen", *argv, "--out", str(tmp_path / "x.xml")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err, err


def test_a_free_wheel_fit_puts_its_rotor_on_the_pendulum(tmp_path, capsys, record_property):
    fit = tmp_path / "fit.json"
    assert main(["fit", "data/recordings/ramp_synthetic_a.csv", "--json", str(fit)]) == 0
    out = tmp_path / "p.xml"
    argv = ["gen", "--bench", "--fit", str(fit), "--rig-mass", "0.5", "--rig-length", "0.15", "--out", str(out)]
    assert main([*argv, "--no-tune", "--speed-seconds", "0"]) == 0
    m = mujoco.MjModel.from_xml_path(str(out))
    J = json.loads(fit.read_text())["params"]["J"]["value"]
    wheel = wheel_own_inertia(build_bench_spec())
    armature_error = abs(m.dof_armature[0] / (J - wheel) - 1.0)  # the wheel is off, the arm is on
    friction_error = abs(m.dof_frictionloss[0] / json.loads(fit.read_text())["params"]["Dc"]["value"] - 1.0)
    record_property("armature_relative_error", armature_error)
    record_property("frictionloss_relative_error", friction_error)
    # the MJCF's 6 significant digits: measured 3.3e-7 and 4.8e-7 (2026-12-25); tolerance 4x the larger
    assert armature_error < 2e-6 and friction_error < 2e-6
