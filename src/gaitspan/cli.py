"""The ``gaitspan`` command: one entry point, subcommands over typed dataclass configs (tyro)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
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


def _train_seed():
    from gaitspan.train.seed_training import TrainSeed

    return TrainSeed


def _grow():
    from gaitspan.train.grow import Grow

    return Grow


def _evaluation() -> dict:
    from gaitspan import cli_eval

    return {"eval": cli_eval.Eval, "report": cli_eval.Report, "play": cli_eval.Play, "export": cli_eval.Export,
            "curve": cli_eval.Curve}


SUBCOMMANDS = {
    "assets": Assets,
    "robots": Robots,
    "train-seed": _train_seed(),
    "grow": _grow(),
    **_evaluation(),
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
