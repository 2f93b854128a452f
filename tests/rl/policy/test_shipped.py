"""The shipped policies in data/policies load with this release's code and balance the robot they were made for."""

from __future__ import annotations

from pathlib import Path

import mujoco
import pytest

from rl.benchmark.trials import make_trials, run_trial
from rl.policy.loading import controller_factory, load_policy

POLICIES = Path(__file__).resolve().parents[3] / "data" / "policies"
SHIPPED = sorted(p.parent for p in POLICIES.rglob("policy.zip"))


def test_every_policy_directory_is_found():
    names = {str(p.relative_to(POLICIES)) for p in SHIPPED}
    assert {"velocity", "station", "velocity/warm_start", "station/warm_start"} <= names, names


@pytest.mark.parametrize("path", SHIPPED, ids=[str(p.relative_to(POLICIES)) for p in SHIPPED])
def test_a_shipped_policy_loads(path):
    task = "velocity" if any("velocity" in part for part in path.relative_to(POLICIES).parts) else "station"
    policy = load_policy(path, task)
    assert policy.config["task"] == task and policy.layers[0][0].shape[0] == 64  # the 64-64 tanh actor


@pytest.mark.parametrize("task", ["velocity", "station"])
def test_the_shipped_policy_balances_its_evaluation_model(task):
    model_path = POLICIES / task / "eval_model.xml"
    m = mujoco.MjModel.from_xml_path(str(model_path))
    spec = make_trials(task, 1, 1, 0, m)[0]
    result = run_trial(m, spec, controller_factory(POLICIES / task, task, m)(m))
    assert result.success and result.steps == spec.horizon


def test_the_transfer_policy_was_trained_on_the_model_its_diagnosis_wrote(record_property):
    """data/policies/transfer/latency_velocity: its model is the one named (sha256) in its config, with the
    wheel delay its bundled diagnosis found, and it balances a twin with that latency."""
    import json

    from model_gen import names as N
    from rl.twin import parse_effects, twin_benchmark_spec
    from sysid.provenance import sha256_file

    path = POLICIES / "transfer" / "latency_velocity"
    cfg = json.loads((path / "config.json").read_text())
    assert sha256_file(path / "eval_model.xml") == cfg["provenance"]["eval_model"]["sha256"]
    found = json.loads((path / "diagnosis.json").read_text())["findings"][0]
    assert found["effect"] == "actuation_latency" and cfg["transfer"]["twin_effects"] == ["latency=0.025"]
    m = mujoco.MjModel.from_xml_path(str(path / "eval_model.xml"))
    aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, N.wheel_actuator(0))
    delay_error = abs(m.actuator_delay[aid] / found["params"]["delay"] - 1.0)
    record_property("written_delay_rel_error", delay_error)
    print(f"written delay relative error {delay_error:.3g}")
    assert delay_error < 1.3e-6  # the MJCF's printed digits: measured 3.3e-7 (2026-12-25); 4x (was 1e-5)
    twin = twin_benchmark_spec(None, parse_effects(cfg["transfer"]["twin_effects"])).compile()
    spec = make_trials("velocity", 1, 1, 0, twin)[0]
    result = run_trial(twin, spec, controller_factory(path, "velocity", twin)(twin))
    assert result.success and result.steps == spec.horizon
