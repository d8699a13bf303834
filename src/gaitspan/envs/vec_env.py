"""The vectorised-env contract the learners and runners are written against (as rsl_rl's `VecEnv`).

`LocomotionEnv`, `train.grow.SeedWaveEnv` (the env plus cached seed waves) and the toy envs of the tests
implement it. Beyond rsl_rl's: a privileged observation for the critic, returned beside the actor's by
``reset`` and ``step``, and the action box. Capabilities some envs have and others lack are their own
protocols below. Checked with isinstance, a protocol's members must be on the object or its class: from
Python 3.12 on isinstance does not see what SeedWaveEnv forwards to its env through ``__getattr__``.

``step(actions) -> (obs, privileged_obs, reward, done, info)``, batched over envs:
    obs (N, num_obs), privileged_obs (N, num_privileged_obs), reward (N,), done (N,) bool: fell or timed out.
    info may hold "time_outs" (N,) bool (done by the time limit: the return is bootstrapped),
    "observations_next" (obs, privileged_obs) the pre-reset observations of the envs that ended (all N rows
    or only the ended envs' rows), "episode" {name: float} of the ended episodes, and whatever else the env
    publishes (LocomotionEnv: "fell", "step_state").
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import torch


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
        self, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, dict[str, Any]]:
        """Advance every env one control step; envs that end are reset in place (see the module doc)."""
        ...


@runtime_checkable
class MirroredEnv(Protocol):
    """Left/right mirror images of observations and actions: FastSAC's symmetry augmentation."""

    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor: ...

    def mirror_priv_obs(self, priv: torch.Tensor) -> torch.Tensor: ...

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor: ...


class CheckpointedEnv(Protocol):
    """Env state a resumed run needs (LocomotionEnv: curriculum progress and its generator)."""

    def state_dict(self) -> dict: ...

    def load_state_dict(self, state: dict) -> None: ...


class CurriculumEnv(Protocol):
    """Reads the share of the training budget done, in [0, 1] (LocomotionEnv: the command bias ramp)."""

    def set_training_progress(self, progress: float) -> None: ...
