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
    task = "velocity" if "velocity" in path.parts else "station"
    policy = load_policy(path, task)
    assert policy.config["task"] == task and policy.layers[0][0].shape[0] == 64  # the 64-64 tanh actor


@pytest.mark.parametrize("task", ["velocity", "station"])
def test_the_shipped_policy_balances_its_evaluation_model(task):
    model_path = POLICIES / task / "eval_model.xml"
    m = mujoco.MjModel.from_xml_path(str(model_path))
    spec = make_trials(task, 1, 1, 0, m)[0]
    result = run_trial(m, spec, controller_factory(POLICIES / task, task, m)(m))
    assert result.success and result.steps == spec.horizon
