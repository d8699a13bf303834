"""Reward terms as named pure torch functions of step state, declared with weights, params and gates.

* ``manager``: :class:`RewardTerm` and :class:`RewardManager`, the one way terms become a reward
  (weight x dt x gate x term, total, named parts, per-episode sums); the regime gate g_dyn.
* ``state``: :class:`RewardState`, the batched tensors the env fills each control step.
* ``task``: the paper's general reward table (:func:`reward_terms`, with H-SLIP) and :func:`compute_reward`.
* ``hslip``: H-SLIP virtual-leg shaping (:func:`hslip_reward_terms`, nested in TaskRewardConfig.hslip).
* ``anchor``: self-anchored regularization (:func:`sa_reward_terms`), phase prototypes, action history.
* ``objective``: the SA group with its state (:class:`SelfAnchorTerms`).
"""

from gaitspan.rewards.anchor import ActionHistory, AnchorConfig, AnchorInputs, PhasePrototypes, sa_reward_terms
from gaitspan.rewards.hslip import HSlipConfig, hslip_reward_terms
from gaitspan.rewards.manager import (
    EpisodeSums,
    RewardManager,
    RewardTerm,
    assemble_objective,
    dynamic_gate,
    regime_gates,
)
from gaitspan.rewards.objective import SelfAnchorTerms
from gaitspan.rewards.state import LEG_LEVELS, RewardState, leg_lengths
from gaitspan.rewards.task import TaskRewardConfig, compute_reward, reward_terms, step_gates

__all__ = [
    "ActionHistory",
    "AnchorConfig",
    "AnchorInputs",
    "EpisodeSums",
    "HSlipConfig",
    "LEG_LEVELS",
    "PhasePrototypes",
    "RewardManager",
    "RewardState",
    "RewardTerm",
    "SelfAnchorTerms",
    "TaskRewardConfig",
    "assemble_objective",
    "compute_reward",
    "dynamic_gate",
    "hslip_reward_terms",
    "leg_lengths",
    "regime_gates",
    "reward_terms",
    "sa_reward_terms",
    "step_gates",
]
