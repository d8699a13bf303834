"""Per-second reward of each walking-objective term for a train-seed PPO checkpoint, mean and sampled actions.

    python notes/probes/k1_reward_rates.py /tmp/k1_last.pt [--fixed vx vy yaw] [--seconds 3]
Rates are summed over the steps each env is alive in its first episode and divided by that alive time, so a
policy that falls early is not diluted. Shows what the noise of the Gaussian costs (action_rate) against
what staying up earns (alive + tracking), i.e. how much a second of survival is worth to PPO.
"""
import argparse

import torch

from gaitspan.algos.ppo import PPO, ppo_preset
from gaitspan.config.train_seed import TrainSeed
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.train.seed_training import seed_env_config
from k1_spec_before_21 import k1_spec_before_21

p = argparse.ArgumentParser()
p.add_argument("checkpoint", nargs="?", default=None, help="omit: the untrained actor (zero mean, initial noise)")
p.add_argument("--robot", default="k1_22dof")
p.add_argument("--spec", choices=["current", "old"], default="current",
               help="old: the K1 spec before #21 (for runs trained on it, e.g. runs/seed_k1_ppo_s0)")
p.add_argument("--envs", type=int, default=16)
p.add_argument("--seconds", type=float, default=3.0)
p.add_argument("--fixed", type=float, nargs=3, default=[0.0, 0.0, 0.0])
p.add_argument("--noise-scale", type=float, default=1.0, help="multiply the checkpoint's sigma by this")
args = p.parse_args()
torch.set_num_threads(1)

for stochastic in (False, True):
    torch.manual_seed(1)
    cfg = TrainSeed(robot=args.robot, algo="ppo", envs=args.envs, threads=1, seed=1)
    env = LocomotionEnv(seed_env_config(cfg), spec=k1_spec_before_21() if args.spec == "old" else None)
    agent = PPO.from_env(env, ppo_preset("cpu"))
    if args.checkpoint:
        agent.load_state_dict(torch.load(args.checkpoint, map_location="cpu", weights_only=False)["agent"])
    with torch.no_grad():
        agent.noise_log_std += torch.log(torch.tensor(args.noise_scale))
    env.set_fixed_command(torch.tensor(args.fixed).expand(args.envs, 3).clone())
    obs, _ = env.reset()
    alive = torch.ones(args.envs, dtype=torch.bool)
    sums: dict[str, torch.Tensor] = {}
    alive_steps = torch.zeros(args.envs)
    clipped = torch.zeros(args.envs)  # the per-step total clipped at zero (only_positive_rewards)
    with torch.no_grad():
        for _ in range(int(args.seconds / env.dt)):
            obs, _, reward, done, info = env.step(agent.act(obs, deterministic=not stochastic))
            clipped += reward.clamp(min=0.0) * alive / env.dt
            for name, value in info["reward_terms"].items():
                sums[name] = sums.get(name, torch.zeros(args.envs)) + value * alive
            alive_steps += alive.float()
            alive &= ~done
    t = alive_steps * env.dt
    sigma = agent.distribution(agent.normalize(obs), obs)[1].mean()
    print(f"{'sampled' if stochastic else 'mean'} actions (noise sigma {sigma:.3f} raw units), cmd {args.fixed}: "
          f"alive {t.mean():.2f} s of {args.seconds}")
    rates = {k: float((v / t).mean()) for k, v in sums.items()}
    print("  per second: " + " ".join(f"{k}={v:+.3f}" for k, v in sorted(rates.items(), key=lambda kv: kv[1])))
    print(f"  total {sum(rates.values()):+.3f}/s; clipped at zero per step {float((clipped * env.dt / t).mean()):+.3f}/s")
