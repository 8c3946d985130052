"""`praxis export`'s ONNX models, of every kind of policy, against onnx's checker,
Praxis's own inference (the export's probe) and `praxis evaluate`, through
praxis_envs.load_policy, which drives the skill horizon and HiPPO's periods."""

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


def run_and_export(cli, root, name, task, algo, *extra, epochs=1, variant=None):
    """A short run of `algo` on `task`, exported with a probe of 1000 observations."""
    run = root / name
    command = [cli, "train", "--task", task, "--algo", algo, "--epochs", str(epochs), "--steps-per-epoch", "1024", "--actors", "1",
               "--seed", "3", "--run-dir", run, *extra]
    if variant:
        command += ["--variant", variant]
    subprocess.run(command, check=True, capture_output=True)
    model = root / f"{name}.onnx"
    subprocess.run([cli, "export", run, "--onnx", model, "--probe", "1000"], check=True, capture_output=True)
    return run, model


def pretrain(cli, cache, *extra):
    """Small block skills (seconds, not the main job's minutes); the skills file's path."""
    out = subprocess.run([cli, "pretrain", "--dataset", "block", "--workers", "2", "--bc-steps", "30", "--cache-dir", cache, *extra],
                         check=True, capture_output=True, text=True).stdout
    line = next(l for l in out.splitlines() if l.startswith(("skills: ", "cached skills: ")))
    return line.split("skills: ", 1)[1].split(" (")[0]


# name -> (task, algo, extra flags, epochs); "skills" / "multires" stand for the skills files.
# After one epoch DSR's RND errors are 0.1–0.7, far above the task's c, and ReSkill's
# schedule is near 0 until its C: both would hide the residual (α ≈ 0). These constants
# put α mid-range, so the refinement shows in the actions.
RND_MID = ["--set", "dsr.rnd_c=0.4", "--set", "dsr.rnd_k=-10"]
RUNS = {
    "ppo": ("reach", "ppo", [], 2),
    "sac": ("reach", "sac", [], 1),
    "dsr": ("slippery_push", "dsr", ["--skills", "skills", *RND_MID], 1),
    "reskill": ("slippery_push", "reskill", ["--skills", "skills", "--set", "dsr.reskill_c=0"], 1),
    "direct_refinement": ("slippery_push", "direct_refinement", ["--skills", "skills"], 1),
    "no_refinement": ("slippery_push", "no_refinement", ["--skills", "skills"], 1),
    "multires_dsr": ("slippery_push", "multires_dsr", ["--skills", "multires", *RND_MID], 1),
    "hippo": ("reach", "hippo", [], 1),
    "hippo_fixed_p": ("reach", "hippo", ["--set", "hippo.random_period=false"], 4),
}
KIND = {"ppo": "flat", "sac": "squashed", "hippo": "hippo", "hippo_fixed_p": "hippo"}


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    """Every run of RUNS, trained and exported, on the source variants (where 90
    demonstrations' skills already solve some episodes)."""
    root = tmp_path_factory.mktemp("export")
    cli = praxis_cli()
    skills = {
        "skills": pretrain(cli, root / "cache", "--episodes", "90", "--steps", "400"),
        "multires": pretrain(cli, root / "cache", "--episodes", "30", "--steps", "30", "--horizons", "5,10"),
    }
    out = {}
    for name, (task, algo, extra, epochs) in RUNS.items():
        extra = [skills.get(a, a) for a in extra]
        out[name] = (cli, *run_and_export(cli, root, name, task, algo, *extra, epochs=epochs, variant="source"))
    return out


@pytest.mark.parametrize("name", RUNS)
def test_the_checker_accepts_every_kind_and_its_metadata_names_the_run(exports, name):
    _, run, model = exports[name]
    proto = onnx.load(model)
    onnx.checker.check_model(proto, full_check=True)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta["praxis.kind"] == KIND.get(name, "skill") and meta["praxis.algo"] == RUNS[name][1]
    outputs = [o.name for o in proto.graph.output]
    if meta["praxis.kind"] == "flat":
        assert (meta["praxis.obs_dim"], meta["praxis.act_dim"]) == ("12", "4")
        assert outputs == ["action_mean", "action_log_std"]
    if name == "dsr":
        assert outputs[:5] == ["next_skill", "action", "a_dec", "alpha", "rnd_error"] and meta["praxis.skill_horizon"] == "10"
    if name == "multires_dsr":
        assert meta["praxis.horizons"] == "5,10"


@pytest.mark.parametrize("name", RUNS)
def test_onnxruntime_acts_as_praxis_does_on_a_thousand_observations(exports, name):
    """load_policy steps through the probe's episodes, picking skills (and HiPPO latents)
    on its own clock: a segment held too long or too short would change the actions.
    HiPPO's periods are the ones Praxis drew, in order."""
    _, _, model = exports[name]
    probe = load_file(model.with_name(f"{name}.probe.safetensors"))
    assert probe["obs"].shape[0] == 1000
    periods = iter(probe["segment_len"][probe["segment_start"] == 1].astype(int).tolist())
    policy = praxis_envs.load_policy(model, period_draw=lambda rng: next(periods))
    actions = []
    for obs, starts in zip(probe["obs"], probe["episode_start"]):
        if starts:
            policy.reset()
        actions.append(policy.act(obs))
    assert np.abs(np.array(actions) - probe["actions"]).max() < 1e-5
    if policy.kind in ("skill", "hippo"):
        assert 50 <= probe["segment_start"].sum() < 1000, "segments of several steps, and many of them"
    if name in ("hippo", "multires_dsr"):
        assert len(set(probe["segment_len"].tolist())) > 1, "more than one segment length was exercised"
    if policy.kind == "flat":
        assert np.allclose(policy.act(probe["obs"][:5]), actions[:5]), "a batch acts as its rows"
    if name in ("dsr", "reskill", "multires_dsr"):
        feed = {"obs": probe["obs"], "skill": np.zeros((1000, int(policy.metadata["code_dim"])), np.float32)}
        (feed["skill"],) = policy.session.run(["next_skill"], feed)
        action, a_dec = policy.session.run(["action", "a_dec"], feed)
        assert np.abs(action - a_dec).max() > 1e-3, "the refinement moves the actions, so the test sees it"


@pytest.mark.parametrize("name", ["dsr", "multires_dsr", "hippo"])
def test_a_batch_of_envs_keeps_a_clock_per_env(exports, name):
    """Three envs in one batch, each replaying the probe from a different episode, so
    their segments start at different steps; `reset(rows)` starts one env's episode."""
    _, _, model = exports[name]
    probe = load_file(model.with_name(f"{name}.probe.safetensors"))
    offsets = np.flatnonzero(probe["episode_start"])[:3]
    assert len(offsets) == 3, "the probe holds three episodes"
    steps = 1000 - offsets[-1]
    # The periods in the order load_policy draws them: by step, then by row.
    draws = [int(probe["segment_len"][o + t]) for t in range(steps) for o in offsets if probe["segment_start"][o + t]]
    periods = iter(draws)
    policy = praxis_envs.load_policy(model, period_draw=lambda rng: next(periods))
    got = []
    for t in range(steps):
        starting = [i for i, o in enumerate(offsets) if probe["episode_start"][o + t] and t > 0]
        if starting:
            policy.reset(starting)
        got.append(policy.act(probe["obs"][offsets + t]))
    want = np.stack([probe["actions"][offsets + t] for t in range(steps)])
    assert np.abs(np.array(got) - want).max() < 1e-5
    with pytest.raises(ValueError, match="reset"):
        policy.act(probe["obs"][:2])


GYM_IDS = {"ppo": "praxis/Reach-v0", "dsr": "praxis/SlipperyPush-v0", "hippo_fixed_p": "praxis/Reach-v0"}


@pytest.mark.parametrize("name", GYM_IDS)
def test_load_policy_in_the_gym_env_scores_what_praxis_evaluate_scores(exports, name):
    """A flat, a skill-based and a HiPPO policy (its fixed period: with random periods the
    draws are each runtime's own), deterministic, on `praxis evaluate`'s episode seeds."""
    cli, run, model = exports[name]
    out = subprocess.run([cli, "evaluate", run, "--episodes", "200", "--seed", "5"], check=True, capture_output=True, text=True)
    praxis = json.loads(out.stdout.strip().splitlines()[-1])
    policy = praxis_envs.load_policy(model)
    env = gym.make(GYM_IDS[name], variant="source")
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


def test_a_run_without_a_config_is_refused_by_name(tmp_path):
    cli = praxis_cli()
    out = subprocess.run([cli, "export", tmp_path, "--onnx", tmp_path / "x.onnx"], capture_output=True, text=True)
    assert out.returncode != 0 and "config" in out.stderr.lower(), out.stderr
    assert not (tmp_path / "x.onnx").exists()
