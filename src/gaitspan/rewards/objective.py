"""The growth objective of one step as named contributions: r_total = r_task + lambda_H r_H-SLIP - lambda_SA L_SA.

Every part is one named per-step contribution (N,), already weight * dt * term:

* task:   w_i dt r_i              named after its TaskRewardConfig field (tracking_lin_vel, ..., alive), task.py;
* H-SLIP: dt lambda_H w_x r_x     global_slip_comp, ..., touchdown, flight_time, stance_slip, hslip.py;
* SA:     -dt lambda_SA w_j L_j   sa_seed_anchor, sa_residual, sa_self_similarity, sa_temporal, anchor.py.

`assemble_objective` adds named groups into (total, terms): `compute_reward` (the env's task + H-SLIP part, it
needs the physics state) and the training loop's objective (`train.objective.GrowthObjective`, which adds the
SA group from the actor's parts of the same step) both build their reward with it. `SelfAnchorTerms` computes
the SA group and owns the terms' state, each an object with ``reset(env_ids)``: the self-similarity's phase
prototypes and the temporal term's last actions. `EpisodeSums` sums contributions over each episode for the
logs (``rew_<name>``, the env's convention for its own terms).

The coefficient anchor depends on the memory's parameters, not on the action, so it stays an actor loss
(`train.objective.CoefficientAnchorLoss`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import torch
from torch import Tensor

from gaitspan.config.rewards import AnchorConfig
from gaitspan.rewards.anchor import (
    ActionHistory,
    AnchorInputs,
    PhasePrototypes,
    as_reward_terms,
    self_anchored_loss,
    self_similarity_features,
)


def assemble_objective(*groups: Mapping[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
    """(total (N,), name -> (N,) contribution) of named groups of per-step contributions, in the order given.

    The total is one stacked sum of the contributions. A name given twice raises KeyError.
    """
    terms: dict[str, Tensor] = {}
    for group in groups:
        for name, value in group.items():
            if name in terms:
                raise KeyError(f"objective term {name!r} clashes with one given before")
            terms[name] = value
    if not terms:
        raise ValueError("assemble_objective needs at least one term")
    return torch.stack(list(terms.values())).sum(0), terms


class SelfAnchorTerms:
    """The SA group of one step, -dt lambda_SA w_j L_j per term, from the actor's parts and the step's state.

    Actions come in joint-target radians (raw x action scale), so a joint weighs the same whatever the scale.
    State: `PhasePrototypes` (EMA feature per phase bin, over every env) and `ActionHistory` (a_{t-1}, a_seed_{t-1}
    per env). Terms with weight 0 are not computed; the coefficient weight is ignored (an actor loss).
    """

    def __init__(self, cfg: AnchorConfig, dt: float, num_envs: int, num_actions: int, default_pose: Tensor):
        self.cfg = dataclasses.replace(cfg, coefficient=0.0)
        self.dt, self.default_pose = dt, default_pose
        device = default_pose.device
        self.prototypes = PhasePrototypes(cfg.num_phase_bins, 2 * num_actions + 3, cfg.prototype_momentum).to(device)
        self.history = ActionHistory(num_envs, num_actions, device)

    @torch.no_grad()
    def __call__(self, actions: Tensor, seed_actions: Tensor, wave_actions: Tensor, alpha: Tensor, g_dyn: Tensor,
                 step_state: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """Contributions sa_<term> (N,) of this step; then the prototypes and the history take the step in.

        actions a_t, seed_actions a_seed_t (the seed at its own rhythm), wave_actions a_wave_t (so a_res = a_t -
        a_wave_t): (N, D) radians; alpha (N, K), g_dyn (N,) the actor's; step_state: the env's pre-reset state
        of the step (dof_pos, dof_vel, projected_gravity, gait_phase; LocomotionEnv's info["step_state"]).
        """
        features = self_similarity_features(step_state["dof_pos"], step_state["dof_vel"],
                                            step_state["projected_gravity"], self.default_pose, self.cfg.dof_vel_scale)
        phase = step_state["gait_phase"][:, 0]
        inputs = AnchorInputs(
            actions=actions, seed_actions=seed_actions, residual=actions - wave_actions,
            last_actions=self.history.actions, last_seed_actions=self.history.seed_actions, alpha=alpha,
            g_dyn=g_dyn, features=features, phase=phase,
        )
        prototypes = self.prototypes if self.cfg.self_similarity else None
        _, parts = self_anchored_loss(inputs, self.cfg, prototypes)
        if prototypes is not None:
            prototypes.update(features, phase)
        self.history.update(actions, seed_actions)
        return as_reward_terms(parts, self.dt)

    def reset(self, env_ids: Tensor) -> None:
        """The episodes of ``env_ids`` (long indices) start again."""
        self.prototypes.reset(env_ids)
        self.history.reset(env_ids)

    def state_dict(self) -> dict:
        return {"prototypes": self.prototypes.state_dict(), **self.history.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.prototypes.load_state_dict(state["prototypes"])
        if "last_actions" in state:  # checkpoints of the first sessions hold the prototypes only
            self.history.load_state_dict(state)


class EpisodeSums:
    """Per-env sums of named per-step contributions over the running episode."""

    def __init__(self, num_envs: int, device: torch.device | str = "cpu"):
        self.num_envs, self.device = num_envs, device
        self.sums: dict[str, Tensor] = {}

    def add(self, terms: Mapping[str, Tensor]) -> None:
        for name, value in terms.items():
            buf = self.sums.setdefault(name, torch.zeros(self.num_envs, device=self.device))
            buf += value

    def pop(self, env_ids: Tensor) -> dict[str, float]:
        """Mean over the ended envs ``env_ids`` of each term's episode sum, as ``rew_<name>``; their sums restart."""
        log = {f"rew_{name}": float(buf[env_ids].mean()) for name, buf in self.sums.items()}
        self.reset(env_ids)
        return log

    def reset(self, env_ids: Tensor | None = None) -> None:
        """Restart the sums of ``env_ids`` (all envs for None)."""
        for buf in self.sums.values():
            if env_ids is None:
                buf.zero_()
            else:
                buf[env_ids] = 0.0
