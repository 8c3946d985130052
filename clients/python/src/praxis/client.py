"""The Praxis gRPC client: a :class:`Client` of one coordinator and the :class:`Run` s on it."""

from __future__ import annotations

import os
import socket
import ssl
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Union

import grpc

from praxis.errors import PraxisError
from praxis.settings import run_spec
from praxis.v1 import control_pb2 as pb
from praxis.v1 import control_pb2_grpc as rpc

_STATES = {
    pb.RUN_STATE_UNSPECIFIED: "unspecified",
    pb.RUN_STATE_RUNNING: "running",
    pb.RUN_STATE_COMPLETED: "completed",
    pb.RUN_STATE_STOPPED: "stopped",
    pb.RUN_STATE_FAILED: "failed",
}
#: The states a run ends in.
ENDED = ("completed", "stopped", "failed")


def epoch_record(metrics: pb.EpochMetrics) -> Dict[str, Any]:
    """An epoch's metrics as a flat dict: the fixed fields, then every scalar by its name."""
    record: Dict[str, Any] = {
        "epoch": metrics.epoch,
        "policy_version": metrics.policy_version,
        "env_steps": metrics.env_steps,
        "actor_reported_steps": metrics.actor_reported_steps,
        "total_env_steps": metrics.total_env_steps,
        "segments_accepted": metrics.segments_accepted,
        "rejected_stale": metrics.rejected_stale,
        "rejected_malformed": metrics.rejected_malformed,
        "episodes": metrics.episodes,
        "success_rate": metrics.success_rate,
        "episodic_return": metrics.episodic_return,
        "episode_length": metrics.episode_length,
    }
    record.update(sorted(metrics.scalars.items()))
    return record


@dataclass
class RunStatus:
    """Where a run stands: its state (``"running"``, ``"completed"``, ``"stopped"``,
    ``"failed"``), epochs done of the total, its folder on the server, its events, the
    last epoch's metrics, why it failed, and the message as the server sent it (``raw``)."""

    run_id: str
    state: str
    epoch: int
    epochs_total: int
    run_dir: str
    error: str
    events: List[str] = field(repr=False)
    last_epoch: Optional[Dict[str, Any]] = field(repr=False)
    raw: pb.RunStatus = field(repr=False)

    @property
    def ended(self) -> bool:
        return self.state in ENDED

    @classmethod
    def of(cls, status: pb.RunStatus) -> "RunStatus":
        return cls(
            run_id=status.run_id,
            state=_STATES.get(status.state, "unspecified"),
            epoch=status.epoch,
            epochs_total=status.epochs_total,
            run_dir=status.run_dir,
            error=status.error,
            events=list(status.events),
            last_epoch=epoch_record(status.last_epoch) if status.HasField("last_epoch") else None,
            raw=status,
        )


def _speaks_tls(address: str, timeout: float) -> bool:
    """Whether the server at ``host:port`` answers a TLS handshake (certificate unchecked:
    this only asks which protocol it speaks; the channel then verifies it)."""
    host, _, port = address.rpartition(":")
    host = host.strip("[]")
    context = ssl.create_default_context()
    context.check_hostname = False
    context.verify_mode = ssl.CERT_NONE
    context.set_alpn_protocols(["h2"])
    try:
        with socket.create_connection((host, int(port)), timeout=timeout) as raw:
            with context.wrap_socket(raw, server_hostname=host or None):
                return True
    except (ssl.SSLError, OSError, ValueError):
        return False


class Client:
    """A connection to one Praxis coordinator (``praxis serve``).

    Args:
        address: ``host:port`` of the server.
        token: the bearer token; default: read from ``token_file``, else ``$PRAXIS_TOKEN``.
        token_file: a file holding the token (as ``praxis serve --token-file``).
        tls: ``True``, ``False``, or ``None`` to use TLS exactly when the server speaks it.
        ca_file: the CA (PEM) to verify the server's certificate with; default
            ``$PRAXIS_TLS_CA``, else the system's roots.
        timeout: seconds each unary call may take.
    """

    def __init__(
        self,
        address: str = "127.0.0.1:50051",
        token: Optional[str] = None,
        token_file: Union[str, Path, None] = None,
        tls: Optional[bool] = None,
        ca_file: Union[str, Path, None] = None,
        timeout: float = 60.0,
    ):
        if token is None and token_file is not None:
            token = Path(token_file).read_text().strip()
        if token is None:
            token = os.environ.get("PRAXIS_TOKEN") or None
        self.address = address
        self.timeout = timeout
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        ca_file = ca_file if ca_file is not None else os.environ.get("PRAXIS_TLS_CA") or None
        if tls is None:
            tls = _speaks_tls(address, timeout=min(timeout, 5.0))
        self.tls = tls
        # Praxis's messages are small but for a Welcome of a skills file; match the server.
        options = [("grpc.max_receive_message_length", 64 << 20)]
        if tls:
            roots = Path(ca_file).read_bytes() if ca_file else None
            self._channel = grpc.secure_channel(address, grpc.ssl_channel_credentials(root_certificates=roots), options)
        else:
            self._channel = grpc.insecure_channel(address, options)
        self._stub = rpc.ControlStub(self._channel)

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *_: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Client({self.address!r}, tls={self.tls})"

    def _call(self, method: str, request: Any, timeout: Optional[float] = None) -> Any:
        try:
            return getattr(self._stub, method)(request, timeout=timeout or self.timeout, metadata=self._metadata)
        except grpc.RpcError as error:
            raise PraxisError.from_rpc(error) from None

    def _stream(self, method: str, request: Any) -> Iterator[Any]:
        try:
            yield from getattr(self._stub, method)(request, metadata=self._metadata)
        except grpc.RpcError as error:
            raise PraxisError.from_rpc(error) from None

    def start_run(self, task: str = "", algo: str = "", **settings: Any) -> "Run":
        """Starts a run of ``algo`` on ``task``; every other setting by its spec-file name
        (``epochs=50``, ``variant="downstream"``, ``ppo={"clip": 0.1}``, ``**{"dsr.rnd_c": 0.05}``,
        ``preset="main_job"``). What is left out takes the server's defaults, the same for
        every client: the spec is resolved by the coordinator alone."""
        spec = run_spec(task=task, algo=algo, **settings)
        status = self._call("StartRun", pb.StartRunRequest(spec=spec))
        return Run(self, status.run_id)

    def run(self, run_id: str) -> "Run":
        """The run of this id (raises :class:`PraxisError` ``NOT_FOUND`` when there is none)."""
        self._call("GetRun", pb.GetRunRequest(run_id=run_id))
        return Run(self, run_id)

    def runs(self) -> List["Run"]:
        """Every run the server knows (running and recently finished)."""
        return [Run(self, status.run_id) for status in self._call("ListRuns", pb.ListRunsRequest()).runs]

    def resume(self, run: str, actors: int = 0) -> "Run":
        """Resumes a stopped or failed run from its latest checkpoint: its id or its folder
        inside the server's runs root; ``actors`` = 0 keeps its actor count."""
        status = self._call("ResumeRun", pb.ResumeRunRequest(run_dir=run, actors=actors))
        return Run(self, status.run_id)

    def hosts(self) -> List[Dict[str, Any]]:
        """The actor hosts connected for any run, as dicts of their status fields."""
        from google.protobuf import json_format

        response = self._call("ListHosts", pb.ListHostsRequest())
        return [json_format.MessageToDict(h, preserving_proto_field_name=True) for h in response.hosts]


class Run:
    """One training run on a :class:`Client`'s server."""

    def __init__(self, client: Client, run_id: str):
        self.client = client
        self.run_id = run_id

    def __repr__(self) -> str:
        return f"Run({self.run_id!r})"

    def status(self) -> RunStatus:
        return RunStatus.of(self.client._call("GetRun", pb.GetRunRequest(run_id=self.run_id)))

    def watch(self, progress: bool = False) -> Iterator[Dict[str, Any]]:
        """Each epoch's metrics as it finishes (see :func:`epoch_record`), ending when the run
        ends; with ``progress=True`` a ``tqdm`` bar counts the epochs."""
        bar = None
        if progress:
            from tqdm.auto import tqdm

            status = self.status()
            bar = tqdm(total=status.epochs_total, initial=status.epoch, desc=self.run_id, unit="epoch")
        try:
            for event in self.client._stream("WatchRun", pb.WatchRunRequest(run_id=self.run_id)):
                if event.HasField("epoch"):
                    record = epoch_record(event.epoch)
                    if bar is not None:
                        bar.update(record["epoch"] - bar.n)
                        bar.set_postfix(success=f"{record['success_rate']:.1%}")
                    yield record
                elif event.HasField("state") and _STATES.get(event.state.state) in ENDED:
                    return
        finally:
            if bar is not None:
                bar.close()

    def wait(self, timeout: Optional[float] = None) -> RunStatus:
        """Blocks until the run has ended and returns its final status; ``TimeoutError``
        after ``timeout`` seconds."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            status = self.status()
            if status.ended:
                return status
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"run {self.run_id} still {status.state} after {timeout} s")
            time.sleep(0.2)

    def stop(self) -> RunStatus:
        return RunStatus.of(self.client._call("StopRun", pb.StopRunRequest(run_id=self.run_id)))

    def scale(self, actors: int, host: str = "") -> RunStatus:
        """Sets the run's actor count (of the coordinator's own actors, or of actor host
        ``host``), applied at the next epoch boundary."""
        return RunStatus.of(self.client._call("ScaleActors", pb.ScaleActorsRequest(run_id=self.run_id, actors=actors, host=host)))

    def checkpoint(self, name: str = "") -> Dict[str, Any]:
        """Snapshots the latest checkpoint under ``name``; returns its folder and epoch."""
        response = self.client._call("Checkpoint", pb.CheckpointRequest(run_id=self.run_id, name=name))
        return {"path": response.path, "epoch": response.epoch}

    def evaluate(self, episodes: int = 20, variant: str = "", checkpoint: str = "", seed: int = 0) -> Dict[str, Any]:
        """Runs the policy's means for ``episodes`` episodes (on ``variant``: another
        variant of the run's task is zero-shot transfer) and returns what they measured."""
        request = pb.EvaluateRequest(run_id=self.run_id, episodes=episodes, variant=variant, checkpoint=checkpoint, seed=seed)
        response = self.client._call("Evaluate", request, timeout=max(self.client.timeout, 600.0))
        return {
            "checkpoint": response.checkpoint,
            "epoch": response.epoch,
            "episodes": response.episodes,
            "success_rate": response.success_rate,
            "mean_return": response.mean_return,
            "mean_length": response.mean_length,
            "variant": response.variant,
        }

    def metrics(self, source: str = "grpc"):
        """The run's metrics.csv as a ``pandas.DataFrame`` (one row per epoch, integer
        counters as ``Int64``, the rest ``float64``): read over gRPC (``source="grpc"``), or
        from the run's folder when this machine sees it (``source="folder"``)."""
        from praxis.files import metrics_frame, read_metrics

        if source == "folder":
            return read_metrics(Path(self.status().run_dir) / "metrics.csv")
        if source != "grpc":
            raise ValueError(f"source = {source!r}: 'grpc' or 'folder'")
        columns: List[str] = []
        rows: List[List[float]] = []
        after = 0
        while True:
            page = self.client._call("GetMetrics", pb.GetMetricsRequest(run_id=self.run_id, after_epoch=after, max_rows=1000))
            columns = list(page.columns) or columns
            rows.extend(list(row.values) for row in page.rows)
            if not page.more or not page.rows:
                break
            after = int(page.rows[-1].values[0])
        return metrics_frame(columns, rows)
