"""Circular on-device replay buffer, `capacity_per_env` transitions per env; `state_dict` for checkpoints."""

from __future__ import annotations

from dataclasses import dataclass, fields

import torch


@dataclass
class TransitionBatch:
    """A flat batch of transitions. `terminals` is 1.0 where the episode truly ended (no bootstrap);
    time-outs are not terminals."""

    obs: torch.Tensor
    priv_obs: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    terminals: torch.Tensor
    next_obs: torch.Tensor
    next_priv_obs: torch.Tensor

    def __len__(self) -> int:
        return self.rewards.shape[0]

    def map(self, fn) -> TransitionBatch:
        """A batch with ``fn`` applied to every field."""
        return TransitionBatch(**{f.name: fn(getattr(self, f.name)) for f in fields(self)})

    def split(self, num_chunks: int) -> list[TransitionBatch]:
        """``num_chunks`` consecutive batches of len // num_chunks rows each (a remainder is dropped)."""
        chunk = len(self) // num_chunks
        return [self.map(lambda t, i=i: t[i * chunk : (i + 1) * chunk]) for i in range(num_chunks)]

    @staticmethod
    def cat(batches: list[TransitionBatch]) -> TransitionBatch:
        """The batches' rows concatenated field by field."""
        return TransitionBatch(
            **{f.name: torch.cat([getattr(b, f.name) for b in batches], dim=0) for f in fields(TransitionBatch)}
        )


class ReplayBuffer:
    """Stores (time, env, ...) tensors on the env's device; the oldest step is overwritten once full.

    `state_dict()` holds the filled slots and the write position (the runner saves it next to its checkpoint,
    in its own file: it is large), so a resumed run samples from the same transitions.
    """

    FIELDS = ("obs", "priv_obs", "actions", "rewards", "terminals", "next_obs", "next_priv_obs")

    def __init__(
        self,
        num_envs: int,
        capacity_per_env: int,
        num_obs: int,
        num_priv_obs: int,
        num_actions: int,
        device: torch.device | str = "cpu",
    ) -> None:
        self.num_envs, self.capacity = num_envs, capacity_per_env
        self.device = torch.device(device)

        def zeros(*shape: int) -> torch.Tensor:
            return torch.zeros((capacity_per_env, num_envs, *shape), device=self.device)

        self.obs, self.next_obs = zeros(num_obs), zeros(num_obs)
        self.priv_obs, self.next_priv_obs = zeros(num_priv_obs), zeros(num_priv_obs)
        self.actions = zeros(num_actions)
        self.rewards, self.terminals = zeros(), zeros()
        self.step = 0  # total steps ever added; slot = step % capacity

    def __len__(self) -> int:
        """Number of stored transitions (over all envs)."""
        return min(self.step, self.capacity) * self.num_envs

    @torch.no_grad()
    def add(
        self,
        obs: torch.Tensor,
        priv_obs: torch.Tensor,
        actions: torch.Tensor,
        rewards: torch.Tensor,
        terminals: torch.Tensor,
        next_obs: torch.Tensor,
        next_priv_obs: torch.Tensor,
    ) -> None:
        """Store one step of every env (each tensor (N, ...); ``terminals`` bool or float) over the oldest slot."""
        slot = self.step % self.capacity
        self.obs[slot] = obs
        self.priv_obs[slot] = priv_obs
        self.actions[slot] = actions
        self.rewards[slot] = rewards
        self.terminals[slot] = terminals.float()
        self.next_obs[slot] = next_obs
        self.next_priv_obs[slot] = next_priv_obs
        self.step += 1

    def state_dict(self) -> dict:
        """Plain data: sizes, `step`, and every stored tensor's filled slots [:min(step, capacity)] on the CPU."""
        filled = min(self.step, self.capacity)
        state: dict = {"num_envs": self.num_envs, "capacity": self.capacity, "step": self.step}
        for name in self.FIELDS:
            stored = getattr(self, name)
            # A full buffer is saved as is; a slice is cloned, since torch.save writes a view's whole storage.
            state[name] = (stored if filled == self.capacity else stored[:filled].clone()).cpu()
        return state

    @torch.no_grad()
    def load_state_dict(self, state: dict) -> None:
        """Restore `state_dict()`; ValueError if it was saved from a buffer of another shape."""
        if (state["num_envs"], state["capacity"]) != (self.num_envs, self.capacity):
            raise ValueError(
                f"saved buffer holds {state['capacity']} steps x {state['num_envs']} envs, this one "
                f"{self.capacity} x {self.num_envs}"
            )
        filled = min(int(state["step"]), self.capacity)
        for name in self.FIELDS:
            stored, saved = getattr(self, name), state[name]
            if tuple(saved.shape) != (filled, *stored.shape[1:]):
                raise ValueError(f"saved '{name}' has shape {tuple(saved.shape)}, expected {(filled, *stored.shape[1:])}")
        for name in self.FIELDS:
            getattr(self, name)[:filled] = state[name].to(self.device)
        self.step = int(state["step"])

    @torch.no_grad()
    def sample(self, batch_size: int, generator: torch.Generator | None = None) -> TransitionBatch:
        """Uniform over all stored (time, env) pairs, with replacement."""
        filled = min(self.step, self.capacity)
        if filled == 0:
            raise RuntimeError("cannot sample from an empty replay buffer")
        flat = torch.randint(0, filled * self.num_envs, (batch_size,), device=self.device, generator=generator)
        t, e = flat // self.num_envs, flat % self.num_envs
        return TransitionBatch(
            obs=self.obs[t, e],
            priv_obs=self.priv_obs[t, e],
            actions=self.actions[t, e],
            rewards=self.rewards[t, e],
            terminals=self.terminals[t, e],
            next_obs=self.next_obs[t, e],
            next_priv_obs=self.next_priv_obs[t, e],
        )
