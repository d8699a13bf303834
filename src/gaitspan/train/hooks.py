"""The runners' extension point: a hook reshapes each step's reward from the policy's outputs and logs extras.

Subclass `TrainingHook` and override what you need; the runners call every method (no probing). GaitSpan's
objective (`train.objective.GrowthObjective`: the env's reward plus the self-anchored terms), the energy
penalty of the multi-expert baseline and AMP's style reward are hooks.

Per step the runners call ``on_step`` and then ``pop_episode_log``; ``on_reset`` after every env.reset()
(the start of each learn() call), ``on_log`` at each log point.
"""

from __future__ import annotations

import torch


class TrainingHook:
    """No-op defaults: the reward passes through, nothing is logged or checkpointed."""

    def bind(self, agent) -> None:
        """Called once with the learner (its normaliser and last actor parts are there)."""

    def on_step(self, obs: torch.Tensor, actions: torch.Tensor, next_obs: torch.Tensor, reward: torch.Tensor,
                done: torch.Tensor, info: dict) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The step's reward, reshaped, and scalars to log (means over the log interval, as train/<key>)."""
        return reward, {}

    def on_reset(self) -> None:
        """Every env was reset: per-env state (last actions, running sums) starts again."""

    def pop_episode_log(self) -> dict[str, float]:
        """Values of the episodes the last on_step ended (means over those envs, e.g. rew_<term> sums), logged as
        episode/<key> beside the env's info["episode"]; empty when none ended. Clears them."""
        return {}

    def on_log(self, writer, step: int) -> None:
        """Extra TensorBoard data at each log point."""

    def state_dict(self) -> dict:
        """Plain-data state the checkpoint keeps (none by default)."""
        return {}

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output."""
        pass
