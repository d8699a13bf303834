"""The vectorised-env contract the learners and runners are written against (as rsl_rl's `VecEnv`).

`LocomotionEnv`, the training wrappers around it (`envs.wrapper.EnvWrapper`: the growth env
`envs.growth_env.GrowthEnv`, the multi-expert energy penalty, AMP's style reward) and the toy envs of the tests
implement it. Beyond rsl_rl's: a privileged observation for the critic, returned beside the actor's by ``reset``
and ``step``, the action box, and the actor parts the actions came from. Capabilities some envs have and others
lack are their own protocols below (checked with isinstance, a protocol's members must be on the object or its
class).

``step(actions, parts=None) -> (obs, privileged_obs, reward, done, info)``, batched over envs:
    actions (N, num_actions) as the env executes them; parts: the composed actor's outputs these actions came from
    (`ActorParts`, what the learner's ``explore`` returns beside the actions; None for a plain actor). Envs whose
    reward does not depend on the policy ignore them; the growth env's self-anchoring terms read them.
    obs (N, num_obs), privileged_obs (N, num_privileged_obs), reward (N,), done (N,) bool: fell or timed out.
    info may hold "time_outs" (N,) bool (done by the time limit: the return is bootstrapped),
    "observations_next" (obs, privileged_obs) the pre-reset observations of the envs that ended (all N rows
    or only the ended envs' rows), "episode" {name: float} of the ended episodes (logged as episode/<name>),
    "metrics" {name: 0-dim tensor} of the step (their means over a log interval are logged as train/<name>)
    and whatever else the env publishes (LocomotionEnv: "fell", "reward_terms", "step_state").
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import torch

# The composed actor's outputs of one step, by name (GaitSpanActor.forward_parts: a_seed, alpha, a_wave, mean, log_std,
# g_dyn, residual_scale): what a learner acted with, handed to env.step beside the actions.
ActorParts = Mapping[str, torch.Tensor]

# The key of a reward wrapper's own state in its env state_dict (`envs.wrapper`); checkpoints written before issue #23
# kept that state in a runner hook's "hook" entry, which `train.checkpoint` hands over under this key.
REWARD_STATE_KEY = "reward_state"


@runtime_checkable
class VecEnv(Protocol):
    num_envs: int
    num_obs: int  # actor observation width (the critic's is wider: num_privileged_obs)
    num_privileged_obs: int
    num_actions: int
    device: torch.device
    dt: float  # control period [s]

    @property
    def action_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(low, high), (num_actions,) each: the box of raw actions the learner samples in."""
        ...

    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every env; (obs, privileged_obs)."""
        ...

    def step(
        self, actions: torch.Tensor, parts: ActorParts | None = None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Advance every env one control step with ``actions`` (and the actor ``parts`` they came from); envs
        that end are reset in place (see the module doc)."""
        ...


@runtime_checkable
class MirroredEnv(Protocol):
    """Left/right mirror images of observations and actions: FastSAC's symmetry augmentation."""

    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor: ...

    def mirror_priv_obs(self, priv: torch.Tensor) -> torch.Tensor: ...

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor: ...


@runtime_checkable
class CheckpointedEnv(Protocol):
    """Env state a resumed run needs (LocomotionEnv: curriculum progress and its generator; a reward wrapper adds
    its own reward state, e.g. the growth env's SA prototypes, under ``REWARD_STATE_KEY``)."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


@runtime_checkable
class CurriculumEnv(Protocol):
    """Reads the share of the training budget done, in [0, 1] (LocomotionEnv: the command bias ramp)."""

    def set_training_progress(self, progress: float) -> None: ...
