"""On-policy training loop for PPO: collect `num_steps_per_env` steps from every env, then update.

Same contract as `train.runner.Runner` (budgets in steps and/or seconds counted over resumes, curriculum
progress, hook, TensorBoard keys, timers, NaN guard, atomic `<log_dir>/last.pt`, resume). Checkpoints are
taken between iterations, where the rollout storage is empty, so nothing but the env's physics state is
lost on a resume; like Runner, every learn() call starts with env.reset(). Budgets are checked between
iterations: a step budget may be overshot by up to num_steps_per_env - 1 steps. Single process only.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import torch

from gaitspan.algos.ppo import PPO, PPOConfig
from gaitspan.envs.vec_env import VecEnv
from gaitspan.train import distributed as ddp
from gaitspan.train.hooks import TrainingHook
from gaitspan.train.checkpoint import seed_everything
from gaitspan.train.runner_base import TIMERS, IntervalStats, RunConfig, RunnerBase, RunResult, all_finite


class OnPolicyRunner(RunnerBase):
    """`OnPolicyRunner(env, ppo_cfg, run_cfg, log_dir, actor=None, hook=None).learn() -> RunResult`.

    ``hook``: as Runner's (a `train.hooks.TrainingHook`); its ``on_step`` gets the actions the env executed (the
    sample clipped into the action box). Checkpoints: `train.checkpoint.RunCheckpoints` plus the iteration.
    ``on_iteration``: callables ``f(runner)`` run after every update (e.g. policy snapshots).
    """

    algo, log_prefix = "ppo", "[ppo-runner]"

    def __init__(
        self, env: VecEnv, ppo_cfg: PPOConfig, run_cfg: RunConfig, log_dir: str | Path, actor=None, hook=None,
        on_iteration: list[Callable[[OnPolicyRunner], None]] | None = None,
    ) -> None:
        if run_cfg.steps is None and run_cfg.seconds is None:
            raise ValueError("RunConfig needs a budget: steps and/or seconds")
        if ddp.is_distributed():
            raise NotImplementedError("the PPO runner is single-process; use --algo fastsac under torchrun")
        self.env, self.agent_cfg, self.run_cfg = env, ppo_cfg, run_cfg
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.device = torch.device(env.device)
        seed_everything(run_cfg.seed)  # before building networks, so initial weights follow the seed
        self.agent = PPO.from_env(env, ppo_cfg, actor)
        self.hook = hook if hook is not None else TrainingHook()
        self.hook.bind(self.agent)
        self.on_iteration = list(on_iteration or [])
        self.global_step = 0  # vectorised env steps over all calls
        self.iteration = 0  # PPO updates over all calls
        self.wall_seconds = 0.0  # training wall-clock over all calls (resumes included), for the curriculum
        self._call_start: float | None = None
        self.timers: dict[str, float] = {name: 0.0 for name in (*TIMERS, "loop")}
        self.last_log: dict[str, float] = {}
        self.resumed_from: Path | None = None
        if run_cfg.resume:
            self._resume()
        elif self.checkpoint_path.exists():
            print(f"[ppo-runner] note: {self.checkpoint_path} exists and will be overwritten (resume=False)")

    # ---------------------------------------------------------------- checkpoints (see RunCheckpoints)
    def _extra_checkpoint_state(self, path: Path) -> dict:
        return {"iteration": self.iteration}

    def _load_extra_checkpoint_state(self, state: dict) -> None:
        self.iteration = int(state["iteration"])

    # ---------------------------------------------------------------- loop
    def _collect(self, obs, priv, start, stats, ep_return, ep_length):
        """One rollout of num_steps_per_env steps; returns the last observations or a NaN RunResult."""
        env, agent, cfg = self.env, self.agent, self.run_cfg
        for _ in range(self.agent_cfg.num_steps_per_env):
            if hasattr(env, "set_training_progress"):
                env.set_training_progress(self.training_progress(time.perf_counter() - start))
            with self._timed("act"):
                actions = agent.explore(obs, priv)
            with self._timed("env"):
                next_obs, next_priv, reward, done, info = env.step(actions)
            with self._timed("hook"):
                reward, hook_scalars = self.hook.on_step(obs, actions, next_obs, reward, done, info)
            stats.add_metrics(hook_scalars)
            with self._timed("other"):
                done = done.bool()
                time_outs = info.get("time_outs")
                time_outs = torch.zeros_like(done) if time_outs is None else time_outs.bool()
                final_priv = _terminal_priv(info, next_priv, done)
                if cfg.nan_guard and not all_finite(next_obs, next_priv, reward, final_priv):
                    return self._nan_stop("observations or rewards from the env")
                agent.process_env_step(reward, done, time_outs, final_priv)
                agent.observe(next_obs, next_priv)
                ep_return += reward
                ep_length += 1
                stats.add_episodes(ep_return, ep_length, done, info.get("episode"), self.hook.pop_episode_log())
                ep_return.masked_fill_(done, 0.0)
                ep_length.masked_fill_(done, 0.0)
                obs, priv = next_obs, next_priv
                self.global_step += 1
        return obs, priv

    def learn(self) -> RunResult:
        env, agent, cfg = self.env, self.agent, self.run_cfg
        writer = self._writer()
        ep_return = torch.zeros(env.num_envs, device=self.device)
        ep_length = torch.zeros(env.num_envs, device=self.device)
        stats = IntervalStats(self.device)
        start = last_checkpoint = last_log_time = time.perf_counter()
        start_step = self.global_step
        last_log_step, last_log_updates, last_log_timers = self.global_step, agent.num_gradient_steps, dict(self.timers)
        bar = self._progress_bar()
        self._call_start = start
        result: RunResult | None = None
        obs, priv = env.reset()
        self.hook.on_reset()
        agent.observe(obs, priv)
        try:
            while (reason := self._budget_reached(start)) is None:
                loop_start = time.perf_counter()
                collected = self._collect(obs, priv, start, stats, ep_return, ep_length)
                if isinstance(collected, RunResult):
                    result = collected
                    break
                obs, priv = collected
                with self._timed("update"):
                    agent.compute_returns(priv)
                    metrics = agent.update()
                self.iteration += 1
                if cfg.nan_guard and not all_finite(*metrics.values()):
                    result = self._nan_stop(f"losses ({', '.join(metrics)})")
                    break
                stats.add_metrics(metrics)
                for callback in self.on_iteration:
                    callback(self)
                now = time.perf_counter()
                self.timers["loop"] += now - loop_start
                if self.global_step - last_log_step >= cfg.log_every_steps:
                    self._log(writer, bar, stats, now - last_log_time, self.global_step - last_log_step,
                              agent.num_gradient_steps - last_log_updates, last_log_timers)
                    last_log_time, last_log_step, last_log_updates = now, self.global_step, agent.num_gradient_steps
                    last_log_timers = dict(self.timers)
                if now - last_checkpoint >= 60.0 * cfg.checkpoint_every_minutes:
                    self.save()
                    last_checkpoint = now
                self._advance_bar(bar, start)
        except KeyboardInterrupt:
            agent.storage.clear()  # a partial rollout is dropped
            path = self.save()
            result = RunResult("interrupted", self.global_step, path, f"[ppo-runner] interrupted; saved {path}")
            print(result.message)
        finally:
            bar.close()
            writer.close()
        self.wall_seconds += time.perf_counter() - start
        self._call_start = None
        if result is not None:
            return result
        path = self.save()
        message = (f"[ppo-runner] done ({reason} budget) at global step {self.global_step} (iteration "
                   f"{self.iteration}) in {time.perf_counter() - start:.1f}s ({self.wall_seconds:.1f}s over all "
                   f"calls); saved {path}")
        if self.resumed_from and self.global_step == start_step:
            message += " (the budget was already spent: pass a larger --seconds/--steps to train on)"
        print(message)
        return RunResult(reason, self.global_step, path, message)



def _terminal_priv(info: dict, next_priv: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
    """Privileged observation each transition really ended in: the pre-reset one for ended envs, if the env
    gives it (full (N, D) rows or only the ended envs' (K, D) rows)."""
    final = info.get("observations_next")
    if final is None:
        return next_priv
    final_priv = final[1]
    if final_priv.shape[0] == next_priv.shape[0]:
        return torch.where(done[:, None], final_priv, next_priv)
    priv = next_priv.clone()
    priv[done] = final_priv
    return priv
