"""Training throughput: env steps/s, updates/s and where the wall-clock goes (env / act / update / other).

    python benchmarks/train_throughput.py --env toy --preset cpu --num-envs 64 --steps 200
    python benchmarks/train_throughput.py --env g1_23dof --preset cpu --num-envs 128 --steps 60 --threads 1
    python benchmarks/train_throughput.py --env toy --preset paper --num-envs 4096 --device cuda

Uses the runner's own timers (CUDA: synchronised around each phase so the shares are exact).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch

from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.log import show_messages
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.runner_base import RunConfig

REPO_ROOT = Path(__file__).resolve().parents[1]


def make_env(name: str, num_envs: int, device: str):
    if name == "toy":
        sys.path.insert(0, str(REPO_ROOT / "tests"))  # the toy env lives with the tests
        from toy_envs import PointMassReach

        return PointMassReach(num_envs, device=device)
    from gaitspan.robots import ROBOTS

    if name in ROBOTS:  # the seed-training env of that robot: walking objective, randomisation on
        from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
        from gaitspan.rewards.task import TaskRewardConfig

        backend = "cpu" if device == "cpu" else "warp"
        return LocomotionEnv(EnvConfig(robot=name, num_envs=num_envs, backend=backend,
                                       device=None if device == "cpu" else device, rewards=TaskRewardConfig.walking()))
    raise SystemExit(f"unknown env {name!r} (available: toy, {', '.join(ROBOTS)})")


def main() -> None:
    show_messages()  # the runner's lines, as `gaitspan` prints them
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="toy")
    parser.add_argument("--preset", default="cpu", choices=["cpu", "paper"])
    parser.add_argument("--num-envs", type=int, default=64)
    parser.add_argument("--steps", type=int, default=200, help="vectorised env steps to time")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (CPU)")
    parser.add_argument("--compile", action="store_true")
    parser.add_argument("--no-symmetry", action="store_true")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)

    cfg = fastsac_preset(args.preset)
    cfg.compile = args.compile
    cfg.use_symmetry = not args.no_symmetry
    env = make_env(args.env, args.num_envs, args.device)
    with tempfile.TemporaryDirectory() as log_dir:
        runner = OffPolicyRunner(env, cfg, RunConfig(steps=args.steps, progress_bar=False, sync_timers=True), log_dir)
        start = time.perf_counter()
        runner.learn()
        wall = time.perf_counter() - start
    loop = runner.timers["loop"]
    print(f"env={args.env} preset={args.preset} device={args.device} num_envs={args.num_envs} "
          f"steps={args.steps} threads={torch.get_num_threads()} symmetry={cfg.use_symmetry}")
    print(f"env steps/s   {args.steps * args.num_envs / loop:10.1f}   (transitions collected per second)")
    print(f"updates/s     {runner.num_updates / loop:10.1f}   (critic gradient steps, batch {cfg.batch_size}"
          f"{' x2 mirrored' if runner.agent.symmetry else ''})")
    print(f"loop {loop:.2f}s of {wall:.2f}s wall (rest: setup, reset, final checkpoint)")
    labels = {"env": "physics + env", "act": "inference", "update": "learning", "other": "other"}
    for name, share in runner.timer_shares().items():
        print(f"  {labels.get(name, name):14s} {100 * share:5.1f}%  {runner.timers[name]:8.3f}s")


if __name__ == "__main__":
    main()
