"""One resolution of a spec for every client: the same spec through `praxis train` (its
in-process coordinator), a raw gRPC StartRun and this client writes the same config.toml,
byte for byte but for the run's own id, folder, instance tag and skills path."""

from __future__ import annotations

import os
import re
import subprocess
from pathlib import Path

import grpc
import pytest

import praxis
from praxis.v1 import control_pb2 as pb
from praxis.v1 import control_pb2_grpc

from conftest import REPO, Server, praxis_bin

# Small and quick: one epoch of 256 env steps on one actor.
SMALL = dict(actors=1, envs_per_actor=8, epochs=1, steps_per_epoch=256, seed=3, learner_threads=1)


def skills_cache() -> Path:
    """Where the Rust tests make their skills (target/tmp/praxis-cache): pretraining here
    with their arguments finds their files."""
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    cache = target / "tmp" / "praxis-cache"
    cache.mkdir(parents=True, exist_ok=True)
    return cache


def pretrain(*extra: str) -> Path:
    out = subprocess.run(
        [praxis_bin(), "pretrain", "--dataset", "block", "--episodes", "600", *extra, "--cache-dir", str(skills_cache())],
        capture_output=True, text=True, timeout=3600, check=True,
    ).stdout
    line = next(l for l in out.splitlines() if l.startswith(("skills: ", "cached skills: ")))
    return Path(line.split("skills: ", 1)[1].split(" (")[0])


@pytest.fixture(scope="module")
def skills():
    return {"block": pretrain(), "multires": pretrain("--horizons", "5,10,20", "--steps", "1000")}


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    server = Server(tmp_path_factory.mktemp("serve-resolution"), skills_root=skills_cache())
    yield server
    server.close()


# name: (CLI flags, the same spec as a client's settings); the skills file by its kind.
SPECS = {
    "main_job": ([], dict(preset="main_job"), "block"),
    "hippo_adapting": (["--task", "slippery_push", "--algo", "hippo", "--set", "hippo.latents=0"],
                       dict(task="slippery_push", algo="hippo", hippo={"latents": 0}), "block"),
    "multires_dsr": (["--task", "table_cleanup", "--algo", "multires_dsr"], dict(task="table_cleanup", algo="multires_dsr"), "multires"),
    "dapg": (["--task", "slippery_push", "--algo", "dapg"], dict(task="slippery_push", algo="dapg"), "block"),
    "reach_ppo": (["--task", "reach", "--algo", "ppo"], dict(task="reach", algo="ppo"), None),
}

OWN = re.compile(r'^(run_id|run_dir|instance|skills) = .*$', re.MULTILINE)


def comparable(run_dir: Path) -> str:
    """config.toml without the lines that are the run's own."""
    return OWN.sub(r"\1 = <own>", (run_dir / "config.toml").read_text())


def cli_flags(small: dict) -> list[str]:
    flags = []
    for key, value in small.items():
        flags += [f"--{key.replace('_', '-')}", str(value)]
    return flags


def stop_when_started(client: praxis.Client, run_id: str) -> Path:
    run = client.run(run_id)
    run.stop()
    return Path(run.status().run_dir)


@pytest.mark.parametrize("name", SPECS)
def test_the_same_spec_writes_the_same_config_through_the_cli_grpc_and_this_client(name, skills, served, tmp_path):
    flags, settings, kind = SPECS[name]
    path = skills[kind] if kind else None
    skill_settings = dict(skills=str(path)) if path else {}
    # The CLI, with its in-process coordinator.
    cli_dir = tmp_path / f"cli-{name}"
    command = [praxis_bin(), "train", *flags, *cli_flags(SMALL), "--run-dir", str(cli_dir)]
    if path:
        command += ["--skills", str(path)]
    trained = subprocess.run(command, capture_output=True, text=True, timeout=900, cwd=tmp_path)
    assert trained.returncode == 0 and (cli_dir / "config.toml").is_file(), f"praxis train failed:\n{trained.stdout}\n{trained.stderr}"
    # A raw gRPC StartRun of the same spec.
    spec = praxis.run_spec(**settings, **SMALL, **skill_settings, run_id=f"grpc-{name.replace('_', '-')}")
    with grpc.insecure_channel(served.address) as channel:
        status = control_pb2_grpc.ControlStub(channel).StartRun(pb.StartRunRequest(spec=spec), timeout=60)
    with praxis.Client(served.address) as client:
        grpc_dir = stop_when_started(client, status.run_id)
        # This client.
        run = client.start_run(**settings, **SMALL, **skill_settings, run_id=f"python-{name.replace('_', '-')}")
        python_dir = stop_when_started(client, run.run_id)
    cli, raw, python = comparable(cli_dir), comparable(grpc_dir), comparable(python_dir)
    assert cli == raw, f"{name}: the CLI's config.toml differs from a gRPC StartRun's:\n{cli}\n---\n{raw}"
    assert raw == python, f"{name}: the Python client's config.toml differs from a gRPC StartRun's:\n{raw}\n---\n{python}"
    assert f'algo = "{settings.get("algo", "dsr")}"' in cli
