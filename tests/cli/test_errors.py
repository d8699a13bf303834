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
    ("train-seed-no-budget", ["train-seed", "--seconds", "None", "--steps", "None", "--out", "{tmp}"], "--steps"),
    ("grow-missing-seed", ["grow", "--seed-policy", "{tmp}/nope.onnx", "--out", "{tmp}"], "nope.onnx"),
    ("eval-missing-policy", ["eval", "--policy", "grown={tmp}/nope.pt"], "nope.pt"),
    ("eval-text-onnx", ["eval", "--policy", "{text}", "--seconds", "1", "--warmup", "0", "--envs", "1",
                        "--speeds", "0.5", "--threads", "1", "--out", "{tmp}"], "text.onnx"),
    ("grow-text-onnx", ["grow", "--seed-policy", "{text}", *QUICK, "--out", "{tmp}"], "text.onnx"),
    ("export-text-onnx", ["export", "--policy", "{text}", "--out", "{tmp}/x.onnx"], "text.onnx"),
    ("unknown-robot", ["eval", "--policy", "{seed}", "--robot", "g2_7dof"], "g1_29dof"),
    ("not-a-number", ["eval", "--policy", "{seed}", "--envs", "many"], "--envs: 'many' is not a whole number"),
    ("misspelled-option", ["eval", "--policy", "{seed}", "--speed", "0.5"],
     "Perhaps you meant --seed or --speeds (see gaitspan eval --help)"),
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


# ------------------------------------------------------------------------------------------ unreadable files
# Library internals an error line must never quote (torch's and protobuf's own messages, cut off or not).
INTERNALS = ("Weights only", "weights_only", "miniz", "PytorchStreamReader", "If yo", "fr)", "DecodeError",
             "UnpicklingError", "RuntimeError", "KeyError", "EOFError", "Error parsing message", "Wire format",
             "pickle protocol", "UserWarning")


def _bad_files(tmp_path, seed_path):
    """{name: path} of files no command can load, each wrong in its own way."""
    import os
    import pickle

    import torch

    good = tmp_path / "good.pt"
    torch.save({"kind": "seed", "weights": torch.zeros(4096)}, good)
    files = {}
    files["truncated.pt"] = tmp_path / "truncated.pt"
    files["truncated.pt"].write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    files["random.pt"] = tmp_path / "random.pt"
    files["random.pt"].write_bytes(bytes(random_bytes(3000)))
    files["empty.pt"] = tmp_path / "empty.pt"
    files["empty.pt"].write_bytes(b"")
    files["text.pt"] = tmp_path / "text.pt"
    files["text.pt"].write_text("not a checkpoint\n")
    files["pickle.pt"] = tmp_path / "pickle.pt"
    files["pickle.pt"].write_bytes(pickle.dumps({"a": 1}, protocol=4))
    files["folder.pt"] = tmp_path / "folder.pt"
    files["folder.pt"].mkdir()
    files["run"] = tmp_path / "a_run"  # a run folder given where its policy is meant
    files["run"].mkdir()
    (files["run"] / "policy.pt").write_bytes(good.read_bytes())
    files["truncated.onnx"] = tmp_path / "truncated.onnx"
    files["truncated.onnx"].write_bytes(seed_path.read_bytes()[:20000])
    files["random.onnx"] = tmp_path / "random.onnx"
    files["random.onnx"].write_bytes(bytes(random_bytes(3000)))
    assert os.path.getsize(files["truncated.pt"]) > 0
    return files


def random_bytes(n: int) -> list[int]:
    import random

    rng = random.Random(0)
    return [rng.randrange(256) for _ in range(n)]


# (id, argv with {NAME} = a file of _bad_files and {tmp} = the test's folder, what the line must say)
FILE_CASES = [
    ("eval-truncated-pt", ["eval", "--policy", "{truncated.pt}"], ["truncated.pt", "truncated"]),
    ("eval-random-pt", ["eval", "--policy", "{random.pt}"], ["random.pt", "not a torch file"]),
    ("eval-empty-pt", ["eval", "--policy", "{empty.pt}"], ["empty.pt", "empty (0 bytes)"]),
    ("eval-text-pt", ["eval", "--policy", "{text.pt}"], ["text.pt", "a text file, not a torch file"]),
    ("eval-pickle-pt", ["eval", "--policy", "{pickle.pt}"], ["pickle.pt", "a plain Python pickle"]),
    ("eval-folder", ["eval", "--policy", "{folder.pt}"], ["folder.pt is a folder, not a file"]),
    ("eval-run-folder", ["eval", "--policy", "{run}"], ["is a folder, not a file: pass", "policy.pt"]),
    ("export-truncated-pt", ["export", "--policy", "{truncated.pt}", "--out", "{tmp}/x.onnx"], ["truncated"]),
    ("grow-seed-folder", ["grow", "--seed-policy", "{folder.pt}", *QUICK, "--out", "{tmp}/g"], ["is a folder"]),
    ("grow-seed-truncated-onnx", ["grow", "--seed-policy", "{truncated.onnx}", *QUICK, "--out", "{tmp}/g"],
     ["truncated.onnx", "corrupt or truncated"]),
    ("eval-random-onnx", ["eval", "--policy", "{random.onnx}"], ["random.onnx", "corrupt or truncated"]),
    ("curve-file-as-folder", ["curve", "--log-dir", "{text.pt}"], ["text.pt is a file, not a folder"]),
    ("grow-resume-truncated-checkpoint", ["grow", "--resume", *QUICK, "--out", "{resume}"],
     ["last.pt", "truncated", "--overwrite"]),
]


@pytest.mark.parametrize("argv, fragments", [pytest.param(a, f, id=i) for i, a, f in FILE_CASES])
def test_an_unreadable_file_is_one_line_naming_it(argv, fragments, tmp_path, g1_seed_path, run_gaitspan):
    """A truncated, random, empty, text or pickle .pt, a corrupt ONNX, a folder where a file is meant: rc 2 and
    one line naming the file and what is wrong with it, never a library's own (cut-off) message."""
    files = _bad_files(tmp_path, g1_seed_path)
    resume = tmp_path / "resume"  # a run whose checkpoint was cut off
    resume.mkdir()
    (resume / "last.pt").write_bytes(files["truncated.pt"].read_bytes())
    names = {k: str(v) for k, v in files.items()} | {"tmp": str(tmp_path), "resume": str(resume)}
    args = [names[a[1:a.index("}")]] + a[a.index("}") + 1:] if a.startswith("{") else a for a in argv]
    if args[0] == "eval":
        args += ["--out", str(tmp_path / "e")]
    before = set(tmp_path.iterdir())
    done = run_gaitspan(*args, cwd=tmp_path)
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    for fragment in fragments:
        assert fragment in lines[0], lines[0]
    for internal in INTERNALS:
        assert internal not in lines[0], lines[0]
    assert "not found" not in lines[0]  # every file here exists: a folder is a folder, not a missing file
    assert (resume / "last.pt").read_bytes() == files["truncated.pt"].read_bytes()  # a refused resume changes nothing
    assert set(tmp_path.iterdir()) == before  # no results or run folder is left behind (eval's e/, grow's g/)
