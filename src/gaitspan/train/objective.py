"""The training loop's one assembly point of the growth objective: r = r_task + lambda_H r_H-SLIP - lambda_SA L_SA.

The env computes r_task and r_H-SLIP (they need physics state; its `rewards.manager.RewardManager` of
`rewards.task.reward_terms`) and publishes the named terms and the step's pre-reset state in ``info``.
`GrowthObjective` adds the SA group (`rewards.objective.SelfAnchorTerms`, a manager of
`rewards.anchor.sa_reward_terms`) from the actor's parts of the *same* step (the parts the learner acted
with) and that pre-reset state, with the one g_dyn the actor computed from the command it saw, and sums all
named contributions with `rewards.manager.assemble_objective`. The coefficient anchor acts on the memory's
parameters (it depends on state and command, not on the action), so it is an auxiliary actor loss
(`CoefficientAnchorLoss`, owned here as ``coefficient_anchor``), not a reward.

Logs: every SA term's per-episode sum as episode/rew_sa_<term> (the env logs its own terms as
episode/rew_<term>), the SA terms' step means as train/sa_<term> (lambda_SA w_j L_j, >= 0) and the coefficient
anchor's last value as train/coefficient_anchor.
"""

from __future__ import annotations

import torch

from gaitspan.config.rewards import AnchorConfig
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.rewards.anchor import coefficient_anchor, coefficient_weight
from gaitspan.rewards.manager import assemble_objective
from gaitspan.rewards.objective import SelfAnchorTerms
from gaitspan.train.hooks import TrainingHook

ENV_REWARD_TERM = "task_hslip"  # the env's r_task + lambda_H r_H-SLIP when it does not publish its named parts


def rest_coefficients(actor: GaitSpanActor) -> tuple[float, ...]:
    """What the coefficient anchor pulls alpha toward at walking speed: the seed for the additive composition
    (alpha = 0), beta for the normalised blend (the paper's beta read as relative weights)."""
    if actor.cfg.composition == "additive":
        return (0.0,) * actor.num_waves
    return tuple(actor.cfg.memory.beta)


class CoefficientAnchorLoss(torch.nn.Module):
    """w(v) ||alpha - alpha_rest||^2, stronger at low commanded speed; added to the actor loss.

    ``last_value`` holds the last batch's loss (detached; None before the first actor update) for the logs.
    """

    def __init__(self, actor: GaitSpanActor, cfg: AnchorConfig):
        super().__init__()
        self.weight = cfg.lambda_sa * cfg.coefficient
        self.w_min = cfg.coefficient_w_min
        self.register_buffer("rest", torch.tensor(rest_coefficients(actor)), persistent=False)
        self._actor = [actor]  # not a submodule: the actor owns this loss, not the other way round
        self.last_value: torch.Tensor | None = None

    def forward(self, obs_norm: torch.Tensor, obs_raw: torch.Tensor) -> torch.Tensor:
        """The anchor's mean over the batch (0-dim tensor, differentiable in the memory's parameters) for
        (normalised, raw) observations; zero when its weight is 0 or the actor has no memory."""
        actor = self._actor[0]
        if self.weight == 0.0 or actor.memory is None:
            return obs_norm.new_zeros(())
        command = actor.command(obs_raw[..., : actor.obs_dim])
        alpha = actor.memory(actor.memory_state(obs_norm[..., : actor.obs_dim]), command)
        weight = coefficient_weight(actor.dynamic_gate(command), self.w_min)
        loss = (self.weight * coefficient_anchor(alpha, self.rest.to(alpha), weight)).mean()
        self.last_value = loss.detach()
        return loss


class GrowthObjective(TrainingHook):
    """The per-step reward the learner sees: the env's named task + H-SLIP contributions and the SA terms.

    ``on_step`` returns r_total = assemble_objective(env_contributions, sa_contributions). The env's part enters
    by name when the env publishes its contributions in ``info["reward_terms"]`` (they must sum to its reward),
    otherwise as one term ``task_hslip`` (the env's reward). Actions enter the SA terms in joint-target radians.
    """

    def __init__(self, actor: GaitSpanActor, cfg: AnchorConfig, env):
        self.actor, self.cfg = actor, cfg
        self.scale = env.spec.action_scale
        self.speed_max = env.cfg.commands.lin_vel_x[1]
        self.sa_terms = SelfAnchorTerms(cfg, env.dt, env.num_envs, env.num_actions, env.default_pose.float())
        self.num_envs, self.device = env.num_envs, env.device
        self.coefficient_anchor = CoefficientAnchorLoss(actor, cfg)  # the actor's auxiliary loss
        self.agent = None
        self._episode_log: dict[str, float] = {}

    def bind(self, agent) -> None:
        """Keep the learner: its ``last_parts`` are the actor's parts the SA terms read each step."""
        self.agent = agent

    def _parts(self, obs: torch.Tensor) -> dict[str, torch.Tensor]:
        """The actor's parts of this step: the ones the learner acted with (both learners keep them in
        ``last_parts``), so the actor runs once per env step."""
        parts = self.agent.last_parts
        if parts is None or parts["a_wave"].shape[0] != obs.shape[0]:
            raise RuntimeError("the learner kept no actor parts for this step: GrowthObjective needs a learner "
                               "whose explore() records the composed actor's parts in last_parts")
        return parts

    @torch.no_grad()
    def sa_contributions(self, parts: dict[str, torch.Tensor], actions: torch.Tensor,
                         info: dict) -> dict[str, torch.Tensor]:
        """The SA group sa_<term> (N,) of the step from the actor's parts; advances the SA terms' state
        (prototypes, last actions): once per env step."""
        return self.sa_terms(actions=actions * self.scale, seed_actions=parts["a_seed"][0] * self.scale,
                             wave_actions=parts["a_wave"] * self.scale, alpha=parts["alpha"], g_dyn=parts["g_dyn"],
                             step_state=info["step_state"])

    @staticmethod
    def env_contributions(reward: torch.Tensor, info: dict) -> dict[str, torch.Tensor]:
        """The env's named task + H-SLIP contributions if it publishes them, else its reward as one term."""
        return info.get("reward_terms") or {ENV_REWARD_TERM: reward}

    @torch.no_grad()
    def on_step(self, obs, actions, next_obs, reward, done, info):
        """``(r_total (N,), scalars)``: the env's contributions plus the SA group of this step (from the learner's
        ``last_parts``); ends the SA episode sums of the envs that are done. Scalars: each SA term's step mean, the
        mean alpha of the waves beyond the seed's, the mean |residual| (rad) and the last coefficient anchor."""
        parts = self._parts(obs)
        sa = self.sa_contributions(parts, actions, info)
        total, _ = assemble_objective(self.env_contributions(reward, info), sa)
        ended = done.bool().nonzero().flatten()
        if len(ended):
            self._episode_log = self.sa_terms.manager.pop_episode(ended)
            self.sa_terms.reset(ended)
        scalars = {name: value.mean() / -self.sa_terms.dt for name, value in sa.items()}  # lambda_SA w_j L_j
        if parts["alpha"].shape[1] > 1:
            scalars["alpha_mean_wave1"] = parts["alpha"][:, 1:].mean()
        scalars["residual_abs_mean"] = ((actions - parts["a_wave"]) * self.scale).abs().mean()
        if self.coefficient_anchor.last_value is not None:
            scalars["coefficient_anchor"] = self.coefficient_anchor.last_value
        return total, scalars

    def on_reset(self) -> None:
        """Every env restarts (the runner's env.reset()): the SA terms' per-env state and the sums too."""
        self.sa_terms.reset(torch.arange(self.num_envs, device=self.device))
        self.sa_terms.manager.reset()
        self._episode_log = {}

    def pop_episode_log(self) -> dict[str, float]:
        """The SA terms' episode sums (rew_sa_<term>) of the episodes the last on_step ended; clears them."""
        log, self._episode_log = self._episode_log, {}
        return log

    def on_log(self, writer, step: int) -> None:
        """The coefficient field: alpha per wave at a grid of commanded speeds (at the mean state)."""
        memory = self.actor.memory
        if memory is None:
            return
        speeds = torch.linspace(0.0, self.speed_max, 12)
        with torch.no_grad():
            alpha = memory.field(speeds, torch.zeros(1, memory.state_dim))
        for k in range(alpha.shape[1]):
            for speed, value in zip(speeds.tolist(), alpha[:, k].tolist()):
                writer.add_scalar(f"coefficients/alpha{k}_v{speed:.1f}", value, step)

    def state_dict(self) -> dict:
        """The SA terms' state (phase prototypes, last actions) for the checkpoint."""
        return self.sa_terms.state_dict()  # {"prototypes", "last_actions", "last_seed"}: the keys checkpoints hold

    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict`'s output."""
        self.sa_terms.load_state_dict(state)
