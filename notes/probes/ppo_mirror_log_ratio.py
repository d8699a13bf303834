"""Do the mirrored rows' PPO log-ratios blow up where the original rows' do not? (issue 20 item 1)

One rollout (4 envs x 24 steps) of the G1-29 growth env, then one PPO update with symmetry augmentation; after
every mini-batch step, log pi_new - log pi_old over ALL rows of the rollout, original and mirrored halves apart,
and the z-scores |m(a) - mu(m(s))| / sigma of the mirrored actions at the start. Run for a fresh agent and
for a run's checkpoint (default: the diverged symmetry-augmentation run).

    python notes/probes/ppo_mirror_log_ratio.py [--run /work/main/runs/g1_sym_aug_s0]
"""
import argparse
import dataclasses
from pathlib import Path

import torch

from gaitspan.algos.ppo import PPO, gaussian_log_prob
from gaitspan.config.grow import Grow, replaced
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.train.checkpoint import load_checkpoint
from gaitspan.train.grow import load_seed

parser = argparse.ArgumentParser()
parser.add_argument("--run", type=Path, default=Path("/work/main/runs/g1_sym_aug_s0"))
parser.add_argument("--envs", type=int, default=4)
args = parser.parse_args()


def build(checkpoint: Path | None):
    torch.manual_seed(0)
    cfg = replaced(Grow(), {"env": {"envs": args.envs, "threads": 1}}).resolved()
    ppo_cfg = dataclasses.replace(cfg.ppo, symmetry_augmentation=True)
    actor_cfg = cfg.actor_config()
    loco = LocomotionEnv(cfg.env_config(actor_cfg.wave_scales))
    loco.set_training_progress(1.0)
    actor = GaitSpanActor(load_seed(None, loco), loco.layout, loco.num_obs, loco.num_actions, actor_cfg)
    env = GrowthEnv(loco, actor, cfg.anchor)
    agent = PPO(env.num_obs, env.num_privileged_obs, env.num_actions, args.envs, ppo_cfg, "cpu", *env.action_bounds,
                actor=actor, mirror=env)
    if checkpoint is not None:
        agent.load_state_dict(load_checkpoint(checkpoint)["agent"])
    return env, agent


def stats(x: torch.Tensor) -> str:
    a = x.abs()
    return (f"median|.| {a.median():7.2f}  p99 {a.quantile(0.99):8.2f}  max {a.max():9.2f}  "
            f">20: {float((a > 20).float().mean()):5.1%}")


def probe(label: str, checkpoint: Path | None) -> None:
    env, agent = build(checkpoint)
    obs, priv = env.reset()
    agent.observe(obs, priv)
    with torch.no_grad():
        for _ in range(agent.cfg.num_steps_per_env):
            actions, parts = agent.explore(obs, priv)
            obs, priv, reward, done, info = env.step(actions, parts)
            agent.process_env_step(reward, done, info["time_outs"])
            agent.observe(obs, priv)
        agent.compute_returns(priv)
    flat = agent.storage.flat()
    mirrored = agent._mirrored_rollout(flat)
    z = ((mirrored["actions"] - mirrored["mu"]) / mirrored["sigma"]).abs()
    z_orig = ((flat["actions"] - flat["mu"]) / flat["sigma"]).abs()
    asym = (mirrored["mu"] - env.mirror_actions(flat["mu"])).square().mean()
    print(f"== {label}: lr {agent.learning_rate:.1e}, sigma mean {flat['sigma'].mean():.4f}, "
          f"symmetry loss at collection {asym:.4f}")
    print(f"   |z| of stored actions: original mean {z_orig.mean():.2f} max {z_orig.max():.1f}; "
          f"mirrored mean {z.mean():.2f} max {z.max():.1f}")

    step = [0]
    original_step = agent.optimizer.step

    def step_and_measure(*a, **k):
        out = original_step(*a, **k)
        step[0] += 1
        with torch.no_grad():
            for half, rows in (("orig", flat), ("mirr", mirrored)):
                mu, sigma = agent.distribution(rows["obs_norm"], rows["obs_raw"])
                log_ratio = gaussian_log_prob(rows["actions"], mu, sigma) - rows["log_probs"]
                print(f"   step {step[0]:2d} {half}: log-ratio {stats(log_ratio)}")
        return out

    agent.optimizer.step = step_and_measure
    metrics = agent.update()
    print(f"   update: symmetry_loss {float(metrics['symmetry_loss']):.4f}, approx_kl {float(metrics['approx_kl']):.4f}, "
          f"clip_fraction {float(metrics['clip_fraction']):.3f}, lr after {agent.learning_rate:.1e}")


torch.set_num_threads(1)
probe("fresh agent", None)
if (args.run / "last.pt").exists():
    probe(f"checkpoint {args.run}/last.pt", args.run / "last.pt")
