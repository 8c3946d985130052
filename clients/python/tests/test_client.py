"""The Python client against a real `praxis serve`: runs started, watched to their end,
scaled, snapshotted, evaluated and stopped; metrics as a DataFrame; refusals as PraxisError."""

from __future__ import annotations

import time

import pandas as pd
import pytest

import praxis

# reach/ppo is the quickest run Praxis has: a few seconds for three epochs.
QUICK = dict(task="reach", algo="ppo", actors=1, steps_per_epoch=512)


def poll(what, condition, timeout=120.0):
    """Polls `condition` every 50 ms until it returns a true value, and returns that."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(0.05)


@pytest.fixture
def client(server):
    with praxis.Client(server.address) as client:
        yield client


def test_a_run_is_watched_to_its_end_and_its_metrics_are_a_typed_dataframe(client):
    run = client.start_run(epochs=3, seed=7, **QUICK)
    epochs = [record["epoch"] for record in run.watch(progress=True)]
    assert epochs == [1, 2, 3]
    status = run.wait(timeout=60)
    assert status.state == "completed" and status.epoch == 3 and status.last_epoch["epoch"] == 3

    metrics = run.metrics()
    assert isinstance(metrics, pd.DataFrame)
    assert list(metrics["epoch"]) == [1, 2, 3]
    assert str(metrics["epoch"].dtype) == "Int64" and metrics["success_rate"].dtype == "float64"
    assert metrics["success_rate"].between(0, 1).all()
    assert list(metrics["total_env_steps"]) == [512, 1024, 1536]
    assert "charts/sps" in metrics.columns

    # GetMetrics pages by epoch and bounds a page.
    from praxis.v1 import control_pb2 as pb

    first = client._call("GetMetrics", pb.GetMetricsRequest(run_id=run.run_id, max_rows=2))
    assert [row.values[0] for row in first.rows] == [1, 2] and first.more
    rest = client._call("GetMetrics", pb.GetMetricsRequest(run_id=run.run_id, after_epoch=2))
    assert [row.values[0] for row in rest.rows] == [3] and not rest.more
    with pytest.raises(praxis.PraxisError) as too_many:
        client._call("GetMetrics", pb.GetMetricsRequest(run_id=run.run_id, max_rows=5000))
    assert too_many.value.code == "INVALID_ARGUMENT" and too_many.value.field == "max_rows"

    from_folder = run.metrics(source="folder")
    pd.testing.assert_frame_equal(metrics, from_folder[metrics.columns])

    record = praxis.read_run(status.run_dir)
    assert record.config["task"] == "reach" and record.config["epochs"] == 3 and record.config["seed"] == 7
    assert len(record.metrics) == 3 and record.checkpoints
    assert run.run_id in {r.run_id for r in client.runs()}
    assert client.run(run.run_id).status().state == "completed"


def test_a_long_run_is_scaled_snapshotted_evaluated_and_stopped(client):
    run = client.start_run(epochs=100000, **QUICK)
    try:
        poll("the first epoch", lambda: run.status().epoch >= 1)
        run.scale(2)
        alive_actors = lambda: [p for p in run.status().raw.processes if p.role == "actor" and p.alive]
        poll("two live actors", lambda: len(alive_actors()) == 2)
        before = run.status().epoch
        poll("an epoch with two actors", lambda: run.status().epoch > before + 1)

        snapshot = run.checkpoint("from-python")
        assert snapshot["epoch"] >= 1 and snapshot["path"].endswith("from-python")

        result = run.evaluate(episodes=3)
        assert result["episodes"] == 3 and 0.0 <= result["success_rate"] <= 1.0 and result["variant"] == "source"
    finally:
        stopped = run.stop()
    assert stopped.state == "stopped"
    assert not [p for p in stopped.raw.processes if p.alive]


def test_a_bad_setting_raises_praxis_error_naming_the_field(client):
    with pytest.raises(praxis.PraxisError) as refused:
        client.start_run(task="reach", ppo={"clip": 5.0})
    assert refused.value.code == "INVALID_ARGUMENT" and refused.value.field == "ppo.clip", refused.value
    with pytest.raises(praxis.PraxisError) as dotted:
        client.start_run(task="reach", **{"ppo.clip": 5.0})
    assert dotted.value.field == "ppo.clip"
    with pytest.raises(praxis.PraxisError) as unknown:
        client.start_run(task="reach", ppo={"clipp": 0.1})
    assert unknown.value.code == "INVALID_ARGUMENT" and unknown.value.field == "ppo.clipp", unknown.value
    with pytest.raises(praxis.PraxisError) as missing:
        client.run("no-such-run")
    assert missing.value.code == "NOT_FOUND" and missing.value.field == "run_id"


def test_a_wrong_token_is_refused_and_the_right_one_served(token_server):
    with praxis.Client(token_server.address, token="a-wrong-token") as wrong:
        with pytest.raises(praxis.PraxisError) as refused:
            wrong.runs()
    assert refused.value.code == "UNAUTHENTICATED", refused.value
    with praxis.Client(token_server.address) as none:
        with pytest.raises(praxis.PraxisError) as anonymous:
            none.runs()
    assert anonymous.value.code == "UNAUTHENTICATED"
    with praxis.Client(token_server.address, token_file=token_server.token_file) as right:
        assert right.runs() == []
        assert right.hosts() == []


def test_tls_is_used_exactly_when_the_server_speaks_it(server, tls_server):
    with praxis.Client(server.address) as plaintext:
        assert plaintext.tls is False
    with praxis.Client(tls_server.address, ca_file=tls_server.ca) as verified:
        assert verified.tls is True and verified.runs() == []
    with praxis.Client(tls_server.address, tls=False, timeout=10) as forced:
        with pytest.raises(praxis.PraxisError) as refused:
            forced.runs()
    assert refused.value.code in ("UNAVAILABLE", "INTERNAL"), refused.value
