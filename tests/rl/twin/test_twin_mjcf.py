"""The twin written as MJCF for the benchmark (rl.twin.twin_benchmark_spec, ballbot gen --twin-effect) and
``ballbot eval --design-model``: the LQR designed on one model, its trials run on the twin."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest

from ballbot.cli import main
from model_gen import names as N
from model_gen.robot import read_provenance
from rl.twin import TwinEffectError, parse_effects, twin_benchmark_spec


def test_latency_is_the_wheel_actuators_native_delay():
    m = twin_benchmark_spec(effects=parse_effects(["latency=0.015"])).compile()
    d = mujoco.MjData(m)
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, N.wheel_actuator(0))
    assert m.actuator_delay[aid] == pytest.approx(0.015)
    mujoco.mj_forward(m, d)
    d.ctrl[aid] = 1.0  # N m, a step at t = 0
    force = []
    for _ in range(12):
        mujoco.mj_step(m, d)
        force.append(float(d.actuator_force[aid]))
    steps = int(round(0.015 / m.opt.timestep))  # 7.5 -> the command acts from the 8th step on (zero-order hold)
    assert all(abs(f) < 1e-9 for f in force[: steps - 1]), force
    assert force[-1] == pytest.approx(1.0 * m.actuator_gear[aid, 0], rel=1e-6), force


def test_imu_tilt_is_the_imu_sites_rotation_as_the_twins_run_reports_it():
    e = parse_effects(["imu_pitch_deg=1.5", "imu_roll_deg=-1.0"])
    nominal = twin_benchmark_spec().compile()
    tilted = twin_benchmark_spec(effects=e).compile()
    out = []
    for m in (nominal, tilted):
        d = mujoco.MjData(m)
        mujoco.mj_forward(m, d)
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, N.SITE_IMU)
        adr = m.sensor_adr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, N.SENSOR_IMU_QUAT)]
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, d.sensordata[adr : adr + 4])
        out.append((d.site_xmat[sid].reshape(3, 3).copy(), R.reshape(3, 3)))
    (site_nominal, _), (_, imu_tilted) = out
    np.testing.assert_allclose(imu_tilted, site_nominal @ e.imu_rotation, atol=1e-9)  # R_imu = R_site R_tilt
    assert not np.allclose(imu_tilted, site_nominal, atol=1e-3)


def test_model_changes_carry_over_and_what_an_mjcf_cannot_hold_is_refused():
    nominal = twin_benchmark_spec()
    moved = twin_benchmark_spec(effects=parse_effects(["com_offset_x=0.02"]))
    shift = np.asarray(moved.body(N.TORSO).ipos) - np.asarray(nominal.body(N.TORSO).ipos)
    np.testing.assert_allclose(shift, [0.02, 0.0, 0.0], atol=1e-12)
    assert nominal.option.timestep == pytest.approx(0.002)
    for item in ("gyro_bias_x=0.01", "disturbance_amplitude=0.5"):
        with pytest.raises(TwinEffectError, match="not expressible in an MJCF file"):
            twin_benchmark_spec(effects=parse_effects([item]))


def test_ballbot_gen_writes_the_twin_with_its_truth(tmp_path, capsys, one_line_error):
    out = tmp_path / "twin.xml"
    assert main(["gen", "--twin-effect", "latency=0.02", "--twin-effect", "torsion_scale=5", "--out", str(out)]) == 0
    assert "robot twin" in capsys.readouterr().out
    m = mujoco.MjModel.from_xml_path(str(out))
    prov = read_provenance(m)
    assert prov["twin"]["effects"] == ["latency=0.02", "torsion_scale=5"]
    assert prov["twin"]["truth"]["values"]["latency"] == pytest.approx(0.02)
    json.dumps(prov)  # JSON-safe
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, N.wheel_actuator(2))
    assert m.actuator_delay[aid] == pytest.approx(0.02)
    cases = [
        (["gen", "--twin-effect", "latency=0.02", "--virtual-joint", "--out", str(out)], "does not combine with"),
        (["gen", "--twin-effect", "gyro_bias_x=0.01", "--out", str(out)], "not expressible in an MJCF file"),
        (["gen", "--twin-effect", "latency=20", "--out", str(out)], "is it in ms?"),
    ]
    for argv, needle in cases:
        assert needle in one_line_error(argv), argv


def test_eval_designs_the_lqr_on_one_model_and_runs_the_trials_on_the_twin(tmp_path, capsys, one_line_error):
    twin, nominal = tmp_path / "twin.xml", tmp_path / "nominal.xml"
    assert main(["gen", "--twin-effect", "com_offset_x=0.02", "--out", str(twin)]) == 0
    assert main(["gen", "--out", str(nominal), "--speed-seconds", "0"]) == 0
    capsys.readouterr()
    result = tmp_path / "eval.json"
    common = ["--task", "station", "--level", "1", "--trials", "1", "--workers", "1", "--no-progress"]
    argv = ["eval", "--controller", "lqr", *common, "--model", str(twin), "--design-model", str(nominal)]
    assert main([*argv, "--json", str(result)]) == 0
    printed = capsys.readouterr().out
    assert f"gains designed on {nominal}" in printed and "lqr designed on nominal.xml" in printed
    assert f"x_COM from {nominal}" in printed  # the controller's own model, not the twin's concealed CoM
    assert json.loads(result.read_text())["known_model"] == str(nominal)
    cell = json.loads(result.read_text())["cells"]["station/1"]
    assert cell["success_rate"] is not None
    bad = tmp_path / "bad.xml"
    bad.write_text("not xml")
    base = ["eval", "--controller", "lqr", *common, "--model", str(twin)]
    assert "not a MuJoCo model" in one_line_error([*base, "--design-model", str(bad)])
    assert "no such file" in one_line_error([*base, "--design-model", str(tmp_path / "missing.xml")])
    assert "no such file" in one_line_error([*base, "--known-model", str(tmp_path / "missing.xml")])
    rig = tmp_path / "rig.xml"
    assert main(["gen", "--bench", "--out", str(rig)]) == 0
    assert "does not have the simulated robot's joints" in one_line_error([*base, "--known-model", str(rig)])
    policy = tmp_path / "policy.zip"
    policy.write_bytes(b"")
    swapped = ["eval", "--controller", str(policy), *common, "--model", str(twin), "--design-model", str(nominal)]
    assert "--design-model applies to lqr" in one_line_error(swapped)
