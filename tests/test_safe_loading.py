"""A shared policy file is data, never code: every entry point that reads a .pt refuses pickled objects with
one `error:` line (rc 2), plain files round-trip, an old pickled file is refused, and rejected files (missing
keys, wrong kind, wrong robot) are one line each."""

from __future__ import annotations

import os
import random
from pathlib import Path

import numpy as np
import pytest
import torch

from gaitspan.cli import main
from gaitspan.policies.seed import MLPSpec, ObsLayout, SeedPolicy, save_seed_checkpoint
from gaitspan.safe_io import OldFormatError, check_plain, load_plain
from gaitspan.train.checkpoint import load_checkpoint, rng_state, save_checkpoint, set_rng_state

SEED_POLICY_FLAG = "--seed-policy"  # `gaitspan grow`'s seed-policy flag (the one place to rename it)
ZOO = Path(__file__).resolve().parents[1] / "zoo"
GROWN = ZOO / "g1_29dof_gaitspan_cpu" / "policy.pt"
SEED_23 = ZOO / "g1_23dof_seed_cpu" / "seed.pt"


class _RunsCommand:
    """Pickles as a call of os.system: torch.load(weights_only=False) would run the command."""

    def __init__(self, command: str) -> None:
        self.command = command

    def __reduce__(self):
        return (os.system, (self.command,))


def write_malicious(path: Path, marker: Path) -> Path:
    torch.save({"kind": "gaitspan", "x": _RunsCommand(f"touch {marker}")}, path)
    return path


def assert_one_error_line(stderr: str, *fragments: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert "Traceback" not in stderr, stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    return lines[0]


# Every command that reads a policy or checkpoint, given the malicious file ({evil}) or a run folder whose
# last.pt is that file ({run}). Budgets and sizes are tiny: the file is refused before anything runs.
ENTRY_POINTS = {
    "eval": ["eval", "--policy", "{evil}", "--speeds", "0.5", "--envs", "1", "--seconds", "2", "--warmup", "1",
             "--out", "o"],
    "report": ["report", "--policy", "{evil}", "--speeds", "0.5", "--envs", "1", "--out", "o"],
    "play": ["play", "--policy", "{evil}", "--seconds", "1", "--out", "o.mp4"],
    "export": ["export", "--policy", "{evil}", "--out", "o.onnx"],
    "grow-seed": ["grow", SEED_POLICY_FLAG, "{evil}", "--envs", "2", "--steps", "1", "--out", "g"],
    "grow-resume": ["grow", "--resume", "--envs", "2", "--steps", "1", "--out", "{run}"],
    "train-seed-resume": ["train-seed", "--resume", "--envs", "2", "--steps", "1", "--out", "{run}"],
}


@pytest.mark.parametrize("name", list(ENTRY_POINTS))
def test_malicious_pickle_runs_nothing(name, tmp_path, run_gaitspan):
    marker = tmp_path / "pwned"
    evil = write_malicious(tmp_path / "evil_policy.pt", marker)
    run = tmp_path / "run"
    run.mkdir()
    write_malicious(run / "last.pt", marker)
    args = [a.format(evil=evil, run=run) for a in ENTRY_POINTS[name]]
    result = run_gaitspan(*args, cwd=tmp_path)
    assert not marker.exists(), f"{name} executed the pickled command"
    assert result.returncode == 2, result.stderr
    file = run / "last.pt" if "{run}" in ENTRY_POINTS[name] else evil
    assert_one_error_line(result.stderr, str(file), "pickled objects", "posix.system", "can run code")


def test_the_malicious_file_would_run_its_command(tmp_path):
    """The fixture is really malicious: loading it as plain data refuses it, unpickling it creates the marker."""
    marker = tmp_path / "pwned"
    evil = write_malicious(tmp_path / "evil.pt", marker)
    with pytest.raises(OldFormatError):
        load_plain(evil)
    assert not marker.exists()
    torch.load(evil, weights_only=False)
    assert marker.exists()


# ------------------------------------------------------------------------------------------ plain data
def test_rng_state_is_plain_and_round_trips(tmp_path):
    random.seed(1), np.random.seed(2), torch.manual_seed(3)
    np.random.standard_normal()  # numpy caches the second gaussian: its state carries it
    state = rng_state()
    expected = (random.random(), np.random.standard_normal(3), torch.rand(3))
    path = save_checkpoint(tmp_path / "ckpt.pt", {"rng": state, "note": ("a", 1, 2.5, None, b"x")})
    loaded = torch.load(path, weights_only=True)  # plain data: the strict loader reads it
    random.seed(9), np.random.seed(9), torch.manual_seed(9)
    set_rng_state(loaded["rng"])
    assert random.random() == expected[0]
    np.testing.assert_array_equal(np.random.standard_normal(3), expected[1])
    assert torch.equal(torch.rand(3), expected[2])
    assert loaded["note"] == ("a", 1, 2.5, None, b"x")


def test_save_checkpoint_refuses_objects_that_would_need_unpickling(tmp_path):
    with pytest.raises(TypeError, match=r"ckpt.pt.cfg.path: pathlib.*PosixPath"):
        save_checkpoint(tmp_path / "ckpt.pt", {"cfg": {"path": Path("runs")}})
    with pytest.raises(TypeError, match="numpy.ndarray"):
        check_plain({"a": [np.zeros(2)]})
    assert not (tmp_path / "ckpt.pt").exists()


def tiny_seed(tmp_path: Path, metadata: dict | None = None) -> tuple[Path, torch.Tensor]:
    layout = ObsLayout.for_seed(3, 1.0, 1.0)
    gen = torch.Generator().manual_seed(0)
    weights = {"layers.0.weight": torch.randn(8, layout.dim, generator=gen), "layers.0.bias": torch.zeros(8),
               "norms.0.weight": torch.ones(8), "norms.0.bias": torch.zeros(8),
               "layers.1.weight": torch.randn(3, 8, generator=gen), "layers.1.bias": torch.zeros(3)}
    path = save_seed_checkpoint(tmp_path / "seed.pt", MLPSpec(layout.dim, 3, (8,)), weights, metadata or {}, layout)
    return path, torch.randn(4, layout.dim, generator=gen)


def test_project_seed_round_trips_as_plain_data(tmp_path):
    path, obs = tiny_seed(tmp_path, {"robot": "toy", "kp": [1.0, 2.0, 3.0]})
    payload = torch.load(path, weights_only=True)
    assert payload["kind"] == "seed" and payload["metadata"]["robot"] == "toy"
    first, second = SeedPolicy.from_checkpoint(path), SeedPolicy.from_checkpoint(path)
    assert first.metadata.kp == (1.0, 2.0, 3.0)
    assert torch.equal(first(obs), second(obs))


@pytest.mark.parametrize("path", [GROWN, SEED_23], ids=["grown", "seed"])
def test_zoo_policies_are_plain_data(path):
    assert isinstance(torch.load(path, weights_only=True), dict)


def test_a_pickled_old_checkpoint_is_refused_in_one_line(tmp_path):
    """What the first sessions wrote (numpy RNG states, paths pickled): refused, naming the file and what it
    pickles; nothing is unpickled."""
    old = tmp_path / "old.pt"
    torch.save({"global_step": 7, "rng": {"numpy": np.random.get_state()}, "cfg": {"out": Path("runs/x")}}, old)
    with pytest.raises(OldFormatError, match=rf"{old} holds pickled objects .*numpy"):
        load_checkpoint(old)


# ------------------------------------------------------------------------------------------ rejected files
def eval_args(policy: Path, robot: str = "g1_29dof") -> list[str]:
    return ["eval", "--robot", robot, "--policy", str(policy), "--speeds", "0.5", "--envs", "1", "--seconds", "2",
            "--warmup", "1", "--out", "unused"]


def test_rejected_files_are_one_error_line(assets, tmp_path, capsys):
    grown = torch.load(GROWN, weights_only=True)
    cases = []
    no_config = tmp_path / "no_config.pt"
    torch.save({k: v for k, v in grown.items() if k != "actor_config"}, no_config)
    cases.append((eval_args(no_config), [str(no_config), "missing actor_config"]))
    no_layout = tmp_path / "no_layout.pt"
    torch.save({**grown, "actor_config": {k: v for k, v in grown["actor_config"].items() if k != "layout"}},
               no_layout)
    cases.append((eval_args(no_layout), ["missing actor_config.layout"]))
    other_kind = tmp_path / "other_kind.pt"
    torch.save({**grown, "kind": "banana"}, other_kind)
    cases.append((eval_args(other_kind), [str(other_kind), "unknown policy kind 'banana'"]))
    cases.append((eval_args(SEED_23), [str(SEED_23), "robot g1_23dof, not g1_29dof"]))  # wrong robot
    cases.append((["export", "--policy", str(SEED_23), "--robot", "g1_29dof", "--out", str(tmp_path / "x.onnx")],
                  ["expects 23 joints", "g1_29dof has 29"]))
    training = tmp_path / "last.pt"
    save_checkpoint(training, {"agent": {}, "global_step": 3})
    cases.append((eval_args(training), ["training checkpoint, not a policy"]))
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(GROWN.read_bytes()[:1000])
    cases.append((eval_args(truncated), [f"cannot read policy {truncated}"]))
    # A grown policy as the seed of `grow` is a new growth stage, but only if it says which box it was trained on.
    no_box = tmp_path / "no_box.pt"
    torch.save({k: v for k, v in grown.items() if k not in ("command_ranges", "env")}, no_box)
    cases.append((["grow", SEED_POLICY_FLAG, str(no_box), "--envs", "2", "--steps", "1", "--out", str(tmp_path / "g")],
                  [str(no_box), "does not say which command box", "record_trained_command_ranges.py"]))
    for argv, fragments in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        assert_one_error_line(capsys.readouterr().err, *fragments)
