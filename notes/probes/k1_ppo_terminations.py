"""What ends the episodes of a train-seed PPO checkpoint: cause (height < 0.5 h* / tilt > 60 deg), time, command.

    python notes/probes/k1_ppo_terminations.py /tmp/k1_last.pt [--envs 16] [--seconds 20] [--stochastic]
        [--fixed vx vy yaw] [--no-rand] [--spec old]   (old: for runs trained before #21, e.g. runs/seed_k1_ppo_s0)
The agent is rebuilt as `gaitspan train-seed --resume` builds it (seed_env_config + PPO.from_env + ppo_preset('cpu'))
and its checkpoint's agent state loaded. Each env runs until its first termination (the env auto-resets; only
the first episode of each env is counted). Prints per-episode cause, fall time, command at the fall, fall
direction (sign of projected gravity x / y at the fall: the side the robot tips to), and a table by command class.
"""
import argparse

import torch

from gaitspan.algos.ppo import PPO, ppo_preset
from gaitspan.config.train_seed import TrainSeed
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.train.seed_training import seed_env_config
from k1_spec_before_21 import k1_spec_before_21

p = argparse.ArgumentParser()
p.add_argument("checkpoint")
p.add_argument("--robot", default="k1_22dof")
p.add_argument("--envs", type=int, default=16)
p.add_argument("--seconds", type=float, default=20.0)
p.add_argument("--stochastic", action="store_true", help="sample the Gaussian as in training (default: its mean)")
p.add_argument("--fixed", type=float, nargs=3, default=None, help="hold this command (vx vy yaw) in every env")
p.add_argument("--no-rand", action="store_true")
p.add_argument("--seed", type=int, default=1)
p.add_argument("--spec", choices=["current", "old"], default="current",
               help="old: K1's gains/pose before the booster_deploy walking config (for runs trained on it)")
args = p.parse_args()
torch.set_num_threads(1)
torch.manual_seed(args.seed)

cfg = TrainSeed(robot=args.robot, algo="ppo", envs=args.envs, threads=1, seed=args.seed, randomization=not args.no_rand)
env = LocomotionEnv(seed_env_config(cfg), spec=k1_spec_before_21() if args.spec == "old" else None)
state = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
agent = PPO.from_env(env, ppo_preset("cpu"))
agent.load_state_dict(state["agent"])
if args.fixed is not None:
    env.set_fixed_command(torch.tensor(args.fixed).expand(args.envs, 3).clone())
obs, priv = env.reset()
n, steps = args.envs, int(args.seconds / env.dt)
end_t = torch.full((n,), float("nan"))
cause = [""] * n
cmd_at_end = torch.zeros(n, 3)
grav_at_end = torch.zeros(n, 3)
h_star = env.spec.base_height_target
sat = []
vel_sum, vel_steps = torch.zeros(n, 3), torch.zeros(n)
with torch.no_grad():
    for t in range(steps):
        actions = agent.act(obs, deterministic=not args.stochastic)
        sat.append(((actions - agent.action_low).abs() < 1e-4) | ((actions - agent.action_high).abs() < 1e-4))
        cmd = env.command.clone()
        obs, priv, _, done, info = env.step(actions)
        running = end_t.isnan() & ~done
        vel_sum[running] += priv[running][:, env.obs_blocks.privileged][:, 0:3]  # base_lin_vel (root frame)
        vel_steps += running.float()
        new = done & end_t.isnan()
        if new.any():
            # the fall's cause from the pre-reset observations (the env has already reset these rows)
            pre_obs, pre_priv = info["observations_next"]
            grav = pre_obs[:, env.layout.slice("projected_gravity")]
            height = pre_priv[:, env.obs_blocks.privileged][:, 3]  # PRIVILEGED_TERMS: lin vel (3), height (1)
            for i in new.nonzero().flatten().tolist():
                end_t[i], cmd_at_end[i], grav_at_end[i] = (t + 1) * env.dt, cmd[i], grav[i]
                low = bool(height[i] < env.cfg.min_base_height_frac * h_star)
                tilted = bool(grav[i, 2] > -env.cfg.max_tilt_cos)
                cause[i] = "+".join(c for c, on in (("height", low), ("tilt", tilted)) if on) if info["fell"][i] else "timeout"
        if not end_t.isnan().any():
            break
sat = torch.stack(sat).float().mean(dim=(0, 1))


def kind(c: torch.Tensor) -> str:
    if c.abs().sum() == 0:
        return "stand"
    big = c.abs().argmax().item()
    return ("fwd/back", "lateral", "yaw")[big]


print(f"{'env':>3} {'t_end':>6} {'cause':>12} {'vx':>6} {'vy':>6} {'yaw':>6}  class     g_x    g_y")
for i in range(n):
    c = cmd_at_end[i]
    print(f"{i:3d} {end_t[i]:6.2f} {cause[i] or 'running':>12} {c[0]:6.2f} {c[1]:6.2f} {c[2]:6.2f}  {kind(c):8s} "
          f"{grav_at_end[i, 0]:6.2f} {grav_at_end[i, 1]:6.2f}")
fin = end_t.nan_to_num(args.seconds)
print(f"mean first-episode length {fin.mean():.2f} s (median {fin.median():.2f}); causes:",
      {c: cause.count(c) for c in set(cause)})
v = vel_sum / vel_steps.clamp(min=1)[:, None]
print(f"mean root-frame velocity while up: vx {v[:, 0].mean():+.3f} vy {v[:, 1].mean():+.3f} (commanded, mean over"
      f" envs: vx {cmd_at_end[:, 0].mean():+.3f} vy {cmd_at_end[:, 1].mean():+.3f})")
print("action saturation share per joint (at the box edge):",
      " ".join(f"{name[:10]}={s:.2f}" for name, s in zip(env.spec.joint_names, sat.tolist()) if s > 0.05) or "none > 5%")
