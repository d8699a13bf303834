"""Reward terms as named pure torch functions of env state, with typed weight configs.

* ``state``: :class:`RewardState`, the batched tensors the env fills each control step.
* ``task``: the paper's general reward table and :func:`compute_reward` (sum_i w_i dt r_i).
* ``hslip``: H-SLIP virtual-leg shaping (nested in TaskRewardConfig.hslip).
* ``anchor``: self-anchored regularization (subtracted with lambda_SA), phase prototypes, action history.
* ``objective``: the whole objective as named per-step contributions (:func:`assemble_objective`), the SA
  group with its state (:class:`SelfAnchorTerms`) and per-episode sums (:class:`EpisodeSums`).
"""

from gaitspan.rewards.anchor import (
    ActionHistory,
    AnchorConfig,
    AnchorInputs,
    PhasePrototypes,
    as_reward_terms,
    self_anchored_loss,
)
from gaitspan.rewards.hslip import HSlipConfig, dynamic_gate, hslip_reward, hslip_terms
from gaitspan.rewards.objective import EpisodeSums, SelfAnchorTerms, assemble_objective
from gaitspan.rewards.state import LEG_LEVELS, RewardState, leg_lengths
from gaitspan.rewards.task import TASK_TERMS, TaskRewardConfig, compute_reward

__all__ = [
    "ActionHistory",
    "AnchorConfig",
    "AnchorInputs",
    "EpisodeSums",
    "HSlipConfig",
    "LEG_LEVELS",
    "PhasePrototypes",
    "RewardState",
    "SelfAnchorTerms",
    "TASK_TERMS",
    "TaskRewardConfig",
    "as_reward_terms",
    "assemble_objective",
    "compute_reward",
    "dynamic_gate",
    "hslip_reward",
    "hslip_terms",
    "leg_lengths",
    "self_anchored_loss",
]
