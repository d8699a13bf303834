"""The commands around the policies: assets (where robot models and seeds are, download), robots (the
embodiments) and export (a policy as one ONNX graph); each a light dataclass whose ``run()`` imports what it runs."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from tyro.conf import Positional

from gaitspan.config.robots import RobotName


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
        print()
        print(robot_settings_table())
        return 0


def robot_settings_table() -> str:
    """The paper's per-robot settings (h*, d*, training iterations) with the cpu preset's budget, the zoo's grown
    policy for the robot (its folder, the first if several) and the walking seed each robot grows from, one row per
    robot."""
    from gaitspan.assets import released_seed_asset, zoo_grown, zoo_seeds
    from gaitspan.config.grow import PAPER_ITERATIONS, cpu_seconds
    from gaitspan.robots.configs import ROBOTS

    grown = {name: zoo_grown(name) for name in ROBOTS}
    width = max([len("zoo grown policy"), *(len(str(g[0].parent)) for g in grown.values() if g)])
    head = (f"{'robot':<10} {'h* m':>5} {'d* m':>5} {'paper iters':>11} {'cpu budget':>10}  "
            f"{'zoo grown policy':<{width}}  walking seed")
    lines = ["per-robot settings (paper appendix, Robot-specific configurations):", head, "-" * len(head)]
    for name, spec in ROBOTS.items():
        if released_seed_asset(name):
            seed = "released (Holosoma FastSAC)"
        else:
            zoo = zoo_seeds(name)
            seed = f"{zoo[0]} (project)" if zoo else "none: gaitspan train-seed, or --seed-policy"
        iters = PAPER_ITERATIONS[name.split("_")[0]]
        policy = str(grown[name][0].parent) if grown[name] else "-"
        lines.append(f"{name:<10} {spec.base_height_target:>5.2f} {spec.close_feet_threshold:>5.2f} "
                     f"{iters // 1000:>10}K {cpu_seconds(name) / 3600:>9.0f} h  {policy:<{width}}  {seed}")
    return "\n".join(lines)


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
