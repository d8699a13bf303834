"""Small vectorised torch envs with the GaitSpan env interface (rsl_rl-like), for algorithm tests."""

from __future__ import annotations

import torch


class PointMassReach:
    """2-D point mass pushed by a force towards a random goal in the unit square.

    obs  = [pos, vel, goal - pos]             (6)
    priv = obs + [goal, distance]             (9)
    action = force in [-1, 1]^2
    reward = 0.2 * exp(-2 * distance) per step (positive, so leaving the arena is never attractive)
    Episodes time out after `episode_length` steps and terminate when the mass leaves |x|, |y| < 2.
    The task is symmetric under y -> -y, which the mirror functions implement.
    """

    dt = 0.05

    def __init__(
        self,
        num_envs: int = 64,
        episode_length: int = 100,
        random_start_progress: bool = True,
        nan_at_step: int | None = None,
        device: str = "cpu",
    ) -> None:
        self.num_envs, self.episode_length = num_envs, episode_length
        self.num_obs, self.num_privileged_obs, self.num_actions = 6, 9, 2
        self.device = torch.device(device)
        self.random_start_progress = random_start_progress
        self.nan_at_step = nan_at_step
        self.total_steps = 0  # counter that survives checkpoints via state_dict
        self.pos = torch.zeros(num_envs, 2, device=self.device)
        self.vel = torch.zeros_like(self.pos)
        self.goal = torch.zeros_like(self.pos)
        self.progress = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.episode_return = torch.zeros(num_envs, device=self.device)

    @property
    def action_bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        ones = torch.ones(self.num_actions, device=self.device)
        return -ones, ones

    def _reset_envs(self, ids: torch.Tensor) -> None:
        n = ids.numel()
        self.pos[ids] = torch.rand(n, 2, device=self.device) * 2 - 1
        self.goal[ids] = torch.rand(n, 2, device=self.device) * 2 - 1
        self.vel[ids] = 0.0
        self.progress[ids] = 0
        self.episode_return[ids] = 0.0

    def _observations(self) -> tuple[torch.Tensor, torch.Tensor]:
        to_goal = self.goal - self.pos
        obs = torch.cat([self.pos, self.vel, to_goal], dim=-1)
        priv = torch.cat([obs, self.goal, to_goal.norm(dim=-1, keepdim=True)], dim=-1)
        return obs, priv

    def reset(self) -> tuple[torch.Tensor, torch.Tensor]:
        self._reset_envs(torch.arange(self.num_envs, device=self.device))
        if self.random_start_progress:  # desynchronise time-outs across envs
            self.progress[:] = torch.randint(0, self.episode_length, (self.num_envs,), device=self.device)
        return self._observations()

    def step(self, actions: torch.Tensor, parts=None):  # parts: the actor's outputs, not read here
        force = actions.clamp(-1.0, 1.0)
        self.vel += self.dt * (4.0 * force - self.vel)
        self.pos += self.dt * self.vel
        self.progress += 1
        self.total_steps += 1
        distance = (self.goal - self.pos).norm(dim=-1)
        reward = 0.2 * torch.exp(-2.0 * distance)
        self.episode_return += reward

        terminated = (self.pos.abs() > 2.0).any(dim=-1)
        time_outs = (self.progress >= self.episode_length) & ~terminated
        done = terminated | time_outs
        terminal_obs = self._observations()
        info: dict = {"time_outs": time_outs, "observations_next": terminal_obs}
        ended = done.nonzero(as_tuple=False).squeeze(-1)
        if ended.numel() > 0:
            info["episode"] = {
                "final_distance": distance[ended].mean().item(),
                "length": self.progress[ended].float().mean().item(),
                "return": self.episode_return[ended].mean().item(),
            }
            self._reset_envs(ended)
        obs, priv = self._observations()
        if self.nan_at_step is not None and self.total_steps >= self.nan_at_step:
            obs = obs.clone()
            obs[0, 0] = float("nan")
        return obs, priv, reward, done, info

    # y -> -y: negate the y components of every 2-D vector; the distance is unchanged.
    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor:
        sign = torch.tensor([1.0, -1.0] * 3, device=obs.device)
        return obs * sign

    def mirror_priv_obs(self, priv: torch.Tensor) -> torch.Tensor:
        sign = torch.tensor([1.0, -1.0] * 4 + [1.0], device=priv.device)
        return priv * sign

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor:
        return actions * torch.tensor([1.0, -1.0], device=actions.device)

    def state_dict(self) -> dict:
        return {"total_steps": self.total_steps}

    def load_state_dict(self, state: dict) -> None:
        self.total_steps = int(state["total_steps"])


@torch.no_grad()
def evaluate_return(env: PointMassReach, policy, num_steps: int | None = None) -> float:
    """Mean undiscounted return of one full episode per env, all starting together (no random progress)."""
    assert not env.random_start_progress
    obs, _ = env.reset()
    total = torch.zeros(env.num_envs, device=env.device)
    alive = torch.ones(env.num_envs, dtype=torch.bool, device=env.device)
    for _ in range(num_steps or env.episode_length):
        obs, _, reward, done, _ = env.step(policy(obs))
        total += reward * alive
        alive &= ~done  # count each env's first episode only
    return total.mean().item()
