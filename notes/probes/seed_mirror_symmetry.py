"""How left/right symmetric is a released seed under the env's mirror maps? (PPO symmetry, issue 20)

Rolls the seed in the G1 / T1 env (randomisation off, commands of the walking range) and compares
seed(mirror(obs)) with mirror(seed(obs)): a small relative error says the mirror maps are right and the
mirrored wave cache (GrowthEnv.mirror_obs) is close to the mirrored state's own waves.

    python notes/probes/seed_mirror_symmetry.py --robot g1_29dof
"""
import argparse

import torch

from gaitspan.assets import find_asset
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.policies.seed import SeedPolicy

parser = argparse.ArgumentParser()
parser.add_argument("--robot", default="g1_29dof")
parser.add_argument("--steps", type=int, default=150)
args = parser.parse_args()
torch.set_num_threads(1)
cfg = EnvConfig(robot=args.robot, num_envs=16, nthread=1, seed=0)
cfg.randomization.enabled = False
env = LocomotionEnv(cfg)
seed = SeedPolicy.from_onnx(find_asset(f"seeds/holosoma/fastsac_{args.robot}.onnx"), layout=env.layout)
obs, _ = env.reset()
errors, norms = [], []
with torch.no_grad():
    for t in range(args.steps):
        a = seed(obs)
        if t >= 50:
            a_m = seed(env.mirror_obs(obs))
            errors.append((a_m - env.mirror_actions(a)).norm(dim=-1))
            norms.append(a.norm(dim=-1))
        obs, *_ = env.step(a)
err, norm = torch.cat(errors), torch.cat(norms)
print(f"{args.robot}: |seed(m(s)) - m(seed(s))| mean {err.mean():.3f}, |seed(s)| mean {norm.mean():.3f}, "
      f"relative {float(err.mean() / norm.mean()):.3f}")
# a wrong mirror (identity) for scale
with torch.no_grad():
    a, a_id = seed(obs), seed(env.mirror_obs(obs))
print(f"  for scale, |seed(m(s)) - seed(s)| (no action mirror) relative {float((a_id - a).norm(dim=-1).mean() / a.norm(dim=-1).mean()):.3f}")
