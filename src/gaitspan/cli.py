"""The ``gaitspan`` command: one entry point, subcommands over typed dataclass configs (tyro)."""

from __future__ import annotations

import dataclasses
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import tyro

from gaitspan.errors import GaitSpanError


@dataclass
class Assets:
    """Show where robot models and released seeds are found, or download what is missing."""

    action: tyro.conf.Positional[Literal["show", "download"]] = "show"
    base_url: str | None = None  # mirror serving the assets tree (default: the pinned upstream sources)

    def run(self) -> int:
        import os

        from gaitspan.assets import assets_main

        if self.base_url:
            os.environ["GAITSPAN_ASSETS_URL"] = self.base_url
        return assets_main(self.action)


@dataclass
class Robots:
    """Print the five embodiments: DoF, mass, foot bodies, source model."""

    def run(self) -> int:
        from gaitspan.robots.model import robots_table

        print(robots_table())
        return 0


@dataclass
class Eval:
    """Speed sweep of one or more policies (ONNX files or GaitSpan checkpoints) at constant forward commands."""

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
        from gaitspan.eval.sweep import SweepConfig, format_table, run_sweep, sweep_env, write_metrics
        from gaitspan.policies.loading import load_policy, parse_policy_args, policy_wave_scales

        cfg = SweepConfig(
            robot=self.robot, speeds=self.speeds, envs_per_speed=self.envs, seconds=self.seconds,
            warmup_s=self.warmup, randomization=self.randomization, terrain=self.terrain, nthread=self.threads,
            seed=self.seed,
        )
        envs: dict[tuple, object] = {}  # one env per observation variant (GaitSpan policies add a phase block)
        results = {}
        for name, path in parse_policy_args(self.policy):
            wave_scales = policy_wave_scales(path)
            if wave_scales not in envs:
                envs[wave_scales] = sweep_env(dataclasses.replace(cfg, extra_env={"wave_scales": wave_scales}))
            env = envs[wave_scales]
            policy = load_policy(path, env)
            print(f"evaluating {name} ({path}) on {self.robot}: speeds {list(self.speeds)}, {self.envs} envs each")
            results[name] = run_sweep(policy, cfg, env=env)["metrics"]
        command = "gaitspan " + shlex.join(sys.argv[1:])
        path = write_metrics(self.out, results, cfg, command)
        print(format_table(results))
        print(f"wrote {path}")
        return 0


def _train_seed():
    from gaitspan.train.seed_training import TrainSeed

    return TrainSeed


def _grow():
    from gaitspan.train.grow import Grow

    return Grow


SUBCOMMANDS = {
    "assets": Assets,
    "robots": Robots,
    "eval": Eval,
    "train-seed": _train_seed(),
    "grow": _grow(),
}


def main(argv: list[str] | None = None) -> int:
    cmd = tyro.extras.subcommand_cli_from_dict(
        {name: cls for name, cls in SUBCOMMANDS.items()}, args=argv, prog="gaitspan",
        description="GaitSpan: grow a frozen walking seed into jogging and running.",
    )
    import os

    if int(os.environ.get("WORLD_SIZE", "1")) > 1:  # launched by torchrun: one process per rank
        from gaitspan.train.distributed import init_distributed

        init_distributed()
    try:
        return int(cmd.run() or 0)
    except GaitSpanError as err:  # bad input: one clear line, no traceback
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
