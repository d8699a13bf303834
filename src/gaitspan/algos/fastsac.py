"""FastSAC: SAC with a distributional (C51) twin critic, tuned for many parallel envs (Holosoma/FastTD3 style).

One implementation for CPU and CUDA: bf16 autocast is used on CUDA only, and `compile` optionally wraps the
loss functions in torch.compile.
"""

from __future__ import annotations

import contextlib
import copy
import math
import warnings

import torch
import torch.nn.functional as F
from torch import nn

from gaitspan.algos.networks import (
    ComposedActor,
    action_box,
    DistributionalCritic,
    GaussianActor,
    polyak_update,
    project_categorical,
)
from gaitspan.algos.normalizer import EmpiricalNormalizer
from gaitspan.algos.replay import ReplayBuffer, TransitionBatch
from gaitspan.algos.symmetry import SymmetryAugmenter
from gaitspan.config.learners import FastSACConfig, fastsac_preset  # noqa: F401 (the configs run here, re-exported)
from gaitspan.envs.vec_env import ActorParts, VecEnv


def _log_one_minus_tanh_sq(u: torch.Tensor) -> torch.Tensor:
    """log(1 - tanh(u)^2) without the cancellation near |u| large."""
    return 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))


class FastSAC:
    """Agent: networks, optimisers, normalisers, and the update rule. Owns no env and no buffer."""

    def __init__(
        self,
        num_obs: int,
        num_priv_obs: int,
        num_actions: int,
        cfg: FastSACConfig,
        device: torch.device | str = "cpu",
        action_low: torch.Tensor | None = None,
        action_high: torch.Tensor | None = None,
        actor: nn.Module | None = None,
        symmetry: SymmetryAugmenter | None = None,
        auxiliary_loss: nn.Module | None = None,
    ) -> None:
        """``auxiliary_loss(obs_norm, obs_raw) -> scalar`` (optional) is added to the actor loss (GaitSpan's
        coefficient anchor on its memory; plain actors get ``(obs,)``)."""
        self.cfg, self.device = cfg, torch.device(device)
        self.auxiliary_loss = auxiliary_loss
        self.num_obs, self.num_priv_obs, self.num_actions = num_obs, num_priv_obs, num_actions
        self.action_low, self.action_high, self.action_scale, self.action_bias = action_box(
            num_actions, action_low, action_high, self.device)
        self.symmetry = symmetry if cfg.use_symmetry else None

        self.actor = (
            actor
            if actor is not None
            else GaussianActor(
                num_obs, num_actions, cfg.actor_hidden_dims, cfg.layer_norm, cfg.log_std_min, cfg.log_std_max
            )
        ).to(self.device)
        self.composed = isinstance(self.actor, ComposedActor)
        self.critic = DistributionalCritic(
            num_priv_obs, num_actions, cfg.critic_hidden_dims, cfg.num_atoms, cfg.v_min, cfg.v_max,
            cfg.num_critics, cfg.layer_norm,
        ).to(self.device)
        self.target_critic = copy.deepcopy(self.critic).requires_grad_(False)
        self.obs_normalizer = EmpiricalNormalizer(num_obs, clip=cfg.obs_clip).to(self.device)
        self.priv_obs_normalizer = EmpiricalNormalizer(num_priv_obs, clip=cfg.obs_clip).to(self.device)
        self.log_alpha = torch.tensor(math.log(cfg.alpha_init), device=self.device, requires_grad=True)
        self.target_entropy = cfg.target_entropy_per_action * num_actions

        fused = self.device.type == "cuda"  # fused AdamW kernels exist for CUDA only
        opt = dict(weight_decay=cfg.weight_decay, betas=cfg.adam_betas, fused=fused)
        self.actor_optimizer = torch.optim.AdamW(self.actor.parameters(), lr=cfg.actor_lr, **opt)
        self.critic_optimizer = torch.optim.AdamW(self.critic.parameters(), lr=cfg.critic_lr, **opt)
        # No weight decay on log alpha: it would pull alpha towards 1 regardless of the entropy target.
        self.alpha_optimizer = torch.optim.AdamW([self.log_alpha], lr=cfg.alpha_lr, weight_decay=0.0, betas=cfg.adam_betas)
        self.num_critic_updates = 0
        self._last_actor_metrics = {
            "actor_loss": torch.zeros((), device=self.device),
            "entropy": torch.zeros((), device=self.device),
        }
        self._use_bf16 = cfg.bf16 and self.device.type == "cuda"
        self._critic_loss_fn = torch.compile(self._critic_loss) if cfg.compile else self._critic_loss
        self._actor_loss_fn = torch.compile(self._actor_loss) if cfg.compile else self._actor_loss

    @classmethod
    def from_env(cls, env: VecEnv, cfg: FastSACConfig, actor: nn.Module | None = None,
                 auxiliary_loss: nn.Module | None = None) -> FastSAC:
        """Build from the env's sizes, device and action box, and its mirror functions if it has them."""
        low, high = env.action_bounds
        symmetry = SymmetryAugmenter.from_env(env) if cfg.use_symmetry else None
        if cfg.use_symmetry and symmetry is None:
            warnings.warn("use_symmetry is set but the env has no mirror_obs/mirror_priv_obs/mirror_actions: off")
        return cls(env.num_obs, env.num_privileged_obs, env.num_actions, cfg, env.device, low, high, actor, symmetry,
                   auxiliary_loss)

    def make_replay_buffer(self, num_envs: int) -> ReplayBuffer:
        """A `ReplayBuffer` of ``buffer_size_per_env`` steps for ``num_envs`` envs, sized to this agent, on its
        device."""
        return ReplayBuffer(
            num_envs, self.cfg.buffer_size_per_env, self.num_obs, self.num_priv_obs, self.num_actions, self.device
        )

    # ---------------------------------------------------------------- acting
    def _autocast(self):
        if self._use_bf16:
            return torch.autocast(device_type="cuda", dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def _sample(self, actor_input, deterministic: bool = False
                ) -> tuple[torch.Tensor, torch.Tensor, ActorParts | None]:
        """Squashed-Gaussian action in raw units, its log-probability (B,) and the composed actor's parts (None for
        a plain actor)."""
        parts = None
        if self.composed:  # deterministic base + stochastic residual of its own (state-dependent) range
            parts = self.actor.forward_parts(*actor_input)
            mean, log_std = parts["mean"].float(), parts["log_std"].float()
        else:
            mean, log_std = (t.float() for t in self.actor(actor_input)[:2])
        log_std = log_std.clamp(self.cfg.log_std_min, self.cfg.log_std_max)
        noise = torch.zeros_like(mean) if deterministic else torch.randn_like(mean)
        pre_tanh = mean + log_std.exp() * noise
        squashed = torch.tanh(pre_tanh)
        scale = self.action_scale
        if self.composed:
            bound = parts["residual_scale"]
            scale = self.action_scale if bound is None else torch.minimum(bound.float(), self.action_scale)
            actions = torch.maximum(torch.minimum(parts["a_wave"].float() + scale * squashed, self.action_high),
                                    self.action_low)
        else:
            actions = self.action_bias + scale * squashed
        gaussian_log_prob = -0.5 * noise.square() - log_std - 0.5 * math.log(2 * math.pi)
        log_prob = (gaussian_log_prob - _log_one_minus_tanh_sq(pre_tanh) - scale.log()).sum(-1)
        return actions, log_prob, parts

    @torch.no_grad()
    def _act(self, obs: torch.Tensor, deterministic: bool) -> tuple[torch.Tensor, ActorParts | None]:
        with self._autocast():
            actions, _, parts = self._sample(self._actor_input(obs), deterministic)
        return actions, parts

    def act(self, obs: torch.Tensor, deterministic: bool = False) -> torch.Tensor:
        """Actions (N, A) in raw env units for raw observations (normalised here, stats not updated)."""
        return self._act(obs, deterministic)[0]

    def explore(self, obs: torch.Tensor, priv: torch.Tensor | None = None) -> tuple[torch.Tensor, ActorParts | None]:
        """``(actions, parts)`` for data collection: stochastic actions and the composed actor's parts they came
        from (None for a plain actor), which the runner hands to ``env.step``: one actor pass per env step serves
        both the action and the growth env's SA terms. ``priv`` is unused: the learners share one signature."""
        return self._act(obs, deterministic=False)

    @torch.no_grad()
    def observe(self, obs: torch.Tensor, priv_obs: torch.Tensor) -> None:
        """Update the running normalisers with freshly collected observations."""
        if self.cfg.obs_normalization:
            self.obs_normalizer.update(obs)
            self.priv_obs_normalizer.update(priv_obs)

    def _actor_input(self, obs: torch.Tensor):
        """Normalised obs; ``(normalised, raw)`` for a `ComposedActor` (one holding a frozen
        seed policy, which must see the observation it was trained on, while its learned parts see normalised)."""
        normalised = self.obs_normalizer(obs) if self.cfg.obs_normalization else obs
        if self.composed:
            return normalised, obs
        return normalised

    def _normalize_priv_obs(self, priv_obs: torch.Tensor) -> torch.Tensor:
        return self.priv_obs_normalizer(priv_obs) if self.cfg.obs_normalization else priv_obs

    # ---------------------------------------------------------------- learning
    @torch.no_grad()
    def critic_target(self, rewards, terminals, next_obs, next_priv_obs, alpha):
        """Target distributions (num_critics, B, atoms), one per target critic, and log pi(a'|s') (B,).
        Observations are normalised; a' comes from the current actor."""
        next_actions, next_log_prob, _ = self._sample(next_obs)
        target_probs = torch.softmax(self.target_critic(next_priv_obs, next_actions).float(), dim=-1)
        discount = self.cfg.gamma * (1.0 - terminals)
        # Soft Bellman target atoms: r + gamma (1 - terminal) (z - alpha log pi(a'|s')).
        atoms = rewards[:, None] + discount[:, None] * (self.critic.support[None, :] - alpha * next_log_prob[:, None])
        target = project_categorical(target_probs, atoms.expand_as(target_probs), self.cfg.v_min, self.cfg.v_max)
        return target, next_log_prob

    def _critic_loss(self, priv_obs, actions, rewards, terminals, next_obs, next_priv_obs, alpha):
        target, next_log_prob = self.critic_target(rewards, terminals, next_obs, next_priv_obs, alpha)
        logits = self.critic(priv_obs, actions).float()
        # Each critic is regressed to the projection of its own target critic's distribution.
        loss = -(target * F.log_softmax(logits, dim=-1)).sum(-1).mean(-1).sum(0)
        q_mean = self.critic.expected_q(logits.detach()).mean()
        return loss, next_log_prob, q_mean

    def _actor_loss(self, obs, priv_obs, alpha):
        actions, log_prob, _ = self._sample(obs)
        q = self.critic.expected_q(self.critic(priv_obs, actions)).mean(0)  # mean of the critics
        loss = (alpha * log_prob - q).mean()
        if self.auxiliary_loss is not None:
            loss = loss + self.auxiliary_loss(*(obs if isinstance(obs, tuple) else (obs,)))
        return loss, -log_prob.detach().mean()

    def _step(self, optimizer: torch.optim.Optimizer, loss: torch.Tensor, params) -> None:
        optimizer.zero_grad(set_to_none=True)
        params = list(params)
        loss.backward(inputs=params)  # gradients only where they are used (not into the critic from the actor)
        if self.cfg.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(params, self.cfg.max_grad_norm)
        optimizer.step()

    def update(self, batch: TransitionBatch) -> dict[str, torch.Tensor]:
        """One critic (+ alpha) gradient step, an actor step every `policy_frequency` calls, and a Polyak
        update of the target critics. `batch` holds raw (unnormalised) observations. Returns 0-dim tensors
        (call float() to read; kept on device to avoid a sync per update)."""
        cfg = self.cfg
        obs, next_obs = self._actor_input(batch.obs), self._actor_input(batch.next_obs)
        priv_obs, next_priv_obs = self._normalize_priv_obs(batch.priv_obs), self._normalize_priv_obs(batch.next_priv_obs)
        alpha = self.log_alpha.detach().exp()
        with self._autocast():
            critic_loss, next_log_prob, q_mean = self._critic_loss_fn(
                priv_obs, batch.actions, batch.rewards, batch.terminals, next_obs, next_priv_obs, alpha
            )
        self._step(self.critic_optimizer, critic_loss, self.critic.parameters())
        polyak_update(self.target_critic.parameters(), self.critic.parameters(), cfg.tau)

        alpha_loss = -(self.log_alpha.exp() * (next_log_prob.detach() + self.target_entropy)).mean()
        warm = self.num_critic_updates >= cfg.actor_warmup_updates
        if cfg.autotune_alpha and warm:
            self._step(self.alpha_optimizer, alpha_loss, [self.log_alpha])

        self.num_critic_updates += 1
        if warm and self.num_critic_updates % cfg.policy_frequency == 0:
            with self._autocast():
                actor_loss, entropy = self._actor_loss_fn(obs, priv_obs, self.log_alpha.detach().exp())
            self._step(self.actor_optimizer, actor_loss, self.actor.parameters())
            self._last_actor_metrics = {"actor_loss": actor_loss.detach(), "entropy": entropy}
        return {
            "critic_loss": critic_loss.detach(),
            "q_mean": q_mean,
            "alpha": self.log_alpha.detach().exp(),
            "alpha_loss": alpha_loss.detach(),
            **self._last_actor_metrics,
        }

    def train_step(self, replay: ReplayBuffer) -> dict[str, torch.Tensor]:
        """All updates for one env step: sample once, split into `num_updates_per_step` batches, mirror each
        (if symmetry is on), update on each. Returns the metrics averaged over the updates."""
        n = self.cfg.num_updates_per_step
        chunks = replay.sample(n * self.cfg.batch_size).split(n)
        metrics: list[dict[str, torch.Tensor]] = []
        for chunk in chunks:
            if self.symmetry is not None:
                chunk = self.symmetry.augment(chunk)
            metrics.append(self.update(chunk))
        return {k: torch.stack([m[k] for m in metrics]).mean() for k in metrics[0]}

    # ---------------------------------------------------------------- state
    def state_dict(self) -> dict:
        """Plain-data state for checkpoints: networks, target critics, normalisers, log alpha, optimisers and the
        update count."""
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "target_critic": self.target_critic.state_dict(),
            "obs_normalizer": self.obs_normalizer.state_dict(),
            "priv_obs_normalizer": self.priv_obs_normalizer.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "actor_optimizer": self.actor_optimizer.state_dict(),
            "critic_optimizer": self.critic_optimizer.state_dict(),
            "alpha_optimizer": self.alpha_optimizer.state_dict(),
            "num_critic_updates": self.num_critic_updates,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.target_critic.load_state_dict(state["target_critic"])
        self.obs_normalizer.load_state_dict(state["obs_normalizer"])
        self.priv_obs_normalizer.load_state_dict(state["priv_obs_normalizer"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"].to(self.device))
        self.actor_optimizer.load_state_dict(state["actor_optimizer"])
        self.critic_optimizer.load_state_dict(state["critic_optimizer"])
        self.alpha_optimizer.load_state_dict(state["alpha_optimizer"])
        self.num_critic_updates = int(state["num_critic_updates"])
