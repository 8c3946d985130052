"""One Praxis env as a ``gymnasium.Env``."""

from __future__ import annotations

import json
from typing import Any

import gymnasium
import numpy as np

from . import _native

# End codes of ``_native``: why a step ended its episode.
END_NONE, END_SUCCESS, END_FAILURE, END_FINISHED, END_TIME_LIMIT = 0, 1, 2, 3, 4


def spaces(task: str) -> tuple[gymnasium.spaces.Box, gymnasium.spaces.Box, dict]:
    """The observation and action spaces of ``task`` and its registry row."""
    rows = {row["name"]: row for row in json.loads(_native.tasks())}
    if task not in rows:
        raise ValueError(f"task = {task!r}: not a task; one of {', '.join(rows)}")
    row = rows[task]
    observation = gymnasium.spaces.Box(-np.inf, np.inf, (row["obs_dim"],), np.float32)
    action = gymnasium.spaces.Box(-1.0, 1.0, (row["act_dim"],), np.float32)
    return observation, action, row


def env_json(env: dict[str, Any] | None) -> str:
    """A run spec's ``[env]`` keys as the JSON the Rust side validates."""
    if env is None:
        return "{}"
    if not isinstance(env, dict):
        raise ValueError(f"env = {env!r}: a dict of [env] keys")
    return json.dumps(env)


class PraxisEnv(gymnasium.Env):
    """A Praxis task (``task``, ``variant``, the ``[env]`` overrides ``env``).

    Success terminates the episode, as does a fall or the last object collected; the
    task's time limit truncates it. ``info["is_success"]`` is 1.0 on a step that succeeded,
    else 0.0 (gymnasium-robotics' convention). Actions outside [-1, 1] are clipped by the
    task, as Praxis's actors' are.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, task: str, variant: str = "source", env: dict[str, Any] | None = None, render_mode: str | None = None):
        self.observation_space, self.action_space, self._row = spaces(task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}: one of {self.metadata['render_modes']}")
        if render_mode is not None and not self._row["drawn"]:
            raise ValueError(f"render_mode = {render_mode!r}: Praxis's renderer does not draw task {task}")
        self.task, self.variant, self.render_mode = task, variant, render_mode
        self._env = _native.Env(task, variant, env_json(env))
        self._seeded = False
        self._obs = np.zeros(self._row["obs_dim"], np.float32)
        self._action = np.zeros(self._row["act_dim"], np.float32)
        step_s = self._env.step_s
        if render_mode is not None and step_s is None:
            raise ValueError(f"render_mode = {render_mode!r}: an env with env.action_repeat is not drawn")
        if step_s:
            self.metadata = {**self.metadata, "render_fps": round(1.0 / step_s)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None and not 0 <= seed < 2**64:
            raise ValueError(f"seed = {seed}: from 0 to 2**64 - 1")
        if options:
            raise ValueError(f"options = {options!r}: PraxisEnv takes none")
        super().reset(seed=seed)
        if seed is None and not self._seeded:
            # The first episode without a seed: one from the OS's entropy (Gymnasium's
            # np_random), so unseeded envs differ; later ones continue the env's stream.
            seed = int(self.np_random.integers(0, 2**63))
        self._seeded = True
        self._env.reset(self._obs, seed)
        return self._obs.copy(), {}

    def step(self, action):
        np.copyto(self._action, np.asarray(action, dtype=np.float32).reshape(self._action.shape))
        reward, end = self._env.step(self._action, self._obs)
        terminated = end in (END_SUCCESS, END_FAILURE, END_FINISHED)
        truncated = end == END_TIME_LIMIT
        return self._obs.copy(), float(reward), terminated, truncated, {"is_success": float(end == END_SUCCESS)}

    def render(self):
        if self.render_mode is None:
            return None
        height, width, pixels = self._env.render()
        return np.frombuffer(pixels, np.uint8).reshape(height, width, 3).copy()


class PraxisUndrawnEnv(PraxisEnv):
    """A task Praxis's renderer does not draw (reach, which is kinematic): no render modes."""

    metadata = {"render_modes": [], "render_fps": 25}
