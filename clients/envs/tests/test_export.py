"""`praxis export`'s ONNX models against onnx's checker, Praxis's own inference (the
export's probe) and `praxis evaluate`, through praxis_envs.load_policy."""

from __future__ import annotations

import json
import subprocess

import gymnasium as gym
import numpy as np
import onnx
import pytest
from safetensors.numpy import load_file

import praxis_envs
from test_envs import praxis_cli


@pytest.fixture(scope="module")
def flat_run(tmp_path_factory):
    """A short flat-PPO run of reach, part-way to solving it (success neither 0 nor 1)."""
    run = tmp_path_factory.mktemp("export") / "run"
    cli = praxis_cli()
    subprocess.run(
        [cli, "train", "--task", "reach", "--algo", "ppo", "--epochs", "2", "--steps-per-epoch", "1024", "--actors", "1",
         "--seed", "3", "--run-dir", run],
        check=True,
        capture_output=True,
    )
    model = run.parent / "reach.onnx"
    subprocess.run([cli, "export", run, "--onnx", model, "--probe", "1000"], check=True, capture_output=True)
    return cli, run, model


def test_the_checker_accepts_the_model_and_its_metadata_names_the_run(flat_run):
    _, run, model = flat_run
    proto = onnx.load(model)
    onnx.checker.check_model(proto, full_check=True)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["praxis.kind"] == "flat" and meta["praxis.task"] == "reach"
    assert (meta["praxis.obs_dim"], meta["praxis.act_dim"]) == ("12", "4")
    assert [o.name for o in proto.graph.output] == ["action_mean", "action_log_std"]


def test_onnxruntime_acts_as_praxis_does_on_a_thousand_observations(flat_run):
    _, _, model = flat_run
    probe = load_file(model.with_name("reach.probe.safetensors"))
    assert probe["obs"].shape == (1000, 12)
    policy = praxis_envs.load_policy(model)
    actions = policy.act(probe["obs"])
    assert np.abs(actions - probe["actions"]).max() < 1e-5
    assert np.allclose(policy.act(probe["obs"][0]), actions[0]), "one observation as a batch of one"


def test_load_policy_in_the_gym_env_scores_what_praxis_evaluate_scores(flat_run):
    cli, run, model = flat_run
    out = subprocess.run([cli, "evaluate", run, "--episodes", "200", "--seed", "5"], check=True, capture_output=True, text=True)
    praxis = json.loads(out.stdout.strip().splitlines()[-1])
    policy = praxis_envs.load_policy(model)
    env = gym.make("praxis/Reach-v0")
    successes = 0
    for seed in praxis_envs.evaluation_seeds(5, 200):
        obs, _ = env.reset(seed=seed)
        policy.reset()
        while True:
            obs, _, terminated, truncated, info = env.step(policy.act(obs))
            if terminated or truncated:
                successes += info["is_success"]
                break
    assert 0.0 < praxis["success_rate"] < 1.0, f"a policy part-way: {praxis}"
    assert abs(successes / 200 - praxis["success_rate"]) <= 0.02, (successes / 200, praxis)


def test_a_policy_export_does_not_write_is_refused_by_name(tmp_path):
    cli = praxis_cli()
    out = subprocess.run([cli, "export", tmp_path, "--onnx", tmp_path / "x.onnx"], capture_output=True, text=True)
    assert out.returncode != 0 and "config" in out.stderr.lower(), out.stderr
    # A HiPPO checkpoint: its manager and skill graphs are not written yet, and it says so.
    run = tmp_path / "hippo"
    subprocess.run(
        [cli, "train", "--task", "reach", "--algo", "hippo", "--epochs", "1", "--steps-per-epoch", "512", "--actors", "1", "--run-dir", run],
        check=True,
        capture_output=True,
    )
    out = subprocess.run([cli, "export", run, "--onnx", tmp_path / "h.onnx"], capture_output=True, text=True)
    assert out.returncode != 0 and "a hippo policy" in out.stderr, out.stderr
    assert not (tmp_path / "h.onnx").exists()
