#!/usr/bin/env python3
"""Env steps per second of Praxis's tasks as Gymnasium envs against gymnasium-robotics'
FetchPush-v4 (MuJoCo), in one run on the same cores.

`praxis bench gym` runs this script in a virtual environment of its own that it makes on
demand (gymnasium-robotics with the MuJoCo it runs on, and praxis_envs built from this
checkout), never in tests. Every env takes uniform random actions from one seeded
stream and is reset when its episode ends; each figure is the best of --repeats timed
runs of --steps env steps (over all sub-envs for a vector env).

- praxis/SlipperyPush-v0: one env (gymnasium.make), and PraxisVectorEnv (make_vec, Rust
  threads) at each N of --nums;
- FetchPush-v4: one env, and gymnasium's AsyncVectorEnv (one process per env) at each
  N of --async-nums.

Prints one JSON line per figure, then the ratios Praxis / Fetch at equal N.
"""

import argparse
import json
import time

import gymnasium as gym
import gymnasium_robotics
import numpy as np

import praxis_envs  # noqa: F401  (registers praxis/*)

gym.register_envs(gymnasium_robotics)


def single_rate(env, steps, repeats):
    rng = np.random.default_rng(0)
    shape = env.action_space.shape
    env.reset(seed=0)
    best = 0.0
    for _ in range(repeats):
        actions = rng.uniform(-1.0, 1.0, (steps,) + shape).astype(np.float32)
        began = time.perf_counter()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        best = max(best, steps / (time.perf_counter() - began))
    return best


def vector_rate(envs, steps, repeats):
    # Autoreset is the vector env's own (next-step): no reset calls in the loop.
    rng = np.random.default_rng(0)
    n = envs.num_envs
    rounds = max(1, steps // n)
    envs.reset(seed=0)
    best = 0.0
    for _ in range(repeats):
        actions = rng.uniform(-1.0, 1.0, (rounds,) + envs.action_space.shape).astype(np.float32)
        began = time.perf_counter()
        for a in actions:
            envs.step(a)
        best = max(best, rounds * n / (time.perf_counter() - began))
    return best


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--fetch-steps", type=int, default=None, help="default: a fifth of --steps")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--nums", default="1,2,8,32")
    p.add_argument("--async-nums", default="2,8")
    args = p.parse_args()
    args.fetch_steps = args.fetch_steps or max(1, args.steps // 5)
    rows = []

    def report(**row):
        rows.append(row)
        print(json.dumps(row), flush=True)

    env = gym.make("praxis/SlipperyPush-v0")
    report(env="praxis/SlipperyPush-v0", mode="single", num_envs=1, steps_per_s=single_rate(env, args.steps, args.repeats))
    for n in map(int, args.nums.split(",")):
        envs = gym.make_vec("praxis/SlipperyPush-v0", num_envs=n)
        report(env="praxis/SlipperyPush-v0", mode="vector", num_envs=n, threads=envs.unwrapped.threads,
               steps_per_s=vector_rate(envs, args.steps, args.repeats))
        envs.close()
    env = gym.make("FetchPush-v4")
    report(env="FetchPush-v4", mode="single", num_envs=1, steps_per_s=single_rate(env, args.fetch_steps, args.repeats))
    for n in map(int, args.async_nums.split(",")):
        envs = gym.make_vec("FetchPush-v4", num_envs=n, vectorization_mode="async")
        report(env="FetchPush-v4", mode="async", num_envs=n, steps_per_s=vector_rate(envs, args.fetch_steps, args.repeats))
        envs.close()

    fetch = {(r["mode"] == "single", r["num_envs"]): r["steps_per_s"] for r in rows if r["env"] == "FetchPush-v4"}
    for r in rows:
        if r["env"] != "FetchPush-v4":
            single = r["mode"] == "single"
            other = fetch.get((single, r["num_envs"]))
            if other:
                print(json.dumps({"ratio": f"praxis {r['mode']} / fetch {'single' if single else 'async'}",
                                  "num_envs": r["num_envs"], "value": r["steps_per_s"] / other}))


if __name__ == "__main__":
    main()
