"""How much of a grown policy's action comes from the GaitWave memory and how much from the residual, at one
commanded speed: per step, |a_wave - a_seed^(0)| (what the coefficients add to the seed's own wave) and
|s tanh(mean)| (the residual), mean L2 over envs and steps, with the coefficients alpha_k (mean, p5, p95).

    python notes/probes/wave_vs_residual.py ROBOT POLICY.pt [SPEED ...] [--envs N]

Randomisation on, fixed command, 10 s after 5 s of start-up, deterministic actions.
"""
import sys

import numpy as np
import torch

from gaitspan.config.eval import SweepConfig
from gaitspan.eval.sweep import match_observation, sweep_env
from gaitspan.policies.loading import load_policy


def main() -> None:
    robot, path = sys.argv[1], sys.argv[2]
    args = sys.argv[3:]
    envs = int(args[args.index("--envs") + 1]) if "--envs" in args else 8
    speeds = [float(a) for a in args if not a.startswith("--") and a != str(envs)] or [2.0]
    torch.set_num_threads(1)
    for speed in speeds:
        env = sweep_env(SweepConfig(robot=robot, speeds=(speed,), envs_per_speed=envs, seconds=15.0, nthread=1))
        policy = load_policy(path, env)
        match_observation(env, policy)
        command = torch.zeros(env.num_envs, 3)
        command[:, 0] = speed
        env.set_fixed_command(command)
        obs, _ = env.reset()
        actor = policy.actor
        waves, residuals, seeds, alphas = [], [], [], []
        for t in range(int(15.0 / env.dt)):
            with torch.no_grad():
                obs_norm = policy.normalize(obs)
                parts = actor.forward_parts(obs_norm, obs)
                action = policy(obs)
            if t * env.dt >= 5.0:
                scale = parts["residual_scale"].expand_as(parts["mean"])
                residual = scale * torch.tanh(parts["mean"])
                waves.append((parts["a_wave"] - parts["a_seed"][0]).norm(dim=-1))
                residuals.append(residual.norm(dim=-1))
                seeds.append(parts["a_seed"][0].norm(dim=-1))
                alphas.append(parts["alpha"])
            obs, *_ = env.step(action)
        alpha = torch.cat(alphas).numpy()
        print(f"{robot} {path} cmd {speed}: |a_seed^(0)| {torch.cat(seeds).mean():.3f}, "
              f"|a_wave - a_seed^(0)| {torch.cat(waves).mean():.3f}, |residual| {torch.cat(residuals).mean():.3f} "
              "(raw action units, L2 over joints)")
        print("  alpha_k mean " + " ".join(f"{m:+.3f}" for m in alpha.mean(0))
              + " | p5 " + " ".join(f"{m:+.3f}" for m in np.percentile(alpha, 5, axis=0))
              + " | p95 " + " ".join(f"{m:+.3f}" for m in np.percentile(alpha, 95, axis=0)))


if __name__ == "__main__":
    main()
