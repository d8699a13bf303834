"""Where does PPO's KL come from? Per commanded-speed band, from a grow run's checkpoint (issue 20).

Loads RUN/last.pt into the cpu-preset PPO agent, collects one rollout, takes ONE gradient step of the
update at the checkpoint's learning rate, and splits the KL between the rollout's and the stepped
policy's distributions by commanded speed. It also splits the step by parameter group: memory only,
residual head only (each step alone, from the same gradients), to show which part moves the walking rows.

    python notes/probes/ppo_kl_by_speed.py runs/g1_b3600_s0 --envs 64
"""
import argparse
import copy
from pathlib import Path

import torch
from grow_checkpoint import load_grow_run

from gaitspan.algos.ppo import gaussian_kl

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("--envs", type=int, default=64)
args = parser.parse_args()
cfg, env, actor, agent = load_grow_run(args.run, args.envs)
ppo_cfg = agent.cfg
obs, priv = env.reset()
with torch.no_grad():
    for _ in range(ppo_cfg.num_steps_per_env):
        actions, parts = agent.explore(obs, priv)
        next_obs, next_priv, reward, done, info = env.step(actions, parts)  # the growth env's whole reward
        agent.process_env_step(reward, done, info["time_outs"])
        obs, priv = next_obs, next_priv
    agent.compute_returns(priv)
flat = agent.storage.flat()
speed = flat["obs_raw"][:, env.layout.slices["command_lin_vel"]].norm(dim=-1)
print(f"lr {agent.learning_rate:.1e}, noise sigma mean {flat['sigma'].mean():.4f}")
bands = [(0.0, 0.8), (0.8, 1.4), (1.4, 3.0)]
for b in bands:
    m = (speed >= b[0]) & (speed < b[1])
    print(f"  speed {b}: {int(m.sum())} rows, sigma mean {flat['sigma'][m].mean():.4f}")


def kl_after_step(param_filter):
    trial = copy.deepcopy(agent)
    batch = flat
    mu, sigma = trial.distribution(batch["obs_norm"], batch["obs_raw"])
    log_prob = (-0.5 * ((batch["actions"] - mu) / sigma).square() - sigma.log()).sum(-1)
    ratio = torch.exp(log_prob - batch["log_probs"] - 0.0)
    adv = batch["advantages"]
    loss = torch.max(-adv * ratio, -adv * ratio.clamp(0.8, 1.2)).mean()
    trial.optimizer.zero_grad()
    loss.backward()
    names = dict(trial.actor.named_parameters())
    for name, p in names.items():
        if p.grad is not None and not param_filter(name):
            p.grad = None
    trial.optimizer.step()
    with torch.no_grad():
        mu1, sigma1 = trial.distribution(batch["obs_norm"], batch["obs_raw"])
        kl = gaussian_kl(batch["mu"], batch["sigma"], mu1, sigma1)
    return kl


for label, keep in (("all actor parameters", lambda n: True), ("memory only", lambda n: n.startswith("memory")),
                    ("residual head only", lambda n: n.startswith("residual"))):
    kl = kl_after_step(keep)
    parts = ", ".join(f"{b}: {float(kl[(speed >= b[0]) & (speed < b[1])].mean()):.4f}" for b in bands)
    print(f"one step, {label}: KL mean {float(kl.mean()):.4f} ({parts})")
