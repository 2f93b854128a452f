"""The twin's structural differences from the model (rl.twin.structure): each lands in the compiled twin as
asked (read back from the model), the recording's truth names it as outside the vocabulary, the nominal
parameters stay what the diagnosis is given, and bad values are one line."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from model_gen import names as N
from model_gen.params import RobotParams
from model_gen.robot import build_robot_spec
from rl.twin import (
    BalanceScript,
    ConcealedEffects,
    TwinEffectError,
    TwinRunOptions,
    nominal_setup,
    parse_effects,
    run_twin,
    twin_benchmark_spec,
    twin_model,
    wheel_ball_pairs,
)
from rl.twin.effects import model_values


@pytest.fixture(scope="module")
def base():
    return model_values(twin_model())


def _values(items: list[str]) -> dict:
    return model_values(twin_model(effects=parse_effects(items)))


def test_numerics_land_in_the_twins_options(base):
    v = _values(["integrator=RK4", "timestep_ms=0.5", "solver_iterations=7", "solver_tolerance=1e-5"])
    assert base["integrator"] == "implicitfast" and v["integrator"] == "rk4"
    assert base["timestep_s"] == 0.001 and v["timestep_s"] == pytest.approx(0.0005)
    assert (v["solver_iterations"], v["solver_tolerance"]) == (7, pytest.approx(1e-5))
    assert base["noslip_iterations"] == 1 and _values(["noslip_iterations=0"])["noslip_iterations"] == 0
    # the benchmark's MJCF carries the twin's step, not its own default of 2 ms
    assert twin_benchmark_spec(effects=parse_effects(["timestep=0.0005"])).option.timestep == pytest.approx(0.0005)


def test_radii_and_wheel_angles_land_in_the_geometry(base):
    v = _values(["ball_radius_scale=1.01", "wheel_radius_scale=0.99", "roller_radius_scale=1.03"])
    assert v["ball_radius_m"] == pytest.approx(1.01 * base["ball_radius_m"], rel=1e-12)
    assert v["roller_max_radius_m"] == pytest.approx(1.03 * base["roller_max_radius_m"], rel=1e-12)
    p = RobotParams()
    dist = 1.01 * p.ball.radius + 0.99 * p.wheel.radius - p.wheel.preload  # ball centre to wheel centre [m]
    np.testing.assert_allclose(v["wheel_centre_distance_m"], dist, rtol=1e-12)
    z = _values(["wheel_zenith_offset_deg=0.5"])["wheel_zenith_rad"]
    np.testing.assert_allclose(np.degrees(z), 45.5, atol=1e-9)
    az = np.degrees(_values(["wheel_azimuth_offset_1_deg=1", "wheel_azimuth_offset_2=-0.01"])["wheel_azimuth_rad"])
    assert az[0] == pytest.approx(0.0, abs=1e-9) and az[1] == pytest.approx(121.0)
    assert az[2] % 360 == pytest.approx(240.0 - math.degrees(0.01))
    np.testing.assert_allclose(np.degrees(base["wheel_azimuth_rad"]) % 360, [0, 120, 240], atol=1e-9)


def test_a_turned_wheel_keeps_its_drive_axis_tangent_to_the_ball():
    """The wheel body turns with its contact point: its axis stays perpendicular to the ball-centre direction."""
    m = twin_model(effects=parse_effects(["wheel_azimuth_offset_0_deg=2"]))
    d = mujoco.MjData(m)
    mujoco.mj_kinematics(m, d)
    w = m.body(N.wheel_joint(0)).id
    torso = m.body(N.TORSO).id
    axis = d.xmat[w].reshape(3, 3)[:, 2]
    radial = d.xpos[w] - d.xpos[torso]
    assert abs(axis @ radial) / np.linalg.norm(radial) < 1e-9
    assert math.degrees(math.atan2(radial[1], radial[0])) == pytest.approx(2.0)


def test_roller_count_and_shape_change_and_the_mass_stays():
    nominal = build_robot_spec().compile()
    m = twin_model(effects=parse_effects(["n_rollers=8", "roller_primitive=capsule"]))
    v = model_values(m)
    assert v["rollers_per_wheel"] == 8 and v["roller_geom_types"] == ["capsule"]
    assert len(wheel_ball_pairs(m)) == 3 * 8
    assert m.body_subtreemass[0] == pytest.approx(nominal.body_subtreemass[0], rel=1e-9)  # 16.4 kg either way


def test_contact_softness_and_rolling_friction_land_in_their_pairs(base):
    v = _values(["floor_contact_timeconst=0.01", "floor_contact_dampratio=0.7", "floor_contact_width=0.002"])
    assert v["ball_floor_solref"] == pytest.approx([0.01, 0.7])
    assert v["ball_floor_solimp"][2] == pytest.approx(0.002)
    assert v["wheel_ball_solref"] == base["wheel_ball_solref"]  # the wheel-ball pairs untouched
    r = _values(["wheel_rolling_friction=0.002"])
    assert base["wheel_ball_condim"] == 3 and r["wheel_ball_condim"] == 6
    assert r["wheel_ball_friction"][3:] == pytest.approx([0.002, 0.002])
    w = _values(["wheel_contact_dampratio=0.5", "wheel_contact_dmin=0.6"])
    assert w["wheel_ball_solref"][1] == 0.5 and w["wheel_ball_solimp"][0] == 0.6


def test_torso_full_inertia_and_arm_offset_land_in_the_mass_distribution(base):
    v = _values(["torso_inertia_ixy=0.005", "torso_inertia_ixz=0.02"])
    full = np.array(v["torso_inertia_kgm2"])
    np.testing.assert_allclose(np.diag(full), RobotParams().body.torso_inertia, atol=1e-9)
    assert full[0, 1] == pytest.approx(0.005) and full[0, 2] == pytest.approx(0.02) and abs(full[1, 2]) < 1e-9
    np.testing.assert_allclose(np.array(base["torso_inertia_kgm2"]), np.diag(RobotParams().body.torso_inertia))
    scaled = np.array(_values(["torso_inertia_ixz=0.02", "torso_mass_scale=1.2"])["torso_inertia_kgm2"])
    assert scaled[0, 2] == pytest.approx(1.2 * 0.02) and scaled[2, 2] == pytest.approx(1.2 * 0.045)
    a = _values(["arm_offset_x=0.03", "arm_offset_z=-0.02"])["arm_shoulder_pos_m"]
    for side in N.ARM_SIDES:
        np.testing.assert_allclose(np.subtract(a[side], base["arm_shoulder_pos_m"][side]), [0.03, 0, -0.02], atol=1e-12)


def test_truth_names_structure_as_outside_the_vocabulary():
    e = parse_effects(["ball_radius_scale=1.01", "latency=0.01", "integrator=euler"])
    truth = e.truth(twin_model(effects=e))
    assert set(truth["structural"]) == {"ball_radius_scale", "integrator"}
    assert truth["in_vocabulary"] == {"latency": True, "ball_radius_scale": False, "integrator": False}
    assert truth["values"]["integrator"] == "euler" and truth["model"]["integrator"] == "euler"
    assert ConcealedEffects().structural() == []


def test_the_run_integrates_at_the_concealed_step_and_records_the_nominal_parameters():
    setup = nominal_setup()
    rec = run_twin(
        None,
        parse_effects(["timestep_ms=0.5", "ball_radius_scale=1.01"]),
        BalanceScript(seed=1, duration=1.0),
        TwinRunOptions(seed=1),
        setup=setup,
    )
    assert rec.meta["physics_timestep_s"] == pytest.approx(0.0005)
    assert rec.meta["run_end"]["measured"]["physics_steps_per_period"] == {"20": rec.n}
    assert rec.meta["params"]["ball"]["radius"] == RobotParams().ball.radius  # what a diagnosis is given
    assert rec.meta["truth"]["model"]["ball_radius_m"] == pytest.approx(1.01 * RobotParams().ball.radius)


@pytest.mark.parametrize(
    "item, msg",
    [
        ("integrator=verlet", "choose from euler, implicit, implicitfast, rk4"),
        ("roller_primitive=cube", "choose from ellipsoid, capsule, sphere"),
        ("timestep=0.5", "is it in ms"),
        ("timestep_ms=0.01", "outside 0.0001..0.005 s"),
        ("solver_iterations=0", "outside 1..1000"),
        ("solver_iterations=2.5", "whole number"),
        ("noslip_iterations=-1", "outside 0..100"),
        ("solver_tolerance=0.5", "outside 0..0.01"),
        ("n_rollers=7", "even count"),
        ("ball_radius_scale=101", "a factor"),
        ("wheel_zenith_offset=0.5", "is it in degrees"),
        ("wheel_azimuth_offset_1=30", "is it in degrees"),
        ("floor_contact_dmin=1.5", r"in \(0, 1\)"),
        ("floor_contact_timeconst=0", "positive"),
        ("wheel_rolling_friction=2", "is it in mm"),
        ("torso_inertia_ixy=50", "is it g m"),
        ("arm_offset_y=30", "is it in mm"),
        ("integrator=", "expected NAME=VALUE"),
    ],
)
def test_bad_structural_values_are_one_line(item, msg):
    with pytest.raises(TwinEffectError, match=msg) as err:
        parse_effects([item])
    assert "\n" not in str(err.value)


def test_an_inertia_tensor_no_rigid_body_has_is_refused_when_built():
    e = parse_effects(["torso_inertia_ixy=0.05"])  # the slender torso (0.66, 0.63, 0.045) cannot take it
    with pytest.raises(TwinEffectError, match="triangle inequality"):
        twin_model(effects=e)
