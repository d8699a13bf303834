"""The command line itself: it starts without torch or MuJoCo, its help reads right, its names agree across
commands, and its results folders never overwrite silently."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from gaitspan import cli
from gaitspan.commands.checks import check_options, options
from gaitspan.commands.error_lines import usage_error_line
from gaitspan.commands.evaluation import Eval, Report, results_path
from gaitspan.config.eval import ReportConfig, SweepConfig
from gaitspan.config.grow import Grow
from gaitspan.config.robots import ROBOT_NAMES
from gaitspan.config.train_seed import TrainSeed
from gaitspan.errors import UsageError

HEAVY = ("torch", "mujoco", "numpy", "onnx", "matplotlib")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, timeout=120)


def test_parsing_imports_no_simulator_and_no_torch():
    code = ("import sys; from gaitspan.cli import parse; parse(['eval', '--policy', 'p.onnx', '--envs', '2']); "
            f"print([m for m in {HEAVY!r} if m in sys.modules])")
    done = _run("-c", code)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


@pytest.mark.parametrize("command", ["eval", "report", "train-seed", "grow", "play", "export", "curve", "assets"])
def test_every_option_has_its_own_help(command, help_entries):
    done = _run("-m", "gaitspan", command, "--help")
    assert done.returncode == 0, done.stderr
    entries = help_entries(done.stdout)
    assert entries
    for flag, text in entries.items():
        assert not text.startswith(("(default", "(required")), (flag, text)  # an option without help
    if "--robot" in done.stdout:
        choices = re.search(r"--robot \{([^}]*)\}", done.stdout).group(1).split(",")
        assert tuple(choices) == ROBOT_NAMES


def test_threads_options_are_documented(help_entries):
    done = _run("-m", "gaitspan", "train-seed", "--help")
    entries = help_entries(done.stdout)
    assert "Physics threads" in entries["--threads"] and "Torch intra-op threads" in entries["--torch-threads"]


def test_robot_names_are_the_robots():
    from gaitspan.robots import ROBOTS

    assert ROBOT_NAMES == tuple(ROBOTS)


def test_options_are_named_alike_in_every_command():
    eval_opts = options(Eval(policy=("p",)))
    report_opts = options(Report(policy=("p",)))
    shared = {"--robot", "--speeds", "--envs", "--seconds", "--warmup", "--threads", "--seed", "--randomization",
              "--sim2sim", "--terrains", "--progress", "--out"}
    assert shared <= set(eval_opts) and shared <= set(report_opts)
    assert isinstance(eval_opts["--sim2sim"], tuple) and isinstance(report_opts["--sim2sim"], tuple)
    assert report_opts["--envs"] == 4 and eval_opts["--envs"] == 8  # the same knob, each command's default
    seed_opts = options(TrainSeed())
    assert {"--envs", "--threads", "--torch-threads", "--seed"} <= set(seed_opts)
    grow_opts = options(Grow())
    assert {"--envs", "--threads", "--torch-threads", "--seed", "--seed-policy"} <= set(grow_opts)
    assert "--anchor.lambda-sa" in grow_opts  # a nested config keeps its prefix


def test_check_options_accepts_defaults_and_rejects_what_no_run_can_use(tmp_path):
    policy = tmp_path / "p.onnx"
    policy.write_bytes(b"")
    check_options(Eval(policy=(str(policy),)))
    check_options(Report(policy=(f"seed={policy}",)))
    check_options(Eval(policy=(str(policy),), sweep=SweepConfig(seconds=5.02, warmup_s=5.0)))
    bad = [
        (Eval(policy=(str(policy),), sweep=SweepConfig(envs_per_speed=0)), "--envs must be positive"),
        (Eval(policy=(str(policy),), sweep=SweepConfig(seconds=5.0)), "--seconds 5 leaves nothing"),
        (Eval(policy=(str(policy),), sweep=SweepConfig(speeds=())), "--speeds needs at least one"),
        (Report(policy=(str(policy),), report=ReportConfig(ramp_seconds=0.0)), "--ramp-seconds must be positive"),
        (Eval(policy=(f"a={tmp_path / 'missing.pt'}",)), "missing.pt"),
        (TrainSeed(threads=-1), "--threads must be 0 or more"),
        (TrainSeed(seconds=None, steps=None), "no budget"),
    ]
    for cmd, message in bad:
        with pytest.raises(UsageError, match=re.escape(message)):
            check_options(cmd)


def results_dir(kind: str, out, policies, marker: str, overwrite: bool) -> Path:
    """`commands.evaluation.results_path`, created and checked writable, as eval and report make it before any work."""
    from gaitspan.run_folder import ensure_writable

    return ensure_writable(results_path(kind, out, policies, marker, overwrite))


def test_results_go_next_to_the_policy_and_never_overwrite(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    run = tmp_path / "run"
    run.mkdir()
    policy = run / "policy.pt"
    policy.write_bytes(b"")
    first = results_dir("eval", None, [("grown", policy)], "metrics.json", overwrite=False)
    assert first.parent == run and first.name.startswith("eval-")
    assert first.is_dir()  # created (and checked writable) before any work
    second = results_dir("eval", None, [("grown", policy)], "metrics.json", overwrite=False)
    assert second != first and second.parent == run
    # an asset (a released seed under GAITSPAN_ASSETS) is not written next to: a timestamped folder under out/
    assets = tmp_path / "assets"
    (assets / "seeds").mkdir(parents=True)
    seed = assets / "seeds" / "s.onnx"
    seed.write_bytes(b"")
    monkeypatch.setenv("GAITSPAN_ASSETS", str(assets))
    assert results_dir("eval", None, [("s", seed)], "metrics.json", False).parent == Path("out")
    # a policy git tracks (a zoo entry) is not written next to either: results stay out of the repository
    tracked = tmp_path / "repo" / "zoo" / "policy.pt"
    tracked.parent.mkdir(parents=True)
    tracked.write_bytes(b"")
    subprocess.run(["git", "init", "-q", str(tmp_path / "repo")], check=True)
    subprocess.run(["git", "-C", str(tmp_path / "repo"), "add", "zoo/policy.pt"], check=True)
    assert results_dir("eval", None, [("z", tracked)], "metrics.json", False).parent == Path("out")
    # an explicit --out holding results is kept unless --overwrite
    (first / "metrics.json").write_text("{}")
    with pytest.raises(UsageError, match="--overwrite"):
        results_dir("eval", first, [("grown", policy)], "metrics.json", overwrite=False)
    assert results_dir("eval", first, [("grown", policy)], "metrics.json", overwrite=True) == first


def test_results_never_land_unignored_in_a_git_work_tree(tmp_path, monkeypatch):
    """Beside a policy in a git-ignored folder (runs/), under out/ for any other file of a work tree (an untracked
    policy in zoo/ included), so eval and report never add files to git status."""
    monkeypatch.chdir(tmp_path)
    repo = tmp_path / "repo"
    (repo / "runs" / "a").mkdir(parents=True)
    (repo / "zoo").mkdir()
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    (repo / ".gitignore").write_text("/runs/\n/out/\n")
    ignored, untracked = repo / "runs" / "a" / "policy.pt", repo / "zoo" / "new.pt"
    ignored.write_bytes(b"")
    untracked.write_bytes(b"")
    assert results_dir("eval", None, [("g", ignored)], "metrics.json", False).parent == ignored.parent
    assert results_dir("report", None, [("n", untracked)], "report.html", False).parent == Path("out")
    # the repository's own out/ is git-ignored
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run(["git", "-C", str(root), "check-ignore", "-q", "out/eval-x"], capture_output=True)
    if done.returncode != 128:  # a checkout with its .git (not an exported tree)
        assert done.returncode == 0


def test_usage_error_box_becomes_one_line():
    box = """╭─ Value error ─────────────────────────────────────────────╮
│ Error parsing --envs: invalid literal for int() with base 10: 'x' │
│ ───────────────────────────────────────────────────────────────── │
│ Argument helptext:                                                │
│     --envs INT                                                    │
│ ───────────────────────────────────────────────────────────────── │
│ For full helptext, see gaitspan --help                            │
╰───────────────────────────────────────────────────────────────────╯"""
    assert usage_error_line(box) == "--envs: 'x' is not a whole number (see gaitspan --help)"
    assert usage_error_line(box, "eval") == "--envs: 'x' is not a whole number (see gaitspan eval --help)"
    # tyro lists every command's look-alike flags with their help: only this command's flag names are kept
    meant = """╭─ Unrecognized options ───────────────────────────────────────────────────────╮
│ Unrecognized options: --speed, 0.5                                           │
│ ──────────────────────────────────────────────────────────────────────────── │
│ Perhaps you meant:                                                           │
│     --seed INT                                                               │
│         RNG seed of the envs (randomisation, resets). (default: 0)           │
│         in gaitspan eval --help                                              │
│         RNG seed of the env and the learner (fixes a CPU run). (default: 0)  │
│         in gaitspan grow --help                                              │
│     [...]                                                                    │
│     --speeds [FLOAT [FLOAT ...]]                                             │
│         Commanded forward speeds [m/s]. (default: 0.5 1.0 1.5 2.0)           │
│         in gaitspan eval --help                                              │
│     --max-speed FLOAT                                                        │
│         Top commanded forward speed (m/s). (default: 2.2)                    │
│         in gaitspan grow --help                                              │
│ ──────────────────────────────────────────────────────────────────────────── │
│ For full helptext, run gaitspan --help                                       │
╰──────────────────────────────────────────────────────────────────────────────╯"""
    assert usage_error_line(meant, "eval") == ("Unrecognized options: --speed, 0.5. Perhaps you meant --seed or "
                                               "--speeds (see gaitspan eval --help)")
    assert usage_error_line(meant, "grow").endswith("Perhaps you meant --seed or --max-speed (see gaitspan grow --help)")


def test_help_is_printed_and_exits_0(capsys):
    assert cli.main(["eval", "--help"]) == 0
    assert "--warmup" in capsys.readouterr().out


@pytest.mark.skipif(os.environ.get("GAITSPAN_TIMING") != "1", reason="timing: GAITSPAN_TIMING=1 (noisy when shared)")
def test_help_starts_within_a_second():
    import time

    start = time.perf_counter()
    assert _run("-m", "gaitspan", "--help").returncode == 0
    assert time.perf_counter() - start < 1.0


def test_sigterm_is_taken_as_ctrl_c_so_a_background_run_saves(tmp_path):
    """A background job ignores SIGINT, and `kill` / a session's end sends SIGTERM: `gaitspan` raises
    KeyboardInterrupt for it, so the runner's Ctrl-C path (save, then "interrupted", rc 130) runs."""
    saved = tmp_path / "saved"
    script = f"""
import sys, time
from gaitspan import cli
def run_command(cmd):
    try:  # the signal may be handled as soon as print returns
        print("ready", flush=True)
        time.sleep(60)
    except KeyboardInterrupt:
        open({str(saved)!r}, "w").write("checkpoint")
        raise
cli.run_command = run_command
sys.exit(cli.main(["robots"]))
"""
    env = {k: v for k, v in os.environ.items() if k != "WORLD_SIZE"}
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env)
    assert proc.stdout.readline().strip() == "ready"
    proc.terminate()  # SIGTERM
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "interrupted" in err
    assert saved.read_text() == "checkpoint"
