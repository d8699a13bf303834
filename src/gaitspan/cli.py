"""The ``gaitspan`` command: one entry point, subcommands over typed dataclass configs (tyro).

Parsing imports neither torch nor MuJoCo: every command's options are light dataclasses (here and in
``gaitspan.config``). Dispatch lives here (`dispatch`): grow, train-seed and compare are configs of
``gaitspan.config`` run by the function it imports for them; the commands of this module run themselves (their
``run()`` imports what it runs).
Bad input ends with one line ``error: ...`` and exit code 2: tyro's own usage errors (reflowed from its
box), values no run can use (``check_options``, before anything heavy is imported) and every GaitSpanError.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import io
import logging
import math
import os
import re
import shlex
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Literal

import tyro
from tyro.conf import OmitArgPrefixes, Positional

from gaitspan.config.compare import Compare
from gaitspan.config.eval import ReportConfig, SimVariantName, SweepConfig
from gaitspan.config.grow import PRESETS, Grow, current_flags, replaced, summary_speeds
from gaitspan.config.robots import RobotName
from gaitspan.config.train_seed import TrainSeed
from gaitspan.errors import GaitSpanError, input_file_problem
from gaitspan.log import show_messages


log = logging.getLogger(__name__)


class UsageError(GaitSpanError, ValueError):
    """An option value no run can use."""


def _command_line() -> str:
    return "gaitspan " + shlex.join(sys.argv[1:])


# ----------------------------------------------------------------------------- commands


@dataclass
class Assets:
    """Show where robot models and released seeds are found, or download what is missing."""

    action: Positional[Literal["show", "download"]] = "show"
    base_url: str | None = None
    """Mirror serving the assets tree (default: the pinned upstream sources)."""

    def run(self) -> int:
        """Show or download the assets; returns the exit code."""
        from gaitspan.assets import assets_main

        if self.base_url:
            os.environ["GAITSPAN_ASSETS_URL"] = self.base_url
        return assets_main(self.action)


@dataclass
class Robots:
    """Print the five embodiments: DoF, mass, foot bodies, source model."""

    def run(self) -> int:
        """Print the robots table; returns 0."""
        from gaitspan.robots.model import robots_table

        print(robots_table())
        return 0


@dataclass
class Eval:
    """Speed sweep of one or more policies side by side; optionally also on other simulations, on unseen
    terrains, and over a speed ramp."""

    policy: tuple[str, ...]
    """PATH or NAME=PATH: an ONNX seed, a project seed .pt or a grown policy .pt; several side by side."""
    sweep: Annotated[SweepConfig, OmitArgPrefixes] = field(default_factory=SweepConfig)
    sim2sim: tuple[SimVariantName, ...] = ()
    """Also run the sweep on these simulations, side by side with the RL-ready one (e.g. rl-ready official)."""
    terrains: tuple[str, ...] = ()
    """Also run the sweep on these eval terrains, KIND:VALUE (e.g. rough:0.04 slope:5 friction:0.3 push:0.6)."""
    ramp: bool = False
    """Also a 0 -> --ramp-to m/s speed ramp per policy (foot trajectories, contacts)."""
    ramp_to: float = 2.5
    """Top speed [m/s] of the ramp."""
    progress: bool = True
    """Progress bars."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default). On a 2-core machine next to other work: 1."""
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Results folder (default: a new eval-DATE-TIME folder next to the first policy, or under out/)."""
    overwrite: bool = False
    """Replace the results already in --out."""

    def run(self) -> int:
        """Check the policy files, make the results folder, run the sweeps (`eval.evaluate.run_eval`); returns 0."""
        from gaitspan.eval.evaluate import run_eval
        from gaitspan.policies.loading import check_policy_files, parse_policy_args
        from gaitspan.run_folder import discarded_when_refused, ensure_writable

        policies = parse_policy_args(self.policy)
        check_policy_files(policies)  # an unreadable file: refused before any folder or env is made
        path = results_path("eval", self.out, policies, "metrics.json", self.overwrite)
        with discarded_when_refused(path):  # a policy refused by the env leaves no empty results folder
            out = ensure_writable(path)  # before the sweep, so no work is lost to an unwritable folder
            run_eval(policies, self.sweep, out, _command_line(), sim2sim=self.sim2sim, terrains=self.terrains,
                     ramp_to=self.ramp_to if self.ramp else None, progress=self.progress)
        return 0


@dataclass
class Report:
    """Sweep (in-distribution and OOD speeds), speed ramp and terrain table of policies, as one offline HTML page.
    A grown policy's seed is reported beside it. Prints its plan and rough cost before it starts (the full report
    of a grown policy and its seed: about 12 min on 2 cores); --quick is a look in about a minute."""

    policy: tuple[str, ...]
    """PATH or NAME=PATH: an ONNX seed, a project seed .pt or a grown policy .pt; several side by side."""
    report: Annotated[ReportConfig, OmitArgPrefixes] = field(default_factory=ReportConfig)
    keep_pdf: bool = False
    """Also keep each figure's PDF next to its PNG."""
    progress: bool = True
    """Progress bars."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default). On a 2-core machine next to other work: 1."""
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Results folder (default: a new report-DATE-TIME folder next to the first policy, or under out/)."""
    overwrite: bool = False
    """Replace the report already in --out."""

    def resolved(self) -> Report:
        """This command with --quick's values filled in (`ReportConfig.profiled`)."""
        return dataclasses.replace(self, report=self.report.profiled())

    def run(self) -> int:
        """Check the policies and terrains, make the results folder, write the report page; returns 0."""
        from gaitspan.eval.report import write_report
        from gaitspan.eval.terrain import parse_terrain
        from gaitspan.policies.loading import check_policy_files, parse_policy_args
        from gaitspan.run_folder import discarded_when_refused, ensure_writable

        cfg = self.report.profiled()
        for t in cfg.terrains:
            parse_terrain(t)  # fail before any rollout
        policies = parse_policy_args(self.policy)
        check_policy_files(policies)
        path = results_path("report", self.out, policies, "report.html", self.overwrite)
        with discarded_when_refused(path, spare=("*seed.onnx", "*seed.pt")):  # the seeds it extracts first
            out = ensure_writable(path)
            page = write_report(policies, cfg, out, _command_line(), keep_pdf=self.keep_pdf,
                                progress=self.progress)  # prints its plan and rough cost first (gaitspan.eval.plan)
        print(f"wrote {page}")
        return 0


@dataclass
class Play:
    """Render one env under a speed ramp to an mp4 (offscreen, CPU: EGL or OSMesa)."""

    policy: str
    """PATH or NAME=PATH: an ONNX seed, a project seed .pt or a grown policy .pt."""
    robot: RobotName = "g1_29dof"
    """Robot to simulate."""
    speed_ramp: str = "0:2.5"
    """START:END in m/s over --seconds (or one number: a constant command)."""
    seconds: float = 10.0
    """Length [s] of the video."""
    terrain: str = "flat"
    """Any eval terrain, KIND:VALUE, e.g. rough:0.04, slope:5."""
    randomization: bool = False
    """Domain randomisation."""
    width: int = 640
    """Frame width [px] (rounded down to even)."""
    height: int = 480
    """Frame height [px] (rounded down to even)."""
    fps: int = 25
    """Frames per second of the video (the sim runs at 50 Hz)."""
    threads: int = 1
    """Physics threads (0: all cores)."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default)."""
    seed: int = 0
    """RNG seed of the env."""
    out: Path = Path("run.mp4")
    """Video file to write."""

    def run(self) -> int:
        """Record the speed ramp of one policy and write the mp4; returns 0."""
        from gaitspan.eval.ramp import RampConfig, parse_ramp
        from gaitspan.eval.terrain import parse_terrain
        from gaitspan.eval.video import VideoConfig, record_ramp, write_mp4
        from gaitspan.policies.loading import check_policy_files, load_policy, parse_policy_args

        start, end = parse_ramp(self.speed_ramp)
        terrain = parse_terrain(self.terrain)
        (_, path), = policies = parse_policy_args([self.policy])
        check_policy_files(policies)
        cfg = RampConfig(robot=self.robot, start_speed=start, end_speed=end, seconds=self.seconds,
                         randomization=self.randomization, nthread=self.threads, seed=self.seed)
        video = VideoConfig(width=self.width - self.width % 2, height=self.height - self.height % 2, fps=self.fps)
        frames, result = record_ramp(lambda env: load_policy(path, env), cfg, video, terrain)
        write_mp4(frames, self.out, video.fps)
        fell = bool(result.rollout.fallen[-1, 0])
        print(f"wrote {self.out} ({len(frames)} frames, {len(frames) / video.fps:.1f} s{', the robot fell' if fell else ''})")
        return 0


@dataclass
class Export:
    """Export a policy (released/project seed or grown GaitSpan policy) to one ONNX graph with metadata.

    The metadata holds the whole deployment recipe (obs_terms, gait_clock, wave_phase, action_map, pd_control,
    physics_dt_s, train_command_ranges, mujoco_scene; key list in gaitspan/policies/export.py), enough for
    examples/run_onnx_mujoco.py to run the file with numpy, onnxruntime and mujoco alone.
    """

    policy: Path
    """An ONNX seed, a project seed .pt or a grown policy .pt."""
    robot: RobotName = "g1_29dof"
    """Robot the policy drives."""
    out: Path = Path("policy.onnx")
    """ONNX file to write."""

    def run(self) -> int:
        """Write the policy as one ONNX graph with metadata; returns 0."""
        from gaitspan.policies.export import export_policy

        print(f"wrote {export_policy(self.policy, self.robot, self.out)}")
        return 0


@dataclass
class Curve:
    """Learning curves of a training run from its TensorBoard logs (against wall-clock), as PNG/PDF + CSV."""

    log_dir: Path
    """The training run's folder (its TensorBoard event files)."""
    tags: tuple[str, ...] = ("episode/tracking_error_xy", "episode/episode_length_s", "rollout/episode_return")
    """TensorBoard scalar tags to plot."""
    out: Annotated[Path | None, tyro.conf.arg(metavar="DIR")] = None
    """Output folder (default: LOG_DIR/curves)."""

    def run(self) -> int:
        """Write the run's learning curves (PNG/PDF + CSV); returns 0."""
        from gaitspan.eval.figures import write_learning_curves

        write_learning_curves(self.log_dir, self.tags, self.out or self.log_dir / "curves")
        return 0


SUBCOMMANDS = {
    "assets": Assets,
    "robots": Robots,
    "train-seed": TrainSeed,
    "grow": Grow,
    "eval": Eval,
    "report": Report,
    "play": Play,
    "export": Export,
    "curve": Curve,
    "compare": Compare,  # every method at one budget: summary.csv, figures, report
}


# ----------------------------------------------------------------------------- results folders


def results_path(kind: str, out: Path | None, policies: list[tuple[str, Path]], marker: str, overwrite: bool) -> Path:
    """``out``, unless it holds earlier results (``marker``) and ``overwrite`` is off; by default a new folder
    ``{kind}-DATE-TIME`` next to the first policy, unless that would put it into a git work tree unignored (a zoo
    policy, any file of the repository outside runs/), the policy is an asset, or its folder is not writable:
    then under ``out/`` (git-ignored here)."""
    if out is not None:
        if (out / marker).exists() and not overwrite:
            raise UsageError(f"{out} already holds {marker}: pass --overwrite to replace it, or another --out")
        return out
    first = Path(policies[0][1]).absolute()
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    beside = (os.access(first.parent, os.W_OK) and not _is_asset(first) and not _is_tracked(first)
              and not _unignored_in_git(first.parent / f"{kind}-{stamp}"))
    parent = first.parent if beside else Path("out")
    path, n = parent / f"{kind}-{stamp}", 1
    while path.exists():
        n += 1
        path = parent / f"{kind}-{stamp}-{n}"
    return path


def _git_returncode(path: Path, *args: str) -> int | None:
    """``git -C <path's folder> ARGS <path's name>``'s exit code; None without git (or if it hangs)."""
    import subprocess

    try:
        return subprocess.run(["git", "-C", str(path.parent), *args, path.name], capture_output=True,
                              timeout=10).returncode
    except (OSError, subprocess.SubprocessError):
        return None


def _is_tracked(path: Path) -> bool:
    """A file git tracks (a zoo policy): results go under out/ then, not into the repository tree."""
    return _git_returncode(path, "ls-files", "--error-unmatch") == 0


def _unignored_in_git(path: Path) -> bool:
    """Whether ``path`` lies in a git work tree and is not git-ignored there (results would show up in git status)."""
    return _git_returncode(path, "check-ignore", "-q") == 1  # 0: ignored, 1: not ignored, 128: no work tree


def _is_asset(path: Path) -> bool:
    from gaitspan.assets import candidate_roots

    return any(path.is_relative_to(root.absolute()) for root in candidate_roots())


# ----------------------------------------------------------------------------- validation

POSITIVE = {"envs", "num-envs", "steps", "seconds", "ramp-seconds", "contact-window", "checkpoint-minutes",
            "max-speed", "width", "height", "fps"}
NON_NEGATIVE = {"warmup", "threads", "torch-threads", "snapshot-minutes"}
NON_EMPTY = {"policy", "speeds"}
INPUT_FILES = {"policy", "seed-policy"}
INPUT_DIRS = {"log-dir"}
SPEED_LISTS = {"speeds", "terrain-speeds"}
MAX_COMMAND_SPEED = 6.0  # m/s: no humanoid here runs faster; beyond the trained range a speed is OOD, not refused
MAX_ENVS = 65536  # per batched env: larger is a typo, not a run
# Memory of one env in an eval rollout on the CPU backend: ~25 kB of physics state plus the recorded rollout,
# ~0.8 kB per control step (measured on G1-29: 8 and 128 envs x 2 speeds x 6 s peaked at 851 and 909 MB). A run needs about the physics part.
ENV_STATE_BYTES = 25_000
ROLLOUT_BYTES_PER_STEP = 800


def _available_memory() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is none)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def _check_memory(opts: dict[str, object]) -> None:
    """Refuse a size whose estimated memory exceeds what the machine has free (CPU backend)."""
    envs = opts.get("--envs", opts.get("--num-envs"))
    if not isinstance(envs, int) or opts.get("--backend", "cpu") != "cpu":
        return
    speeds = opts.get("--speeds")
    total = envs * (len(speeds) if isinstance(speeds, tuple) and "--policy" in opts else 1)
    per_env = ENV_STATE_BYTES
    seconds = opts.get("--seconds")
    if "--policy" in opts and isinstance(seconds, (int, float)):  # eval/report: the rollout is recorded
        per_env += int(seconds / 0.02) * ROLLOUT_BYTES_PER_STEP
    need, free = total * per_env, _available_memory()
    if free is not None and need > 0.8 * free:
        raise UsageError(f"--envs {envs}: about {need / 1e9:.1f} GB for {total} envs, but {free / 1e9:.1f} GB is "
                         f"free; pass fewer --envs")


def options(cmd, prefix: str = "") -> dict[str, object]:
    """{flag: value} of a parsed command, flags named as tyro names them (nested prefixes, renames)."""
    hints = typing.get_type_hints(type(cmd), include_extras=True)
    out: dict[str, object] = {}
    for f in dataclasses.fields(cmd):
        hint = hints[f.name]
        meta = typing.get_args(hint)[1:] if typing.get_origin(hint) is Annotated else ()
        renamed = [m.name for m in meta if isinstance(m, type(tyro.conf.arg())) and m.name]
        name = (renamed[-1] if renamed else f.name).replace("_", "-")
        value = getattr(cmd, f.name)
        if dataclasses.is_dataclass(value):
            out.update(options(value, prefix if OmitArgPrefixes in meta else f"{prefix}{name}."))
        else:
            out[f"--{prefix}{name}"] = value
    return out


def _policy_paths(value) -> list[Path]:
    """The files of ``PATH`` / ``NAME=PATH`` arguments (as ``gaitspan.policies.loading.parse_policy_args``)."""
    items = value if isinstance(value, (tuple, list)) else (value,)
    return [Path(str(v).partition("=")[2] if "=" in str(v) else str(v)) for v in items]


def settled_backend(cmd: Grow) -> tuple[Grow, str | None]:
    """``cmd`` with --backend auto settled on this machine (`gaitspan.sim.backends.auto_backend`: warp where MuJoCo
    Warp is installed and torch sees a CUDA GPU, else cpu), and the note printed before the run when auto falls back
    to the CPU (None otherwise). The command asks the machine; the config only holds what was asked for."""
    if cmd.env.backend != "auto":
        return cmd, None
    from gaitspan.sim.backends import auto_backend

    backend, why = auto_backend()
    settled = replaced(cmd, {"env": {"backend": backend}})
    if backend != "cpu":
        return settled, None
    return settled, (f"note: --preset {cmd.preset}: {why}, so the physics runs on the CPU backend; {cmd.env.envs} "
                     "envs there are slow (--envs, --seconds for a look)")


def check_options(cmd) -> None:
    """Raise UsageError for the first value no run can use: counts <= 0, non-positive durations, a rollout no
    longer than its warm-up, a missing input file (BackendUnavailableError: a backend not installed here)."""
    if isinstance(cmd, Grow):
        cmd, _ = settled_backend(cmd)  # the memory check is the CPU backend's
    opts = options(cmd.resolved() if isinstance(cmd, (Grow, Report)) else cmd)  # --preset / --quick values filled in
    for flag, value in opts.items():
        key = flag.rsplit(".", 1)[-1].removeprefix("--")
        if value is None or isinstance(value, bool):
            continue
        if key in POSITIVE and isinstance(value, (int, float)) and not value > 0:
            raise UsageError(f"{flag} must be positive, got {value:g}")
        if key in NON_NEGATIVE and isinstance(value, (int, float)) and value < 0:
            raise UsageError(f"{flag} must be 0 or more, got {value:g}")
        if key in NON_EMPTY and isinstance(value, tuple) and not value:
            raise UsageError(f"{flag} needs at least one value")
        if key in INPUT_FILES:
            for path in _policy_paths(value) if key == "policy" else [Path(value)]:
                if (problem := input_file_problem(path)) is not None:  # missing, a folder, unreadable
                    raise UsageError(f"{flag}: {problem}")
        if key in INPUT_DIRS and not Path(value).is_dir():
            raise UsageError(f"{flag}: {value} is a file, not a folder" if Path(value).exists()
                             else f"{flag}: folder not found: {value}")
        if key == "backend":
            from gaitspan.sim.backends import require_backend

            require_backend(value)  # --backend warp without MuJoCo Warp: one line, before any env is built
        if key in ("envs", "num-envs") and isinstance(value, int) and value > MAX_ENVS:
            raise UsageError(f"{flag} {value} is more than {MAX_ENVS} envs in one batch; pass fewer")
        if isinstance(value, float) and not math.isfinite(value):
            raise UsageError(f"{flag} must be a finite number, got {value}")
        if key in SPEED_LISTS and isinstance(value, tuple):
            for speed in value:
                if not (math.isfinite(speed) and 0.0 <= speed <= MAX_COMMAND_SPEED):
                    raise UsageError(f"{flag}: {speed:g} m/s is not a forward speed in [0, {MAX_COMMAND_SPEED:g}]")
        if key == "max-speed" and isinstance(value, (int, float)) and value > MAX_COMMAND_SPEED:
            raise UsageError(f"{flag} {value:g} m/s is beyond {MAX_COMMAND_SPEED:g} m/s, faster than any humanoid runs")
    seconds, warmup = opts.get("--seconds"), opts.get("--warmup")
    if isinstance(seconds, (int, float)) and isinstance(warmup, (int, float)) and seconds <= warmup:
        raise UsageError(f"--seconds {seconds:g} leaves nothing to measure after the {warmup:g} s warm-up: "
                         f"pass --seconds above {warmup:g}, or a shorter --warmup")
    if "--steps" in opts and "--seconds" in opts and opts["--steps"] is None and opts["--seconds"] is None:
        raise UsageError("no budget: give --seconds or --steps (or both)")
    _check_memory(opts)


# ----------------------------------------------------------------------------- entry point


def _suggestions(text: str, subcommand: str | None) -> list[str]:
    """The flags of tyro's "Perhaps you meant:" list that belong to ``subcommand`` (tyro lists every command's
    look-alikes, each with its help and "in gaitspan CMD --help"); all of them where no command is named."""
    inner = [re.sub(r"^[│ ]?\s?", "", raw.rstrip().removesuffix("│").rstrip()) for raw in text.splitlines()]
    if "Perhaps you meant:" not in [line.strip() for line in inner]:
        return []
    flags: dict[str, set[str]] = {}
    current = None
    for line in inner[[line.strip() for line in inner].index("Perhaps you meant:") + 1:]:
        stripped = line.strip()
        if stripped and set(stripped) <= {"─"}:
            break
        if re.match(r"^\s{2,6}--", line):
            current = stripped.split()[0].rstrip(",")
            flags.setdefault(current, set())
        elif current and (found := re.match(r"in gaitspan ([\w-]+) --help", stripped)):
            flags[current].add(found.group(1))
    return [f for f, commands in flags.items() if not commands or subcommand in commands]


def _usage_error_line(text: str, subcommand: str | None = None) -> str:
    """tyro's usage error, printed as a box over several lines, as one line: Python's parse messages in words
    (not "invalid literal for int() with base 10"), look-alike flags of this subcommand only, and its --help."""
    segments, current = [], []
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith(("╭", "╰")):
            continue
        line = line.strip("│").strip()
        if line and set(line) <= {"─"}:
            segments.append(" ".join(current))
            current = []
        elif line:
            current.append(line)
    segments.append(" ".join(current))
    segments = [s for s in segments if s]
    hint = next((s for s in segments if s.startswith("For full helptext")), "")
    body = [s for s in segments if s is not hint and not s.startswith(("Argument helptext", "Perhaps you meant"))]
    message = ". ".join(s.rstrip(".") for s in body) or text.strip().replace("\n", " ")
    message = re.sub(r"Error parsing (--[\w.-]+): invalid literal for int\(\) with base 10: ('[^']*')",
                     r"\1: \2 is not a whole number", message)
    message = re.sub(r"Error parsing (--[\w.-]+): could not convert string to float: ('[^']*')",
                     r"\1: \2 is not a number", message)
    # A config's own check (its __post_init__, `errors.ConfigError`) says which option; tyro prefixes the inner
    # class name ("Error parsing __tyro-dummy-inner__.actor: ...").
    message = re.sub(r"Error parsing (?!--)[\w.-]+: ", "", message)
    suggested = _suggestions(text, subcommand)
    if suggested:
        message += f". Perhaps you meant {' or '.join(suggested)}"
    help_cmd = re.search(r"(?:run:?|see)\s+(.+?--help)", hint)
    if subcommand in SUBCOMMANDS:
        help_cmd = f"gaitspan {subcommand} --help"
    elif help_cmd:
        help_cmd = help_cmd.group(1)
    return message + (f" (see {help_cmd})" if help_cmd else "")


def one_line(text: str) -> str:
    """An error message as one line: its lines joined with '; ' (a message never spans lines on the terminal)."""
    return "; ".join(line.strip() for line in text.strip().splitlines() if line.strip()) or "unknown error"


def _subcommand(args: list[str]) -> str | None:
    """The subcommand a command line names (its first word that is not an option), None if none."""
    return next((a for a in args if not a.startswith("-")), None)


def grow_preset(args: list[str]) -> str:
    """The preset ``gaitspan grow ARGS`` names with --preset, the last one as argparse reads it (cpu without one; an
    unknown name is tyro's to refuse)."""
    preset = "cpu"
    for i, arg in enumerate(args):
        flag, eq, value = arg.partition("=")
        if flag == "--preset":
            value = value if eq else (args[i + 1] if i + 1 < len(args) else "")
            preset = value if value in PRESETS else "cpu"
    return preset


def commands_type(preset: str):
    """The union of subcommands tyro parses: grow over the preset's whole `Grow` instance (`PRESETS`), so every flag
    overrides that preset and --help shows its values; the others built by their classes."""
    entries = [Annotated[Grow, tyro.conf.subcommand(name, default=PRESETS[preset])] if cls is Grow else
               Annotated[typing.Any, tyro.conf.subcommand(name, constructor=cls)] for name, cls in SUBCOMMANDS.items()]
    return typing.Union[tuple(entries)]


def parse(argv: list[str] | None):
    """The parsed command; a usage error raises SystemExit(2) after printing one ``error:`` line. A grow command
    line is read in today's spelling first (`config.grow.current_flags`: the flags run folders' commands use)."""
    args = list(sys.argv[1:] if argv is None else argv)
    sub = _subcommand(args)
    captured = io.StringIO()
    try:
        if sub == "grow":
            at = args.index("grow") + 1
            args = args[:at] + current_flags(args[at:])
        with contextlib.redirect_stderr(captured):
            cmd = tyro.cli(commands_type(grow_preset(args) if sub == "grow" else "cpu"), args=args, prog="gaitspan",
                           description="GaitSpan: grow a frozen walking seed into jogging and running.")
    except GaitSpanError as err:
        print(f"error: {one_line(str(err))} (see gaitspan {sub} --help)", file=sys.stderr)
        raise SystemExit(2) from None
    except SystemExit as exit_:
        if exit_.code not in (0, None):
            print(f"error: {_usage_error_line(captured.getvalue(), sub)}", file=sys.stderr)
            raise SystemExit(2) from None
        raise
    sys.stderr.write(captured.getvalue())  # warnings of a successful parse, if any
    return cmd


TRAINING_COMMANDS = (Grow, TrainSeed, Compare)


def check_seed_first(cmd) -> None:
    """A training command's seed, read as data before its run folder or env is made: an unreadable
    --seed-policy, or a robot without a released seed, is refused in a second (compare checks its own)."""
    if not isinstance(cmd, Grow):
        return
    from gaitspan.policies.loading import check_policy_files

    if cmd.seed_policy is not None:
        check_policy_files([("seed", Path(cmd.seed_policy))])
    else:
        from gaitspan.train.grow import released_seed

        released_seed(cmd.env.robot)  # NoSeedError names --seed-policy and train-seed


def grow(cmd: Grow) -> int:
    """`gaitspan grow`: --backend auto settled (`settled_backend`, its note printed), the training
    (`gaitspan.train.grow.grow_command`, printing the speed each snapshot reaches:
    `gaitspan.eval.summary.snapshot_probe`), then, after a finished run and unless --no-summary, the closing table
    of the grown policy against its seed (`gaitspan.eval.summary.grow_summary`). Training sits below evaluation and
    imports none of it, so the command puts the two together. Returns the training's exit code."""
    from gaitspan.eval.summary import grow_summary, snapshot_probe
    from gaitspan.train import distributed as ddp
    from gaitspan.train.grow import grow_command, seed_file

    cmd, note = settled_backend(cmd)
    if note is not None:
        log.info(note)
    code = grow_command(cmd, probe=snapshot_probe(cmd))
    if code == 0 and cmd.summary and ddp.is_main():  # not after a NaN stop (1) or Ctrl-C (130); rank 0 prints
        print(grow_summary(cmd.env.robot, cmd.out / "policy.pt", seed_file(cmd.seed_policy, cmd.env.robot),
                           speeds=summary_speeds(cmd.env.max_speed), threads=max(cmd.env.threads, 1)))
    return code


def dispatch(cmd) -> int:
    """Run a parsed command and return its exit code: `grow` (this module's) for grow,
    `gaitspan.train.seed_training.train_seed` for train-seed, `gaitspan.eval.comparison.run_compare` for compare
    (each imported only here, when it runs); the other commands are this module's and run themselves."""
    if isinstance(cmd, Grow):
        return grow(cmd)
    if isinstance(cmd, TrainSeed):
        from gaitspan.train.seed_training import train_seed

        return train_seed(cmd)
    if isinstance(cmd, Compare):
        from gaitspan.eval.comparison import run_compare

        return run_compare(cmd)
    return cmd.run()


def run_command(cmd) -> int:
    """`dispatch(cmd)` with its --torch-threads applied; a training command first claims its --out (`gaitspan.run_folder`: refuses to mix runs, a
    --resume without a checkpoint, a second process on the folder); rank 0 claims it for all ranks."""
    if isinstance(cmd, (Eval, Report, Play)) and cmd.torch_threads:  # training commands set their own
        import torch

        torch.set_num_threads(cmd.torch_threads)
    if not isinstance(cmd, TRAINING_COMMANDS) or int(os.environ.get("RANK", "0")) != 0:
        return int(dispatch(cmd) or 0)
    from gaitspan.run_folder import claimed_run_folder, discarded_when_refused

    check_seed_first(cmd)
    checkpoints = ("compare.json", "*/last.pt") if isinstance(cmd, Compare) else ("last.pt",)
    with discarded_when_refused(cmd.out), claimed_run_folder(  # a seed refused at start leaves no empty run folder
            cmd.out, resume=cmd.resume, overwrite=cmd.overwrite, checkpoints=checkpoints,
            lock=not isinstance(cmd, Compare)):  # compare locks each method's folder
        return int(dispatch(cmd) or 0)


def main(argv: list[str] | None = None) -> int:
    """The ``gaitspan`` command: parse ``argv`` (default sys.argv[1:]), check, run; returns the exit code (0, 1 a
    run that failed, 2 bad input in one ``error:`` line, 130 interrupted). The library's messages print on stdout
    (`gaitspan.log.show_messages`)."""
    show_messages()
    try:
        cmd = parse(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)
    try:
        check_options(cmd)
        if int(os.environ.get("WORLD_SIZE", "1")) > 1:  # launched by torchrun: one process per rank
            from gaitspan.train.distributed import init_distributed

            init_distributed()
        return run_command(cmd)
    except GaitSpanError as err:  # bad input: one clear line, no traceback
        print(f"error: {one_line(str(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # what a run had saved stays saved (runners checkpoint on Ctrl-C)
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        if int(os.environ.get("WORLD_SIZE", "1")) > 1:
            # Under torchrun: a process group left to the interpreter's exit can abort it ("terminate called
            # without an active exception", SIGABRT after a finished run), so it is destroyed here.
            from gaitspan.train.distributed import shutdown

            shutdown()


if __name__ == "__main__":
    sys.exit(main())
