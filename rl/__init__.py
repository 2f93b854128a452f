"""Controllers on the generated robot: LQR, the paper's benchmark, gymnasium environments and PPO.

Subpackages in import order (each may import the ones before it): :mod:`rl.tasks` and
:mod:`rl.randomization` (the tasks, the controller interface, domain randomization),
:mod:`rl.control` (linearization and LQR), :mod:`rl.benchmark` (trials, metrics, evaluation),
:mod:`rl.envs` (gymnasium environments), :mod:`rl.policy` (trained-policy artefacts and
loading), :mod:`rl.training` (PPO and imitation).
"""
