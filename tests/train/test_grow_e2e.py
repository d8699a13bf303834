"""End to end: `gaitspan grow` trains the composed actor, the seed stays bit-identical, `gaitspan eval` runs it."""

from __future__ import annotations

import json
from pathlib import Path

import torch

from gaitspan.cli import main
from gaitspan.policies.loading import load_gaitspan_policy


def test_grow_then_eval(tmp_path, g1_seed):
    torch.set_num_threads(1)
    run = tmp_path / "grow"
    code = main(["grow", "--robot", "g1_29dof", "--steps", "40", "--seconds", "None", "--envs", "4", "--threads", "1",
                 "--actor-warmup-updates", "20", "--algo", "fastsac", "--no-summary", "--out", str(run)])
    assert code == 0 and (run / "policy.pt").exists() and (run / "last.pt").exists()
    config = json.loads((run / "config.json").read_text())
    assert config["grow"]["ablation"] == "full" and config["env"]["wave_scales"] == [1.0, 1.25, 1.5, 2.0]

    grown = load_gaitspan_policy(torch.load(run / "policy.pt", weights_only=True))
    before, after = g1_seed.state_dict(), grown.actor.seed.state_dict()
    assert before.keys() == after.keys()
    assert all(torch.equal(before[k], after[k]) for k in before)  # the frozen seed never moved
    trained = torch.load(run / "last.pt", weights_only=True)["agent"]
    assert trained["num_critic_updates"] > 20  # past the warm-up: the actor was updated too

    out = tmp_path / "eval"
    assert main(["eval", "--robot", "g1_29dof", "--policy", f"grown={run / 'policy.pt'}", "--speeds", "0.5", "2.0",
                 "--envs", "1", "--seconds", "3", "--warmup", "1", "--threads", "1", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())["policies"]["grown"]
    assert set(metrics) == {"0.5", "2"}


def test_the_snapshot_speed_probe_reads_a_policy_file(g1_seed_path):
    """What the progress line prints at each snapshot: the released seed does not run (~0.7 m/s at cmd 2.0)."""
    import re

    from gaitspan.eval.summary import SpeedProbe

    line = SpeedProbe("g1_29dof", 2.0)(g1_seed_path)
    match = re.fullmatch(r"(\d+\.\d\d) m/s at cmd 2 \((\d+)% falls, 4 envs, 6 s\)", line)
    assert match, line
    assert 0.3 < float(match.group(1)) < 1.2 and match.group(2) == "0"


ZOO_GROWN = Path(__file__).resolve().parents[2] / "zoo" / "g1_29dof_gaitspan_cpu" / "policy.pt"


def test_grow_from_a_grown_seed_then_eval_both(tmp_path, assets):
    """Stage 2: the zoo's grown policy.pt frozen whole as the seed, --max-speed 3; eval runs stage 2 (164 inputs)
    beside stage 1 (116) in one command."""
    torch.set_num_threads(1)
    run = tmp_path / "stage2"
    code = main(["grow", "--robot", "g1_29dof", "--seed-policy", str(ZOO_GROWN), "--max-speed", "3.0", "--steps", "4",
                 "--seconds", "None", "--envs", "2", "--threads", "1", "--actor-warmup-updates", "2", "--no-summary",
                 "--snapshot-minutes", "0", "--no-progress", "--out", str(run)])
    assert code == 0
    payload = torch.load(run / "policy.pt", weights_only=True)
    stage1 = torch.load(ZOO_GROWN, weights_only=True)
    assert payload["command_ranges"]["lin_vel_x"] == [0.0, 3.0] and payload["seed_command_ranges"]["lin_vel_x"] == [0.0, 2.2]
    assert [e["kind"] for e in payload["lineage"]] == ["seed", "gaitspan"] and payload["lineage"][1]["source"] == "policy.pt"
    assert len(payload["env"]["wave_scales"]) == 16 and payload["actor_config"]["obs_dim"] == 164
    nested = payload["seed_gaitspan"]["actor_state_dict"]
    assert all(torch.equal(nested[k], v) for k, v in stage1["actor_state_dict"].items())  # stage 1 never moved
    assert payload["actor_config"]["cfg"]["memory"]["speed_max"] == 3.0

    out = tmp_path / "eval"
    assert main(["eval", "--robot", "g1_29dof", "--policy", f"stage2={run / 'policy.pt'}", f"stage1={ZOO_GROWN}",
                 "--speeds", "2.5", "--envs", "1", "--seconds", "2", "--warmup", "1", "--threads", "1",
                 "--no-progress", "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())["policies"]
    assert metrics["stage2"]["2.5"]["ood"] is False and metrics["stage1"]["2.5"]["ood"] is True  # each its own box


def test_grown_seeds_that_cannot_be_used_are_refused_in_one_line(tmp_path, capsys, assets):
    onnx = ZOO_GROWN.with_suffix(".onnx")
    code = main(["grow", "--robot", "g1_29dof", "--seed-policy", str(onnx), "--steps", "1", "--seconds", "None",
                 "--envs", "1", "--threads", "1", "--out", str(tmp_path / "a")])
    err = capsys.readouterr().err
    assert code == 2 and "exported for deployment" in err and "policy.pt" in err and err.count("\n") == 1
    code = main(["grow", "--robot", "t1_29dof", "--seed-policy", str(ZOO_GROWN), "--steps", "1", "--seconds", "None",
                 "--envs", "1", "--threads", "1", "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err
    assert code == 2 and "grown on robot g1_29dof, not t1_29dof" in err and err.count("\n") == 1
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()  # no run folder left behind


def test_the_actors_initial_weights_follow_the_seed_not_the_process_history(tmp_path, monkeypatch, assets):
    """Compare trains methods one after another in one process: each run's initial actor must depend on --seed
    alone (before the fix, run_grow built the actor before anything seeded torch)."""
    import pytest

    from gaitspan.config.grow import Grow, replaced
    from gaitspan.train import grow as grow_module

    class Built(Exception):
        pass

    def capture(algo):
        def runner(env, agent_cfg, run_cfg, out, actor, **kwargs):
            raise Built({k: v.clone() for k, v in actor.state_dict().items()})
        return runner

    monkeypatch.setattr(grow_module, "runner_class", capture)

    def initial_actor(seed: int, out: str) -> dict:
        cfg = replaced(Grow(), {"seed": seed, "steps": 1, "progress": False, "snapshot_minutes": 0.0,
                                "summary": False, "out": tmp_path / out,
                                "env": {"robot": "g1_29dof", "envs": 2, "threads": 1}}).resolved()
        with pytest.raises(Built) as built:
            grow_module.run_grow(cfg)
        return built.value.args[0]

    first = initial_actor(0, "a")
    torch.randn(12345)  # whatever ran before in the process
    again, other = initial_actor(0, "b"), initial_actor(1, "c")
    assert all(torch.equal(first[k], again[k]) for k in first)
    assert any(not torch.equal(first[k], other[k]) for k in first)
