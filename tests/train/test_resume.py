"""Runs that survive interruption: the replay buffer is checkpointed (replay.pt, written before last.pt and
matched to it by a token), a resumed run continues exactly as one continued in memory, a save that fails
midway leaves the previous checkpoint and buffer loadable, the env's generator is saved, an interrupted and
resumed run ends where an uninterrupted one does, and a process killed with SIGKILL resumes in a new one."""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from toy_envs import PointMassReach, evaluate_return

import gaitspan.train.checkpoint as checkpoint_module
from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.algos.replay import ReplayBuffer
from gaitspan.config.env import EnvConfig
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.train.checkpoint import CorruptCheckpointError, load_checkpoint, save_checkpoint
from gaitspan.train.offpolicy_runner import CHECKPOINT_NAME, REPLAY_NAME, OffPolicyRunner, RunConfig

NUM_ENVS = 8
HALF = 40  # steps before the interruption; the buffer (30 steps) has wrapped by then
pytestmark = pytest.mark.usefixtures("single_thread")  # conftest: one torch thread per test


def tiny_cfg():
    return dataclasses.replace(fastsac_preset("cpu"), actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                               batch_size=64, buffer_size_per_env=30)


def run_cfg(**kw) -> RunConfig:
    return RunConfig(progress_bar=False, log_every_steps=20, **kw)


def buffer_tensors(replay: ReplayBuffer) -> dict[str, torch.Tensor]:
    return {name: getattr(replay, name).clone() for name in ReplayBuffer.FIELDS}


# ------------------------------------------------------------------------------------------ the buffer
def filled_buffer(steps: int, capacity: int = 3) -> ReplayBuffer:
    replay = ReplayBuffer(2, capacity, num_obs=2, num_priv_obs=3, num_actions=1)
    for t in range(steps):  # every value says which step wrote it
        full = lambda d: torch.full((2, d), float(t))  # noqa: E731
        replay.add(full(2), full(3), full(1), torch.full((2,), float(t)), torch.tensor([t % 2 == 0, False]),
                   full(2) + 0.5, full(3) + 0.5)
    return replay


def test_buffer_state_round_trips_with_its_write_position(tmp_path):
    replay = filled_buffer(5)  # capacity 3: slots hold steps 3, 4, 2; the next write goes to slot 2
    state = replay.state_dict()
    assert state["step"] == 5 and state["obs"][:, 0, 0].tolist() == [3.0, 4.0, 2.0]
    save_checkpoint(tmp_path / "replay.pt", state)
    restored = ReplayBuffer(2, 3, num_obs=2, num_priv_obs=3, num_actions=1)
    restored.load_state_dict(load_checkpoint(tmp_path / "replay.pt"))
    assert restored.step == 5 and len(restored) == 6
    for name, value in buffer_tensors(replay).items():
        assert torch.equal(getattr(restored, name), value), name
    for buffer in (replay, restored):
        buffer.add(*(torch.full((2, d), 9.0) for d in (2, 3, 1)), torch.zeros(2), torch.zeros(2, dtype=torch.bool),
                   torch.zeros(2, 2), torch.zeros(2, 3))
    assert restored.obs[:, 0, 0].tolist() == [3.0, 4.0, 9.0]  # overwrote the oldest step (2), as the original
    a, b = (buffer.sample(16, torch.Generator().manual_seed(0)) for buffer in (replay, restored))
    assert torch.equal(a.obs, b.obs) and torch.equal(a.terminals, b.terminals)


def test_partly_filled_buffer_saves_only_its_filled_slots():
    state = filled_buffer(2, capacity=100).state_dict()
    assert state["obs"].shape == (2, 2, 2) and state["rewards"][:, 0].tolist() == [0.0, 1.0]
    other = ReplayBuffer(2, 50, num_obs=2, num_priv_obs=3, num_actions=1)
    with pytest.raises(ValueError, match="100 steps x 2 envs"):
        other.load_state_dict(state)


# ------------------------------------------------------------------------------------------ the runner
def test_resumed_run_continues_like_one_continued_in_memory(tmp_path):
    cfg = tiny_cfg()
    # Reference: stopped at HALF and continued by the same objects (no checkpoint involved).
    in_memory = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=HALF), tmp_path / "a")
    in_memory.learn()
    in_memory.run_cfg.steps = 2 * HALF
    in_memory.learn()
    # Stopped at HALF; a fresh OffPolicyRunner (as a new process would build) resumes from the files on disk.
    OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=HALF), tmp_path / "b").learn()
    resumed = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=2 * HALF, resume=True), tmp_path / "b")
    assert resumed.replay.step == HALF and resumed.global_step == HALF
    resumed.learn()

    for module in ("actor", "critic", "target_critic", "obs_normalizer", "priv_obs_normalizer"):
        torch.testing.assert_close(getattr(resumed.agent, module).state_dict(),
                                   getattr(in_memory.agent, module).state_dict(), rtol=0, atol=0, msg=module)
    assert torch.equal(resumed.agent.log_alpha, in_memory.agent.log_alpha)
    assert resumed.replay.step == in_memory.replay.step == 2 * HALF
    for name, value in buffer_tensors(in_memory.replay).items():
        assert torch.equal(getattr(resumed.replay, name), value), name
    # Updates never paused: as many critic steps as an uninterrupted run of 2 * HALF steps makes.
    assert resumed.agent.num_critic_updates == cfg.num_updates_per_step * (2 * HALF - cfg.learning_starts)


def test_resumed_rng_streams_match(tmp_path):
    """After resume the global RNGs continue where the saved run stopped (the checkpoint's own state)."""
    cfg = tiny_cfg()
    first = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=HALF), tmp_path)
    first.learn()
    expected = torch.rand(3)  # the next draws of the stopped run
    OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=2 * HALF, resume=True), tmp_path)
    assert torch.equal(torch.rand(3), expected)


@pytest.mark.parametrize("failing", ["buffer", "checkpoint"])
def test_a_save_that_fails_midway_leaves_a_loadable_checkpoint(failing, tmp_path, monkeypatch, capsys):
    cfg = tiny_cfg()
    runner = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=HALF), tmp_path)
    runner.learn()
    saved = buffer_tensors(runner.replay)
    token = load_checkpoint(tmp_path / CHECKPOINT_NAME)["replay"]["token"]
    real_save = torch.save

    def crashing_save(obj, f, *args, **kwargs):  # a crash while writing one of the two files
        if ("buffer" in obj) == (failing == "buffer"):
            with open(f, "wb") as handle:
                handle.write(b"partial")
            raise OSError("killed mid-save")
        real_save(obj, f, *args, **kwargs)

    monkeypatch.setattr(checkpoint_module.torch, "save", crashing_save)
    runner.run_cfg.steps = HALF + 10
    with pytest.raises(OSError, match="killed mid-save"):
        runner.learn()  # the final save fails
    monkeypatch.setattr(checkpoint_module.torch, "save", real_save)
    assert sorted(p.name for p in tmp_path.iterdir() if "tfevents" not in p.name) == [
        CHECKPOINT_NAME, REPLAY_NAME]  # no partial or temporary file
    assert load_checkpoint(tmp_path / CHECKPOINT_NAME)["replay"]["token"] == token  # last.pt is the old one

    capsys.readouterr()
    resumed = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=2 * HALF, resume=True), tmp_path)
    assert resumed.global_step == HALF
    if failing == "buffer":  # the old pair is intact: the buffer comes back as it was at HALF
        assert resumed.replay.step == HALF
        for name, value in saved.items():
            assert torch.equal(getattr(resumed.replay, name), value), name
    else:  # replay.pt is newer than last.pt: refused (token), refilled with a note
        assert resumed.replay.step == 0
        assert "is not the buffer of" in capsys.readouterr().out


def test_missing_buffer_file_refills_with_a_note(tmp_path, capsys):
    cfg = tiny_cfg()
    OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=HALF), tmp_path).learn()
    (tmp_path / REPLAY_NAME).unlink()
    capsys.readouterr()
    resumed = OffPolicyRunner(PointMassReach(NUM_ENVS), cfg, run_cfg(steps=2 * HALF, resume=True), tmp_path)
    assert resumed.global_step == HALF and resumed.replay.step == 0
    out = capsys.readouterr().out
    assert "not found" in out and "the replay buffer refills" in out


def test_checkpoint_missing_a_key_is_one_clear_error(tmp_path):
    save_checkpoint(tmp_path / CHECKPOINT_NAME, {"format": 1, "global_step": 3})
    with pytest.raises(CorruptCheckpointError, match=r"missing key 'agent'; pass --overwrite to start the run again"):
        OffPolicyRunner(PointMassReach(NUM_ENVS), tiny_cfg(), run_cfg(steps=10, resume=True), tmp_path)


# ------------------------------------------------------------------------------------------ the env's generator
def commands_after_reset(env: LocomotionEnv) -> tuple[torch.Tensor, torch.Tensor]:
    env.reset()
    return env.command.clone(), env.push_timer.clone()


def test_locomotion_env_state_carries_its_generator(tmp_path):
    """Resets, commands and randomisation come from the env's own generator: a resumed env draws on."""
    cfg = lambda seed: EnvConfig(robot="g1_29dof", num_envs=2, nthread=1, seed=seed)  # noqa: E731
    env = LocomotionEnv(cfg(3))
    env.set_training_progress(0.25)
    save_checkpoint(tmp_path / "env.pt", {"env": env.state_dict()})  # plain data (a uint8 tensor)
    expected = commands_after_reset(env)  # the draws the saved env makes next

    resumed = LocomotionEnv(cfg(4))  # another seed: only the loaded state can make its draws match
    resumed.load_state_dict(load_checkpoint(tmp_path / "env.pt")["env"])
    assert resumed.progress == 0.25
    for got, want in zip(commands_after_reset(resumed), expected):
        assert torch.equal(got, want)

    old = LocomotionEnv(cfg(4))  # a checkpoint written before the generator was saved: progress only
    old.load_state_dict({"progress": 0.25})
    assert old.progress == 0.25
    own_stream = commands_after_reset(old)[0]
    assert torch.equal(own_stream, commands_after_reset(LocomotionEnv(cfg(4)))[0])  # its seed's stream
    assert not torch.equal(own_stream, expected[0])


# ------------------------------------------------------------------------------------------ within noise
STEPS, EVAL_EVERY = 400, 25


@torch.no_grad()
def deterministic_return(agent) -> float:
    """Return of the deterministic policy on a fixed set of 64 starts and goals (RNGs left untouched)."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(123)
        return evaluate_return(PointMassReach(64, random_start_progress=False),
                               lambda obs: agent.act(obs, deterministic=True))


@torch.no_grad()
def probe_actions(agent) -> torch.Tensor:
    """Deterministic actions on 512 fixed observations (position, velocity, goal offset)."""
    gen = torch.Generator().manual_seed(7)
    probe = torch.cat([torch.rand(512, 2, generator=gen) * 2 - 1, torch.randn(512, 2, generator=gen),
                       torch.rand(512, 2, generator=gen) * 2 - 1], dim=-1)
    return agent.act(probe, deterministic=True)


def test_interrupted_and_resumed_run_ends_where_an_uninterrupted_one_does(tmp_path, capsys):
    """FastSAC on the point mass (32 envs, 64-64 networks, batch 256), 400 steps. Run A is never stopped;
    at step 200 it writes its periodic checkpoint, and run B is a fresh OffPolicyRunner resuming from a copy of those
    files, as if A had been killed right after that write. B's env restarts its episodes (learn() resets
    the env) and so draws other data: the two runs then drift apart as any two RL runs do, but far less
    than runs of other seeds. Measured over seeds 0-5 (1 thread), with the learning curve = mean return of
    the deterministic policy evaluated every 25 steps after the interruption:
      curve        |A - B| 0.02-0.36 (mean 0.22);  between seeds |A_i - A_j| mean 2.1 (seed means sd 1.5)
      actions      mean |a_A - a_B| 0.05-0.12;     between seeds at least 0.33 (mean 0.48)
      final return |A - B| up to 1.2;              between seeds mean 1.8 (one evaluation alone is noisy:
                   within a run it moves by up to 1.8 between evaluations 25 steps apart)
    Seed 0: final returns 9.14 (A) and 9.19 (B), curves 4.67 and 4.79, actions 0.05 apart; the untrained
    policy gets 4.16 (it stands still; the PD oracle 17.2). A broken resume fails: without the buffer B's
    curve is 2.4 and its actions 0.49 away, with fresh normalisers 2.0 and 0.30."""
    cfg = dataclasses.replace(fastsac_preset("cpu"), actor_hidden_dims=(64, 64), critic_hidden_dims=(64, 64),
                              batch_size=256, buffer_size_per_env=STEPS)
    curves: dict[str, list[float]] = {"a": [], "b": []}

    def record(name: str):
        def evaluate(runner: OffPolicyRunner) -> None:
            if runner.global_step > STEPS // 2 and runner.global_step % EVAL_EVERY == 0:
                curves[name].append(deterministic_return(runner.agent))
        return evaluate

    def killed_after_checkpoint(runner: OffPolicyRunner) -> None:
        if runner.global_step == STEPS // 2:  # where the periodic checkpoint writes, after a full step
            runner.save()
            (tmp_path / "b").mkdir()
            for name in (CHECKPOINT_NAME, REPLAY_NAME):
                shutil.copy(tmp_path / "a" / name, tmp_path / "b" / name)

    config = RunConfig(steps=STEPS, seed=0, progress_bar=False, log_every_steps=100)
    uninterrupted = OffPolicyRunner(PointMassReach(32), cfg, config, tmp_path / "a",
                           callbacks=[killed_after_checkpoint, record("a")])
    untrained = deterministic_return(uninterrupted.agent)
    uninterrupted.learn()
    capsys.readouterr()
    resumed = OffPolicyRunner(PointMassReach(32), cfg, dataclasses.replace(config, resume=True), tmp_path / "b",
                     callbacks=[record("b")])
    assert resumed.global_step == STEPS // 2 and "replay buffer restored" in capsys.readouterr().out
    resumed.learn()

    final_a, final_b = curves["a"][-1], curves["b"][-1]
    assert len(curves["a"]) == len(curves["b"]) == STEPS // 2 // EVAL_EVERY
    assert final_a > 1.5 * untrained and final_b > 1.5 * untrained  # both learned
    assert abs(statistics.mean(curves["a"]) - statistics.mean(curves["b"])) < 0.5
    assert (probe_actions(uninterrupted.agent) - probe_actions(resumed.agent)).abs().mean() < 0.2
    assert abs(final_a - final_b) < 1.5


# ------------------------------------------------------------------------------------------ kill -9
TRAIN_SCRIPT = """
import dataclasses, sys
import torch
sys.path.insert(0, {tests!r})
from toy_envs import PointMassReach
from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.log import show_messages
from gaitspan.train.offpolicy_runner import OffPolicyRunner, RunConfig
show_messages()
torch.set_num_threads(1)
steps, resume, folder = int(sys.argv[1]), sys.argv[2] == "resume", sys.argv[3]
cfg = dataclasses.replace(fastsac_preset("cpu"), actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32),
                          batch_size=64, buffer_size_per_env=30)
run = RunConfig(steps=steps, resume=resume, checkpoint_every_minutes=1 / 60, progress_bar=False)
OffPolicyRunner(PointMassReach(8), cfg, run, folder).learn()
""".format(tests=str(Path(__file__).resolve().parents[1]))  # tests/, where toy_envs lives


def test_a_run_killed_with_sigkill_resumes_in_a_new_process(tmp_path):
    run = tmp_path / "run"
    with open(tmp_path / "first.log", "w") as log:
        first = subprocess.Popen([sys.executable, "-c", TRAIN_SCRIPT, "1000000", "fresh", str(run)],
                                 stdout=log, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + 60
        while not (run / CHECKPOINT_NAME).exists():  # the first periodic checkpoint (1 s into the loop)
            assert first.poll() is None, (tmp_path / "first.log").read_text()
            assert time.monotonic() < deadline, "no checkpoint within 60 s"
            time.sleep(0.01)
        os.kill(first.pid, signal.SIGKILL)  # mid-training, ~1 s before the next checkpoint
        assert first.wait(timeout=30) == -signal.SIGKILL
    saved = load_checkpoint(run / CHECKPOINT_NAME)
    at = saved["global_step"]
    assert at > 0 and saved["replay"]["token"] == load_checkpoint(run / REPLAY_NAME)["token"]

    second = subprocess.run([sys.executable, "-c", TRAIN_SCRIPT, str(at + 20), "resume", str(run)],
                            capture_output=True, text=True, timeout=120)
    assert second.returncode == 0, second.stdout + second.stderr
    assert f"resumed from {run / CHECKPOINT_NAME} at global step {at}" in second.stdout
    transitions = min(at, 30) * 8  # 8 envs, 30 steps each once full
    assert f"replay buffer restored from {run / REPLAY_NAME} ({transitions} transitions)" in second.stdout
    assert f"done (steps budget) at global step {at + 20}" in second.stdout
    final = load_checkpoint(run / CHECKPOINT_NAME)
    assert final["global_step"] == at + 20 and final["env"]["total_steps"] == at + 20  # env state counted on
    assert load_checkpoint(run / REPLAY_NAME)["buffer"]["step"] == at + 20  # the same buffer, not a refill
    assert final["wall_seconds"] > saved["wall_seconds"]  # the curriculum's clock counted on too
