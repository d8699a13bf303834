"""The growth objective's learner side: the coefficient anchor, an auxiliary actor loss, and its logs.

The reward r = r_task + lambda_H r_H-SLIP - lambda_SA L_SA is finished in the env (`envs.growth_env.GrowthEnv`:
the task and H-SLIP terms of the wrapped env plus the SA terms from the actor parts the learner acted with). The
coefficient anchor acts on the memory's parameters (it depends on state and command, not on the action), so it is
an auxiliary actor loss (`CoefficientAnchorLoss`, handed to the learner as ``auxiliary_loss``), not a reward.

Logs (`CoefficientLog`, a runner logger): the coefficient anchor's last value as train/coefficient_anchor and the
coefficient field, alpha per wave at a grid of commanded speeds, as coefficients/alpha<k>_v<speed>.
"""

from __future__ import annotations

import torch

from gaitspan.config.rewards import AnchorConfig
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.rewards.anchor import coefficient_anchor, coefficient_weight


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


class CoefficientLog:
    """A runner logger, ``f() -> {tag: value}`` at every log point: the coefficient anchor's last value
    (train/coefficient_anchor, once the actor has been updated) and the coefficient field, alpha per wave at 12
    commanded speeds from 0 to ``speed_max`` at the mean state (coefficients/alpha<k>_v<speed>; none without a
    memory)."""

    def __init__(self, actor: GaitSpanActor, anchor: CoefficientAnchorLoss, speed_max: float):
        self.actor, self.anchor, self.speed_max = actor, anchor, speed_max

    @torch.no_grad()
    def __call__(self) -> dict[str, float]:
        values: dict[str, float] = {}
        if self.anchor.last_value is not None:
            values["train/coefficient_anchor"] = float(self.anchor.last_value)
        memory = self.actor.memory
        if memory is None:
            return values
        speeds = torch.linspace(0.0, self.speed_max, 12)
        alpha = memory.field(speeds, torch.zeros(1, memory.state_dim))
        for k in range(alpha.shape[1]):
            for speed, value in zip(speeds.tolist(), alpha[:, k].tolist()):
                values[f"coefficients/alpha{k}_v{speed:.1f}"] = value
        return values
