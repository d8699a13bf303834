"""Evaluation subcommands of ``gaitspan``: ``eval`` (speed sweeps, with ``--sim2sim`` / ``--terrains`` /
``--ramp``), ``report``, ``play`` and ``export``."""

from __future__ import annotations

import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

# Literal copies of eval.sim2sim.DEFAULT_VARIANTS / eval.terrain.DEFAULT_TERRAINS, so parsing the command
# line imports no simulator (tests/test_report.py checks they agree).
DEFAULT_VARIANTS = ("rl-ready", "official", "official-cg-elliptic")
DEFAULT_TERRAINS = ("flat", "rough:0.02", "rough:0.04", "rough:0.06", "slope:5", "slope:10", "friction:0.3", "push:0.6")


def _command_line() -> str:
    return "gaitspan " + shlex.join(sys.argv[1:])


@dataclass
class Sweep:
    """The plain speed sweep (the base of `gaitspan eval`)."""

    policy: tuple[str, ...]  # PATH or NAME=PATH, several for a side-by-side sweep
    robot: str = "g1_29dof"
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
    envs: int = 8  # envs per speed
    seconds: float = 20.0
    warmup: float = 5.0  # s skipped before metrics
    randomization: bool = True
    terrain: Literal["flat", "rough"] = "flat"
    threads: int = 0
    seed: int = 0
    out: Path = Path("out/eval")

    def run(self) -> int:
        from gaitspan.eval.sweep import (
            SweepConfig,
            format_table,
            run_sweep,
            sweep_env,
            write_metrics,
        )
        from gaitspan.policies.loading import load_policy, parse_policy_args

        cfg = SweepConfig(
            robot=self.robot, speeds=self.speeds, envs_per_speed=self.envs, seconds=self.seconds,
            warmup_s=self.warmup, randomization=self.randomization, terrain=self.terrain, nthread=self.threads,
            seed=self.seed,
        )
        env = sweep_env(cfg)
        results = {}
        for name, path in parse_policy_args(self.policy):
            policy = load_policy(path, env)
            print(f"evaluating {name} ({path}) on {self.robot}: speeds {list(self.speeds)}, {self.envs} envs each")
            results[name] = run_sweep(policy, cfg, env=env)["metrics"]
        command = "gaitspan " + shlex.join(sys.argv[1:])
        path = write_metrics(self.out, results, cfg, command)
        print(format_table(results))
        print(f"wrote {path}")
        return 0


@dataclass
class Eval(Sweep):
    """Speed sweep of one or more policies; optionally also on other simulations, other terrains, and a speed ramp."""

    sim2sim: bool = False  # also run the sweep on the sims in --sim-variants, side by side with the RL-ready one
    sim_variants: tuple[str, ...] = DEFAULT_VARIANTS  # see gaitspan.eval.sim2sim.VARIANTS
    terrains: bool = False  # also run the sweep on the eval terrains in --terrain-set (fall rate, tracking error)
    terrain_set: tuple[str, ...] = DEFAULT_TERRAINS  # KIND:VALUE, e.g. rough:0.04 slope:5 friction:0.3 push:0.6
    ramp: bool = False  # also a 0 -> --ramp-to m/s ramp (foot trajectories, contacts) per policy
    ramp_to: float = 2.5

    def run(self) -> int:
        code = super().run()  # the flat sweep: metrics.json / metrics.csv, and the baseline of the extras
        if code or not (self.sim2sim or self.terrains or self.ramp):
            return code
        import json

        from gaitspan.eval import figures
        from gaitspan.eval.ramp import RampConfig, ramp_band_metrics, run_ramp
        from gaitspan.eval.sim2sim import format_side_by_side, get_variant, run_sim2sim
        from gaitspan.eval.sweep import SweepConfig, sweep_env
        from gaitspan.eval.terrain import (
            format_terrain_table,
            parse_terrain,
            run_terrain_table,
        )
        from gaitspan.policies.loading import load_policy, parse_policy_args

        for v in self.sim_variants if self.sim2sim else ():
            get_variant(v)  # fail before any rollout
        terrains = tuple(parse_terrain(t) for t in self.terrain_set) if self.terrains else ()
        cfg = SweepConfig(
            robot=self.robot, speeds=self.speeds, envs_per_speed=self.envs, seconds=self.seconds,
            warmup_s=self.warmup, randomization=self.randomization, terrain=self.terrain, nthread=self.threads,
            seed=self.seed,
        )
        baseline = json.loads((self.out / "metrics.json").read_text())["policies"]
        env = sweep_env(cfg)
        extras: dict = {}
        for name, path in parse_policy_args(self.policy):
            policy = load_policy(path, env)
            base = {float(s): m for s, m in baseline[name].items()}  # this sweep = the RL-ready sim on --terrain
            flat = base if self.terrain == "flat" else None
            extras[name] = {}
            if self.sim2sim:
                table = run_sim2sim(policy, cfg, self.sim_variants, baseline=base)
                print(f"\nsim-to-sim, {name}:\n{format_side_by_side(table)}")
                extras[name]["sim2sim"] = table
            if terrains:
                table = run_terrain_table(policy, cfg, terrains, baseline=flat)
                print(f"\nterrains, {name} (fall rate, tracking error [m/s]):\n{format_terrain_table(table)}")
                extras[name]["terrain"] = table
            if self.ramp:
                ramp = run_ramp(policy, RampConfig(robot=self.robot, end_speed=self.ramp_to, seconds=self.seconds,
                                                   nthread=self.threads, seed=self.seed))
                stem = self.out / f"ramp_{name}"
                figures.plot_foot_trajectories(ramp.rollout.foot_pos[:, 0], ramp.speed, f"{stem}_feet")
                figures.plot_contact_timeline(ramp.rollout.contact[:, 0], ramp.dt, f"{stem}_contacts")
                extras[name]["ramp_bands"] = {"ramp": ramp_band_metrics(ramp)}
                print(f"wrote {stem}_feet.png, {stem}_contacts.png")
        payload = {n: {k: {a: {f"{s:g}": m for s, m in b.items()} for a, b in t.items()} for k, t in e.items()}
                   for n, e in extras.items()}
        path = self.out / "extras.json"
        path.write_text(json.dumps({"command": _command_line(), "policies": payload}, indent=2))
        print(f"wrote {path}")
        return 0


@dataclass
class Report:
    """Sweep (in-distribution and OOD speeds), speed ramp and terrain table of policies, as one offline HTML page."""

    policy: tuple[str, ...]  # PATH or NAME=PATH, several for a side-by-side report
    robot: str = "g1_29dof"
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0, 2.2, 2.5)
    envs: int = 4  # envs per speed
    seconds: float = 20.0
    warmup: float = 5.0
    randomization: bool = True
    ramp_to: float = 2.5
    ramp_seconds: float = 20.0
    terrains: tuple[str, ...] = DEFAULT_TERRAINS  # pass --terrains with nothing after it to skip the table
    terrain_speeds: tuple[float, ...] = (0.5, 1.0)
    sim2sim: tuple[str, ...] = ()  # e.g. --sim2sim rl-ready official
    threads: int = 0
    seed: int = 0
    keep_pdf: bool = False  # also keep each figure's PDF next to its PNG
    progress: bool = True  # progress bars
    out: Path = Path("out/report")

    def run(self) -> int:
        from gaitspan.eval.report import ReportConfig, write_report
        from gaitspan.eval.sim2sim import get_variant
        from gaitspan.eval.terrain import parse_terrain
        from gaitspan.policies.loading import parse_policy_args

        for t in self.terrains:
            parse_terrain(t)
        for v in self.sim2sim:
            get_variant(v)
        cfg = ReportConfig(
            robot=self.robot, speeds=self.speeds, envs_per_speed=self.envs, seconds=self.seconds, warmup_s=self.warmup,
            randomization=self.randomization, ramp_to=self.ramp_to, ramp_seconds=self.ramp_seconds,
            terrains=self.terrains, terrain_speeds=self.terrain_speeds, sim2sim=self.sim2sim, nthread=self.threads,
            seed=self.seed,
        )
        page = write_report(parse_policy_args(self.policy), cfg, self.out, _command_line(), keep_pdf=self.keep_pdf,
                            progress=self.progress)
        print(f"wrote {page}")
        return 0


@dataclass
class Play:
    """Render one env under a speed ramp to an mp4 (offscreen, CPU: EGL or OSMesa)."""

    policy: str  # ONNX seed or GaitSpan checkpoint
    robot: str = "g1_29dof"
    speed_ramp: str = "0:2.5"  # START:END in m/s over --seconds (or one number: constant command)
    seconds: float = 10.0
    terrain: str = "flat"  # any eval terrain, e.g. rough:0.04, slope:5
    randomization: bool = False
    width: int = 640
    height: int = 480
    fps: int = 25
    threads: int = 1
    seed: int = 0
    out: Path = Path("run.mp4")

    def run(self) -> int:
        from gaitspan.eval.ramp import RampConfig, parse_ramp
        from gaitspan.eval.terrain import parse_terrain
        from gaitspan.eval.video import VideoConfig, record_ramp, write_mp4
        from gaitspan.policies.loading import load_policy, parse_policy_args

        start, end = parse_ramp(self.speed_ramp)
        terrain = parse_terrain(self.terrain)
        (_, path), = parse_policy_args([self.policy])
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
    """Export a policy (released/project seed or grown GaitSpan policy) to one ONNX graph with metadata."""

    policy: Path
    robot: str = "g1_29dof"
    out: Path = Path("policy.onnx")

    def run(self) -> int:
        from gaitspan.policies.export import export_policy

        path = export_policy(self.policy, self.robot, self.out)
        print(f"wrote {path}")
        return 0


@dataclass
class Curve:
    """Learning curves of a training run from its TensorBoard logs (against wall-clock), as PNG/PDF + CSV."""

    log_dir: Path  # the training run's folder (its TensorBoard event files)
    tags: tuple[str, ...] = ("episode/tracking_error_xy", "episode/episode_length_s", "rollout/episode_return")
    out: Path | None = None  # default: <log_dir>/curves

    def run(self) -> int:
        import csv
        import glob

        from tensorboard.backend.event_processing.event_accumulator import (
            EventAccumulator,
        )

        from gaitspan.eval.figures import plot_learning_curve

        out = self.out or self.log_dir / "curves"
        out.mkdir(parents=True, exist_ok=True)
        series: dict[str, list[tuple[float, int, float]]] = {t: [] for t in self.tags}
        files = sorted(glob.glob(str(self.log_dir / "events.out.tfevents.*")))
        if not files:
            print(f"error: no TensorBoard event files in {self.log_dir}", file=sys.stderr)
            return 2
        for f in files:  # a resumed run writes one file per call; the x axis includes pauses between calls
            acc = EventAccumulator(f)
            acc.Reload()
            for tag in self.tags:
                if tag in acc.Tags()["scalars"]:
                    series[tag] += [(e.wall_time, e.step, e.value) for e in acc.Scalars(tag)]
        start = min((v[0][0] for v in series.values() if v), default=0.0)
        with open(out / "curves.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["tag", "wall_s", "step", "value"])
            for tag, values in series.items():
                for wall, step, value in values:
                    writer.writerow([tag, f"{wall - start:.1f}", step, value])
        for tag, values in series.items():
            if values:
                x = [(w - start) / 60 for w, _, _ in values]
                plot_learning_curve(x, [v for _, _, v in values], "wall-clock (min)", tag, out / tag.replace("/", "_"))
                print(f"{tag}: {len(values)} points, last {values[-1][2]:.3f} at step {values[-1][1]}")
        print(f"wrote {out}")
        return 0
