"""Self-anchored (SA) regularization (paper appendix "Self-Anchored Regularization", Sec. 3 eq. total_objective).

    r_total = r_task + lambda_H-SLIP r_H-SLIP - lambda_SA L_SA

L_SA = sum of the weighted terms below, each a pure, batched (N,) function of policy outputs and
state features; all are >= 0 and differentiable in the actions. :func:`sa_reward_terms` declares the
per-step ones as reward terms (weight -lambda_SA w_j) for the reward manager:

* seed anchoring        g_seed ||a - a_seed||^2, g_seed = 1 - g_dyn (manager.dynamic_gate);
* residual compactness  ||a_res||^2;
* phase self-similarity ||f - fbar_bin(phi)||^2 with EMA prototypes per phase bin (PhasePrototypes);
* temporal consistency  ReLU(sim(a_seed_t, a_seed_t-1) - sim(a_t, a_t-1)), cosine sim with eps;
* coefficient anchor    w(v) ||alpha - beta||^2, w = 1 - g_dyn + w_min (stronger at low speed),
  beta = (1.0, 0.25, 0.10, 0.05) over the rhythm scales (1.0, 1.25, 1.5, 2.0).

The paper gives no lambdas, bin count or EMA rate: the AnchorConfig defaults are ours.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import torch
from torch import Tensor, nn

from gaitspan.config.rewards import AnchorConfig
from gaitspan.rewards.manager import RewardTerm


@dataclass
class AnchorInputs:
    """Per-step inputs of L_SA, batched over N envs (D actions, K rhythm scales, F features)."""

    actions: Tensor  # (N,D) final action a_t = clip(a_wave + a_res)
    seed_actions: Tensor  # (N,D) a_seed_t, the frozen seed queried at its own rhythm (scale 1.0)
    residual: Tensor  # (N,D) a_res_t
    last_actions: Tensor  # (N,D) a_{t-1}
    last_seed_actions: Tensor  # (N,D) a_seed_{t-1}
    alpha: Tensor  # (N,K) wave coefficients from the memory
    g_dyn: Tensor  # (N,) dynamic gate of the commanded speed (manager.dynamic_gate)
    features: Tensor | None = None  # (N,F) f_t = phi(s_t), see self_similarity_features
    phase: Tensor | None = None  # (N,) rad in [-pi, pi), locomotion phase used for the bins


def seed_anchor(actions: Tensor, seed_actions: Tensor) -> Tensor:
    """||a - a_seed||^2 (its term is gated by g_seed = 1 - g_dyn, see sa_reward_terms)."""
    return (actions - seed_actions).square().sum(-1)


def residual_compactness(residual: Tensor) -> Tensor:
    """||a_res||^2."""
    return residual.square().sum(-1)


def cosine_similarity(x: Tensor, y: Tensor, eps: float = 1e-6) -> Tensor:
    """x.y / (||x|| ||y|| + eps), over the last axis (eps outside the product, as in the paper)."""
    return (x * y).sum(-1) / (torch.linalg.vector_norm(x, dim=-1) * torch.linalg.vector_norm(y, dim=-1) + eps)


def temporal_consistency(
    actions: Tensor, last_actions: Tensor, seed_actions: Tensor, last_seed_actions: Tensor, eps: float = 1e-6
) -> Tensor:
    """ReLU(sim(a_seed_t, a_seed_t-1) - sim(a_t, a_t-1)): > 0 only when the policy is less smooth than the seed."""
    seed_sim = cosine_similarity(seed_actions, last_seed_actions, eps)
    policy_sim = cosine_similarity(actions, last_actions, eps)
    return torch.relu(seed_sim - policy_sim)


def coefficient_weight(g_dyn: Tensor, w_min: float = 0.1) -> Tensor:
    """w(v) = 1 - g_dyn + w_min: ~1 + w_min at walking speed, w_min well above the seed's range."""
    return 1.0 - g_dyn + w_min


def coefficient_anchor(alpha: Tensor, beta: Tensor, weight: Tensor) -> Tensor:
    """w(v) ||alpha - beta||^2; alpha (N,K), beta (K,)."""
    return weight * (alpha - beta).square().sum(-1)


def self_similarity_features(
    dof_pos: Tensor,
    dof_vel: Tensor,
    projected_gravity: Tensor,
    default_pose: Tensor | None = None,
    dof_vel_scale: float = 0.05,
) -> Tensor:
    """f = phi(s) = (q - q_def, dq * dof_vel_scale, g_proj): (N, 2D + 3). Scaling keeps the parts commensurate."""
    q = dof_pos if default_pose is None else dof_pos - default_pose
    return torch.cat((q, dof_vel * dof_vel_scale, projected_gravity), dim=-1)


def phase_bin(phase: Tensor, num_bins: int) -> Tensor:
    """(N,) long bin index of a phase in radians; [-pi, pi) maps onto 0 .. num_bins-1 (wrapped)."""
    x = torch.remainder(phase + math.pi, 2.0 * math.pi) / (2.0 * math.pi)
    return torch.clamp((x * num_bins).long(), 0, num_bins - 1)


class PhasePrototypes(nn.Module):
    """EMA feature prototype per phase bin; buffers only, so no gradient ever flows into them.

    ``update`` folds a whole batch in one EMA step per bin: fbar_j <- (1 - mu) fbar_j + mu mean_j(f),
    mean_j over the envs in bin j this step (a batched scatter, no loop over envs). A bin's first
    update sets it to that mean, so prototypes start unbiased; until then its loss is 0.
    """

    def __init__(self, num_bins: int, feature_dim: int, momentum: float = 0.01):
        super().__init__()
        self.num_bins, self.momentum = num_bins, momentum
        self.register_buffer("prototypes", torch.zeros(num_bins, feature_dim))
        self.register_buffer("initialized", torch.zeros(num_bins, dtype=torch.bool))

    def bins(self, phase: Tensor) -> Tensor:
        return phase_bin(phase, self.num_bins)

    def reset(self, env_ids: Tensor) -> None:
        """Nothing to reset: the prototypes are statistics over every env's episodes, not one env's."""

    def loss(self, features: Tensor, phase: Tensor) -> Tensor:
        """(N,) ||f - fbar_bin(phase)||^2 (prototype detached; 0 for a bin never updated)."""
        j = self.bins(phase)
        proto = self.prototypes[j].detach()
        return (features - proto).square().sum(-1) * self.initialized[j]

    @torch.no_grad()
    def update(self, features: Tensor, phase: Tensor) -> None:
        j = self.bins(phase)
        f = features.detach().to(self.prototypes.dtype)
        sums = torch.zeros_like(self.prototypes).index_add_(0, j, f)
        counts = torch.bincount(j, minlength=self.num_bins).to(f.dtype)
        seen = counts > 0
        mean = sums / counts.clamp_min(1.0).unsqueeze(-1)
        ema = (1.0 - self.momentum) * self.prototypes + self.momentum * mean
        new = torch.where(self.initialized.unsqueeze(-1), ema, mean)
        self.prototypes.copy_(torch.where(seen.unsqueeze(-1), new, self.prototypes))
        self.initialized |= seen


class ActionHistory:
    """a_{t-1} and a_seed_{t-1} of the temporal term, per env; zero at an episode's start (`reset`)."""

    def __init__(self, num_envs: int, num_actions: int, device: torch.device | str = "cpu"):
        self.actions = torch.zeros(num_envs, num_actions, device=device)
        self.seed_actions = torch.zeros(num_envs, num_actions, device=device)

    def update(self, actions: Tensor, seed_actions: Tensor) -> None:
        self.actions, self.seed_actions = actions.detach(), seed_actions.detach()

    def reset(self, env_ids: Tensor) -> None:
        """Zero the history of ``env_ids`` (long indices), whose episodes start again."""
        self.actions = self.actions.index_fill(0, env_ids, 0.0)
        self.seed_actions = self.seed_actions.index_fill(0, env_ids, 0.0)

    def state_dict(self) -> dict[str, Tensor]:
        return {"last_actions": self.actions, "last_seed": self.seed_actions}

    def load_state_dict(self, state: dict[str, Tensor]) -> None:
        self.actions, self.seed_actions = state["last_actions"], state["last_seed"]


def _seed_anchor(x: AnchorInputs) -> Tensor:
    return seed_anchor(x.actions, x.seed_actions)


def _residual(x: AnchorInputs) -> Tensor:
    return residual_compactness(x.residual)


def _self_similarity(x: AnchorInputs, prototypes: PhasePrototypes) -> Tensor:
    return prototypes.loss(x.features, x.phase)


def _temporal(x: AnchorInputs, eps: float) -> Tensor:
    return temporal_consistency(x.actions, x.last_actions, x.seed_actions, x.last_seed_actions, eps)


def sa_reward_terms(cfg: AnchorConfig, prototypes: PhasePrototypes) -> dict[str, RewardTerm]:
    """-lambda_SA L_SA as reward terms of AnchorInputs (zero weights included; the manager drops them, and the names
    in ``cfg.disabled``): sa_seed_anchor (gated by g_seed), sa_residual, sa_self_similarity (reads ``prototypes``),
    sa_temporal (config.rewards.SA_TERM_NAMES); then ``cfg.extra``, each its reward weight times lambda_SA.

    The coefficient anchor acts on the memory's parameters, not on the action: an actor loss
    (train.objective.CoefficientAnchorLoss), not a term here.
    """
    lam = cfg.lambda_sa
    terms = {
        "sa_seed_anchor": RewardTerm(_seed_anchor, -lam * cfg.seed_anchor, "seed"),
        "sa_residual": RewardTerm(_residual, -lam * cfg.residual),
        "sa_self_similarity": RewardTerm(_self_similarity, -lam * cfg.self_similarity,
                                         params={"prototypes": prototypes}),
        "sa_temporal": RewardTerm(_temporal, -lam * cfg.temporal, params={"eps": cfg.similarity_eps}),
    }
    for name, term in cfg.extra.items():  # names checked by AnchorConfig (config.rewards.check_term_names)
        terms[name] = replace(term, weight=lam * term.weight)
    return terms
