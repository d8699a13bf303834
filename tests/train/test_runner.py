"""OffPolicyRunner: resume continues the run, NaN guard, atomic checkpoints, seeding, budgets, terminal bookkeeping."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from toy_envs import PointMassReach

import gaitspan.train.checkpoint as checkpoint_module
from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.train.checkpoint import load_checkpoint, save_checkpoint
from gaitspan.train.offpolicy_runner import (
    CHECKPOINT_NAME,
    NAN_CHECKPOINT_NAME,
    OffPolicyRunner,
    RunConfig,
)

NUM_ENVS = 16
pytestmark = pytest.mark.usefixtures("single_thread")  # conftest: one torch thread per test


def tiny_cfg():
    return dataclasses.replace(
        fastsac_preset("cpu"), actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32), batch_size=64
    )


def run_cfg(**kw) -> RunConfig:
    return RunConfig(progress_bar=False, log_every_steps=50, **kw)


def adam_steps(optimizer: dict) -> int:
    return int(next(iter(optimizer["state"].values()))["step"])


def updates_for(env_steps: int, cfg) -> int:
    """Critic steps of one learn() call: updates start once the (fresh) buffer holds > learning_starts steps."""
    return cfg.num_updates_per_step * max(0, env_steps - cfg.learning_starts)


def test_resume_continues_step_counter_optimizers_and_normalizers(tmp_path):
    cfg = tiny_cfg()
    first = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=120), tmp_path)
    result = first.learn()
    assert result.status == "steps" and result.global_step == 120
    saved = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert saved["global_step"] == 120 and saved["env"]["total_steps"] == 120
    assert adam_steps(saved["agent"]["critic_optimizer"]) == updates_for(120, cfg)
    assert int(saved["agent"]["obs_normalizer"]["count"]) == NUM_ENVS * (1 + 120)  # reset obs + one per step
    assert set(saved["agent"]) >= {"actor", "critic", "target_critic", "log_alpha", "actor_optimizer",
                                   "alpha_optimizer", "priv_obs_normalizer"}
    assert {"python", "numpy", "torch"} <= set(saved["rng"]) and saved["agent_cfg"]["batch_size"] == 64

    env = PointMassReach(NUM_ENVS)
    second = OffPolicyRunner(env, cfg, run_cfg(steps=200, resume=True), tmp_path)
    assert second.global_step == 120  # continued, not restarted
    torch.testing.assert_close(second.agent.actor.state_dict(), first.agent.actor.state_dict())
    result = second.learn()
    assert result.global_step == 200 and env.total_steps == 200
    resumed = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert resumed["global_step"] == 200
    # The replay buffer is restored with the checkpoint: updates go on from the first resumed step.
    assert adam_steps(resumed["agent"]["critic_optimizer"]) == updates_for(120, cfg) + cfg.num_updates_per_step * 80
    assert adam_steps(resumed["agent"]["actor_optimizer"]) == adam_steps(resumed["agent"]["critic_optimizer"]) // 2
    assert int(resumed["agent"]["obs_normalizer"]["count"]) == NUM_ENVS * (1 + 120 + 1 + 80)
    assert resumed["agent"]["num_critic_updates"] == adam_steps(resumed["agent"]["critic_optimizer"])
    assert len(list(tmp_path.glob("events.out.tfevents.*"))) == 2  # both calls log into the same run folder


def test_resume_without_checkpoint_starts_fresh(tmp_path):
    runner = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(steps=5, resume=True), tmp_path)
    assert runner.global_step == 0 and runner.resumed_from is None


def test_nan_observation_stops_cleanly_with_a_checkpoint(tmp_path, capsys):
    env = PointMassReach(NUM_ENVS, nan_at_step=30)
    runner = OffPolicyRunner(env, tiny_cfg(), run_cfg(steps=100), tmp_path)
    result = runner.learn()
    assert result.status == "nan"
    assert result.global_step == 29  # the 30th step's data was rejected, not stored
    assert result.checkpoint == tmp_path / NAN_CHECKPOINT_NAME and result.checkpoint.exists()
    assert load_checkpoint(result.checkpoint)["global_step"] == 29
    assert torch.isfinite(runner.replay.next_obs[: runner.replay.step]).all()
    printed = capsys.readouterr().out
    assert printed.count("NaN guard") == 1 and "step 29" in printed
    assert not (tmp_path / CHECKPOINT_NAME).exists()  # the last good checkpoint is never overwritten with NaNs


def test_nan_loss_stops_cleanly(tmp_path):
    runner = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(steps=100), tmp_path)
    runner.agent.train_step = lambda replay: {"critic_loss": torch.tensor(float("nan"))}
    result = runner.learn()
    assert result.status == "nan" and "losses" in result.message
    assert result.global_step == tiny_cfg().learning_starts + 1  # first step with an update


def test_checkpoint_write_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "ckpt.pt"
    save_checkpoint(path, {"value": 1})
    real_save = torch.save

    def failing_save(obj, f, *args, **kwargs):
        with open(f, "wb") as handle:
            handle.write(b"partial")  # simulate a crash mid-write
        raise OSError("disk full")

    monkeypatch.setattr(checkpoint_module.torch, "save", failing_save)
    with pytest.raises(OSError):
        save_checkpoint(path, {"value": 2})
    with pytest.raises(OSError):
        save_checkpoint(tmp_path / "new.pt", {"value": 3})
    monkeypatch.setattr(checkpoint_module.torch, "save", real_save)
    assert load_checkpoint(path)["value"] == 1  # the old checkpoint is intact
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt.pt"]  # no partial or temporary file


def test_same_seed_same_run_different_seed_different_run(tmp_path):
    def train(seed: int, folder: str) -> dict:
        runner = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(steps=30, seed=seed), tmp_path / folder)
        runner.learn()
        return runner.agent.actor.state_dict()

    a, b, c = train(1, "a"), train(1, "b"), train(2, "c")
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert any(not torch.equal(a[k], c[k]) for k in a)


def test_seconds_budget_and_timers(tmp_path):
    runner = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(seconds=1.0), tmp_path)
    result = runner.learn()
    assert result.status == "seconds" and result.global_step > 0
    assert 0.9 < runner.timers["loop"] < 5.0
    shares = runner.timer_shares()
    assert set(shares) == {"env", "act", "update", "other"}
    assert 0.95 < sum(shares.values()) <= 1.0 + 1e-6 and shares["update"] > 0


def test_time_outs_bootstrap_and_keep_the_pre_reset_observation(tmp_path):
    env = PointMassReach(NUM_ENVS, episode_length=5, random_start_progress=False)
    runner = OffPolicyRunner(env, tiny_cfg(), run_cfg(steps=5), tmp_path)
    runner.learn()
    replay = runner.replay
    assert replay.terminals[:5].sum() == 0  # every env timed out at step 5: no terminal
    torch.testing.assert_close(replay.next_obs[:4], replay.obs[1:5])  # transitions chain within the episode
    assert (replay.next_obs[4, :, 2:4].abs().sum(-1) > 0).all()  # moving mass (pre-reset), not a reset state
    assert runner.last_log == {} or "rollout/episode_return" in runner.last_log


def test_runner_logs_episode_info_and_losses(tmp_path):
    runner = OffPolicyRunner(PointMassReach(NUM_ENVS, episode_length=20), tiny_cfg(), run_cfg(steps=60), tmp_path)
    runner.learn()
    log = runner.last_log
    for key in ("rollout/episode_return", "episode/final_distance", "episode/length", "train/critic_loss",
                "train/actor_loss", "train/alpha", "train/entropy", "train/q_mean", "perf/env_steps_per_s",
                "perf/updates_per_s", "perf/share_env"):
        assert key in log, key
    assert log["train/alpha"] > 0


def test_budget_is_required(tmp_path):
    with pytest.raises(ValueError):
        OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), RunConfig(), tmp_path)


def test_periodic_checkpoints_follow_the_interval(tmp_path):
    runner = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(steps=12, checkpoint_every_minutes=0.0), tmp_path)
    saved_steps = []
    real_save = runner.save
    runner.save = lambda path=None: saved_steps.append(runner.global_step) or real_save(path)
    runner.learn()
    assert saved_steps == list(range(1, 13)) + [12]  # interval 0: after every step, plus the final save
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["global_step"] == 12


def test_seconds_budget_counts_over_resumes(tmp_path):
    first = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(seconds=1.0), tmp_path)
    first.learn()
    steps_done = first.global_step
    # the same budget again: already spent, nothing more runs (a crash-resume finishes the same run)
    again = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(seconds=1.0, resume=True), tmp_path)
    result = again.learn()
    assert result.status == "seconds" and again.global_step == steps_done
    assert "already spent" in result.message
    # a larger budget trains on for the difference, and the curriculum progress continues from where it was
    more = OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(seconds=2.0, resume=True), tmp_path)
    assert 0.45 < more.training_progress(0.0) < 0.75
    more.learn()
    assert more.global_step > steps_done
    assert 1.9 < more.wall_seconds < 3.5
