"""On-policy training loop for PPO: collect `num_steps_per_env` steps from every env, then update.

Same contract as `train.offpolicy_runner.OffPolicyRunner` (budgets in steps and/or seconds counted over resumes, curriculum
progress, the actor parts handed to env.step, TensorBoard keys, timers, NaN guard, atomic `<log_dir>/last.pt`, resume). Checkpoints are
taken between iterations, where the rollout storage is empty, so nothing but the env's physics state is
lost on a resume; like OffPolicyRunner, every learn() call starts with env.reset(). Budgets are checked between
iterations: a step budget may be overshot by up to num_steps_per_env - 1 steps. Single process only.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from pathlib import Path

import torch

from gaitspan.algos.ppo import PPO, PPOConfig
from gaitspan.envs.vec_env import VecEnv
from gaitspan.train import distributed as ddp
from gaitspan.train.checkpoint import seed_everything
from gaitspan.train.runner_base import RunConfig, RunnerBase, RunResult, done_flags, terminal_rows


class OnPolicyRunner(RunnerBase):
    """`OnPolicyRunner(env, ppo_cfg, run_cfg, log_dir, actor=None).learn() -> RunResult`.

    Each step: ``actions, parts = agent.explore(obs, priv)`` (the sample clipped into the action box and the
    composed actor's parts), then ``env.step(actions, parts)``; the env's reward is what PPO learns from.
    Checkpoints: `train.checkpoint.RunCheckpoints` plus the iteration. ``auxiliary_loss``: added to PPO's loss;
    ``callbacks``: ``f(runner)`` after every iteration (a rollout and its update), e.g. policy snapshots;
    ``loggers``: ``f() -> {tag: value}`` extra scalars at every log point. The same contract as OffPolicyRunner's
    (`train.runner_base.RunnerBase`).
    """

    algo, log_prefix = "ppo", "[ppo-runner]"

    def __init__(
        self, env: VecEnv, ppo_cfg: PPOConfig, run_cfg: RunConfig, log_dir: str | Path, actor=None,
        auxiliary_loss=None, callbacks: list[Callable[[OnPolicyRunner], None]] | None = None,
        loggers: list[Callable[[], Mapping[str, float]]] | None = None,
    ) -> None:
        if ddp.is_distributed():
            raise NotImplementedError("the PPO runner is single-process; use --algo fastsac under torchrun")
        self._init_run(env, ppo_cfg, run_cfg, log_dir)
        seed_everything(run_cfg.seed)  # before building networks, so initial weights follow the seed
        self.agent = PPO.from_env(env, ppo_cfg, actor, auxiliary_loss)
        self.iteration = 0  # PPO updates over all calls
        self._start_run(callbacks, loggers)

    @property
    def num_updates(self) -> int:
        """Gradient steps of this process (the logged updates per second)."""
        return self.agent.num_gradient_steps

    # ---------------------------------------------------------------- checkpoints (see RunCheckpoints)
    def _extra_checkpoint_state(self, path: Path) -> dict:
        return {"iteration": self.iteration}

    def _load_extra_checkpoint_state(self, state: dict) -> None:
        self.iteration = int(state["iteration"])

    def _on_interrupt(self) -> None:
        self.agent.storage.clear()  # a partial rollout is dropped

    # ---------------------------------------------------------------- loop
    def _collect(self, run, obs, priv):
        """One rollout of num_steps_per_env steps; returns the last observations or a NaN RunResult."""
        agent = self.agent
        for _ in range(self.agent_cfg.num_steps_per_env):
            self._report_progress(time.perf_counter() - run.start)
            with self._timed("act"):
                actions, parts = agent.explore(obs, priv)
            next_obs, next_priv, reward, done, info = self._step_env(run, actions, parts)
            with self._timed("other"):
                done, time_outs = done_flags(done, info)
                final_priv = _terminal_priv(info, next_priv, done)
                if self._guard_tripped(next_obs, next_priv, reward, final_priv):
                    return self._nan_stop("observations or rewards from the env")
                agent.process_env_step(reward, done, time_outs, final_priv)
                self._observe(next_obs, next_priv)
                self._count_step(run, reward, done, info)
                obs, priv = next_obs, next_priv
        return obs, priv

    def learn(self) -> RunResult:
        """Train until a budget of ``run_cfg`` (steps or seconds, counted over resumes) is spent; returns the RunResult.

        Per iteration: a rollout of ``num_steps_per_env`` steps of every env (``agent.explore``, ``env.step`` with the
        actor's parts, ``agent.process_env_step``), GAE returns and one PPO update (epochs of mini-batches), then the callbacks.
        The budget is checked between iterations, so a run ends on a whole rollout. Logs, checkpoints and early stops
        (NaN guard, Ctrl-C: the partial rollout is dropped) as `OffPolicyRunner.learn`."""
        agent = self.agent
        with self._learning() as (run, obs, priv):
            while self._budget_reached(run) is None:
                loop_start = time.perf_counter()
                collected = self._collect(run, obs, priv)
                if isinstance(collected, RunResult):
                    run.result = collected
                    break
                obs, priv = collected
                with self._timed("update"):
                    agent.compute_returns(priv)
                    metrics = agent.update()
                self.iteration += 1
                if self._guard_tripped(*metrics.values()):
                    run.result = self._nan_stop(f"losses ({', '.join(metrics)})")
                    break
                run.stats.add_metrics(metrics)
                for callback in self.callbacks:
                    callback(self)
                self._end_iteration(run, loop_start)
        return self._finish(run, at=f" (iteration {self.iteration})")


def _terminal_priv(info: dict, next_priv: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
    """Privileged observation each transition really ended in (the pre-reset one, if the env gives it)."""
    final = info.get("observations_next")
    return next_priv if final is None else terminal_rows(final[1], next_priv, done)
