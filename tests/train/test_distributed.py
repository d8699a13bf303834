"""Data-parallel helpers: two gloo ranks under torchrun, each with its own data, keep identical weights.

One torchrun launch runs three trainings per rank and saves the resulting tensors; the test compares
the ranks' files bit for bit. Without gradient averaging (the control) the same script must diverge,
which shows the comparison can fail.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from gaitspan.train import distributed as ddp

TESTS = Path(__file__).resolve().parents[1]  # tests/, where toy_envs lives

SCRIPT = textwrap.dedent(
    """
    import sys
    from dataclasses import replace
    from pathlib import Path

    import torch
    from torch import nn

    sys.path.insert(0, sys.argv[2])  # tests/, for toy_envs
    from toy_envs import PointMassReach

    from gaitspan.algos.fastsac import FastSAC, FastSACConfig
    from gaitspan.train import distributed as ddp

    info = ddp.init_distributed()
    torch.set_num_threads(1)
    out = Path(sys.argv[1])
    torch.manual_seed(ddp.rank_seed(0))  # different initial weights and data on each rank

    def flat(tensors):
        return torch.cat([t.detach().reshape(-1).float() for t in tensors])

    # 1. a small MLP with AdamW and explicit all_reduce_gradients; control without it
    def mlp_run(average: bool):
        net = nn.Sequential(nn.Linear(4, 16), nn.Tanh(), nn.Linear(16, 1))
        ddp.broadcast_parameters(net)
        start = flat(net.parameters()).clone()
        opt = torch.optim.AdamW(net.parameters(), lr=1e-2)
        for _ in range(5):
            x = torch.randn(32, 4) + ddp.rank()  # each rank's own data
            loss = (net(x) - x.sum(1, keepdim=True)).square().mean()
            opt.zero_grad()
            loss.backward()
            if average:
                ddp.all_reduce_gradients(net)
            opt.step()
        return start, flat(net.parameters())

    # 2. FastSAC on the toy env, unmodified: gradients averaged by optimiser hooks, normalisers fed the
    #    observations of all ranks
    def fastsac_run():
        env = PointMassReach(num_envs=8, episode_length=20)
        cfg = replace(FastSACConfig(), actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32), num_atoms=11,
                      batch_size=32, num_updates_per_step=2, policy_frequency=2, buffer_size_per_env=16,
                      use_symmetry=False)
        agent = FastSAC.from_env(env, cfg)
        for module in (agent.actor, agent.critic, agent.target_critic):
            ddp.broadcast_parameters(module)
        ddp.broadcast_parameters([agent.log_alpha])
        ddp.average_gradients_before_step(agent.actor_optimizer, agent.critic_optimizer, agent.alpha_optimizer)
        replay = agent.make_replay_buffer(env.num_envs)
        obs, priv = env.reset()
        agent.observe(ddp.all_gather_cat(obs), ddp.all_gather_cat(priv))
        for _ in range(6):
            actions, parts = agent.explore(obs)
            next_obs, next_priv, reward, done, info = env.step(actions, parts)
            replay.add(obs, priv, actions, reward, done & ~info["time_outs"], next_obs, next_priv)
            agent.observe(ddp.all_gather_cat(next_obs), ddp.all_gather_cat(next_priv))
            obs, priv = next_obs, next_priv
            if _ >= 2:
                agent.train_step(replay)
        state = agent.state_dict()
        tensors = [t for key in ("actor", "critic", "target_critic", "obs_normalizer") for t in state[key].values()]
        divergence = ddp.max_divergence(list(agent.actor.parameters()) + list(agent.critic.parameters()))
        return flat(tensors + [state["log_alpha"]]), flat(replay.sample(16).obs.reshape(-1, 1)), divergence

    mlp_start, mlp_synced = mlp_run(average=True)
    _, mlp_control = mlp_run(average=False)
    sac, sac_data, divergence = fastsac_run()
    torch.save(dict(rank=info.rank, world=info.world_size, backend=info.backend, mlp_start=mlp_start,
                    mlp_synced=mlp_synced, mlp_control=mlp_control, sac=sac, sac_data=sac_data,
                    divergence=divergence, main=ddp.is_main(), seed=ddp.rank_seed(7)),
               out / f"rank{info.rank}.pt")
    ddp.shutdown()
    """
)


@pytest.fixture(scope="module")
def ranks(tmp_path_factory) -> list[dict]:
    tmp = tmp_path_factory.mktemp("ddp")
    script = tmp / "train_ddp.py"
    script.write_text(SCRIPT)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if Path("/sys/class/net/lo").exists():
        env.setdefault("GLOO_SOCKET_IFNAME", "lo")  # rendezvous on the loopback device only
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2",
           str(script), str(tmp), str(TESTS)]  # fmt: skip
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return [torch.load(tmp / f"rank{r}.pt") for r in range(2)]


def test_ranks_and_seeds(ranks):
    assert [r["rank"] for r in ranks] == [0, 1] and all(r["world"] == 2 and r["backend"] == "gloo" for r in ranks)
    assert [r["main"] for r in ranks] == [True, False]
    assert ranks[0]["seed"] == 7 and ranks[1]["seed"] == 7 + ddp.RANK_SEED_STRIDE


def test_broadcast_then_averaged_updates_keep_weights_identical(ranks):
    a, b = ranks
    assert torch.equal(a["mlp_start"], b["mlp_start"])  # rank 1's own initial weights were replaced
    assert torch.equal(a["mlp_synced"], b["mlp_synced"])
    assert not torch.equal(a["mlp_start"], a["mlp_synced"])  # the updates did change the weights
    # control: the same updates without averaging drift apart, so the equality above is not vacuous
    assert (a["mlp_control"] - b["mlp_control"]).abs().max() > 1e-4


def test_fastsac_stays_in_sync_on_different_data(ranks):
    a, b = ranks
    assert not torch.equal(a["sac_data"], b["sac_data"])  # each rank trained on its own transitions
    assert torch.equal(a["sac"], b["sac"])  # actor, critics, targets, normaliser, log alpha: bit-identical
    assert a["divergence"] == 0.0 and b["divergence"] == 0.0


def test_single_process_fallbacks(monkeypatch):
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    info = ddp.init_distributed()
    assert (info.rank, info.world_size, info.backend) == (0, 1, None)
    assert ddp.is_main() and ddp.rank_seed(3) == 3
    x = torch.arange(4.0)
    assert ddp.all_gather_cat(x) is x and torch.equal(ddp.all_reduce_mean(x), x)
    p = torch.nn.Parameter(torch.ones(2))
    p.grad = torch.full((2,), 3.0)
    ddp.all_reduce_gradients([p])
    assert torch.equal(p.grad, torch.full((2,), 3.0))


def test_torchrun_train_seed_cli_keeps_ranks_in_sync(assets, tmp_path):
    """The real command under torchrun: 2 CPU ranks (gloo), each its own envs, a few updates, ranks identical."""
    import os
    import subprocess
    import sys

    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", "2", "-m", "gaitspan",
           "train-seed", "--robot", "g1_29dof", "--steps", "14", "--seconds", "None", "--envs", "4",
           "--threads", "1", "--torch-threads", "1", "--out", str(tmp_path / "run")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    line = next(ln for ln in done.stdout.splitlines() if "max parameter divergence" in ln)
    assert "2 ranks" in line and line.rstrip().endswith("divergence 0")
    assert (tmp_path / "run" / "last.pt").exists() and (tmp_path / "run" / "seed.onnx").exists()
