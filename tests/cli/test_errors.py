"""Every bad input ends with one line `error: ...` on stderr, no traceback, and exit code 2 (run as a user runs it)."""

from __future__ import annotations

import pytest

QUICK = ["--steps", "1", "--envs", "2", "--threads", "1"]  # should a bad grow input get through, it ends at once

# (id, argv with {seed} = the released G1 seed, {text} = a text file named .onnx and {tmp} = a fresh folder,
# what the line must name)
CASES = [
    ("eval-envs-0", ["eval", "--policy", "{seed}", "--envs", "0"], "--envs"),
    ("eval-envs-negative", ["eval", "--policy", "{seed}", "--envs", "-3"], "--envs"),
    ("grow-envs-0", ["grow", "--envs", "0", "--out", "{tmp}"], "--envs"),
    ("eval-seconds-negative", ["eval", "--policy", "{seed}", "--seconds", "-5"], "--seconds"),
    ("eval-seconds-within-warmup", ["eval", "--policy", "{seed}", "--seconds", "3"], "warm-up"),
    ("grow-seconds-negative", ["grow", "--seconds", "-5", "--out", "{tmp}"], "--seconds"),
    ("eval-warmup-negative", ["eval", "--policy", "{seed}", "--warmup", "-1"], "--warmup"),
    ("grow-no-budget", ["grow", "--seconds", "None", "--steps", "None", "--out", "{tmp}"], "--steps"),
    ("grow-missing-seed", ["grow", "--seed-policy", "{tmp}/nope.onnx", "--out", "{tmp}"], "nope.onnx"),
    ("eval-missing-policy", ["eval", "--policy", "grown={tmp}/nope.pt"], "nope.pt"),
    ("eval-text-onnx", ["eval", "--policy", "{text}", "--seconds", "1", "--warmup", "0", "--envs", "1",
                        "--speeds", "0.5", "--threads", "1", "--out", "{tmp}"], "text.onnx"),
    ("grow-text-onnx", ["grow", "--seed-policy", "{text}", *QUICK, "--out", "{tmp}"], "text.onnx"),
    ("export-text-onnx", ["export", "--policy", "{text}", "--out", "{tmp}/x.onnx"], "text.onnx"),
    ("unknown-robot", ["eval", "--policy", "{seed}", "--robot", "g2_7dof"], "g1_29dof"),
    ("not-a-number", ["eval", "--policy", "{seed}", "--envs", "many"], "--envs"),
    ("unknown-sim", ["report", "--policy", "{seed}", "--sim2sim", "bullet"], "official"),
    ("no-command", [], "eval"),
    ("eval-speed-nan", ["eval", "--policy", "{seed}", "--speeds", "nan"], "--speeds"),
    ("eval-speed-negative", ["eval", "--policy", "{seed}", "--speeds", "0.5", "-1"], "-1"),
    ("eval-speed-100", ["eval", "--policy", "{seed}", "--speeds", "100"], "--speeds"),
    ("eval-envs-huge", ["eval", "--policy", "{seed}", "--envs", "100000"], "--envs"),
    ("grow-max-speed-100", ["grow", "--max-speed", "100", "--out", "{tmp}"], "--max-speed"),
    ("eval-out-unwritable", ["eval", "--policy", "{seed}", "--out", "/proc/x"], "/proc/x"),
    ("grow-out-unwritable", ["grow", *QUICK, "--out", "/proc/x"], "/proc/x"),
    ("grow-existing-run", ["grow", *QUICK, "--out", "{run}"], "--overwrite"),
    ("train-seed-existing-run", ["train-seed", *QUICK, "--out", "{run}"], "--resume"),
    ("compare-existing-run", ["compare", "--steps", "1", "--out", "{run}"], "already holds a run"),
    ("grow-robot-without-seed", ["grow", "--robot", "k1_22dof", *QUICK, "--out", "{tmp}/k1"], "train-seed"),
    ("grow-resume-empty", ["grow", "--resume", *QUICK, "--out", "{tmp}/typo"], "no checkpoint"),
    ("compare-robot-without-seed", ["compare", "--robot", "k1_22dof", "--steps", "1", "--out", "{tmp}/k1"],
     "--seed-policy"),
    ("compare-missing-seed", ["compare", "--seed-policy", "{tmp}/nope.onnx", "--steps", "1", "--out", "{tmp}/c"],
     "nope.onnx"),
    ("compare-seed-of-another-robot", ["compare", "--robot", "t1_29dof", "--seed-policy", "{seed}", "--steps", "1",
                                       "--out", "{tmp}/c"], "does not fit --robot t1_29dof"),
    ("compare-repeats-0", ["compare", "--repeats", "0", "--steps", "1", "--out", "{tmp}/c"], "--repeats"),
]


@pytest.mark.parametrize("argv, names", [pytest.param(a, n, id=i) for i, a, n in CASES])
def test_bad_input_is_one_line_and_exit_code_2(argv, names, tmp_path, g1_seed_path, run_gaitspan):
    text = tmp_path / "text.onnx"
    text.write_text("this is not an ONNX graph\n")
    run = tmp_path / "run"  # a folder holding an earlier run
    run.mkdir()
    (run / "last.pt").write_bytes(b"an earlier run's checkpoint")
    (run / "compare.json").write_text("{}")
    args = [a.format(seed=g1_seed_path, text=text, tmp=tmp_path, run=run) for a in argv]
    done = run_gaitspan(*args, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert names in lines[0]
    assert not (tmp_path / "policy.pt").exists()  # nothing ran to the end
    assert (run / "last.pt").read_bytes() == b"an earlier run's checkpoint" and sorted(p.name for p in run.iterdir()) \
        == ["compare.json", "last.pt"]  # a refused command changes nothing on disk
