"""Reading what Praxis writes without a server, and the checked-in stubs against proto/."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

import praxis
from praxis.v1 import control_pb2, control_pb2_grpc

from conftest import REPO, praxis_bin


def test_read_dataset_returns_the_demonstrations_praxis_demos_wrote(tmp_path):
    subprocess.run(
        [praxis_bin(), "demos", "--dataset", "block", "--episodes", "4", "--workers", "1", "--cache-dir", str(tmp_path)],
        check=True,
        capture_output=True,
        timeout=600,
    )
    [path] = list(tmp_path.glob("datasets/*/demos.safetensors"))
    dataset = praxis.read_dataset(path)
    assert dataset.metadata["dataset"] == "block"
    assert dataset.episodes == 4
    obs, actions = dataset["obs"], dataset["actions"]
    assert obs.ndim == 2 and actions.ndim == 2 and len(obs) == len(actions) > 0
    assert obs.dtype == np.float32 and np.isfinite(obs).all()
    assert int(dataset["episode_ends"][-1]) == len(obs)


def test_the_checked_in_stubs_are_those_proto_generates(tmp_path):
    proto = REPO / "proto"
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", "-I", str(proto), f"--python_out={tmp_path}", f"--grpc_python_out={tmp_path}",
         str(proto / "praxis/v1/control.proto")],
        check=True,
        timeout=120,
    )
    # Loaded in a process of its own: one descriptor pool holds a file name once.
    fresh = subprocess.run(
        [sys.executable, "-c",
         "import importlib.util, sys; spec = importlib.util.spec_from_file_location('fresh', sys.argv[1]); "
         "module = importlib.util.module_from_spec(spec); spec.loader.exec_module(module); print(module.DESCRIPTOR.serialized_pb.hex())",
         str(tmp_path / "praxis/v1/control_pb2.py")],
        check=True,
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout.strip()
    same = fresh == control_pb2.DESCRIPTOR.serialized_pb.hex()
    assert same, "clients/python/src/praxis/v1 is stale: run clients/python/generate.sh"
    for name in control_pb2.DESCRIPTOR.services_by_name["Control"].methods_by_name:
        assert hasattr(control_pb2_grpc.ControlStub, "__init__") and name in open(control_pb2_grpc.__file__).read(), name
