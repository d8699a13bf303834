"""The evaluation commands: eval, report, play and curve, each a light dataclass (its flags, its help) whose
``run()`` imports what it runs (`gaitspan.eval`); and where eval and report put their results (`results_path`)."""

from __future__ import annotations

import dataclasses
import datetime
import os
import shlex
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated

import tyro
from tyro.conf import OmitArgPrefixes

from gaitspan.config.eval import ReportConfig, SimVariantName, SweepConfig
from gaitspan.config.robots import RobotName
from gaitspan.errors import UsageError


def command_line() -> str:
    """This process's command line, as a results folder records it."""
    return "gaitspan " + shlex.join(sys.argv[1:])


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
            run_eval(policies, self.sweep, out, command_line(), sim2sim=self.sim2sim, terrains=self.terrains,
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
            page = write_report(policies, cfg, out, command_line(), keep_pdf=self.keep_pdf,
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
