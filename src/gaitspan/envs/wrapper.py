"""`EnvWrapper`: the base of the training wrappers that finish a step's observation or reward around a
`LocomotionEnv` (the growth env `envs.growth_env.GrowthEnv`, the multi-expert energy penalty
`train.baselines.EnergyPenaltyEnv`, AMP's style reward `train.amp.AMPStyleEnv`).

It forwards, by name, the `envs.vec_env.VecEnv` contract, the mirror maps, the checkpointed state and the
curriculum progress, plus the few env attributes the training code reads (spec, cfg, layout, obs_blocks): what a
wrapper offers is written here, nothing is forwarded implicitly. A subclass overrides ``step`` (and what it
changes of the observation).

State: a wrapper that keeps state of its own for the reward (SA prototypes, a discriminator) saves it under
``REWARD_STATE_KEY`` of its state_dict, beside its env's keys. Checkpoints written before issue #23 held that
state in a runner hook's ``"hook"`` entry; `train.checkpoint.RunCheckpoints` hands it over under this key, so
one reward wrapper per env (none is stacked on another today).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import torch

from gaitspan.envs.observations import ObsBlocks
from gaitspan.envs.vec_env import REWARD_STATE_KEY, ActorParts

if TYPE_CHECKING:
    from gaitspan.envs.locomotion import LocomotionEnv

__all__ = ["REWARD_STATE_KEY", "EnvWrapper"]


class EnvWrapper:
    """``EnvWrapper(env)``: ``env``'s contract, forwarded; subclasses change ``step``/``reset`` and their state."""

    def __init__(self, env: LocomotionEnv):
        self.env = env

    # ---------------------------------------------------------------- sizes and box (VecEnv)
    @property
    def num_envs(self) -> int:
        return self.env.num_envs

    @property
    def num_obs(self) -> int:
        """Width of the actor observation (the wrapped env's unless a subclass appends a block)."""
        return self.obs_blocks.num_obs

    @property
    def num_privileged_obs(self) -> int:
        return self.env.num_privileged_obs

    @property
    def num_actions(self) -> int:
        return self.env.num_actions

    @property
    def device(self) -> torch.device:
        return self.env.device

    @property
    def dt(self) -> float:
        return self.env.dt

    @property
    def action_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.env.action_bounds

    # ---------------------------------------------------------------- what training code reads of the env
    @property
    def obs_blocks(self) -> ObsBlocks:
        """The observations' named column blocks (`envs.observations.ObsBlocks`)."""
        return self.env.obs_blocks

    @property
    def spec(self):
        """The robot (`robots.RobotSpec`): name, joints, action scale."""
        return self.env.spec

    @property
    def cfg(self):
        """The wrapped env's `config.env.EnvConfig`."""
        return self.env.cfg

    @property
    def layout(self):
        """The seed observation layout (`envs.observations.ObsLayout`)."""
        return self.env.layout

    # ---------------------------------------------------------------- stepping
    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        return self.env.reset()

    def step(self, actions: torch.Tensor, parts: ActorParts | None = None
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        return self.env.step(actions, parts)

    def set_training_progress(self, progress: float) -> None:
        self.env.set_training_progress(progress)

    # ---------------------------------------------------------------- symmetry (MirroredEnv)
    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor:
        return self.env.mirror_obs(obs)

    def mirror_priv_obs(self, priv: torch.Tensor) -> torch.Tensor:
        return self.env.mirror_priv_obs(priv)

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return self.env.mirror_actions(actions)

    # ---------------------------------------------------------------- checkpoint (CheckpointedEnv)
    def state_dict(self) -> dict:
        """The wrapped env's state (a subclass adds its own under ``REWARD_STATE_KEY``)."""
        return self.env.state_dict()

    def load_state_dict(self, state: dict) -> None:
        self.env.load_state_dict(state)
