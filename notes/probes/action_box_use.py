"""How much of the action box a policy uses: is the 1 rad cap (EnvConfig.action_bound_cap, 4 raw units) binding?

    python notes/probes/action_box_use.py POLICY [POLICY ...] [--speeds 0.5 2.0] [--seconds 4]
Prints, per policy and speed, the largest |raw action| over steps and envs (raw units; x action_scale = rad),
the share of steps and of (step, joint) entries at the cap, and the joints with the largest demand beside the
joint-limit-aware bound Holosoma uses (max |limit - default| / scale, uncapped). A grown policy clips its own
output to the env's box, so "at the cap" (within 1e-3 of it) counts the entries the cap holds back.
"""
import argparse

import torch

from gaitspan.config.eval import SweepConfig
from gaitspan.eval.sweep import sweep_env
from gaitspan.policies.loading import load_policy

p = argparse.ArgumentParser()
p.add_argument("policy", nargs="+")
p.add_argument("--speeds", type=float, nargs="+", default=[0.5, 2.0])
p.add_argument("--envs", type=int, default=1)
p.add_argument("--seconds", type=float, default=4.0)
args = p.parse_args()
torch.set_num_threads(1)
for path in args.policy:
    env = sweep_env(SweepConfig(robot="g1_29dof", speeds=tuple(args.speeds), envs_per_speed=args.envs,
                                seconds=args.seconds, nthread=1, randomization=False))
    cap = env.cfg.action_bound_cap
    spec = env.spec
    # the uncapped (Holosoma) reach per joint, as LocomotionEnv computes it before the cap
    rng = torch.from_numpy(env.model.jnt_range[[env.model.joint(j).id for j in spec.joint_names]])
    dflt = torch.tensor(spec.default_pose)
    reach = torch.maximum((rng[:, 1] - dflt).abs(), (rng[:, 0] - dflt).abs()) / spec.action_scale
    policy = load_policy(path, env)
    command = torch.zeros(env.num_envs, 3)
    command[:, 0] = torch.tensor(args.speeds).repeat_interleave(args.envs)
    env.set_fixed_command(command)
    obs, _ = env.reset()
    actions = []
    with torch.no_grad():
        for _ in range(int(args.seconds / env.dt)):
            a = policy(obs)
            actions.append(a.abs())
            obs, _, _, _, _ = env.step(a)
    acts = torch.stack(actions)[25:]  # skip the first half second
    print(f"{path}: cap {cap:g} raw units = {cap * float(torch.as_tensor(spec.action_scale).max()):.2f} rad; "
          f"uncapped reach {reach.min():.1f}-{reach.max():.1f} units")
    for i, v in enumerate(args.speeds):
        a = acts[:, i * args.envs:(i + 1) * args.envs]
        peak = a.amax(dim=(0, 1))
        top = torch.argsort(peak, descending=True)[:3]
        joints = ", ".join(f"{spec.joint_names[j]} {peak[j]:.2f} (reach {reach[j]:.1f})" for j in top.tolist())
        print(f"  cmd {v:g}: max |a| {a.max():.2f}, at the cap {(a >= cap - 1e-3).float().mean() * 100:.2f} % of (step, joint) entries, {(a >= cap - 1e-3).any(-1).float().mean() * 100:.1f} % of steps; "
              f"largest: {joints}")
