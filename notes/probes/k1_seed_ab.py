"""Short A/B of train-seed PPO variants on K1 from scratch: same seed, same env-step budget, one core.

    python notes/probes/k1_seed_ab.py ARM [--steps 2400] [--seconds 290] [--out /tmp/k1_ab]
ARM: baseline (train-seed PPO and the K1 spec as on main before issue #21: K1_CFG gains 80/30 legs, 4/1 arms, T1-style
leg pose, PPO init_noise_log_std -2) | noise (init_noise_log_std -2.7) | walkcfg (Booster's K1 walking gains and pose,
booster_deploy K1WalkControllerCfg, = the K1 spec after #21) | noise+walkcfg (both: train-seed after #21).
Builds the env and runner as `gaitspan train-seed --robot k1_22dof --algo ppo` does (seed_env_config, OnPolicyRunner,
ppo_preset("cpu")), trains for --steps vectorised steps of 256 envs (or --seconds), then prints the logged
episode length (TensorBoard episode/episode_length_s, last logs) and a deterministic evaluation: 32 envs with
sampled commands, 20 s, mean first-episode length, and 16 envs held at 0.5 m/s forward.
"""
import argparse
import dataclasses
from pathlib import Path

import torch
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from gaitspan.algos.ppo import ppo_preset
from gaitspan.config.train_seed import TrainSeed
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.robots import get_robot
from gaitspan.train.onpolicy_runner import OnPolicyRunner
from gaitspan.train.runner_base import RunConfig
from gaitspan.train.seed_training import seed_env_config
from k1_spec_before_21 import k1_spec_before_21

p = argparse.ArgumentParser()
p.add_argument("arm", choices=["baseline", "noise", "noise+walkcfg", "walkcfg"])
p.add_argument("--steps", type=int, default=2400)
p.add_argument("--seconds", type=float, default=290.0)
p.add_argument("--out", default="/tmp/k1_ab")
p.add_argument("--seed", type=int, default=0)
args = p.parse_args()
torch.set_num_threads(1)

spec = get_robot("k1_22dof")  # Booster's walking config (configs.py after #21)
if "walkcfg" not in args.arm:
    spec = k1_spec_before_21()
ppo_cfg = dataclasses.replace(ppo_preset("cpu"), init_noise_log_std=-2.7 if "noise" in args.arm else -2.0)

cfg = TrainSeed(robot="k1_22dof", algo="ppo", envs=256, threads=1, seed=args.seed, progress=False)
env = LocomotionEnv(seed_env_config(cfg), spec=spec)
out = Path(args.out) / f"{args.arm}_s{args.seed}"
run_cfg = RunConfig(steps=args.steps, seconds=args.seconds, seed=args.seed, checkpoint_every_minutes=1e9,
                    progress_bar=False)
runner = OnPolicyRunner(env, ppo_cfg, run_cfg, out)
result = runner.learn()
agent = runner.agent
print(f"[{args.arm} seed {args.seed}] {result.status} at {runner.global_step} vec steps ({runner.global_step * 256 / 1e6:.2f} M env steps)")

acc = EventAccumulator(str(out), size_guidance={"scalars": 0})
acc.Reload()
lengths = [s.value for s in acc.Scalars("episode/episode_length_s")]
noise = [s.value for s in acc.Scalars("train/noise_std")]
lr = [s.value for s in acc.Scalars("train/learning_rate")]
print(f"[{args.arm} seed {args.seed}] logged episode length: first {lengths[0]:.2f} s, last 5 logs {sum(lengths[-5:]) / 5:.2f} s,"
      f" max {max(lengths):.2f}; noise_std {noise[-1]:.3f}; lr last {lr[-1]:.1e}")


def evaluate(num_envs: int, fixed: tuple[float, float, float] | None) -> float:
    ecfg = seed_env_config(TrainSeed(robot="k1_22dof", algo="ppo", envs=num_envs, threads=1, seed=7))
    eval_env = LocomotionEnv(ecfg, spec=spec)
    if fixed is not None:
        eval_env.set_fixed_command(torch.tensor(fixed).expand(num_envs, 3).clone())
    obs, _ = eval_env.reset()
    end = torch.full((num_envs,), 20.0)
    alive = torch.ones(num_envs, dtype=torch.bool)
    with torch.no_grad():
        for t in range(int(20.0 / eval_env.dt)):
            obs, _, _, done, info = eval_env.step(agent.act(obs))
            new = done & alive & info["fell"]
            end[new] = (t + 1) * eval_env.dt
            alive &= ~done
            if not alive.any():
                break
    return float(end.mean())


print(f"[{args.arm} seed {args.seed}] deterministic first episode: sampled commands {evaluate(32, None):.2f} s,"
      f" 0.5 m/s forward {evaluate(16, (0.5, 0.0, 0.0)):.2f} s, standing {evaluate(16, (0.0, 0.0, 0.0)):.2f} s (of 20)")
