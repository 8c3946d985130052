"""praxis_envs against Gymnasium's checker, its own SyncVectorEnv, and Praxis's own recorded
episodes. Run by .ci/run in a fresh virtual environment (``pip install ./clients/envs[test]``)."""

from __future__ import annotations

import os
import pathlib
import subprocess
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import praxis_envs
from praxis_envs import _native

TASKS = [t["name"] for t in praxis_envs.tasks()]


def test_every_task_is_registered_and_passes_gymnasiums_checker():
    assert TASKS == ["reach", "slippery_push", "table_cleanup", "pyramid_stack", "complex_hook", "snake_gather", "ant_gather"]
    for task in praxis_envs.tasks():
        env = gym.make(praxis_envs.env_id(task["name"]), render_mode="rgb_array" if task["drawn"] else None)
        assert env.observation_space.shape == (task["obs_dim"],) and env.action_space.shape == (task["act_dim"],)
        with warnings.catch_warnings():
            # Praxis's observations are unbounded, as gymnasium-robotics' Fetch tasks' are.
            warnings.filterwarnings("ignore", message=".*Box observation space m.*infinity.*")
            check_env(env.unwrapped)
        env.close()


def test_the_variant_and_env_keys_reach_the_env_and_bad_ones_are_refused_by_name():
    plain = gym.make("praxis/SlipperyPush-v0")
    slick = gym.make("praxis/SlipperyPush-v0", variant="downstream", env={"table_friction": 0.2, "max_steps": 3})
    a, _ = plain.reset(seed=5)
    b, _ = slick.reset(seed=5)
    assert a.shape == b.shape
    ends = [slick.step(np.zeros(4, np.float32))[3] for _ in range(3)]
    assert ends == [False, False, True], "max_steps = 3 truncates the third step"
    for kwargs, field in [
        ({"task": "fly"}, "task"),
        ({"task": "reach", "variant": "downstream"}, "variant"),
        ({"task": "slippery_push", "env": {"table_frictio": 0.5}}, "table_frictio"),
        ({"task": "slippery_push", "env": {"table_friction": -1.0}}, "env.table_friction"),
        ({"task": "slippery_push", "env": {"apples": 3}}, "env.apples"),
    ]:
        with pytest.raises(ValueError, match=field):
            praxis_envs.PraxisEnv(**kwargs)
    env = praxis_envs.PraxisEnv("slippery_push")
    env.reset(seed=1)
    with pytest.raises(ValueError, match="action"):
        env.step(np.array([0.0, np.nan, 0.0, 0.0], np.float32))
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=-1)
    for n in (0, _native.MAX_ENVS + 1):
        with pytest.raises(ValueError, match="num_envs"):
            praxis_envs.PraxisVectorEnv("reach", num_envs=n)


def praxis_cli() -> pathlib.Path:
    """The praxis CLI: PRAXIS_CLI, else the workspace's debug build of `praxis` or of the
    tests' `praxis-node` (the same CLI)."""
    debug = pathlib.Path(__file__).resolve().parents[3] / "target/debug"
    candidates = [pathlib.Path(os.environ["PRAXIS_CLI"])] if "PRAXIS_CLI" in os.environ else [debug / "praxis", debug / "praxis-node"]
    for path in candidates:
        if path.exists():
            return path
    pytest.skip(f"no praxis CLI at {', '.join(map(str, candidates))} (cargo build --bin praxis, or set PRAXIS_CLI)")


def test_reset_with_a_seed_replays_praxis_own_recorded_episodes_bit_for_bit(tmp_path):
    # `praxis demos` records scripted episodes of the block tasks with their episode seeds;
    # the Gym env, reset with each seed and given its actions, must see the same
    # observations to the bit.
    from safetensors.numpy import load_file

    subprocess.run(
        [praxis_cli(), "demos", "--dataset", "block", "--episodes", "6", "--workers", "1", "--cache-dir", tmp_path],
        check=True,
        capture_output=True,
    )
    (dataset,) = tmp_path.glob("datasets/*/demos.safetensors")
    data = load_file(dataset)
    starts = np.concatenate([[0], data["episode_ends"][:-1]])
    checked = set()
    for episode, (start, end) in enumerate(zip(starts, data["episode_ends"])):
        task = TASKS[int(data["task_id"][episode])]
        env = gym.make(praxis_envs.env_id(task))
        obs, _ = env.reset(seed=int(data["seed"][episode]))
        for t in range(start, end):
            assert np.array_equal(obs.view(np.uint32), data["obs"][t].view(np.uint32)), f"{task} episode {episode} step {t - start}"
            obs, _, terminated, truncated, info = env.step(data["actions"][t])
        assert terminated or truncated, "the episode ends where the recording does"
        assert info["is_success"] == float(data["success"][episode])
        checked.add(task)
    assert checked == {"slippery_push", "table_cleanup", "pyramid_stack"}


def rollout(envs: gym.vector.VectorEnv, steps: int, seed: int):
    """Every transition of `steps` steps from reset(seed), under a fixed action stream."""
    rng = np.random.default_rng(seed)
    obs, _ = envs.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        actions = rng.uniform(-1.0, 1.0, envs.action_space.shape).astype(np.float32)
        obs, rewards, terminated, truncated, infos = envs.step(actions)
        out += [obs, rewards, terminated, truncated, infos.get("is_success"), infos.get("_is_success")]
    return out


@pytest.mark.parametrize("task, env", [("reach", {"max_speed": 2.0}), ("slippery_push", {"max_steps": 6}), ("snake_gather", {"max_steps": 5})])
def test_the_vector_env_matches_gymnasiums_own_sync_vector_env_step_for_step(task, env):
    # Gymnasium's SyncVectorEnv of N single envs is the reference of next-step autoreset;
    # short episodes put several resets inside the rollout.
    n = 3
    ours = praxis_envs.PraxisVectorEnv(task, num_envs=n, env=env, threads=2)
    reference = gym.vector.SyncVectorEnv([lambda: praxis_envs.PraxisEnv(task, env=env) for _ in range(n)])
    assert ours.metadata["autoreset_mode"] == reference.metadata["autoreset_mode"] == gym.vector.AutoresetMode.NEXT_STEP
    a, b = rollout(ours, 20, seed=11), rollout(reference, 20, seed=11)
    assert len(a) == len(b)
    for i, (x, y) in enumerate(zip(a, b)):
        assert np.array_equal(np.asarray(x), np.asarray(y)), f"item {i}: {x} against {y}"
    if "max_steps" in env:
        assert np.asarray(a[4::6]).any(), "some episodes were truncated inside the rollout"


def test_threads_do_not_change_a_vector_envs_transitions():
    # Episodes of 4 steps: the 10 steps cross two autoresets in every env.
    one = praxis_envs.PraxisVectorEnv("table_cleanup", num_envs=5, threads=1, env={"max_steps": 4})
    many = praxis_envs.PraxisVectorEnv("table_cleanup", num_envs=5, threads=3, env={"max_steps": 4})
    assert (one.threads, many.threads) == (1, 3)
    a, b = rollout(one, 10, seed=2), rollout(many, 10, seed=2)
    for x, y in zip(a, b):
        assert np.array_equal(np.asarray(x), np.asarray(y))
    assert np.asarray(a[4::6]).sum() >= 10, "every env truncated twice"


def test_unseeded_envs_differ_from_each_other():
    envs = praxis_envs.PraxisVectorEnv("reach", num_envs=4)
    obs, _ = envs.reset()
    assert len({row.tobytes() for row in obs}) == 4, "four envs, four first episodes"
    a, _ = praxis_envs.PraxisEnv("reach").reset()
    b, _ = praxis_envs.PraxisEnv("reach").reset()
    assert not np.array_equal(a, b)


def test_a_bad_batch_is_refused_before_any_env_steps():
    envs = praxis_envs.PraxisVectorEnv("slippery_push", num_envs=3, threads=2)
    obs, _ = envs.reset(seed=4)
    actions = np.zeros((3, 4), np.float32)
    actions[2, 1] = np.inf
    with pytest.raises(ValueError, match=r"action\[2\]\[1\]"):
        envs.step(actions)
    again = praxis_envs.PraxisVectorEnv("slippery_push", num_envs=3, threads=2)
    again.reset(seed=4)
    actions[2, 1] = 0.0
    for x, y in zip(envs.step(actions)[:4], again.step(actions)[:4]):
        assert np.array_equal(x, y), "the refused step moved no env"
    # Arrays that share memory are refused by name.
    native = _native.VecEnv("reach", "source", "{}", 2, 1)
    buffer = np.zeros(64, np.float32)
    with pytest.raises(ValueError, match="actions and obs"):
        native.step(buffer[:8], buffer[:24], np.zeros(2, np.float32), np.zeros(2, np.uint8))
    with pytest.raises(ValueError, match="options"):
        envs.reset(options={"reset_mask": np.ones(3, bool)})


def test_make_vec_builds_the_rust_vector_env():
    envs = gym.make_vec("praxis/Reach-v0", num_envs=4)
    assert isinstance(envs.unwrapped, praxis_envs.PraxisVectorEnv)
    obs, _ = envs.reset(seed=0)
    assert obs.shape == (4, 12) and obs.dtype == np.float32


def test_a_drawn_task_renders_a_frame_and_reach_has_no_render_mode():
    env = gym.make("praxis/SlipperyPush-v0", render_mode="rgb_array")
    env.reset(seed=3)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 3, "a drawn scene, not a blank"
    assert praxis_envs.PraxisEnv.metadata["render_modes"] == ["rgb_array"]
    with pytest.raises(ValueError, match="render_mode"):
        praxis_envs.PraxisEnv("reach", render_mode="rgb_array")


def test_the_readmes_example_runs(tmp_path, monkeypatch):
    # Its policy.onnx: a flat PPO policy of slippery_push, exported as the comment says.
    cli = praxis_cli()
    run = tmp_path / "run"
    subprocess.run(
        [cli, "train", "--task", "slippery_push", "--algo", "ppo", "--epochs", "1", "--steps-per-epoch", "512", "--actors", "1",
         "--run-dir", run],
        check=True,
        capture_output=True,
    )
    subprocess.run([cli, "export", run, "--onnx", tmp_path / "policy.onnx"], check=True, capture_output=True)
    monkeypatch.chdir(tmp_path)
    readme = (pathlib.Path(__file__).resolve().parents[3] / "README.md").read_text()
    section = readme.split("## Praxis tasks from Python", 1)[1]
    code = section.split("```python", 1)[1].split("```", 1)[0]
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["obs"].shape == (25,) and scope["envs"].num_envs == 8


def test_the_docs_table_of_envs_is_the_registrys():
    doc = (pathlib.Path(__file__).resolve().parents[3] / "docs/gymnasium.md").read_text()
    rows = [line.split("|")[1:-1] for line in doc.splitlines() if line.startswith("| `praxis/")]
    want = [
        [f"`{praxis_envs.env_id(t['name'])}`", f"`{t['name']}`", ", ".join(t["variants"]), str(t["obs_dim"]), str(t["act_dim"]), str(t["max_episode_steps"])]
        for t in praxis_envs.tasks()
    ]
    assert [[cell.strip() for cell in row[:6]] for row in rows] == want
    for row, task in zip(rows, praxis_envs.tasks()):
        assert ("success" in row[6]) == task["has_success"], row
