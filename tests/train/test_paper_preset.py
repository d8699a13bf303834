"""`--preset paper` is the paper's whole setup (issue 24 item 9): FastSAC at 4096 envs, the warp backend where
CUDA and MuJoCo Warp are present, mixed terrain, the paper's per-robot iterations as the budget, and the action box
as decided in notes/DESIGN-NOTES.md; `gaitspan grow` with no options stays the cpu preset's 5-minute look."""

from __future__ import annotations

import re

import pytest

from gaitspan import cli
from gaitspan.commands.checks import check_options, options
from gaitspan.commands.grow import settled_backend
from gaitspan.config.grow import CPU_SECONDS, PAPER_ITERATIONS, PRESETS, Grow, preset_budget, replaced
from gaitspan.config.robots import ROBOT_NAMES
from gaitspan.errors import ConfigError
from gaitspan.sim import backends


def grow(*args: str) -> Grow:
    """What `gaitspan grow ARGS` parses to."""
    return cli.parse(["grow", *args])


def test_grow_with_no_options_is_todays_cpu_run():
    assert grow() == Grow() == PRESETS["cpu"]
    cfg = grow().resolved()
    assert (cfg.preset, cfg.algo, cfg.env.envs, cfg.env.backend, cfg.env.terrain, cfg.seconds, cfg.steps) == (
        "cpu", "ppo", 256, "cpu", "flat", 14400.0, None)
    assert (cfg.actor.residual_range, cfg.actor.residual_range_run, cfg.fastsac.actor_warmup_updates,
            cfg.rewards.feet_phase) == (0.5, 1.5, 300, "walking")
    assert grow().preset_notes() == ["note: --preset cpu: 4 h, its measured time to run on 2 cores "
                                     "(--seconds 300 for a 5-minute look; Ctrl-C saves, --resume continues)"]
    assert grow("--seconds", "300").preset_notes() == []
    # a budget given alone is the only budget (compare passes --steps alone to every method)
    assert (grow("--steps", "10").resolved().seconds, grow("--seconds", "60").resolved().steps) == (None, None)
    assert replaced(Grow(), {"steps": 10}).resolved().seconds is None


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_the_paper_preset_trains_each_robot_for_the_papers_iterations(robot, monkeypatch):
    monkeypatch.setattr(backends, "auto_backend", lambda: ("warp", None))
    settled, backend_note = settled_backend(grow("--preset", "paper", "--robot", robot))
    assert backend_note is None
    cfg = settled.resolved()
    expected = {"g1": 50_000, "t1": 100_000, "k1": 100_000}[robot.split("_")[0]]
    assert (cfg.steps, cfg.seconds) == (expected, None)
    assert (cfg.algo, cfg.env.envs, cfg.env.terrain, cfg.env.backend) == ("fastsac", 4096, "mixed", "warp")
    fastsac = cfg.fastsac
    assert (fastsac.actor_lr, fastsac.critic_lr, fastsac.alpha_lr, cfg.actor.residual_range) == (3e-4, 3e-4, 3e-4, None)
    notes = grow("--preset", "paper", "--robot", robot).preset_notes()
    assert notes == [f"note: --preset paper: {expected:,} steps of 4096 envs, the paper's "
                     f"{robot.split('_')[0].upper()} training iterations (--seconds or --steps to change)"]
    monkeypatch.setattr(backends, "require_backend", lambda backend: None)  # as on a machine with MuJoCo Warp
    check_options(grow("--preset", "paper", "--robot", robot))  # a budget, a backend, envs that fit in memory


def test_without_cuda_the_paper_preset_says_it_runs_on_the_cpu(monkeypatch):
    monkeypatch.setattr(backends, "auto_backend", lambda: ("cpu", "torch sees no CUDA GPU"))
    assert grow("--preset", "paper").resolved().env.backend == "auto"  # the config holds what was asked for
    settled, backend_note = settled_backend(grow("--preset", "paper"))
    cfg = settled.resolved()
    assert cfg.env.backend == "cpu" and cfg.env.terrain == "mixed"
    assert backend_note.startswith("note: --preset paper: torch sees no CUDA GPU, so the physics runs on the CPU "
                                   "backend; 4096 envs there are slow")
    with pytest.raises(ConfigError, match="--backend auto is settled by the command"):
        grow("--preset", "paper").env_config()  # an env is never built on an unsettled backend
    # given values win, and leave nothing to note
    given = grow("--preset", "paper", "--backend", "cpu", "--terrain", "flat", "--seconds", "60", "--envs", "8")
    resolved = given.resolved()
    assert (resolved.env.backend, resolved.env.terrain, resolved.steps, resolved.env.envs) == ("cpu", "flat", None, 8)
    assert given.preset_notes() == [] and settled_backend(given) == (given, None)
    assert grow("--preset", "paper", "--backend", "warp").resolved().env.backend == "warp"  # require_backend checks
    check_options(grow("--preset", "paper"))  # no "no budget" error: the paper's steps are the budget


def test_auto_backend_names_why_not(monkeypatch):
    name, why = backends.auto_backend()
    assert (name, why is None) in (("warp", True), ("cpu", False))
    monkeypatch.setattr(backends.importlib.util, "find_spec", lambda module: None)
    assert backends.auto_backend() == ("cpu", "MuJoCo Warp is not installed (mujoco-warp and warp-lang; "
                                              "pip install -e '.[gpu]')")


def test_budgets_and_help_say_the_papers_values(capsys):
    assert set(PAPER_ITERATIONS) == {name.split("_")[0] for name in ROBOT_NAMES}
    # cpu: G1's measured time to run, scaled per robot by the paper's iterations (T1, K1: 100K / 50K)
    assert preset_budget("cpu", "g1_23dof") == {"seconds": CPU_SECONDS} == {"seconds": 14400.0}
    assert preset_budget("cpu", "t1_29dof") == preset_budget("cpu", "k1_22dof") == {"seconds": 28800.0}
    assert PRESETS["paper"].env.backend == "auto" and PRESETS["paper"].env.terrain == "mixed"
    assert cli.main(["grow", "--preset", "paper", "--help"]) == 0
    text = " ".join(line.strip("│ ") for line in capsys.readouterr().out.splitlines())
    for words in ("G1 50,000", "T1 and K1 100,000", "1 rad action cap", "The paper preset, whole"):
        assert words in text, words


@pytest.mark.parametrize("preset", ["cpu", "paper"])
def test_help_shows_the_presets_own_values(preset, capsys, help_entries):
    """`--preset X --help` gives X's value as the default of every option the two presets set differently."""
    other = "paper" if preset == "cpu" else "cpu"
    ours, theirs = options(PRESETS[preset]), options(PRESETS[other])
    differing = {flag: value for flag, value in ours.items() if theirs[flag] != value}
    assert {"--algo", "--envs", "--backend", "--terrain", "--feet-phase", "--residual-range", "--fastsac.actor-lr",
            "--fastsac.actor-warmup-updates", "--ppo.actor-hidden-dims"} <= set(differing)
    assert cli.main(["grow", "--preset", preset, "--help"]) == 0
    entries = help_entries(capsys.readouterr().out)
    for flag, value in differing.items():
        shown = " ".join(map(str, value)) if isinstance(value, tuple) else str(value)
        assert f"(default: {shown})" in entries[flag], (flag, entries[flag])


def test_iterations_match_the_papers_robot_table(assets):
    tex = assets / "paper" / "gaitspan.tex"
    if not tex.is_file():
        pytest.skip(f"no paper source at {tex}")
    table = tex.read_text().split(r"\label{tab:robot_specific}", 1)[1].split(r"\end{tabular}", 1)[0]
    robots = re.search(r"\\textbf\{Term\}(.*?)\\\\", table, re.S).group(1)
    families = [m.lower() for m in re.findall(r"(T1|K1|G1)", robots)]
    counts = re.search(r"Training iterations\s*&(.*?)\\\\", table, re.S).group(1).split("&")
    paper = {f: int(float(c.strip().rstrip("K")) * 1000) for f, c in zip(families, counts)}
    assert paper == PAPER_ITERATIONS
