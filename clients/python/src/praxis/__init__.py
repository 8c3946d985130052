"""Praxis from Python: drive training runs of a Praxis coordinator over gRPC, and read the
datasets and run folders Praxis writes.

>>> import praxis
>>> client = praxis.Client("127.0.0.1:50051")
>>> run = client.start_run(task="slippery_push", algo="dsr", variant="downstream", epochs=50)
>>> for epoch in run.watch(progress=True):
...     pass
>>> run.metrics().plot(x="total_env_steps", y="success_rate")
"""

from praxis.client import ENDED, Client, Run, RunStatus, epoch_record
from praxis.errors import PraxisError
from praxis.files import Dataset, RunRecord, read_dataset, read_metrics, read_run
from praxis.settings import run_spec

__all__ = [
    "ENDED",
    "Client",
    "Dataset",
    "PraxisError",
    "Run",
    "RunRecord",
    "RunStatus",
    "epoch_record",
    "read_dataset",
    "read_metrics",
    "read_run",
    "run_spec",
]
__version__ = "0.1.0"
