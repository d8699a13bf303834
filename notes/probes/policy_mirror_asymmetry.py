"""How far from left/right symmetric is a grown policy, in units of its exploration noise? (PPO symmetry)

Loads RUN/last.pt, rolls it out, and compares mu(mirror(s)) with mirror(mu(s)) per commanded-speed band:
the whole mean, and its wave part a_wave alone. A mirrored transition used for augmentation sits that many
noise sigmas away from the policy's own distribution at the mirrored state.

    python notes/probes/policy_mirror_asymmetry.py runs/g1_b3600_s0 --envs 64
"""
import argparse
from pathlib import Path

import torch

from gaitspan.algos.ppo import PPO
from gaitspan.config.grow import Grow
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.train.checkpoint import load_checkpoint
from gaitspan.train.grow import SeedWaveEnv, actor_config, grow_env_config, learner, load_seed

parser = argparse.ArgumentParser()
parser.add_argument("run", type=Path)
parser.add_argument("--envs", type=int, default=64)
parser.add_argument("--steps", type=int, default=100)
args = parser.parse_args()
torch.set_num_threads(1)
cfg = Grow(envs=args.envs, threads=1).resolved()
ppo_cfg, _ = learner(cfg)
actor_cfg = actor_config(cfg, ppo_cfg.actor_hidden_dims)
env = LocomotionEnv(grow_env_config(cfg, actor_cfg.wave_scales))
env.set_training_progress(1.0)
actor = GaitSpanActor(load_seed(None, env), env.layout, env.num_obs, env.num_actions, actor_cfg)
env = SeedWaveEnv(env, actor)
agent = PPO(env.num_obs, env.num_privileged_obs, env.num_actions, args.envs, ppo_cfg, "cpu", *env.action_bounds,
            actor=actor)
agent.load_state_dict(load_checkpoint(args.run / "last.pt")["agent"])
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
        obs, priv, *_ = env.step(agent.act(obs))
data = {k: torch.cat(v) for k, v in rows.items()}
for lo, hi in ((0.0, 0.8), (0.8, 1.4), (1.4, 3.0)):
    m = (data["speed"] >= lo) & (data["speed"] < hi)
    sig = data["sigma"][m].mean()
    print(f"speed [{lo}, {hi}): |mu(m(s)) - m(mu(s))| {data['mean'][m].mean():.4f} raw ({data['mean'][m].mean() / sig:.1f} sigma), "
          f"a_wave part {data['wave'][m].mean():.4f}, seed asymmetry {data['seed_wave'][m].mean():.4f}, sigma {sig:.4f}")
