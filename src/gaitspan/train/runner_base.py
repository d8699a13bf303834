"""What both runners share: the run's config and result, its clock, and `RunnerBase` (budget check, NaN stop,
TensorBoard logging, progress bar; save/resume from `train.checkpoint.RunCheckpoints`), plus the interval
statistics they log. `train.runner.Runner` (FastSAC) and `train.onpolicy_runner.OnPolicyRunner` (PPO) build on it.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import torch
from tqdm import tqdm

from gaitspan.train import distributed as ddp
from gaitspan.train.checkpoint import NAN_CHECKPOINT_NAME, RunCheckpoints

TIMERS = ("env", "act", "update", "hook", "other")  # the loop's timed phases; "loop" times the whole loop


@dataclass
class RunConfig:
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
    status: str  # "steps" | "seconds" (budget reached), "nan" (guard tripped), "interrupted"
    global_step: int
    checkpoint: Path | None
    message: str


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


class RunnerBase(RunClock, RunCheckpoints):
    """What both runners share: the clock (`RunClock`), save/resume (`train.checkpoint.RunCheckpoints`), the
    budget check, the NaN stop, TensorBoard logging and the progress bar. Expects their attributes and
    ``last_log``."""

    distributed = False  # data parallel under torchrun (FastSAC only)

    def _agree(self, flag: bool) -> bool:
        """True on every rank if it is true on any: stop decisions must be collective, or ranks deadlock."""
        if not self.distributed:
            return flag
        t = torch.tensor(float(flag), device=self.device)
        torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MAX)
        return bool(t.item())

    def _budget_reached(self, start: float) -> str | None:
        if self.run_cfg.steps is not None and self.global_step >= self.run_cfg.steps:
            return "steps"
        run_seconds = self._run_seconds(time.perf_counter() - start)
        if self.run_cfg.seconds is not None and self._agree(run_seconds >= self.run_cfg.seconds):
            return "seconds"
        return None

    def _nan_stop(self, what: str) -> RunResult:
        path = self.save(self.log_dir / NAN_CHECKPOINT_NAME)
        last_good = self.checkpoint_path if self.checkpoint_path.exists() else "none yet"
        message = (
            f"{self.log_prefix} NaN guard: non-finite {what} at global step {self.global_step}; "
            f"saved {path} and stopped (last good checkpoint: {last_good})"
        )
        print(message)
        return RunResult("nan", self.global_step, path, message)

    # ---------------------------------------------------------------- logging / progress
    def _writer(self):
        """TensorBoard writer of rank 0 (a resumed run drops events after its step); the others log nothing."""
        from torch.utils.tensorboard import SummaryWriter  # lazy: importing tensorboard is slow

        if not ddp.is_main():
            return NullWriter()
        return SummaryWriter(str(self.log_dir), purge_step=self.global_step if self.resumed_from else None)

    def _log(self, writer, bar, stats: IntervalStats, wall: float, steps: int, updates: int, timers_before) -> None:
        values = stats.pop_means()
        wall = max(wall, 1e-9)
        values["perf/env_steps_per_s"] = steps * self.env.num_envs / wall
        values["perf/updates_per_s"] = updates / wall
        loop = max(self.timers["loop"] - timers_before["loop"], 1e-9)
        for name in TIMERS:
            values[f"perf/share_{name}"] = (self.timers[name] - timers_before[name]) / loop
        for key, value in values.items():
            writer.add_scalar(key, value, self.global_step)
        self.hook.on_log(writer, self.global_step)
        self.last_log = values
        if "rollout/episode_return" in values:
            bar.set_postfix(ret=f"{values['rollout/episode_return']:.3g}", refresh=False)

    def _progress_bar(self) -> tqdm:
        disable = not self.run_cfg.progress_bar or not ddp.is_main()
        if self.run_cfg.steps is not None:
            return tqdm(total=self.run_cfg.steps, initial=self.global_step, unit="step", disable=disable)
        return tqdm(total=math.ceil(self.run_cfg.seconds), initial=int(self.wall_seconds), unit="s", disable=disable)

    def _advance_bar(self, bar: tqdm, start: float) -> None:
        if self.run_cfg.steps is not None:  # a step budget may be overshot (PPO checks between iterations)
            bar.update(max(0, min(self.global_step, bar.total) - bar.n))
        else:
            bar.update(max(0, int(self.wall_seconds + time.perf_counter() - start) - bar.n))


class NullWriter:
    """TensorBoard writer of the ranks that do not log."""

    def __getattr__(self, name):
        return lambda *args, **kwargs: None


def all_finite(*tensors: torch.Tensor) -> bool:
    return bool(torch.stack([torch.isfinite(t).all() for t in tensors]).all())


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
        for key, value in metrics.items():
            self.metric_sum[key] = self.metric_sum.get(key, 0.0) + value
            self.metric_count[key] += 1

    def pop_means(self) -> dict[str, float]:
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
