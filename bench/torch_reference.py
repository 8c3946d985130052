#!/usr/bin/env python3
"""PyTorch reference of the Praxis learner's update phases, on identical work.

`praxis bench learner --against-torch` runs this script (in a virtual environment it makes
on demand, never in tests) right after its own phases, with the same shapes, sample count,
minibatches, passes and threads, and prints the ratio per phase. Each phase is the update
as CleanRL's `ppo_continuous_action.py` writes it:

- flat:     clipped PPO on a 2x64 tanh Gaussian actor + 2x64 critic (orthogonal init),
            advantages normalised per minibatch, value loss 0.5*(V-R)^2, entropy coef 0,
            global grad-norm clip 0.5, Adam(lr 3e-4, eps 1e-5);
- residual: the same update on DSR's residual policy input (obs + latent + decoder action),
            log sigma starting where the residual's does (--residual-log-std);
- rnd:      the RND predictor (2x64 -> 16) regressed on a frozen target by MSE, minibatch
            256, Adam(lr 3e-4); the frozen target's outputs computed once per update and the
            error after it in one pass, as Praxis does.

Subnormal floats are flushed to zero (torch.set_flush_denormal), as the Praxis learner does.

Prints one JSON line per phase: {"phase", "samples_per_s", "seconds_per_update", ...}.
"""

import argparse
import json
import time

import numpy as np
import torch
import torch.nn as nn


def layer_init(layer, std=np.sqrt(2), bias_const=0.0):
    torch.nn.init.orthogonal_(layer.weight, std)
    torch.nn.init.constant_(layer.bias, bias_const)
    return layer


def mlp(inp, hidden, out, out_std):
    return nn.Sequential(
        layer_init(nn.Linear(inp, hidden)), nn.Tanh(),
        layer_init(nn.Linear(hidden, hidden)), nn.Tanh(),
        layer_init(nn.Linear(hidden, out), std=out_std),
    )


class Agent(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden, log_std=0.0):
        super().__init__()
        self.critic = mlp(obs_dim, hidden, 1, 1.0)
        self.actor_mean = mlp(obs_dim, hidden, act_dim, 0.01)
        self.actor_logstd = nn.Parameter(torch.full((1, act_dim), log_std))

    def get_value(self, x):
        return self.critic(x)

    def get_action_and_value(self, x, action):
        action_mean = self.actor_mean(x)
        action_logstd = self.actor_logstd.expand_as(action_mean)
        probs = torch.distributions.Normal(action_mean, torch.exp(action_logstd))
        return probs.log_prob(action).sum(1), probs.entropy().sum(1), self.critic(x)


def ppo_update(agent, optimizer, b, args):
    n = b["obs"].shape[0]
    minibatch = -(-n // args.minibatches)
    inds = np.arange(n)
    for _ in range(args.update_epochs):
        np.random.shuffle(inds)
        for start in range(0, n, minibatch):
            mb = inds[start:start + minibatch]
            newlogprob, entropy, newvalue = agent.get_action_and_value(b["obs"][mb], b["actions"][mb])
            logratio = newlogprob - b["logprobs"][mb]
            ratio = logratio.exp()
            with torch.no_grad():
                approx_kl = ((ratio - 1) - logratio).mean()
                clipfrac = ((ratio - 1.0).abs() > args.clip).float().mean().item()
            mb_adv = b["advantages"][mb]
            mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
            pg_loss = torch.max(-mb_adv * ratio, -mb_adv * torch.clamp(ratio, 1 - args.clip, 1 + args.clip)).mean()
            v_loss = 0.5 * ((newvalue.view(-1) - b["returns"][mb]) ** 2).mean()
            entropy_loss = entropy.mean()
            loss = pg_loss - 0.0 * entropy_loss + v_loss * 0.5
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(agent.parameters(), 0.5)
            optimizer.step()
            # CleanRL logs these after the loop; reading them per minibatch is what Praxis does.
            approx_kl.item(), pg_loss.item(), v_loss.item(), entropy_loss.item(), clipfrac


def ppo_batch(n, obs_dim, act_dim, action_scale):
    g = torch.Generator().manual_seed(7)
    return {
        "obs": torch.randn(n, obs_dim, generator=g),
        "actions": action_scale * torch.randn(n, act_dim, generator=g),
        "logprobs": torch.full((n,), -4.0),
        "advantages": torch.randn(n, generator=g),
        "returns": torch.randn(n, generator=g),
    }


def rnd_update(predictor, target, optimizer, x, args):
    n = x.shape[0]
    inds = np.arange(n)
    with torch.no_grad():
        goals = target(x)
    for _ in range(args.rnd_rounds):
        np.random.shuffle(inds)
        for start in range(0, n, args.rnd_minibatch):
            mb = inds[start:start + args.rnd_minibatch]
            loss = ((predictor(x[mb]) - goals[mb]) ** 2).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    with torch.no_grad():
        return ((predictor(x) - goals) ** 2).mean().item()


def timed(update, repeats):
    update()  # warm-up
    seconds = []
    for _ in range(repeats):
        started = time.perf_counter()
        update()
        seconds.append(time.perf_counter() - started)
    return seconds


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=4096)
    p.add_argument("--obs-dim", type=int, default=25)
    p.add_argument("--act-dim", type=int, default=4)
    p.add_argument("--latent-dim", type=int, default=4)
    p.add_argument("--hidden", type=int, default=64)
    p.add_argument("--minibatches", type=int, default=8)
    p.add_argument("--update-epochs", type=int, default=10)
    p.add_argument("--clip", type=float, default=0.2)
    p.add_argument("--residual-log-std", type=float, default=-3.0)
    p.add_argument("--rnd-rounds", type=int, default=10)
    p.add_argument("--rnd-minibatch", type=int, default=256)
    p.add_argument("--rnd-hidden", type=int, default=64)
    p.add_argument("--rnd-out", type=int, default=16)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--phases", default="flat,residual,rnd")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(1)
    np.random.seed(1)
    n = args.steps
    common = {"torch": torch.__version__, "threads": torch.get_num_threads(), "steps": n}
    for phase in args.phases.split(","):
        if phase in ("flat", "residual"):
            width = args.obs_dim if phase == "flat" else args.obs_dim + args.latent_dim + args.act_dim
            agent = Agent(width, args.act_dim, args.hidden, 0.0 if phase == "flat" else args.residual_log_std)
            optimizer = torch.optim.Adam(agent.parameters(), lr=3e-4, eps=1e-5)
            # As `praxis bench learner`'s synthetic epoch: N(0, 1) flat actions, 0.2 N(0, 1) residuals.
            batch = ppo_batch(n, width, args.act_dim, 1.0 if phase == "flat" else 0.2)
            seconds = timed(lambda: ppo_update(agent, optimizer, batch, args), args.repeats)
        elif phase == "rnd":
            width = args.obs_dim + args.latent_dim
            predictor = mlp(width, args.rnd_hidden, args.rnd_out, 1.0)
            target = mlp(width, args.rnd_hidden, args.rnd_out, 1.0)
            for param in target.parameters():
                param.requires_grad_(False)
            optimizer = torch.optim.Adam(predictor.parameters(), lr=3e-4)
            x = torch.randn(n, width, generator=torch.Generator().manual_seed(7))
            seconds = timed(lambda: rnd_update(predictor, target, optimizer, x, args), args.repeats)
        else:
            raise SystemExit(f"--phases: unknown phase {phase!r} (known: flat, residual, rnd)")
        mean = sum(seconds) / len(seconds)
        print(json.dumps({"phase": phase, "samples_per_s": n / mean, "seconds_per_update": mean, **common}), flush=True)


if __name__ == "__main__":
    main()
