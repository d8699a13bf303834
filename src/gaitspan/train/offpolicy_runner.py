"""Off-policy training loop: collect one step from every env, store it, run the FastSAC updates.

Checkpoints (`<log_dir>/last.pt`, atomic, plain data read with weights_only=True) hold the agent (actor,
critics, target critics, optimisers, normalisers, log alpha), the global step, the training wall-clock (the
curriculum's clock), RNG states, the env's state_dict (the growth env's holds the SA terms' state) and both configs. The replay buffer is
saved with it in its own atomic file `<log_dir>/replay.pt` (large: 64 envs x 1024 steps of ~200-wide obs is
~100 MB), written first, then last.pt, which records the buffer's token: a resumed run continues with the
same buffer, unless the two files do not match (a crash between the two writes, a deleted replay.pt, another
buffer size, or several ranks, whose shards are not saved); then it prints a note and refills the buffer
(updates restart once `learning_starts` steps are in). What both runners save and resume is
`train.checkpoint.RunCheckpoints`; this runner adds the replay buffer.

A run killed at any moment (kill -9, a machine restart) and resumed continues as the same run, from its last
checkpoint: networks, optimisers, buffer, step and clock (so curves and curriculum), RNG states and the env's
state_dict (LocomotionEnv: curriculum progress and its own generator). The one difference from an
uninterrupted run: every learn() call starts with env.reset(), so the physics state is not resumed and all
episodes restart at the resume point (an episode restart, as after a fall; tests/train/test_resume.py shows the
resumed run ending where the uninterrupted one does, within noise).
"""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Callable, Mapping
from pathlib import Path

import torch

from gaitspan.algos.fastsac import FastSAC, FastSACConfig
from gaitspan.envs.vec_env import VecEnv
from gaitspan.train import distributed as ddp
from gaitspan.errors import GaitSpanError
from gaitspan.train.checkpoint import (
    CHECKPOINT_NAME,
    NAN_CHECKPOINT_NAME,
    load_checkpoint,
    mismatch_words,
    save_checkpoint,
    seed_everything,
)
from gaitspan.train.runner_base import RunClock, RunConfig, RunnerBase, RunResult, done_flags, terminal_rows

log = logging.getLogger(__name__)

__all__ = ["CHECKPOINT_NAME", "NAN_CHECKPOINT_NAME", "REPLAY_NAME", "OffPolicyRunner", "RunClock", "RunConfig",
           "RunResult"]

REPLAY_NAME = "replay.pt"  # the replay buffer of last.pt, saved next to it


class OffPolicyRunner(RunnerBase):
    """`OffPolicyRunner(env, agent_cfg, run_cfg, log_dir, actor=None).learn() -> RunResult`."""

    def __init__(
        self, env: VecEnv, agent_cfg: FastSACConfig, run_cfg: RunConfig, log_dir: str | Path, actor=None,
        auxiliary_loss=None, callbacks: list[Callable[[OffPolicyRunner], None]] | None = None,
        loggers: list[Callable[[], Mapping[str, float]]] | None = None,
    ) -> None:
        """The runner contract both runners share (`train.runner_base.RunnerBase`): ``actor`` (optional) replaces
        the learner's default actor; each step ``actions, parts = agent.explore(obs)`` and ``env.step(actions,
        parts)`` (the growth env's SA terms read the parts the learner acted with); ``auxiliary_loss`` goes to the
        learner's actor loss; ``callbacks``: ``f(runner)`` after every iteration (here: every env step and its
        updates); ``loggers``: ``f() -> {tag: value}`` extra scalars at every log point."""
        self._init_run(env, agent_cfg, run_cfg, log_dir)
        # Data parallel under torchrun: each rank its own envs and replay shard; rank 0 logs and checkpoints.
        self.distributed = ddp.is_distributed()
        seed_everything(ddp.rank_seed(run_cfg.seed))  # before building networks, so initial weights follow the seed
        self.agent = FastSAC.from_env(env, agent_cfg, actor, auxiliary_loss)
        if self.distributed:
            for module in (self.agent.actor, self.agent.critic, self.agent.target_critic):
                ddp.broadcast_parameters(module)
            ddp.broadcast_parameters([self.agent.log_alpha])
            ddp.average_gradients_before_step(
                self.agent.actor_optimizer, self.agent.critic_optimizer, self.agent.alpha_optimizer
            )
        self.replay = self.agent.make_replay_buffer(env.num_envs)
        self.num_updates = 0  # critic gradient steps in this process
        self._start_run(callbacks, loggers)

    # ---------------------------------------------------------------- checkpoints (see RunCheckpoints)
    @property
    def replay_path(self) -> Path:
        """``<log_dir>/replay.pt``, the replay buffer saved beside last.pt."""
        return self.log_dir / REPLAY_NAME

    def save(self, path: Path | None = None) -> Path:
        """Write the checkpoint; at `checkpoint_path` the replay buffer first, then last.pt naming its token,
        so last.pt never refers to a buffer file older than itself (other paths, e.g. the NaN guard's, carry
        no buffer and leave replay.pt as it is)."""
        path = Path(path) if path is not None else self.checkpoint_path
        if ddp.is_main():  # ranks hold identical networks; rank 0 writes
            super().save(path)
        return path

    def _extra_checkpoint_state(self, path: Path) -> dict:
        return {"replay": self._save_replay() if path == self.checkpoint_path else None}

    def _load_extra_checkpoint_state(self, state: dict) -> None:
        self._resume_replay(state.get("replay"))

    def _save_replay(self) -> dict | None:
        if self.distributed:  # every rank holds its own shard; only rank 0 writes: the shards refill
            return None
        token = uuid.uuid4().hex  # os.urandom: consumes none of the seeded RNGs
        save_checkpoint(self.replay_path, {"format": 1, "token": token, "buffer": self.replay.state_dict()})
        return {"file": REPLAY_NAME, "token": token, "step": self.replay.step}

    def _resume_replay(self, saved: dict | None) -> None:
        """The buffer last.pt names, if replay.pt still matches it; otherwise a note, and the buffer refills."""
        def refill(why: str) -> None:
            log.warning(f"[runner] note: {why}: the replay buffer refills "
                  f"(updates restart after {self.agent_cfg.learning_starts} steps)")

        if self.distributed or not saved:
            return refill("several ranks (buffer shards are not saved)" if self.distributed
                          else f"{self.checkpoint_path} records no replay buffer")
        try:
            data = load_checkpoint(self.replay_path, map_location=self.device, hint="")  # a note, then a refill
        except GaitSpanError as err:
            return refill(str(err))
        if data.get("token") != saved.get("token"):
            return refill(f"{self.replay_path} is not the buffer of {self.checkpoint_path} (interrupted save?)")
        try:
            self.replay.load_state_dict(data["buffer"])
        except (KeyError, ValueError) as err:
            return refill(f"{self.replay_path} does not fit this run ({mismatch_words(err)})")
        log.info(f"[runner] replay buffer restored from {self.replay_path} ({len(self.replay)} transitions)")

    def _observe(self, obs: torch.Tensor, priv: torch.Tensor) -> None:
        """Normaliser statistics over every rank's observations, so the ranks' normalisers stay identical."""
        if self.distributed:
            obs, priv = ddp.all_gather_cat(obs), ddp.all_gather_cat(priv)
        self.agent.observe(obs, priv)

    # ---------------------------------------------------------------- helpers
    def _terminal_observations(self, info, next_obs, next_priv, done):
        """Observations the transition really ended in: pre-reset ones for envs that ended, if given."""
        final = info.get("observations_next")
        if final is None:
            return next_obs, next_priv
        return terminal_rows(final[0], next_obs, done), terminal_rows(final[1], next_priv, done)

    # ---------------------------------------------------------------- loop
    def learn(self) -> RunResult:
        """Train until a budget of ``run_cfg`` (steps or seconds, counted over resumes) is spent; returns the RunResult.

        Per iteration: one env step of every env (stochastic actions and the actor's parts from ``agent.explore``,
        ``env.step(actions, parts)``), the transition into the replay buffer (time-outs are not terminals), the normaliser update and, once
        ``learning_starts`` steps are in, ``agent.train_step`` (``num_updates_per_step`` updates); then the callbacks.
        Logs to TensorBoard, checkpoints every ``checkpoint_every_minutes`` and at the end. Stops early on a
        non-finite value (status "nan", nan_guard.pt written) or Ctrl-C (status "interrupted", last.pt written)."""
        agent = self.agent
        with self._learning() as (run, obs, priv):
            while self._budget_reached(run) is None:
                loop_start = time.perf_counter()
                self._report_progress(loop_start - run.start)
                with self._timed("act"):
                    actions, parts = agent.explore(obs)
                next_obs, next_priv, reward, done, info = self._step_env(run, actions, parts)
                with self._timed("other"):
                    done, time_outs = done_flags(done, info)
                    final_obs, final_priv = self._terminal_observations(info, next_obs, next_priv, done)
                    if self._guard_tripped(next_obs, next_priv, reward, final_obs, final_priv):
                        run.result = self._nan_stop("observations or rewards from the env")
                        break
                    self.replay.add(obs, priv, actions, reward, done & ~time_outs, final_obs, final_priv)
                    self._observe(next_obs, next_priv)
                    self._count_step(run, reward, done, info)
                    obs, priv = next_obs, next_priv
                if self.replay.step > self.agent_cfg.learning_starts:
                    with self._timed("update"):
                        metrics = agent.train_step(self.replay)
                    self.num_updates += self.agent_cfg.num_updates_per_step
                    if self._guard_tripped(*metrics.values()):
                        run.result = self._nan_stop(f"losses ({', '.join(metrics)})")
                        break
                    run.stats.add_metrics(metrics)
                self._end_iteration(run, loop_start)
                for callback in self.callbacks:
                    callback(self)
        return self._finish(run)

    def _finish_note(self) -> str:
        if not self.distributed:
            return ""
        gap = max(ddp.max_divergence(m) for m in (self.agent.actor, self.agent.critic, self.agent.obs_normalizer))
        return f"; {ddp.world_size()} ranks, max parameter divergence {gap:.3g}"

