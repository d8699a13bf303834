"""What `gaitspan grow` prints about its policy files: the speed each snapshot reaches while it trains
(`snapshot_probe`), and the closing summary, the grown policy against its seed on one quick sweep and what to run
next (`grow_summary`). Training imports no evaluation; the command hands these to the run
(`gaitspan.commands.grow.grow`)."""

from __future__ import annotations

import shlex
from pathlib import Path

from gaitspan.config.eval import SweepConfig
from gaitspan.config.grow import Grow, running_target


def grow_summary(
    robot: str, grown_policy_path: str | Path, seed_policy_path: str | Path,
    speeds: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0), envs: int = 4, seconds: float = 10.0, threads: int = 1,
) -> str:
    """Evaluate the grown policy and its seed on the same sweep and return a short table of the forward speed
    each reaches per commanded speed, then the commands to run next. Each policy gets a fresh env from the same
    seed, so both meet the same randomised robots and pushes."""
    from gaitspan.eval.sweep import run_sweep, sweep_env
    from gaitspan.policies.loading import load_policy

    grown, seed = Path(grown_policy_path), Path(seed_policy_path)
    cfg = SweepConfig(robot=robot, speeds=tuple(speeds), envs_per_speed=envs, seconds=seconds,
                      warmup_s=min(5.0, seconds / 2), nthread=threads)
    metrics = {}
    for name, path in (("grown", grown), ("seed", seed)):
        env = sweep_env(cfg)
        metrics[name] = run_sweep(load_policy(path, env), cfg, env=env, progress=False)["metrics"]
    return format_summary(robot, grown, seed, cfg, metrics)


def format_summary(robot: str, grown: Path, seed: Path, cfg: SweepConfig, metrics: dict[str, dict[float, dict]]) -> str:
    def cell(m: dict, key: str, fmt: str) -> str:
        value = m.get(key)
        return "-" if value is None or value != value else format(value, fmt)  # NaN: every env fell

    lines = [
        f"speed reached, grown vs seed (mean forward speed [m/s] after {cfg.warmup_s:g} s; {cfg.envs_per_speed} envs x "
        f"{cfg.seconds:g} s per speed, randomisation {'on' if cfg.randomization else 'off'}):",
        f"  {'cmd':>5}  {'grown':>6}  {'seed':>6}  {'grown falls':>11}  {'seed falls':>10}",
    ]
    for speed in cfg.speeds:
        g, s = metrics["grown"][float(speed)], metrics["seed"][float(speed)]
        lines.append(f"  {speed:>5.2f}  {cell(g, 'mean_forward_velocity', '6.3f')}  "
                     f"{cell(s, 'mean_forward_velocity', '6.3f')}  {cell(g, 'fall_rate', '11.2f')}  "
                     f"{cell(s, 'fall_rate', '10.2f')}")
    if not grew(metrics, cfg.speeds):
        lines.append("no visible growth yet: above 1 m/s the grown policy is not faster than its seed without "
                     "falling more. On a 2-core CPU it passes the seed after ~20 min of training and runs (2 m/s) after "
                     "~2 h (zoo/learning_speed); continue this run with --resume --seconds N.")
    speeds = " ".join(f"{v:g}" for v in cfg.speeds)
    q = shlex.quote
    report = f"gaitspan report --robot {robot} --policy grown={q(str(grown))}"
    lines += [
        f"policy: {grown}",
        "next:",
        f"  {report} --quick --out {q(str(grown.parent / 'report-quick'))}   # {report_minutes(True)}",
        f"  {report} --out {q(str(grown.parent / 'report'))}   # the full report, {report_minutes(False)}",
        f"  gaitspan eval --robot {robot} --policy grown={q(str(grown))} seed={q(str(seed))} --speeds {speeds} "
        f"--envs 8 --seconds 20",
    ]
    return "\n".join(lines)


def report_minutes(quick: bool) -> str:
    """'about 50 s' / 'about 12 min': what `gaitspan report` of the grown policy and its seed costs on 2 cores."""
    from gaitspan.config.eval import ReportConfig
    from gaitspan.eval.plan import REPORT_SIM_RATE, duration_words, report_env_seconds

    cfg = ReportConfig(quick=quick).profiled()
    return duration_words(report_env_seconds(cfg, policies=2) / REPORT_SIM_RATE)


def grew(metrics: dict[str, dict[float, dict]], speeds) -> bool:
    """Whether the grown policy beats its seed somewhere above 1 m/s: faster, and falling no more often."""
    for speed in (float(v) for v in speeds if float(v) > 1.0):
        g, s = metrics["grown"][speed], metrics["seed"][speed]
        gv, sv = g.get("mean_forward_velocity"), s.get("mean_forward_velocity")
        if gv is None or sv is None or gv != gv or sv != sv:
            continue
        if gv > sv + 0.05 and g.get("fall_rate", 1.0) <= s.get("fall_rate", 0.0):
            return True
    return False


def snapshot_probe(cfg: Grow) -> SpeedProbe | None:
    """The probe a growth run prints at each snapshot (`train.grow.Snapshots`): the speed reached at the run's
    running target (`config.grow.running_target`, cmd 2.0 at the default --max-speed 2.2); None with
    --no-snapshot-probe."""
    return SpeedProbe(cfg.env.robot, running_target(cfg.env.max_speed)) if cfg.snapshot_probe else None


class SpeedProbe:
    """Forward speed and falls of a policy file at one commanded speed: 4 envs, 6 s, no randomisation (~1 s on
    one core). A glance for the progress line; the learning-speed yardstick is the measurement."""

    def __init__(self, robot: str, speed: float):
        self.cfg = SweepConfig(robot=robot, speeds=(speed,), envs_per_speed=4, seconds=6.0, warmup_s=2.0,
                               randomization=False, nthread=1)
        self.env = None

    def __call__(self, path: Path) -> str:
        from gaitspan.eval.sweep import run_sweep, sweep_env
        from gaitspan.policies.loading import load_policy

        self.env = self.env or sweep_env(self.cfg)
        policy = load_policy(path, self.env)
        (speed, m), = run_sweep(policy, self.cfg, self.env, progress=False)["metrics"].items()
        return f"{m['mean_forward_velocity']:.2f} m/s at cmd {speed:g} ({m['fall_rate']:.0%} falls, 4 envs, 6 s)"
