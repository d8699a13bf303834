"""How much of the residual's bound a grown policy uses at each commanded speed (is the bound what stops it?).

    python notes/probes/residual_saturation.py SNAPSHOT_OR_POLICY.pt [--speeds 0.5 1.0 2.0]
Prints per speed: mean |tanh(mean)|, the share of (step, joint) entries with |tanh| > 0.9, and the joints
that saturate most.
"""
import argparse

import torch

from gaitspan.config.eval import SweepConfig
from gaitspan.eval.sweep import sweep_env
from gaitspan.policies.loading import load_policy

p = argparse.ArgumentParser()
p.add_argument("policy")
p.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0, 1.5, 2.0])
p.add_argument("--envs", type=int, default=4)
p.add_argument("--seconds", type=float, default=8.0)
args = p.parse_args()
torch.set_num_threads(1)
env = sweep_env(SweepConfig(robot="g1_29dof", speeds=tuple(args.speeds), envs_per_speed=args.envs,
                            seconds=args.seconds, nthread=1))
policy = load_policy(args.policy, env)
command = torch.zeros(env.num_envs, 3)
command[:, 0] = torch.tensor(args.speeds).repeat_interleave(args.envs)
env.set_fixed_command(command)
obs, _ = env.reset()
tanh_abs, wave_dev = [], []
with torch.no_grad():
    for _ in range(int(args.seconds / env.dt)):
        parts = policy.actor.forward_parts(policy.normalize(obs), obs)
        tanh_abs.append(torch.tanh(parts["mean"]).abs())
        wave_dev.append((parts["a_wave"] - parts["a_seed"][0]).abs())
        obs, _, _, _, _ = env.step(policy(obs))
t = torch.stack(tanh_abs)[50:]  # skip the first second
w = torch.stack(wave_dev)[50:]
names = env.spec.joint_names
for i, v in enumerate(args.speeds):
    sl = slice(i * args.envs, (i + 1) * args.envs)
    ti = t[:, sl]
    per_joint = (ti > 0.9).float().mean((0, 1))
    top = per_joint.argsort(descending=True)[:4]
    print(f"{v:4.1f} m/s: mean|tanh| {ti.mean():.3f}  saturated {float((ti > 0.9).float().mean()):.3f}  "
          f"|a_wave - a_seed| {w[:, sl].mean():.4f}  top: " + ", ".join(f"{names[j]} {per_joint[j]:.2f}" for j in top))
