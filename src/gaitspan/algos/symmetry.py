"""Left/right symmetry augmentation: append the mirrored copy of every sampled transition."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from gaitspan.algos.replay import TransitionBatch
from gaitspan.envs.vec_env import MirroredEnv

MirrorFn = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class SymmetryAugmenter:
    """Mirrors obs, privileged obs and actions with the env's functions; rewards and terminals are
    mirror-invariant, so they are repeated."""

    mirror_obs: MirrorFn
    mirror_priv_obs: MirrorFn
    mirror_actions: MirrorFn

    @classmethod
    def from_env(cls, env: object) -> SymmetryAugmenter | None:
        """None when the env is no `MirroredEnv` (lacks a mirror function): symmetry then stays off."""
        if not isinstance(env, MirroredEnv):
            return None
        return cls(env.mirror_obs, env.mirror_priv_obs, env.mirror_actions)

    def mirror(self, batch: TransitionBatch) -> TransitionBatch:
        """The batch's left/right mirror image (rewards and terminals unchanged)."""
        return TransitionBatch(
            obs=self.mirror_obs(batch.obs),
            priv_obs=self.mirror_priv_obs(batch.priv_obs),
            actions=self.mirror_actions(batch.actions),
            rewards=batch.rewards,
            terminals=batch.terminals,
            next_obs=self.mirror_obs(batch.next_obs),
            next_priv_obs=self.mirror_priv_obs(batch.next_priv_obs),
        )

    def augment(self, batch: TransitionBatch) -> TransitionBatch:
        """[original; mirrored] — twice the batch."""
        return TransitionBatch.cat([batch, self.mirror(batch)])
