"""What both runners share: the run's config and result, its clock, and `RunnerBase` (setup, budget check, NaN
stop, a learn() call's scaffolding: env reset, TensorBoard logging, periodic checkpoints, progress bar, Ctrl-C,
summary; save/resume from `train.checkpoint.RunCheckpoints`), plus the interval statistics they log, the
per-step helpers (done flags, terminal observations) and `write_run_config` (a run's config.json).
`train.offpolicy_runner.OffPolicyRunner` (FastSAC) and `train.onpolicy_runner.OnPolicyRunner` (PPO) build on it:
their learn() is their algorithm's loop.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import shlex
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tqdm import tqdm

from gaitspan.envs.vec_env import ActorParts, CurriculumEnv
from gaitspan.train import distributed as ddp
from gaitspan.train.checkpoint import NAN_CHECKPOINT_NAME, RunCheckpoints

log = logging.getLogger(__name__)

TIMERS = ("env", "act", "update", "other")  # the loop's timed phases; "loop" times the whole loop


@dataclass
class RunConfig:
    """What a runner's learn() does besides the algorithm: budgets, seed, resume, checkpoint and log intervals."""
    steps: int | None = None  # stop when the global step (vectorised env steps, counted over resumes) reaches it
    # stop when the run's training wall-clock, counted over resumes like steps, reaches it: a resumed run
    # finishes the same budget (and the same curriculum); pass a larger budget to train on
    seconds: float | None = None
    seed: int = 0
    resume: bool = False  # continue from <log_dir>/last.pt if it exists
    checkpoint_every_minutes: float = 10.0
    log_every_steps: int = 100
    progress_bar: bool = True
    nan_guard: bool = True  # stop cleanly on non-finite observations, rewards or losses
    sync_timers: bool = False  # CUDA: synchronise around timed sections so the time shares are exact


@dataclass
class RunResult:
    """How a learn() call ended: its status, the global step, the checkpoint written and the summary line."""
    status: str  # "steps" | "seconds" (budget reached), "nan" (guard tripped), "interrupted"
    global_step: int
    checkpoint: Path | None
    message: str


def write_run_config(log_dir: Path, **sections) -> None:
    """``<log_dir>/config.json``: the exact command line and every config of the run (rank 0 only)."""
    if ddp.is_main():
        payload = {"command": "gaitspan " + shlex.join(sys.argv[1:]), **sections}
        (Path(log_dir) / "config.json").write_text(json.dumps(payload, indent=2, default=str))


class RunClock:
    """Phase timers and the run's budget clock, shared by both runners. Expects ``run_cfg``, ``device``,
    ``timers``, ``wall_seconds`` (earlier calls), ``_call_start`` (the running call) and ``global_step``."""

    @contextlib.contextmanager
    def _timed(self, name: str):
        sync = self.run_cfg.sync_timers and self.device.type == "cuda"
        if sync:
            torch.cuda.synchronize(self.device)
        start = time.perf_counter()
        try:
            yield
        finally:
            if sync:
                torch.cuda.synchronize(self.device)
            self.timers[name] += time.perf_counter() - start

    def timer_shares(self) -> dict[str, float]:
        """Fraction of the loop's wall-clock spent in env stepping, acting, updating and bookkeeping."""
        loop = max(self.timers["loop"], 1e-9)
        return {k: v / loop for k, v in self.timers.items() if k != "loop"}

    def run_seconds(self) -> float:
        """Training wall-clock of the run so far, resumes included."""
        return self.wall_seconds + (time.perf_counter() - self._call_start if self._call_start else 0.0)

    def _run_seconds(self, elapsed: float) -> float:
        """Training wall-clock of the run: earlier calls plus ``elapsed`` of this one."""
        return self.wall_seconds + elapsed

    def training_progress(self, elapsed: float) -> float:
        """Share of the budget done, in [0, 1]: drives env curricula (the high-speed command bias ramp).
        With a step budget it counts steps; otherwise wall-clock over all calls against ``seconds``."""
        if self.run_cfg.steps:
            return min(self.global_step / self.run_cfg.steps, 1.0)
        return min(self._run_seconds(elapsed) / self.run_cfg.seconds, 1.0)


@dataclass
class _LoopState:
    """One learn() call's bookkeeping, made by `RunnerBase._learning`."""

    writer: Any  # SummaryWriter on rank 0, NullWriter elsewhere
    bar: tqdm
    stats: IntervalStats
    ep_return: torch.Tensor  # running return and length of every env's episode
    ep_length: torch.Tensor
    start: float  # perf_counter at the call's start
    start_step: int
    last_checkpoint: float
    last_log_time: float
    last_log_step: int
    last_log_updates: int
    last_log_timers: dict[str, float]
    reason: str | None = None  # the budget that ended the loop
    result: RunResult | None = None  # how the loop stopped otherwise (NaN guard, interrupt)


class RunnerBase(RunClock, RunCheckpoints):
    """What both runners share: the clock (`RunClock`), save/resume (`train.checkpoint.RunCheckpoints`), the
    setup, the budget check, the NaN stop, a learn() call's scaffolding (`_learning`: reset, TensorBoard
    logging, periodic checkpoints, progress bar, interrupt, summary) and the episode bookkeeping. A runner's
    learn() is its algorithm's loop around these. Expects ``agent`` and ``num_updates`` (gradient steps)."""

    distributed = False  # data parallel under torchrun (FastSAC only)

    # ---------------------------------------------------------------- setup
    def _init_run(self, env, agent_cfg, run_cfg: RunConfig, log_dir: str | Path) -> None:
        """Configs, log folder and device; first in __init__ (seed, then the agent, come next)."""
        if run_cfg.steps is None and run_cfg.seconds is None:
            raise ValueError("RunConfig needs a budget: steps and/or seconds")
        self.env, self.agent_cfg, self.run_cfg = env, agent_cfg, run_cfg
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.device = torch.device(env.device)

    def _start_run(self, callbacks: list[Callable[[Any], None]] | None = None,
                   loggers: list[Callable[[], Mapping[str, float]]] | None = None) -> None:
        """Callbacks, loggers, counters and clocks, then resume (run_cfg.resume); last in __init__, once the agent
        and what the runner's checkpoint adds exist."""
        self.callbacks = list(callbacks or [])  # f(runner) after every iteration (e.g. policy snapshots)
        self.loggers = list(loggers or [])  # f() -> {tag: value} of extra scalars at every log point
        self.global_step = 0  # vectorised env steps over all calls
        self.wall_seconds = 0.0  # training wall-clock over all calls (resumes included), for the curriculum
        self._call_start: float | None = None  # start of the running learn() call
        # Seconds spent per phase; "loop" is the wall-clock of the whole loop (the shares' denominator).
        self.timers: dict[str, float] = {name: 0.0 for name in (*TIMERS, "loop")}
        self.last_log: dict[str, float] = {}
        self.resumed_from: Path | None = None
        if self.run_cfg.resume:
            self._resume()
        elif self.checkpoint_path.exists():
            log.warning(f"{self.log_prefix} note: {self.checkpoint_path} exists and will be overwritten (resume=False)")

    def _observe(self, obs: torch.Tensor, priv: torch.Tensor) -> None:
        """Feed the agent's observation normalisers."""
        self.agent.observe(obs, priv)

    # ---------------------------------------------------------------- stops
    def _agree(self, flag: bool) -> bool:
        """True on every rank if it is true on any: stop decisions must be collective, or ranks deadlock."""
        if not self.distributed:
            return flag
        t = torch.tensor(float(flag), device=self.device)
        torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MAX)
        return bool(t.item())

    def _budget_reached(self, run: _LoopState) -> str | None:
        """The budget that is spent, if any (also kept as ``run.reason``)."""
        run.reason = None
        if self.run_cfg.steps is not None and self.global_step >= self.run_cfg.steps:
            run.reason = "steps"
        elif self.run_cfg.seconds is not None and self._agree(
                self._run_seconds(time.perf_counter() - run.start) >= self.run_cfg.seconds):
            run.reason = "seconds"
        return run.reason

    def _guard_tripped(self, *tensors: torch.Tensor) -> bool:
        """The NaN guard is on and some value is not finite (on any rank)."""
        return self.run_cfg.nan_guard and self._agree(not all_finite(*tensors))

    def _nan_stop(self, what: str) -> RunResult:
        path = self.save(self.log_dir / NAN_CHECKPOINT_NAME)
        last_good = self.checkpoint_path if self.checkpoint_path.exists() else "none yet"
        message = (
            f"{self.log_prefix} NaN guard: non-finite {what} at global step {self.global_step}; "
            f"saved {path} and stopped (last good checkpoint: {last_good})"
        )
        log.warning(message)
        return RunResult("nan", self.global_step, path, message)

    # ---------------------------------------------------------------- a learn() call
    @contextlib.contextmanager
    def _learning(self):
        """``with self._learning() as (run, obs, priv):`` the loop. Sets up the call (writer, bar, clocks),
        resets the env; on Ctrl-C saves and records an "interrupted" result; closes the writer and bar and
        books the call's wall-clock. `_finish(run)` then gives the RunResult."""
        writer = self._writer()
        ep_return = torch.zeros(self.env.num_envs, device=self.device)
        ep_length = torch.zeros(self.env.num_envs, device=self.device)
        stats = IntervalStats(self.device)
        start = time.perf_counter()
        run = _LoopState(
            writer=writer, bar=self._progress_bar(), stats=stats, ep_return=ep_return, ep_length=ep_length,
            start=start, start_step=self.global_step, last_checkpoint=start, last_log_time=start,
            last_log_step=self.global_step, last_log_updates=self.num_updates, last_log_timers=dict(self.timers),
        )
        self._call_start = start
        obs, priv = self.env.reset()
        self._observe(obs, priv)
        try:
            yield run, obs, priv
        except KeyboardInterrupt:
            self._on_interrupt()
            path = self.save()
            message = f"{self.log_prefix} interrupted; saved {path}"
            run.result = RunResult("interrupted", self.global_step, path, message)
            log.warning(run.result.message)
        finally:
            run.bar.close()
            writer.close()
        self.wall_seconds += time.perf_counter() - start
        self._call_start = None

    def _on_interrupt(self) -> None:
        """Before the interrupted run's checkpoint (PPO drops its partial rollout)."""

    def _report_progress(self, elapsed: float) -> None:
        """Tell a curriculum env how far training is, ``elapsed`` seconds into this call."""
        if isinstance(self.env, CurriculumEnv):
            self.env.set_training_progress(self.training_progress(elapsed))

    def _step_env(self, run: _LoopState, actions: torch.Tensor, parts: ActorParts | None):
        """``env.step(actions, parts)``, the actor parts the learner acted with handed over (the growth env's SA
        terms read them); the step's info["metrics"] go to the interval's means. Returns ``next_obs, next_priv,
        reward, done, info``."""
        with self._timed("env"):
            next_obs, next_priv, reward, done, info = self.env.step(actions, parts)
        run.stats.add_metrics(info.get("metrics", {}))
        return next_obs, next_priv, reward, done, info

    def _count_step(self, run: _LoopState, reward: torch.Tensor, done: torch.Tensor, info: dict) -> None:
        """Episode returns and lengths (logged for the envs that are done, then restarted); one more step."""
        run.ep_return += reward
        run.ep_length += 1
        run.stats.add_episodes(run.ep_return, run.ep_length, done, info.get("episode"))
        run.ep_return.masked_fill_(done, 0.0)
        run.ep_length.masked_fill_(done, 0.0)
        self.global_step += 1

    def _end_iteration(self, run: _LoopState, loop_start: float) -> None:
        """After one pass of the loop: its time, then a log, a checkpoint and the bar when they are due."""
        now = time.perf_counter()
        self.timers["loop"] += now - loop_start
        self._maybe_log(run, now)
        self._maybe_checkpoint(run, now)
        self._advance_bar(run)

    def _maybe_checkpoint(self, run: _LoopState, now: float) -> None:
        if now - run.last_checkpoint >= 60.0 * self.run_cfg.checkpoint_every_minutes:
            self.save()
            run.last_checkpoint = now

    def _finish(self, run: _LoopState, at: str = "") -> RunResult:
        """The call's RunResult: the NaN/interrupt one, or a budget's, after a final checkpoint. ``at``: more
        about where the run stands, after its global step."""
        if run.result is not None:
            return run.result
        path = self.save()
        message = (f"{self.log_prefix} done ({run.reason} budget) at global step {self.global_step}{at} in "
                   f"{time.perf_counter() - run.start:.1f}s ({self.wall_seconds:.1f}s over all calls); saved {path}")
        if self.resumed_from and self.global_step == run.start_step:
            message += " (the budget was already spent: pass a larger --seconds/--steps to train on)"
        message += self._finish_note()
        if ddp.is_main():
            log.info(message)
        return RunResult(run.reason, self.global_step, path, message)

    def _finish_note(self) -> str:
        """Appended to the summary of a finished run (FastSAC: the ranks' divergence)."""
        return ""

    # ---------------------------------------------------------------- logging / progress
    def _writer(self):
        """TensorBoard writer of rank 0 (a resumed run drops events after its step); the others log nothing."""
        from torch.utils.tensorboard import SummaryWriter  # lazy: importing tensorboard is slow

        if not ddp.is_main():
            return NullWriter()
        return SummaryWriter(str(self.log_dir), purge_step=self.global_step if self.resumed_from else None)

    def _maybe_log(self, run: _LoopState, now: float) -> None:
        """Every ``log_every_steps``: the interval's means, throughput and time shares, to TensorBoard."""
        steps = self.global_step - run.last_log_step
        if steps < self.run_cfg.log_every_steps:
            return
        values = run.stats.pop_means()
        wall = max(now - run.last_log_time, 1e-9)
        values["perf/env_steps_per_s"] = steps * self.env.num_envs / wall
        values["perf/updates_per_s"] = (self.num_updates - run.last_log_updates) / wall
        loop = max(self.timers["loop"] - run.last_log_timers["loop"], 1e-9)
        for name in TIMERS:
            values[f"perf/share_{name}"] = (self.timers[name] - run.last_log_timers[name]) / loop
        for logger in self.loggers:
            values.update(logger())
        for key, value in values.items():
            run.writer.add_scalar(key, value, self.global_step)
        self.last_log = values
        if "rollout/episode_return" in values:
            run.bar.set_postfix(ret=f"{values['rollout/episode_return']:.3g}", refresh=False)
        run.last_log_time, run.last_log_step, run.last_log_updates = now, self.global_step, self.num_updates
        run.last_log_timers = dict(self.timers)

    def _progress_bar(self) -> tqdm:
        disable = not self.run_cfg.progress_bar or not ddp.is_main()
        if self.run_cfg.steps is not None:
            return tqdm(total=self.run_cfg.steps, initial=self.global_step, unit="step", disable=disable)
        return tqdm(total=math.ceil(self.run_cfg.seconds), initial=int(self.wall_seconds), unit="s", disable=disable)

    def _advance_bar(self, run: _LoopState) -> None:
        bar = run.bar
        if self.run_cfg.steps is not None:  # a step budget may be overshot (PPO checks between iterations)
            bar.update(max(0, min(self.global_step, bar.total) - bar.n))
        else:
            bar.update(max(0, int(self.wall_seconds + time.perf_counter() - run.start) - bar.n))


class NullWriter:
    """TensorBoard writer of the ranks that do not log."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def all_finite(*tensors: torch.Tensor) -> bool:
    """Whether every element of every tensor is finite (one host sync for all of them)."""
    return bool(torch.stack([torch.isfinite(t).all() for t in tensors]).all())


def terminal_rows(final: torch.Tensor, next_rows: torch.Tensor, done: torch.Tensor) -> torch.Tensor:
    """What each transition really ended in: the env's pre-reset ``final`` rows (all N, or only the K ended
    envs') where an env is done, ``next_rows`` (after its reset) elsewhere."""
    if final.shape[0] == next_rows.shape[0]:
        return torch.where(done[:, None], final, next_rows)
    rows = next_rows.clone()
    rows[done] = final
    return rows


def done_flags(done: torch.Tensor, info: dict) -> tuple[torch.Tensor, torch.Tensor]:
    """A step's done flags as bools, and which of them are time-outs (none if the env names none)."""
    done = done.bool()
    time_outs = info.get("time_outs")
    return done, torch.zeros_like(done) if time_outs is None else time_outs.bool()


class IntervalStats:
    """Accumulates episode results and update metrics on device between two log points."""

    def __init__(self, device: torch.device) -> None:
        self.device = device
        self._reset()

    def _reset(self) -> None:
        zero = torch.zeros((), device=self.device)
        self.return_sum, self.length_sum, self.count = zero.clone(), zero.clone(), zero.clone()
        self.episode_info: dict[str, list] = defaultdict(list)
        self.metric_sum: dict[str, torch.Tensor] = {}
        self.metric_count: dict[str, int] = defaultdict(int)

    def add_episodes(self, ep_return, ep_length, done, *episode_infos: dict | None) -> None:
        """Returns and lengths of the envs that are done; each info: per-episode values (means over those envs)."""
        self.return_sum += (ep_return * done).sum()
        self.length_sum += (ep_length * done).sum()
        self.count += done.sum()
        for episode_info in episode_infos:
            for key, value in (episode_info or {}).items():
                self.episode_info[key].append(value)

    def add_metrics(self, metrics: dict[str, torch.Tensor]) -> None:
        """Add one iteration's scalar metrics {name: 0-dim tensor} to the interval's sums (kept on device)."""
        for key, value in metrics.items():
            self.metric_sum[key] = self.metric_sum.get(key, 0.0) + value
            self.metric_count[key] += 1

    def pop_means(self) -> dict[str, float]:
        """The interval's means as TensorBoard tags (rollout/episode_return and _length of the episodes that
        ended, episode/<key>, train/<metric>); starts the next interval."""
        values: dict[str, float] = {}
        count = float(self.count)
        if count > 0:
            values["rollout/episode_return"] = float(self.return_sum) / count
            values["rollout/episode_length"] = float(self.length_sum) / count
        for key, items in self.episode_info.items():
            values[f"episode/{key}"] = sum(float(v) for v in items) / len(items)
        for key, total in self.metric_sum.items():
            values[f"train/{key}"] = float(total) / self.metric_count[key]
        self._reset()
        return values
