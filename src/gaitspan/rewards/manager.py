"""One way to turn reward terms into a reward: named terms, each ``weight * dt * gate * func(state, **params)``.

A :class:`RewardTerm` is a pure function of the step's state with its weight, its constant params and an
optional gate: ``"dyn"`` (g_dyn, the running regime), ``"seed"`` (g_seed = 1 - g_dyn, the walking regime) or
``"always"``. Every part of the objective is declared this way, in one table per source of state:

* the task table and H-SLIP (``rewards.task.reward_terms``; state: :class:`~gaitspan.rewards.state.RewardState`),
  summed by the env;
* the self-anchored terms (``rewards.anchor.sa_reward_terms``; state: :class:`~gaitspan.rewards.anchor.AnchorInputs`),
  which need the actor's parts of the step, summed by the growth env (``envs.growth_env``), which joins both.

A :class:`RewardManager` holds one table: it skips zero weights and the names switched off, applies
weight x dt x gate, returns the total and the named contributions, and keeps their per-episode sums for the
logs (``rew_<name>``). Gates are computed once per step by the caller (:func:`regime_gates`), so every
term of a step sees the same g_dyn.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import torch
from torch import Tensor

from gaitspan.config.rewards import GateConfig

Gate = Literal["always", "dyn", "seed"]


@dataclass(frozen=True)
class RewardTerm:
    """``weight * dt * gate * func(state, **params)``, (N,) per step."""

    func: Callable[..., Tensor]
    weight: float
    gate: Gate = "always"
    params: Mapping[str, Any] = field(default_factory=dict)


def dynamic_gate(command: Tensor, gate: GateConfig = GateConfig()) -> Tensor:
    """(N,) g_dyn = sigmoid((|v_cmd_xy| - center) / width): ~0 in the seed's speed range, ~1 well above."""
    speed = torch.linalg.vector_norm(command[:, :2], dim=-1)
    return torch.sigmoid((speed - gate.center) / gate.width)


def regime_gates(g_dyn: Tensor) -> dict[str, Tensor]:
    """The gates a term can name, from one step's g_dyn (N,)."""
    return {"dyn": g_dyn, "seed": 1.0 - g_dyn}


def weighted_terms(terms: Mapping[str, RewardTerm], state: Any, dt: float,
                   gates: Mapping[str, Tensor]) -> dict[str, Tensor]:
    """name -> weight * dt * gate * func(state, **params) of every term given (zero weights included)."""
    out: dict[str, Tensor] = {}
    for name, term in terms.items():
        value = (term.weight * dt) * term.func(state, **term.params)
        if term.gate != "always":
            value = value * gates[term.gate]
        out[name] = value
    return out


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


def active_terms(terms: Mapping[str, RewardTerm], disabled: Iterable[str] = ()) -> dict[str, RewardTerm]:
    """The terms with a nonzero weight, minus the names in ``disabled`` (each must name a term: KeyError)."""
    disabled = set(disabled)
    unknown = disabled - set(terms)
    if unknown:
        raise KeyError(f"no reward term named {', '.join(sorted(unknown))}; the terms are {', '.join(terms)}")
    return {name: term for name, term in terms.items() if term.weight != 0.0 and name not in disabled}


class RewardManager:
    """One table of terms: ``compute(state, gates) -> (total (N,), name -> contribution)``, summed per episode.

    ``terms``: the table (zero weights and ``disabled`` names are dropped here; ``self.terms`` holds the rest,
    ``self.disabled`` the names switched off); ``dt``: the control period (s). ``compute`` adds the step's
    contributions to the episode sums; ``pop_episode(env_ids)`` gives their means over the ended envs as
    ``rew_<name>`` and restarts them.
    """

    def __init__(self, terms: Mapping[str, RewardTerm], dt: float, num_envs: int,
                 device: torch.device | str = "cpu", disabled: Iterable[str] = ()):
        self.disabled = tuple(disabled)
        self.terms, self.dt = active_terms(terms, self.disabled), dt
        self.sums = EpisodeSums(num_envs, device)
        self._zeros = torch.zeros(num_envs, device=device)

    def contributions(self, state: Any, gates: Mapping[str, Tensor]) -> dict[str, Tensor]:
        """name -> weight * dt * gate * term of this step, without touching the sums."""
        return weighted_terms(self.terms, state, self.dt, gates)

    def compute(self, state: Any, gates: Mapping[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        """The step's total (N,) and named contributions; adds them to the episode sums."""
        terms = self.contributions(state, gates)
        self.sums.add(terms)
        if not terms:
            return self._zeros.clone(), terms
        return assemble_objective(terms)

    def pop_episode(self, env_ids: Tensor) -> dict[str, float]:
        return self.sums.pop(env_ids)

    def reset(self, env_ids: Tensor | None = None) -> None:
        self.sums.reset(env_ids)
