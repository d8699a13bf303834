"""Per-term reward sums (per second) of a policy at fixed commanded speeds, under the growth objective.

    python notes/probes/reward_terms_at_speed.py POLICY.pt [--robot R] [--speeds 0.5 1.0 2.0]
        [--comp-share S] [--after-flight]
Shows which terms pay and which cost at each speed (why a policy stops short of a fast command).
"""
import argparse
import torch

from gaitspan.config.eval import SweepConfig
from gaitspan.config.rewards import HSlipConfig, TaskRewardConfig
from gaitspan.eval.sweep import sweep_env
from gaitspan.policies.loading import load_policy
from gaitspan.rewards.manager import RewardManager
from gaitspan.rewards.task import reward_terms

p = argparse.ArgumentParser()
p.add_argument("policy")
p.add_argument("--robot", default="g1_29dof")
p.add_argument("--after-flight", action="store_true", help="grow --hslip-stance-after-flight")
p.add_argument("--comp-share", type=float, default=1.0, help="H-SLIP compression share (grow --hslip-comp-share)")
p.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0, 2.0])
p.add_argument("--envs", type=int, default=8)
p.add_argument("--seconds", type=float, default=10.0)
p.add_argument("--relative-sigma", type=float, default=1.0)
args = p.parse_args()
torch.set_num_threads(1)
cfg = SweepConfig(robot=args.robot, speeds=tuple(args.speeds), envs_per_speed=args.envs, seconds=args.seconds,
                  nthread=1)
env = sweep_env(cfg)
hslip = HSlipConfig(comp_share=args.comp_share, stance_after_flight=args.after_flight)
env.cfg.rewards = TaskRewardConfig(hslip=hslip, lin_vel_sigma_speed_ref=args.relative_sigma, feet_phase_seed_gated=True)
env.rewards = RewardManager(reward_terms(env.cfg.rewards), env.dt, env.num_envs, env.device)
policy = load_policy(args.policy, env)
command = torch.zeros(env.num_envs, 3)
command[:, 0] = torch.tensor(args.speeds).repeat_interleave(args.envs)
env.set_fixed_command(command)
obs, _ = env.reset()
steps = int(args.seconds / env.dt)
with torch.no_grad():
    for _ in range(steps):
        obs, _, _, done, info = env.step(policy(obs))
e = args.envs
sums = env.rewards.sums.sums
names = sorted(sums)
print("per-second reward by term (envs that fell restart their sums)")
print(f"{'term':>22} " + " ".join(f"{v:>8.2f}" for v in args.speeds))
for name in names:
    buf = sums[name] / (env.episode_step.float().clamp(min=1) * env.dt)
    print(f"{name:>22} " + " ".join(f"{float(buf[i*e:(i+1)*e].mean()):8.3f}" for i in range(len(args.speeds))))
