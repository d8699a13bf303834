"""The SA group of the growth objective r_total = r_task + lambda_H r_H-SLIP - lambda_SA L_SA, with its state.

Every part of the objective is a reward term summed by a `rewards.manager.RewardManager`:

* task + H-SLIP: ``task.reward_terms``, summed by the env (they need the physics state);
* SA: ``anchor.sa_reward_terms``, summed here (they need the actor's parts of the step).

`SelfAnchorTerms` owns the SA terms' state, each an object with ``reset(env_ids)``: the self-similarity's phase
prototypes and the temporal term's last actions. The growth env (`envs.growth_env.GrowthEnv`) runs them once per
env step on the actor parts the learner acted with and adds both groups with `rewards.manager.assemble_objective`.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from gaitspan.config.rewards import AnchorConfig
from gaitspan.rewards.anchor import ActionHistory, AnchorInputs, PhasePrototypes, sa_reward_terms, self_similarity_features
from gaitspan.rewards.manager import RewardManager, regime_gates


class SelfAnchorTerms:
    """The SA group of one step, -dt lambda_SA w_j L_j per term, from the actor's parts and the step's state.

    Actions come in joint-target radians (raw x action scale), so a joint weighs the same whatever the scale.
    State: `PhasePrototypes` (EMA feature per phase bin, over every env) and `ActionHistory` (a_{t-1}, a_seed_{t-1}
    per env). ``manager`` sums the terms per episode (``rew_sa_<term>``). Terms with weight 0 and those named in
    ``cfg.disabled`` are not computed; ``cfg.extra`` terms are summed and logged with the table's.
    """

    def __init__(self, cfg: AnchorConfig, dt: float, num_envs: int, num_actions: int, default_pose: Tensor):
        self.cfg, self.dt, self.default_pose = cfg, dt, default_pose
        device = default_pose.device
        self.prototypes = PhasePrototypes(cfg.num_phase_bins, 2 * num_actions + 3, cfg.prototype_momentum).to(device)
        self.history = ActionHistory(num_envs, num_actions, device)
        self.manager = RewardManager(sa_reward_terms(cfg, self.prototypes), dt, num_envs, device, cfg.disabled)

    @torch.no_grad()
    def __call__(self, actions: Tensor, seed_actions: Tensor, wave_actions: Tensor, alpha: Tensor, g_dyn: Tensor,
                 step_state: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """Contributions sa_<term> (N,) of this step (added to the episode sums); then the prototypes and the
        history take the step in.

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
        _, terms = self.manager.compute(inputs, regime_gates(g_dyn))
        if "sa_self_similarity" in self.manager.terms:
            self.prototypes.update(features, phase)
        self.history.update(actions, seed_actions)
        return terms

    def reset(self, env_ids: Tensor) -> None:
        """The episodes of ``env_ids`` (long indices) start again."""
        self.prototypes.reset(env_ids)
        self.history.reset(env_ids)

    def state_dict(self) -> dict:
        return {"prototypes": self.prototypes.state_dict(), **self.history.state_dict()}

    def load_state_dict(self, state: dict) -> None:
        self.prototypes.load_state_dict(state["prototypes"])
        self.history.load_state_dict(state)
