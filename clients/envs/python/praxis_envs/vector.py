"""N Praxis envs of one task as a ``gymnasium.vector.VectorEnv``, stepped in Rust threads."""

from __future__ import annotations

import threading
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from . import _native
from .env import END_FAILURE, END_FINISHED, END_SUCCESS, END_TIME_LIMIT, env_json, spaces


class PraxisVectorEnv(gymnasium.vector.VectorEnv):
    """``num_envs`` envs of ``task`` stepped together by Rust threads with the GIL released
    (``threads``: by default one per 4 envs, up to the cores; at most
    ``_native.MAX_ENVS`` envs). Observations, rewards and flags are written straight into numpy arrays this
    object owns; what a call returns is a copy, so a caller may keep it.

    Envs reset without a seed before any seeded reset take seeds from the OS's entropy.
    Autoreset is Gymnasium's default, next-step: the step after one that ended an episode
    resets that env, ignores its action and returns its first observation with reward 0,
    neither terminated nor truncated, and no ``is_success`` (its ``_is_success`` False). ``reset(seed=s)`` seeds env i with episode seed
    ``s + i`` (Gymnasium's convention), each Praxis's own episode of that seed.
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP, "render_modes": []}

    def __init__(
        self,
        task: str,
        num_envs: int = 1,
        variant: str = "source",
        env: dict[str, Any] | None = None,
        threads: int | None = None,
        render_mode: str | None = None,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode = {render_mode!r}: the vector env does not render; render a PraxisEnv")
        self.single_observation_space, self.single_action_space, row = spaces(task)
        self._envs = _native.VecEnv(task, variant, env_json(env), int(num_envs), threads)
        self.num_envs = self._envs.num_envs
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.task, self.variant, self.render_mode = task, variant, None
        self._obs = np.zeros((self.num_envs, row["obs_dim"]), np.float32)
        self._actions = np.zeros((self.num_envs, row["act_dim"]), np.float32)
        self._rewards = np.zeros(self.num_envs, np.float32)
        self._ends = np.zeros(self.num_envs, np.uint8)
        self._seeded = False
        self._lock = threading.Lock()

    @property
    def threads(self) -> int:
        """The Rust threads that step the envs."""
        return self._envs.threads

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if options:
            raise ValueError(f"options = {options!r}: PraxisVectorEnv takes none (its autoreset is next-step)")
        if seed is None:
            seeds = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: {len(seeds)} seeds for {self.num_envs} envs")
        for s in seeds:
            if s is not None and not 0 <= s < 2**64:
                raise ValueError(f"seed = {s}: from 0 to 2**64 - 1")
        if not self._seeded:
            # Envs never seeded get seeds from the OS's entropy, so they differ from each
            # other and from run to run; later unseeded resets continue each env's stream.
            entropy = np.random.default_rng()
            seeds = [int(entropy.integers(0, 2**63)) if s is None else s for s in seeds]
        self._seeded = True
        with self._lock:
            self._envs.reset(seeds, self._obs)
            return self._obs.copy(), {}

    def step(self, actions):
        with self._lock:
            return self._step(actions)

    def _step(self, actions):
        # Under the lock: the Rust envs read and write this object's arrays with the GIL
        # released, so no other Python thread may touch them meanwhile.
        np.copyto(self._actions, np.asarray(actions, dtype=np.float32).reshape(self._actions.shape))
        self._envs.step(self._actions, self._obs, self._rewards, self._ends)
        ends = self._ends
        terminated = (ends == END_SUCCESS) | (ends == END_FAILURE) | (ends == END_FINISHED)
        truncated = ends == END_TIME_LIMIT
        # A stepped env reports is_success; one reset this step has a reset's empty info,
        # as Gymnasium's own vector envs merge them (the key absent when no env has it).
        stepped = ends != _native.AUTORESET
        infos = {}
        if stepped.any():
            infos = {"is_success": np.where(stepped, (ends == END_SUCCESS).astype(np.float64), 0.0), "_is_success": stepped}
        return self._obs.copy(), self._rewards.astype(np.float64), terminated, truncated, infos
