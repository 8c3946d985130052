"""What Praxis leaves on disk, read without a server: demonstration datasets and run folders."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Sequence, Union

import numpy as np

#: metrics.csv's integer counters; every other column is a float.
INTEGER_COLUMNS = (
    "epoch",
    "policy_version",
    "total_env_steps",
    "env_steps",
    "actor_reported_steps",
    "segments_accepted",
    "rejected_stale",
    "rejected_malformed",
    "episodes",
)


def metrics_frame(columns: Sequence[str], rows: Sequence[Sequence[float]]):
    """A DataFrame of metrics rows, typed as :func:`read_metrics` types them."""
    import pandas as pd

    frame = pd.DataFrame(np.asarray(rows, dtype=np.float64).reshape(len(rows), len(columns)), columns=list(columns))
    return _typed(frame)


def _typed(frame):
    for column in INTEGER_COLUMNS:
        if column in frame.columns:
            frame[column] = frame[column].round().astype("Int64")
    return frame


def read_metrics(path: Union[str, Path]):
    """A run's metrics.csv as a DataFrame: one row per epoch, the counters ``Int64``, the
    rest ``float64`` (an empty cell, a scalar that epoch did not have, is NaN). A last line
    without its newline was cut short by a killed learner and is left out, as Praxis does."""
    import io

    import pandas as pd

    text = Path(path).read_text()
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    frame = pd.read_csv(io.StringIO(text), dtype=np.float64)
    return _typed(frame)


@dataclass
class Dataset:
    """A demonstration dataset of ``praxis demos`` (safetensors): its tensors as numpy arrays
    (``obs`` [steps, obs_dim], ``actions`` [steps, act_dim], ``episode_ends``, ``success``,
    ``task_id``, ``seed``) and its metadata (``dataset``, ``format``)."""

    tensors: Dict[str, np.ndarray]
    metadata: Dict[str, str] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.tensors[name]

    def keys(self):
        return self.tensors.keys()

    @property
    def episodes(self) -> int:
        return int(len(self.tensors["episode_ends"])) if "episode_ends" in self.tensors else 0


def read_dataset(path: Union[str, Path]) -> Dataset:
    """Reads a dataset file of ``praxis demos`` (``.praxis-cache/datasets/<name>/demos.safetensors``)."""
    from safetensors import safe_open

    tensors = {}
    with safe_open(str(path), framework="np") as handle:
        metadata = dict(handle.metadata() or {})
        for name in handle.keys():
            tensors[name] = handle.get_tensor(name)
    return Dataset(tensors=tensors, metadata=metadata)


@dataclass
class RunRecord:
    """A run folder read from disk: its resolved configuration (config.toml) and metrics."""

    run_dir: Path
    config: Dict[str, Any]
    metrics: Any
    checkpoints: List[str]


def read_run(run_dir: Union[str, Path]) -> RunRecord:
    """Reads a run folder (``runs/<run-id>``) without a server: ``config.toml`` as a dict,
    ``metrics.csv`` as a DataFrame (empty before the first epoch) and the checkpoint names."""
    run_dir = Path(run_dir)
    config_path = run_dir / "config.toml"
    if not config_path.is_file():
        raise FileNotFoundError(f"{run_dir}: no config.toml, so not a Praxis run folder")
    config = tomllib.loads(config_path.read_text())
    metrics_path = run_dir / "metrics.csv"
    if metrics_path.is_file():
        metrics = read_metrics(metrics_path)
    else:
        import pandas as pd

        metrics = pd.DataFrame()
    checkpoints_dir = run_dir / "checkpoints"
    checkpoints = sorted(p.name for p in checkpoints_dir.iterdir() if p.is_dir()) if checkpoints_dir.is_dir() else []
    return RunRecord(run_dir=run_dir, config=config, metrics=metrics, checkpoints=checkpoints)
