"""Compiled robot: DoF counts, actuators and limits, mass, sensor names, MJCF round trip."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from model_gen import RobotParams, build_robot_spec, generate, read_provenance
from model_gen.robot import servo_joint_names

SRC = Path(__file__).resolve().parents[2] / "model_gen"


@pytest.fixture(scope="module", params=[False, True], ids=["free_ball", "virtual_joint"])
def model(request):
    return build_robot_spec(RobotParams(), virtual_joint=request.param).compile(), request.param


def _hinges(m):
    return [m.joint(i).name for i in range(m.njnt) if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]


def test_dof_counts(model):
    m, virtual = model
    hinges = _hinges(m)
    assert len(hinges) == 49
    rollers = [h for h in hinges if re.fullmatch(r"roller_[0-2]_\d+", h)]
    assert len(rollers) == 36
    actuated = {m.joint(m.actuator_trnid[a, 0]).name for a in range(m.nu)}
    assert len(actuated) == 13 and actuated <= set(hinges)
    assert not actuated & set(rollers)
    floating = 6 + (3 if virtual else 6)
    assert m.nv == 49 + floating
    names = {m.joint(i).name for i in range(m.njnt)}
    assert "torso_free" in names
    assert ("virtual_ball_joint" in names) == virtual and ("ball_free" in names) != virtual


def test_actuators_and_limits(model):
    m, _ = model
    assert m.nu == 13
    for k in range(3):
        a = m.actuator(f"wheel_{k}_motor")
        assert m.actuator_trntype[a.id] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.joint(m.actuator_trnid[a.id, 0]).name == f"wheel_{k}"
        np.testing.assert_allclose(a.ctrlrange, [-5.5, 5.5])
        np.testing.assert_allclose(a.forcerange, [-5.5, 5.5])
        assert a.gear[0] == 1.0 and a.biastype == mujoco.mjtBias.mjBIAS_NONE
    for j in servo_joint_names():
        a = m.actuator(f"{j}_servo")
        np.testing.assert_allclose(a.forcerange, [-17.0, 17.0])
        np.testing.assert_allclose(a.ctrlrange, m.joint(j).range)
        assert a.biastype == mujoco.mjtBias.mjBIAS_AFFINE and a.gainprm[0] > 0  # position servo


def test_total_mass(model, record_property):
    m, _ = model
    record_property("total_mass_rel_error", abs(m.body("world").subtreemass[0] / RobotParams().body.total_mass - 1.0))
    # measured rel 0 and 3.6e-15 kg (2026-12-25): the masses add up exactly
    assert abs(m.body("world").subtreemass[0] - RobotParams().body.total_mass) <= 1e-9 * RobotParams().body.total_mass
    assert abs(m.body("ball").mass[0] - 3.02) < 1e-9
    heavier = build_robot_spec(RobotParams(body=RobotParams().body.__class__(total_mass=20.0))).compile()
    record_property("heavier_mass_error", abs(heavier.body("world").subtreemass[0] - 20.0))
    assert abs(heavier.body("world").subtreemass[0] - 20.0) < 1e-9


def test_sensors_and_sites(model):
    m, _ = model
    for s in [
        "imu_gyro",
        "imu_quat",
        "imu_acc",
        "B_vel",
        "iphone_pos",
        *(f"wheel_{k}_{q}" for k in range(3) for q in ("pos", "vel", "torque")),
    ]:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, s) >= 0, s
    for site in ("imu", "B", "iphone"):
        assert m.site_bodyid[m.site(site).id] == m.body("torso").id
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.site("B").xpos, d.body("ball").xpos, atol=1e-9)  # B at the ball centre


def test_solver_settings(model):
    m, _ = model
    o = m.opt
    assert o.timestep == 0.002 and o.cone == mujoco.mjtCone.mjCONE_ELLIPTIC and o.impratio == 10
    assert o.solver == mujoco.mjtSolver.mjSOL_NEWTON and o.noslip_iterations == 1
    floor = m.pair("ball_floor")
    assert m.pair_dim[floor.id] == 6
    np.testing.assert_allclose(m.pair_friction[floor.id], [1, 1, 0.01, 1e-4, 1e-4])
    np.testing.assert_allclose(m.pair_solimp[floor.id][:3], [0.85, 0.99, 0.003])
    rp = m.pair("ball_roller_1_5")
    assert m.pair_dim[rp.id] == 3


def test_round_trip(tmp_path):
    path, info = generate(None, kind="robot", out=tmp_path / "robot.xml", speed_seconds=0)
    a = build_robot_spec(RobotParams()).compile()
    b = mujoco.MjModel.from_xml_path(str(path))
    for size in (
        "nq",
        "nv",
        "nu",
        "na",
        "nbody",
        "njnt",
        "ngeom",
        "nsite",
        "nsensor",
        "nsensordata",
        "npair",
        "neq",
        "ntext",
        "nnumeric",
    ):
        assert getattr(a, size) == getattr(b, size), size
    np.testing.assert_allclose(a.body_mass, b.body_mass, rtol=1e-6)
    assert info["nq"] == b.nq and info["n_hinges"] == 49
    assert read_provenance(b)["kind"] == "robot"
    importlib.import_module(
        "mujoco.viewer"
    )  # `python -m mujoco.viewer --mjcf MODEL.xml` needs a display; module present


def test_bench_round_trip(tmp_path):
    path, info = generate(None, kind="bench", out=tmp_path / "bench.xml", speed_seconds=0)
    b = mujoco.MjModel.from_xml_path(str(path))
    assert b.nu == 1 and b.actuator("wheel_0_motor") is not None and info["nv"] == b.nv == 13


def test_no_lookup_by_index():
    """Bodies/joints/actuators are found by name: no ``model.body(3)``-style or ``[index]`` name lookups."""
    pattern = re.compile(r"\.(body|joint|geom|actuator|site|sensor)\(\s*\d+\s*\)|(body|jnt|geom)_\w+\[\s*\d+\s*\]")
    for f in SRC.glob("*.py"):
        for n, line in enumerate(f.read_text().splitlines(), 1):
            assert not pattern.search(line), f"{f.name}:{n}: {line.strip()}"


def test_virtual_joint_twin_presses_the_wheels_on_the_ball_like_the_free_robot(tmp_path, record_property):
    """The training twin carries the free robot's wheel-ball normal force (traction), not just the preload."""
    from model_gen.robot import wheel_ball_normal_force

    free = build_robot_spec(RobotParams(), virtual_joint=False).compile()
    d = mujoco.MjData(free)
    J = mujoco.mjtObj.mjOBJ_JOINT
    joints = [mujoco.mj_name2id(free, J, n) for n in ("torso_free", "ball_free")]
    tq, bq = (int(free.jnt_qposadr[j]) for j in joints)
    vertical = [int(free.jnt_dofadr[j]) + 2 for j in joints]  # z velocity of torso and ball
    for _ in range(1000):  # settle upright (tilt and horizontal motion removed each step)
        mujoco.mj_step(free, d)
        d.qpos[tq + 3 : tq + 7] = d.qpos[bq + 3 : bq + 7] = (1, 0, 0, 0)
        d.qpos[tq : tq + 2] = d.qpos[bq : bq + 2] = 0.0
        vz = d.qvel[vertical].copy()
        d.qvel[:] = 0.0
        d.qvel[vertical] = vz
    d.qvel[:] = 0.0
    mujoco.mj_forward(free, d)
    f_free = wheel_ball_normal_force(free, d)
    # the torso's weight share on the wheels, along the 45 deg contact normals
    m_torso = float(free.body("torso").subtreemass[0])
    record_property("free_normal_force_rel_error", abs(f_free / (m_torso * 9.81 / np.cos(np.radians(45))) - 1.0))
    # measured rel 1.11e-2 (free robot vs m g / cos 45 deg), 5.5e-3 (twin vs free robot) (2026-12-25); 4.0x, 3.6x
    assert f_free == pytest.approx(m_torso * 9.81 / np.cos(np.radians(45)), rel=0.045)
    path, _ = generate(None, kind="robot", virtual_joint=True, out=tmp_path / "vj.xml", speed_seconds=0.0)
    vj = mujoco.MjModel.from_xml_path(str(path))
    dv = mujoco.MjData(vj)
    mujoco.mj_forward(vj, dv)
    record_property("twin_normal_force_rel_error", abs(wheel_ball_normal_force(vj, dv) / f_free - 1.0))
    assert wheel_ball_normal_force(vj, dv) == pytest.approx(f_free, rel=0.02)
    nominal = build_robot_spec(RobotParams(), virtual_joint=True).compile()  # the old twin: preload only
    dn = mujoco.MjData(nominal)
    mujoco.mj_forward(nominal, dn)
    assert wheel_ball_normal_force(nominal, dn) < 0.2 * f_free
    assert read_provenance(vj)["virtual_joint_ball_offset"][2] > 0.0
