"""Shared by the probes: the cpu-preset G1 growth setup with a run's PPO checkpoint loaded."""
from pathlib import Path

import torch

from gaitspan.algos.ppo import PPO
from gaitspan.config.grow import Grow, replaced
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.train.checkpoint import load_checkpoint
from gaitspan.train.grow import load_seed


def load_grow_run(run: Path, envs: int):
    """(cfg, env, actor, agent): the growth env at the end of the command ramp, RUN/last.pt's agent loaded."""
    torch.set_num_threads(1)
    torch.manual_seed(0)  # the rollout's exploration noise: one draw per call, the same every time
    cfg = replaced(Grow(), {"env": {"envs": envs, "threads": 1}}).resolved()
    ppo_cfg, actor_cfg = cfg.ppo, cfg.actor_config()
    env = LocomotionEnv(cfg.env_config(actor_cfg.wave_scales))
    env.set_training_progress(1.0)
    actor = GaitSpanActor(load_seed(None, env), env.layout, env.num_obs, env.num_actions, actor_cfg)
    env = GrowthEnv(env, actor, cfg.anchor)
    agent = PPO(env.num_obs, env.num_privileged_obs, env.num_actions, envs, ppo_cfg, "cpu", *env.action_bounds,
                actor=actor)
    agent.load_state_dict(load_checkpoint(Path(run) / "last.pt")["agent"])
    return cfg, env, actor, agent
