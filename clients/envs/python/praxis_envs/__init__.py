"""Praxis's tasks as Gymnasium environments.

Importing the package registers every task under ``praxis/<Name>-v0``::

    import gymnasium as gym
    import praxis_envs  # noqa: F401  (registers the envs)

    env = gym.make("praxis/SlipperyPush-v0", variant="downstream", env={"table_friction": 0.2})
    envs = gym.make_vec("praxis/SlipperyPush-v0", num_envs=8)  # stepped in Rust threads

The envs are the Rust envs the Praxis actors step (``praxis_envs._native``), so
``reset(seed=s)`` gives Praxis's own episode of episode seed ``s`` bit for bit, and the
``env`` keyword takes a run spec's ``[env]`` keys, validated as a run's are.
"""

from __future__ import annotations

import json

import gymnasium

from . import _native
from .env import PraxisEnv
from .policy import OnnxPolicy, load_policy
from .vector import PraxisVectorEnv

__all__ = ["OnnxPolicy", "PraxisEnv", "PraxisVectorEnv", "env_id", "evaluation_seeds", "load_policy", "tasks"]


def tasks() -> list[dict]:
    """Every Praxis task: name, variants, observation and action sizes, time limit,
    whether it has success, and whether Praxis's renderer draws it."""
    return json.loads(_native.tasks())


def evaluation_seeds(seed: int, episodes: int) -> list[int]:
    """The episode seeds ``praxis evaluate --seed SEED --episodes EPISODES`` plays, in
    order: ``env.reset(seed=s)`` with each gives the same episodes."""
    return [_native.evaluation_seed(seed, episode) for episode in range(episodes)]


def env_id(task: str) -> str:
    """The Gymnasium id of a Praxis task: ``slippery_push`` -> ``praxis/SlipperyPush-v0``."""
    return "praxis/" + "".join(part.capitalize() for part in task.split("_")) + "-v0"


def _register() -> None:
    for task in tasks():
        if env_id(task["name"]) in gymnasium.registry:
            continue
        gymnasium.register(
            id=env_id(task["name"]),
            entry_point="praxis_envs.env:PraxisEnv" if task["drawn"] else "praxis_envs.env:PraxisUndrawnEnv",
            vector_entry_point="praxis_envs.vector:PraxisVectorEnv",
            kwargs={"task": task["name"]},
            # The env ends its own episodes at the task's time limit (truncated), as Praxis
            # does: no TimeLimit wrapper on top.
            max_episode_steps=None,
        )


_register()
