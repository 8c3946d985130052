"""Running a policy `praxis export` wrote, with onnxruntime (the ``[onnx]`` extra)."""

from __future__ import annotations

import numpy as np


class OnnxPolicy:
    """An exported Praxis policy. ``act(obs)`` is its deterministic action (what
    ``praxis evaluate`` plays) for one raw observation or a batch of them; ``sample``
    draws from its Gaussian. ``metadata`` holds the model's ``praxis.*`` entries (task,
    run, epoch, layouts); ``reset()`` starts an episode."""

    def __init__(self, path: str):
        try:
            import onnxruntime
        except ImportError as e:  # the extra is optional: say what to install
            raise ImportError("praxis_envs.load_policy needs onnxruntime: pip install './clients/envs[onnx]'") from e
        self.session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        meta = self.session.get_modelmeta().custom_metadata_map
        self.metadata = {k.removeprefix("praxis."): v for k, v in meta.items() if k.startswith("praxis.")}
        if self.metadata.get("kind") != "flat":
            raise ValueError(f"{path}: kind = {self.metadata.get('kind')!r}: not a Praxis export this version runs")
        self.obs_dim, self.act_dim = int(self.metadata["obs_dim"]), int(self.metadata["act_dim"])

    def reset(self) -> None:
        """Starts an episode (a flat policy keeps no state between steps)."""

    def _run(self, obs):
        obs = np.asarray(obs, dtype=np.float32)
        single = obs.ndim == 1
        batch = obs.reshape(-1, self.obs_dim)
        mean, log_std = self.session.run(None, {"obs": batch})
        return (mean[0] if single else mean), log_std

    def act(self, obs) -> np.ndarray:
        """The deterministic action: the Gaussian's mean."""
        return self._run(obs)[0]

    def sample(self, obs, rng: np.random.Generator) -> np.ndarray:
        """An action drawn from N(mean, exp(log_std)^2)."""
        mean, log_std = self._run(obs)
        return mean + np.exp(log_std) * rng.standard_normal(mean.shape).astype(np.float32)


def load_policy(path: str) -> OnnxPolicy:
    """The policy of a model ``praxis export RUN_DIR --onnx PATH`` wrote."""
    return OnnxPolicy(path)
