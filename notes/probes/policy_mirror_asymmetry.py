"""How far from left/right symmetric is a grown policy, in units of its exploration noise? (PPO symmetry)

Loads RUN/last.pt, rolls it out, and compares mu(mirror(s)) with mirror(mu(s)) per commanded-speed band:
the whole mean, and its wave part a_wave alone. A mirrored transition used for augmentation sits that many
noise sigmas away from the policy's own distribution at the mirrored state.

    python notes/probes/policy_mirror_asymmetry.py runs/g1_b3600_s0 --envs 64
"""
import argparse
from pathlib import Path

import torch
from grow_checkpoint import load_grow_run

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("--envs", type=int, default=64)
parser.add_argument("--steps", type=int, default=100)
args = parser.parse_args()
cfg, env, actor, agent = load_grow_run(args.run, args.envs)
obs, priv = env.reset()
rows = {"speed": [], "mean": [], "wave": [], "sigma": [], "seed_wave": []}
with torch.no_grad():
    for t in range(args.steps):
        norm = agent.normalize(obs)
        mu, sigma, parts = agent._distribution_parts(norm, obs)
        obs_m = env.mirror_obs(obs)
        mu_m, _, parts_m = agent._distribution_parts(agent.normalize(obs_m), obs_m)
        if t >= 20:
            rows["speed"].append(obs[:, env.layout.slices["command_lin_vel"]].norm(dim=-1))
            rows["mean"].append((mu_m - env.mirror_actions(mu)).abs().mean(-1))
            rows["wave"].append((parts_m["a_wave"] - env.mirror_actions(parts["a_wave"])).abs().mean(-1))
            rows["sigma"].append(sigma.mean(-1))
            # the mirrored state's own seed waves vs the mirrored cache (the seed's asymmetry)
            own = actor.seed_waves(obs_m[:, env.obs_blocks.actor])[0]
            rows["seed_wave"].append((own - env.mirror_actions(parts["a_seed"][0])).abs().mean(-1))
        obs, priv, *_ = env.step(agent.clip_actions(mu), parts)  # agent.act(obs), with the parts it came from
data = {k: torch.cat(v) for k, v in rows.items()}
for lo, hi in ((0.0, 0.8), (0.8, 1.4), (1.4, 3.0)):
    m = (data["speed"] >= lo) & (data["speed"] < hi)
    sig = data["sigma"][m].mean()
    print(f"speed [{lo}, {hi}): |mu(m(s)) - m(mu(s))| {data['mean'][m].mean():.4f} raw ({data['mean'][m].mean() / sig:.1f} sigma), "
          f"a_wave part {data['wave'][m].mean():.4f}, seed asymmetry {data['seed_wave'][m].mean():.4f}, sigma {sig:.4f}")
