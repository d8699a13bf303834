"""PPO (clipped surrogate, GAE, adaptive-KL learning rate) on the composed GaitSpan actor or a plain one.

Own compact implementation with rsl_rl's defaults (clip 0.2, 5 epochs x 4 mini-batches, gamma 0.99,
lambda 0.95, Adam lr 1e-3 with the adaptive-KL schedule at desired KL 0.01, clipped value loss with
coefficient 1.0, entropy 0.01, max grad norm 1.0, 24 steps per env per iteration, empirical observation
normalisation), not rsl_rl itself (rsl-rl-lib 6.1.0 read): there a policy is an `MLPModel` whose
`Distribution.update(mlp_output)` sees only the MLP's output, so a mean with a frozen, state-dependent base
(the seed waves, blended by the coefficient memory) and a state-dependent bound (residual_scale) means
re-implementing its model interface (~10 methods of an API that changed at every major version) around
our actor; its PPO has no auxiliary-loss term (the coefficient anchor), its runner does not hand the actor's
parts to the env (the growth env's SA terms), has no wall-clock budgets or our checkpoints, and it adds tensordict/GitPython/onnxscript.

The policy (rsl_rl style: an unsquashed Gaussian in action space; the env gets the sample clipped into the
action box, the log-probability is of the unclipped sample):

    mu    = a_wave + s * tanh(mean)         a_wave: the composed actor's base action (memory-blended seed
                                            waves); s = residual_scale, capped at half the action box
    sigma = s * exp(log_std)                log_std: a learned per-action parameter (noise_std_type
                                            "parameter", rsl_rl's choice) or the actor head's output ("actor")

So mean = 0 acts exactly the seed waves, and exploration scales with the residual's own bound: at
init_noise_log_std = -2 (sigma = 0.135 s) a walking seed keeps walking during the first iterations. A plain
actor (GaussianActor, forward(obs) -> (mean, log_std)) gets a_wave = centre of the box and s = half its width.

Observations are normalised per env step (as FastSAC's runner does) and the rollout stores the normalised
and the raw observations it acted on, so the first mini-batch's ratio is exactly 1.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import torch
from torch import nn

from gaitspan.algos.networks import ComposedActor, GaussianActor, action_box, mlp
from gaitspan.algos.normalizer import EmpiricalNormalizer
from gaitspan.config.learners import PPOConfig, ppo_preset  # noqa: F401 (the configs run here, re-exported)
from gaitspan.envs.vec_env import ActorParts, MirroredEnv, VecEnv


class RolloutStorage:
    """One iteration's transitions, (T, N, ...) tensors, filled step by step."""

    FIELDS = ("obs_norm", "obs_raw", "priv_norm", "priv_raw", "actions", "rewards", "dones", "values", "log_probs", "mu", "sigma")

    def __init__(self, num_envs: int, num_steps: int, num_obs: int, num_priv: int, num_actions: int, device) -> None:
        t, n = num_steps, num_envs
        shapes = {"obs_norm": (num_obs,), "obs_raw": (num_obs,), "priv_norm": (num_priv,), "priv_raw": (num_priv,),
                  "actions": (num_actions,),
                  "mu": (num_actions,), "sigma": (num_actions,)}
        for name in self.FIELDS:
            setattr(self, name, torch.zeros(t, n, *shapes.get(name, ()), device=device))
        self.returns = torch.zeros(t, n, device=device)
        self.advantages = torch.zeros(t, n, device=device)
        self.num_steps, self.num_envs, self.step = t, n, 0

    def add(self, **values: torch.Tensor) -> None:
        """Store one step's fields (each (N, ...)) at the next time index; RuntimeError when the rollout is full."""
        if self.step >= self.num_steps:
            raise RuntimeError("rollout storage is full: call update() (it clears the storage)")
        for name, value in values.items():
            getattr(self, name)[self.step] = value
        self.step += 1

    def clear(self) -> None:
        """Start the next rollout (the tensors are overwritten, not freed)."""
        self.step = 0

    def flat(self) -> dict[str, torch.Tensor]:
        """Every field with (T, N) flattened to T * N rows."""
        return {name: getattr(self, name).flatten(0, 1) for name in (*self.FIELDS, "returns", "advantages")}

    def mini_batch_indices(self, num_mini_batches: int, num_epochs: int) -> Iterator[torch.Tensor]:
        """Row indices into `flat()`: ``num_epochs`` shuffled passes of ``num_mini_batches`` batches each."""
        size = self.num_steps * self.num_envs
        batch = size // num_mini_batches
        for _ in range(num_epochs):
            order = torch.randperm(size, device=self.returns.device)
            for i in range(num_mini_batches):
                yield order[i * batch : (i + 1) * batch]


class PPO:
    """Agent: actor, critic, normalisers, rollout storage, the update rule. Owns no env."""

    def __init__(
        self, num_obs: int, num_priv_obs: int, num_actions: int, num_envs: int, cfg: PPOConfig,
        device: torch.device | str = "cpu", action_low: torch.Tensor | None = None,
        action_high: torch.Tensor | None = None, actor: nn.Module | None = None,
        mirror: MirroredEnv | None = None, auxiliary_loss: nn.Module | None = None,
    ) -> None:
        """``auxiliary_loss(obs_norm, obs_raw) -> scalar`` (optional) is added to the loss of every mini-batch
        (GaitSpan's coefficient anchor on its memory; plain actors get ``(obs_norm,)``)."""
        self.cfg, self.device = cfg, torch.device(device)
        self.auxiliary_loss = auxiliary_loss
        self.num_obs, self.num_priv_obs, self.num_actions = num_obs, num_priv_obs, num_actions
        self.action_low, self.action_high, self.action_scale, self.action_bias = action_box(
            num_actions, action_low, action_high, self.device)
        self.actor = (actor if actor is not None else GaussianActor(
            num_obs, num_actions, cfg.actor_hidden_dims, cfg.actor_layer_norm)).to(self.device)
        self.composed = isinstance(self.actor, ComposedActor)
        self.critic = mlp(num_priv_obs, cfg.critic_hidden_dims, 1, layer_norm=False, activation=nn.ELU).to(self.device)
        # log(sigma / s) per action: relative to the residual's bound, so one init suits every joint.
        self.noise_log_std = nn.Parameter(torch.full((num_actions,), cfg.init_noise_log_std, device=self.device))
        self.obs_normalizer = EmpiricalNormalizer(num_obs, clip=cfg.obs_clip).to(self.device)
        self.priv_obs_normalizer = EmpiricalNormalizer(num_priv_obs, clip=cfg.obs_clip).to(self.device)
        self.actor_params = [p for p in self.actor.parameters() if p.requires_grad]
        if cfg.noise_std_type == "parameter":
            self.actor_params.append(self.noise_log_std)
        self.critic_params = list(self.critic.parameters())
        self.learning_rate = cfg.learning_rate
        self.optimizer = torch.optim.Adam(self.actor_params + self.critic_params, lr=cfg.learning_rate)
        self.storage = RolloutStorage(num_envs, cfg.num_steps_per_env, num_obs, num_priv_obs, num_actions, self.device)
        self.num_gradient_steps = 0
        self._pending: dict[str, torch.Tensor] = {}
        if cfg.uses_symmetry and mirror is None:
            raise ValueError("PPO symmetry needs an env with mirror_obs / mirror_priv_obs / mirror_actions")
        self.mirror = mirror if cfg.uses_symmetry else None

    @classmethod
    def from_env(cls, env: VecEnv, cfg: PPOConfig, actor: nn.Module | None = None,
                 auxiliary_loss: nn.Module | None = None) -> PPO:
        """Build from the env's sizes, device and action box; the env is the mirror when symmetry is on."""
        low, high = env.action_bounds
        mirror = env if cfg.uses_symmetry else None
        return cls(env.num_obs, env.num_privileged_obs, env.num_actions, env.num_envs, cfg, env.device, low, high,
                   actor, mirror, auxiliary_loss)

    # ---------------------------------------------------------------- policy
    def normalize(self, obs: torch.Tensor) -> torch.Tensor:
        """Actor observations (N, num_obs) through the running normaliser (unchanged when normalisation is off)."""
        return self.obs_normalizer(obs) if self.cfg.obs_normalization else obs

    def normalize_priv(self, priv: torch.Tensor) -> torch.Tensor:
        """Privileged observations through their running normaliser (unchanged when normalisation is off)."""
        return self.priv_obs_normalizer(priv) if self.cfg.obs_normalization else priv

    def _distribution_parts(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor):
        """(mu, sigma, parts): the distribution in raw action units and the composed actor's parts (None for a
        plain actor). mu = a_wave + s tanh(mean), s the residual's bound."""
        parts = None
        if self.composed:
            parts = self.actor.forward_parts(obs_norm, obs_raw)
            a_wave, mean, log_std = parts["a_wave"], parts["mean"], parts["log_std"]
            scale = parts["residual_scale"]
        else:  # a plain Gaussian actor: centred in the action box, spanning half of it
            mean, log_std = self.actor(obs_norm)[:2]
            a_wave, scale = self.action_bias.expand_as(mean), None
        scale = self.action_scale if scale is None else torch.minimum(scale.to(self.device), self.action_scale)
        a_wave, mean, log_std, scale = a_wave.float(), mean.float(), log_std.float(), scale.detach().expand_as(mean)
        relative = self.noise_log_std.expand_as(mean) if self.cfg.noise_std_type == "parameter" else log_std
        relative = relative.clamp(*self.cfg.noise_log_std_bounds)
        noise_scale = scale if self.cfg.noise_reference == "bound" else torch.ones_like(scale)
        return a_wave + scale * torch.tanh(mean), noise_scale * relative.exp(), parts

    def distribution(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(mu, sigma), (N, A) each, in raw action units."""
        return self._distribution_parts(obs_norm, obs_raw)[:2]

    def clip_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """``actions`` clipped into the action box [action_low, action_high], elementwise."""
        return torch.maximum(torch.minimum(actions, self.action_high), self.action_low)

    @torch.no_grad()
    def act(self, obs: torch.Tensor, deterministic: bool = True) -> torch.Tensor:
        """Actions clipped into the box for raw observations (no storage, no statistics update)."""
        mu, sigma = self.distribution(self.normalize(obs), obs)
        return self.clip_actions(mu if deterministic else mu + sigma * torch.randn_like(mu))

    @torch.no_grad()
    def explore(self, obs: torch.Tensor, priv: torch.Tensor) -> tuple[torch.Tensor, ActorParts | None]:
        """Sample for data collection: remembers the transition's inputs; returns ``(actions, parts)``, the clipped
        env action and the composed actor's parts it came from (None for a plain actor), which the runner hands to
        ``env.step``: one actor pass per env step serves both the action and the growth env's SA terms."""
        obs_norm, priv_norm = self.normalize(obs), self.normalize_priv(priv)
        mu, sigma, parts = self._distribution_parts(obs_norm, obs)
        actions = mu + sigma * torch.randn_like(mu)
        self._pending = dict(obs_norm=obs_norm, obs_raw=obs, priv_norm=priv_norm, priv_raw=priv, actions=actions,
                             mu=mu, sigma=sigma,
                             values=self.critic(priv_norm).squeeze(-1), log_probs=gaussian_log_prob(actions, mu, sigma))
        return self.clip_actions(actions), parts

    @torch.no_grad()
    def process_env_step(self, reward: torch.Tensor, done: torch.Tensor, time_outs: torch.Tensor,
                         final_priv: torch.Tensor | None = None) -> None:
        """Store the step. Time-outs are not failures: their return is bootstrapped with V(final state)."""
        reward = reward.float().clone()
        if final_priv is not None and bool(time_outs.any()):
            ids = time_outs.nonzero().squeeze(-1)
            reward[ids] += self.cfg.gamma * self.critic(self.normalize_priv(final_priv[ids])).squeeze(-1)
        self.storage.add(**self._pending, rewards=reward, dones=done.float())
        self._pending = {}

    @torch.no_grad()
    def observe(self, obs: torch.Tensor, priv: torch.Tensor) -> None:
        """Update the running normalisers with freshly collected (raw) observations."""
        if self.cfg.obs_normalization:
            self.obs_normalizer.update(obs)
            self.priv_obs_normalizer.update(priv)

    # ---------------------------------------------------------------- learning
    @torch.no_grad()
    def compute_returns(self, last_priv: torch.Tensor) -> None:
        """GAE(lambda) advantages and value targets, bootstrapped from V(last state)."""
        st, cfg = self.storage, self.cfg
        next_values = self.critic(self.normalize_priv(last_priv)).squeeze(-1)
        advantage = torch.zeros_like(next_values)
        for t in reversed(range(st.num_steps)):
            alive = 1.0 - st.dones[t]
            delta = st.rewards[t] + cfg.gamma * alive * next_values - st.values[t]
            advantage = delta + cfg.gamma * cfg.lam * alive * advantage
            st.returns[t] = advantage + st.values[t]
            next_values = st.values[t]
        adv = st.returns - st.values
        st.advantages = (adv - adv.mean()) / (adv.std() + 1e-8)

    @torch.no_grad()
    def _mirrored_rollout(self, flat: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """The rollout's left/right mirror image. Rewards, dones, returns and advantages are mirror-invariant;
        mu, sigma, log-probs and values are the current (= behaviour: no update has run since collection)
        policy's and critic's at the mirrored states, so the mirrored half's ratio starts at exactly 1 too.
        (rsl_rl repeats the original log-probs instead, which is exact only for a symmetric policy.)"""
        m = self.mirror
        obs_raw, priv_raw = m.mirror_obs(flat["obs_raw"]), m.mirror_priv_obs(flat["priv_raw"])
        obs_norm, priv_norm = self.normalize(obs_raw), self.normalize_priv(priv_raw)
        actions = m.mirror_actions(flat["actions"])
        mu, sigma = self.distribution(obs_norm, obs_raw)
        return dict(flat, obs_norm=obs_norm, obs_raw=obs_raw, priv_norm=priv_norm, priv_raw=priv_raw, actions=actions,
                    mu=mu, sigma=sigma, log_probs=gaussian_log_prob(actions, mu, sigma),
                    values=self.critic(priv_norm).squeeze(-1))

    def update(self) -> dict[str, torch.Tensor]:
        """Epochs of clipped-surrogate steps over the full rollout; clears it. Returns 0-dim tensor means.

        With symmetry, every mini-batch is followed by its mirror image: `symmetry_augmentation` trains the
        surrogate and value losses on both halves, `symmetry_loss_coef` adds ||mu(m(s)) - m(mu(s))||^2 (the
        original half's mirrored mean detached, as in rsl_rl). The KL of the lr schedule is taken over every row the
        surrogate trains on: rsl_rl's (the original half only) let the mirrored half drift unchecked, and a G1 growth
        run with it collapsed after 0.4 h (returns 47 -> 0.4, then non-finite losses; notes, session 6).
        """
        cfg, st = self.cfg, self.storage
        if st.step != st.num_steps:
            raise RuntimeError(f"rollout holds {st.step} of {st.num_steps} steps")
        flat = st.flat()
        mirrored = self._mirrored_rollout(flat) if self.mirror is not None else None
        sums: dict[str, torch.Tensor] = {}
        count = 0
        for idx in st.mini_batch_indices(cfg.num_mini_batches, cfg.num_learning_epochs):
            n = len(idx)
            batch = {name: value[idx] for name, value in flat.items()}
            if mirrored is not None:
                batch = {name: torch.cat([value, mirrored[name][idx]]) for name, value in batch.items()}
            mu, sigma = self.distribution(batch["obs_norm"], batch["obs_raw"])
            rows = slice(None) if mirrored is not None and cfg.symmetry_augmentation else slice(0, n)
            log_prob = gaussian_log_prob(batch["actions"][rows], mu[rows], sigma[rows])
            entropy = (sigma[rows].log() + 0.5 * math.log(2 * math.pi * math.e)).sum(-1)
            values = self.critic(batch["priv_norm"][rows]).squeeze(-1)
            with torch.no_grad():  # over every row the losses train on, the mirrored half included
                kl = gaussian_kl(batch["mu"][rows], batch["sigma"][rows], mu[rows], sigma[rows]).mean()
                if cfg.schedule == "adaptive":
                    self._adapt_learning_rate(float(kl))
            ratio = torch.exp(log_prob - batch["log_probs"][rows])
            adv = batch["advantages"][rows]
            surrogate = torch.max(-adv * ratio, -adv * ratio.clamp(1 - cfg.clip_param, 1 + cfg.clip_param)).mean()
            old_values, returns = batch["values"][rows], batch["returns"][rows]
            if cfg.use_clipped_value_loss:
                clipped = old_values + (values - old_values).clamp(-cfg.clip_param, cfg.clip_param)
                value_loss = torch.max((values - returns).square(), (clipped - returns).square()).mean()
            else:
                value_loss = (values - returns).square().mean()
            loss = surrogate + cfg.value_loss_coef * value_loss - cfg.entropy_coef * entropy.mean()
            terms = {"surrogate_loss": surrogate, "value_loss": value_loss, "entropy": entropy.mean()}
            if mirrored is not None:
                symmetry_loss = (mu[n:] - self.mirror.mirror_actions(mu[:n]).detach()).square().mean()
                if cfg.symmetry_loss_coef > 0:
                    loss = loss + cfg.symmetry_loss_coef * symmetry_loss
                terms["symmetry_loss"] = symmetry_loss
            if self.auxiliary_loss is not None:
                inputs = (batch["obs_norm"][:n], batch["obs_raw"][:n]) if self.composed else (batch["obs_norm"][:n],)
                aux = self.auxiliary_loss(*inputs)
                loss = loss + aux
                terms["auxiliary_loss"] = aux
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.max_grad_norm > 0:
                nn.utils.clip_grad_norm_(self.actor_params, cfg.max_grad_norm)
                nn.utils.clip_grad_norm_(self.critic_params, cfg.max_grad_norm)
            self.optimizer.step()
            self.num_gradient_steps += 1
            with torch.no_grad():
                terms.update(approx_kl=kl, clip_fraction=((ratio - 1).abs() > cfg.clip_param).float().mean(),
                             noise_std=sigma[:n].mean())
            for key, value in terms.items():
                sums[key] = sums.get(key, 0.0) + value.detach()
            count += 1
        st.clear()
        metrics = {key: value / count for key, value in sums.items()}
        metrics["learning_rate"] = torch.tensor(self.learning_rate)
        return metrics

    def _adapt_learning_rate(self, kl: float) -> None:
        """rsl_rl's rule: lr / 1.5 above twice the desired KL, x 1.5 below half of it, within [1e-5, 1e-2]."""
        if kl > 2.0 * self.cfg.desired_kl:
            self.learning_rate = max(1e-5, self.learning_rate / 1.5)
        elif 0.0 < kl < 0.5 * self.cfg.desired_kl:
            self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    # ---------------------------------------------------------------- state
    def state_dict(self) -> dict:
        """Plain-data state for checkpoints: networks, noise std, normalisers, optimiser, learning rate, step count."""
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "noise_log_std": self.noise_log_std.detach().clone(),
            "obs_normalizer": self.obs_normalizer.state_dict(),
            "priv_obs_normalizer": self.priv_obs_normalizer.state_dict(),
            "optimizer": self.optimizer.state_dict(), "learning_rate": self.learning_rate,
            "num_gradient_steps": self.num_gradient_steps,
        }

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output (the optimiser's learning rate set to the saved one)."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        with torch.no_grad():
            self.noise_log_std.copy_(state["noise_log_std"].to(self.device))
        self.obs_normalizer.load_state_dict(state["obs_normalizer"])
        self.priv_obs_normalizer.load_state_dict(state["priv_obs_normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.learning_rate = float(state["learning_rate"])
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate
        self.num_gradient_steps = int(state["num_gradient_steps"])


def gaussian_log_prob(x: torch.Tensor, mu: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
    """log N(x; mu, diag(sigma^2)), summed over the last axis."""
    return (-0.5 * ((x - mu) / sigma).square() - sigma.log() - 0.5 * math.log(2 * math.pi)).sum(-1)


def gaussian_kl(mu0: torch.Tensor, sigma0: torch.Tensor, mu1: torch.Tensor, sigma1: torch.Tensor) -> torch.Tensor:
    """KL(N0 || N1) of diagonal Gaussians, summed over the last axis."""
    return (torch.log(sigma1 / sigma0) + (sigma0.square() + (mu0 - mu1).square()) / (2 * sigma1.square()) - 0.5).sum(-1)
