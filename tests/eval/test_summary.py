"""The closing summary of `gaitspan grow`: grown against seed on one sweep, the policy's path, the next commands."""

from __future__ import annotations

import math
import re
from pathlib import Path

import torch

from gaitspan.config.eval import SweepConfig
from gaitspan.eval.summary import format_summary, grow_summary

ZOO = Path(__file__).resolve().parents[2] / "zoo" / "g1_29dof_gaitspan_cpu" / "policy.pt"


def _rows(text: str) -> dict[float, list[str]]:
    return {float(m.group(1)): m.group(2).split() for m in re.finditer(r"^\s+(\d+\.\d\d)\s+(.*)$", text, re.M)}


def test_table_rows_hold_each_policys_numbers():
    cfg = SweepConfig(speeds=(0.5, 2.0), envs_per_speed=4, seconds=10.0, warmup_s=5.0)
    metrics = {
        "grown": {0.5: {"mean_forward_velocity": 0.41, "fall_rate": 0.0}, 2.0: {"mean_forward_velocity": 1.2345,
                                                                                "fall_rate": 0.25}},
        "seed": {0.5: {"mean_forward_velocity": 0.4, "fall_rate": 0.0}, 2.0: {"mean_forward_velocity": math.nan,
                                                                               "fall_rate": 1.0}},
    }
    text = format_summary("g1_29dof", Path("runs/grow/policy.pt"), Path("seed.onnx"), cfg, metrics)
    rows = _rows(text)
    assert rows[0.5] == ["0.410", "0.400", "0.00", "0.00"]
    assert rows[2.0] == ["1.234", "-", "0.25", "1.00"]  # NaN (every env fell) is shown as "-"
    assert "policy: runs/grow/policy.pt" in text
    assert "gaitspan report --robot g1_29dof --policy grown=runs/grow/policy.pt" in text
    assert "gaitspan eval --robot g1_29dof --policy grown=runs/grow/policy.pt seed=seed.onnx --speeds 0.5 2" in text


def test_one_policy_against_itself_reads_the_same_both_ways(g1_seed_path):
    """Grown and seed meet the same robots, pushes and commands: one policy in both columns gives equal rows."""
    torch.set_num_threads(1)
    seed = g1_seed_path
    text = grow_summary("g1_29dof", seed, seed, speeds=(0.5, 1.0), envs=2, seconds=2.0, threads=1)
    rows = _rows(text)
    assert sorted(rows) == [0.5, 1.0]
    for grown_v, seed_v, grown_falls, seed_falls in rows.values():
        assert grown_v == seed_v and grown_falls == seed_falls
        assert 0.0 < float(grown_v) < 1.5  # it walks forward


def test_grow_summary_of_the_zoo_policy(g1_seed_path):
    torch.set_num_threads(1)
    seed = g1_seed_path
    text = grow_summary("g1_29dof", ZOO, seed, speeds=(1.0,), envs=1, seconds=2.0, threads=1)
    (grown_v, seed_v, grown_falls, seed_falls), = _rows(text).values()
    assert 0.0 < float(grown_v) < 1.5 and 0.0 < float(seed_v) < 1.5  # both walk forward at 1 m/s
    assert f"policy: {ZOO}" in text and f"seed={seed}" in text


def test_the_summary_says_when_growth_is_not_visible_yet():
    cfg = SweepConfig(speeds=(0.5, 1.5, 2.0), envs_per_speed=4, seconds=10.0, warmup_s=5.0)
    row = lambda v, f: {"mean_forward_velocity": v, "fall_rate": f}  # noqa: E731
    seed = {0.5: row(0.43, 0.0), 1.5: row(0.80, 0.0), 2.0: row(0.68, 0.0)}
    slower = {"grown": {0.5: row(0.40, 0.0), 1.5: row(0.63, 0.0), 2.0: row(0.58, 0.0)}, "seed": seed}
    faster_but_falling = {"grown": {0.5: row(0.49, 0.0), 1.5: row(0.97, 0.75), 2.0: row(0.86, 0.25)}, "seed": seed}
    faster = {"grown": {0.5: row(0.45, 0.0), 1.5: row(1.01, 0.0), 2.0: row(1.08, 0.5)}, "seed": seed}
    for metrics, visible in ((slower, False), (faster_but_falling, False), (faster, True)):
        text = format_summary("g1_29dof", Path("p.pt"), Path("s.onnx"), cfg, metrics)
        assert ("no visible growth yet" in text) is not visible
