"""End to end: `gaitspan grow` trains the composed actor, the seed stays bit-identical, `gaitspan eval` runs it."""

from __future__ import annotations

import json

import torch

from gaitspan.cli import main
from gaitspan.policies.gaitspan_actor import load_gaitspan_policy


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

    from gaitspan.train.grow import SpeedProbe

    line = SpeedProbe("g1_29dof", 2.0)(g1_seed_path)
    match = re.fullmatch(r"(\d+\.\d\d) m/s at cmd 2 \((\d+)% falls, 4 envs, 6 s\)", line)
    assert match, line
    assert 0.3 < float(match.group(1)) < 1.2 and match.group(2) == "0"
