"""The controllers ``ballbot eval --controller`` names, as benchmark controller factories.

A model-designed controller (:data:`MODEL_CONTROLLERS`: the fixed-gain LQR, the memoryless LQR teacher, the
torque-limited MPC) is designed on the design model; any other name is a trained policy's file. Also the model
whose masses give a controller's x_COM (``--known-model``). Errors are one line (:class:`BallbotError`).
"""

from __future__ import annotations

import importlib.util
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tribology.errors import BallbotError

MODEL_CONTROLLERS = ("lqr", "lqr-teacher", "mpc")  # controllers designed on the model rather than loaded


def load_model(path: Path, option: str) -> Any:
    """The compiled MJCF at ``path`` (a ``mujoco.MjModel``); a one-line BallbotError naming ``option`` when MuJoCo
    cannot load it."""
    import mujoco

    try:
        return mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise BallbotError(f"{option} {path}: not a MuJoCo model ({str(exc).splitlines()[0]})") from None


def policy_factory(path: Path, task: str, model: Any) -> Callable:
    """Controller factory for a trained policy (needs the ``rl`` extra: gymnasium, stable-baselines3, torch)."""
    if importlib.util.find_spec("stable_baselines3") is None:
        raise BallbotError("policy evaluation needs the RL extra: pip install -e '.[rl]'")
    from rl.policy.loading import controller_factory

    return controller_factory(path, task, model)


def choose_controller(
    controller: str, task: str, q: str | None, r: str | None, model: Any, design: Any, design_path: Path
) -> tuple[Callable, str, str]:
    """(factory, name, the paper's rows it compares with: "lqr" or "rl") of ``controller``: a model-designed one
    on ``design`` (the compiled model at ``design_path``; ``q``, ``r`` the LQR weights), or the policy file
    ``controller`` on ``model``."""
    from rl.benchmark.evaluate import lqr_factory

    if controller == "lqr":
        return lqr_factory(design, q, r, design_path), "lqr", "lqr"
    if controller == "lqr-teacher":
        from rl.benchmark.evaluate import teacher_factory

        return teacher_factory(design, task, q, r, design_path), "lqr-teacher", "lqr"
    if controller == "mpc":
        from rl.benchmark.evaluate import mpc_factory

        if task != "velocity":
            raise BallbotError("--controller mpc is a velocity-tracking controller (--task velocity)")
        return mpc_factory(design, task, design_path), "mpc", "rl"
    return policy_factory(Path(controller), task, model), Path(controller).name, "rl"


def known_model_path(known_model: str | None, controller: str, model_path: Path, design_path: Path, model: Any) -> Path:
    """The model whose masses give the controller's x_COM: ``known_model`` if given, else the design model of a
    model-designed controller, else the policy's training model (or ``model_path``); checked to load and to have
    the simulated robot's (``model``'s) joints."""
    from rl.benchmark.trials import KnownCom

    if known_model is not None:
        path = Path(known_model)
        if not path.is_file():
            raise BallbotError(f"--known-model {path}: no such file")
    elif controller in MODEL_CONTROLLERS:
        path = design_path
    else:
        from rl.policy.loading import policy_model_path

        path = policy_model_path(controller) or model_path
    if path != model_path:
        KnownCom(load_model(path, "--known-model"), model)
    return path
