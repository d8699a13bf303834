"""The growth env: one place where a growth step's observation and reward are finished.

`GrowthEnv` wraps the `LocomotionEnv` (physics, and the task + H-SLIP terms of its `rewards.manager.RewardManager`)
and adds, in one ``step``, what needs the frozen seed or the learner's actor:

1. the seed's action waves, appended to the actor observation as the ``wave_cache`` block: the seed runs once
   per env step (K x N rows) instead of inside every update on replayed batches, and the actor reads them from
   there (`GaitSpanActor.expect_wave_cache`);
2. the self-anchoring (SA) terms (`rewards.objective.SelfAnchorTerms`, a manager of `rewards.anchor.sa_reward_terms`,
   minus the names in ``anchor.disabled``, plus ``anchor.extra``), from the actor parts the learner acted with
   (handed over by the runner: ``env.step(actions, parts)``) and the step's pre-reset state, with the one g_dyn the
   actor computed from the command it saw;
3. the one total r = r_task + lambda_H r_H-SLIP - lambda_SA L_SA (`rewards.manager.assemble_objective`).

The SA state (phase prototypes, last actions) is the env's: its state_dict keeps it (``reward_state``), so a
checkpoint resumes it. The coefficient anchor is not here: it acts on the memory's parameters, so it is an
auxiliary actor loss of the learner (`train.objective.CoefficientAnchorLoss`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from gaitspan.config.rewards import AnchorConfig
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.envs.observations import ObsBlocks
from gaitspan.envs.vec_env import ActorParts
from gaitspan.envs.wrapper import REWARD_STATE_KEY, EnvWrapper
from gaitspan.rewards.manager import assemble_objective
from gaitspan.rewards.objective import SelfAnchorTerms

if TYPE_CHECKING:  # the env layer does not import the actor's; it only calls seed_waves and expect_wave_cache
    from gaitspan.policies.gaitspan_actor import GaitSpanActor

ENV_REWARD_TERM = "task_hslip"  # the wrapped env's r_task + lambda_H r_H-SLIP when it does not publish its named parts


class GrowthEnv(EnvWrapper):
    """``GrowthEnv(env, actor, anchor)``: the env a growth run trains on (`envs.vec_env.VecEnv`, `MirroredEnv`).

    Observations: ``env``'s actor observation followed by the seed's waves (``obs_blocks.wave_cache``, K x A
    columns, wave k of joint j at column k * A + j); privileged observations unchanged. Constructing it tells
    ``actor`` that its observations carry that block. ``step(actions, parts)``: ``parts`` are required (the
    actor's outputs the actions came from: a_seed, a_wave, alpha, g_dyn); the reward is the total of the named
    contributions in ``info["reward_terms"]`` (the env's terms, then the SA group sa_<term>, each weight x dt x
    gate x term). Actions enter the SA terms in joint-target radians. ``info["episode"]`` also holds the SA terms'
    episode sums (rew_sa_<term>); ``info["metrics"]`` each SA term's step mean (lambda_SA w_j L_j, >= 0), the
    mean alpha of the waves beyond the seed's and the mean |residual| (rad).
    """

    def __init__(self, env: LocomotionEnv, actor: GaitSpanActor, anchor: AnchorConfig):
        super().__init__(env)
        self.actor = actor
        self._obs_blocks = env.obs_blocks.with_wave_cache(actor.num_waves * env.num_actions)
        self.action_scale = env.spec.action_scale
        self.sa_terms = SelfAnchorTerms(anchor, env.dt, env.num_envs, env.num_actions, env.default_pose.float())
        actor.expect_wave_cache(True)

    @property
    def obs_blocks(self) -> ObsBlocks:
        """The env's blocks with the wave_cache block after the actor observation."""
        return self._obs_blocks

    # ---------------------------------------------------------------- observation
    @torch.no_grad()
    def _with_waves(self, obs: torch.Tensor) -> torch.Tensor:
        waves = self.actor.seed_waves(obs)  # (K, N, A)
        return torch.cat([obs, waves.movedim(0, 1).reshape(obs.shape[0], -1)], dim=1)

    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Every env restarts (the wrapped env's reset), the SA terms' per-env state and episode sums too; the
        seed waves appended to the actor observation."""
        obs, priv = self.env.reset()
        self.sa_terms.reset(torch.arange(self.num_envs, device=self.device))
        self.sa_terms.manager.reset()
        return self._with_waves(obs), priv

    # ---------------------------------------------------------------- step
    @torch.no_grad()
    def step(self, actions: torch.Tensor, parts: ActorParts | None = None):
        """One growth step: physics and the env's terms, the SA group from ``parts``, the total (see the class doc).
        The SA state advances once per call."""
        if parts is None:
            raise ValueError("GrowthEnv.step needs the actor parts the actions came from: pass what the learner's "
                             "explore() returned, env.step(actions, parts)")
        obs, priv, reward, done, info = self.env.step(actions)
        sa = self.sa_terms(actions=actions * self.action_scale, seed_actions=parts["a_seed"][0] * self.action_scale,
                           wave_actions=parts["a_wave"] * self.action_scale, alpha=parts["alpha"],
                           g_dyn=parts["g_dyn"], step_state=info["step_state"])
        env_terms = info.get("reward_terms") or {ENV_REWARD_TERM: reward}  # none published: rewards clipped at 0
        total, info["reward_terms"] = assemble_objective(env_terms, sa)
        ended = done.bool().nonzero().flatten()
        if len(ended):
            info["episode"] = {**info.get("episode", {}), **self.sa_terms.manager.pop_episode(ended)}
            self.sa_terms.reset(ended)
        info["metrics"] = self._metrics(sa, actions, parts)
        if "observations_next" in info:
            final_obs, final_priv = info["observations_next"]
            info["observations_next"] = (self._with_waves(final_obs), final_priv)
        return self._with_waves(obs), priv, total, done, info

    def _metrics(self, sa: dict[str, torch.Tensor], actions: torch.Tensor, parts: ActorParts) -> dict[str, torch.Tensor]:
        metrics = {name: value.mean() / -self.dt for name, value in sa.items()}  # lambda_SA w_j L_j
        if parts["alpha"].shape[1] > 1:
            metrics["alpha_mean_wave1"] = parts["alpha"][:, 1:].mean()
        metrics["residual_abs_mean"] = ((actions - parts["a_wave"]) * self.action_scale).abs().mean()
        return metrics

    # ---------------------------------------------------------------- symmetry
    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Mirror image of the wave-extended observation: the env's mirror plus the mirrored waves."""
        # The mirrored state's waves are taken as the mirrored waves: exact for a left/right-symmetric seed.
        n, a, blocks = obs.shape[0], self.num_actions, self.obs_blocks
        waves = obs[:, blocks.wave_cache].reshape(n, -1, a)
        mirrored = self.env.mirror_actions(waves.reshape(-1, a)).reshape(n, -1)
        return torch.cat([self.env.mirror_obs(obs[:, blocks.actor]), mirrored], dim=1)

    # ---------------------------------------------------------------- checkpoint
    def state_dict(self) -> dict:
        """The env's state (curriculum progress, generator) and the SA terms' (phase prototypes, last actions)."""
        return {**self.env.state_dict(), REWARD_STATE_KEY: self.sa_terms.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output; KeyError if it holds no SA state."""
        self.env.load_state_dict(state)
        self.sa_terms.load_state_dict(state[REWARD_STATE_KEY])
