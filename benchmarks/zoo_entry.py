"""Make a zoo entry from a training run, for any robot: the policy, its ONNX, config, train.json, a 32-env eval
beside its seed, curves and (for a grown policy) its HTML report under zoo/reports/<entry without _cpu>/
(zoo/reports/g1_29dof_gaitspan/ for zoo/g1_29dof_gaitspan_cpu/).

    python benchmarks/zoo_entry.py grown RUN_DIR SNAPSHOT.pt [--out zoo/<robot>_gaitspan_cpu] [--no-report]
    python benchmarks/zoo_entry.py seed RUN_DIR [--out zoo/<robot>_seed_cpu]

GAITSPAN_ASSETS must point at the assets. Everything is read from RUN_DIR/config.json (robot, seed policy,
speed range), so the same command serves every embodiment. The eval uses 32 envs per speed and 20 s, with
randomisation on (with 8 envs one env is 12.5 % of a fall rate).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(*args: str) -> None:
    """Run one gaitspan command, echoing it; stop on failure. It runs under this interpreter (python -m gaitspan),
    so an un-activated venv's python works too."""
    print("+", " ".join(args), flush=True)
    command = [sys.executable, "-m", "gaitspan", *args[1:]] if args[0] == "gaitspan" else list(args)
    subprocess.run(command, check=True, cwd=ROOT)


def grow_env(config: dict) -> dict:
    """The run's env options (robot, max_speed, ...): config.json's grow.env, or grow itself for a run written
    before Grow had parts."""
    return config["grow"].get("env", config["grow"])


def seed_of(config: dict) -> str:
    """The seed the run grew from: its --seed-policy, else the robot's released seed."""
    grow = config["grow"]
    if grow.get("seed_policy"):
        return str(grow["seed_policy"])
    from gaitspan.train.grow import released_seed

    return str(released_seed(grow_env(config)["robot"]))


def machine() -> str:
    return f"{platform.machine()}, {os.cpu_count()} CPU cores, no GPU"


def grown_entry(run_dir: Path, snapshot: Path, out: Path | None, report: bool, threads: int) -> Path:
    import torch

    from gaitspan.safe_io import check_plain
    from gaitspan.train.snapshots import read_snapshot

    config = json.loads((run_dir / "config.json").read_text())
    grow, env = config["grow"], grow_env(config)
    robot, top = env["robot"], float(env["max_speed"])
    out = out or ROOT / "zoo" / f"{robot}_gaitspan_cpu"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    payload = read_snapshot(snapshot)
    train = payload.pop("train")
    check_plain(payload, "policy")
    torch.save(payload, out / "policy.pt")
    (out / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    info = {"wall_clock_s": round(train["wall_clock_s"], 1), "env_steps": train["env_steps"], "algo": train["algo"],
            "preset": grow["preset"], "seed": grow["seed"], "machine": machine(), "snapshot": snapshot.name,
            "run": run_dir.name, "command": config.get("command")}  # the options beyond the preset
    (out / "train.json").write_text(json.dumps(info, indent=2) + "\n")
    print(json.dumps(info))
    speeds = [s for s in (0.5, 1.0, 1.5, 2.0) if s < top] + [top, round(top + 0.3, 2)]  # the last one is OOD
    speeds = [f"{s:g}" for s in speeds]
    seed = seed_of(config)
    th = ["--threads", str(threads), "--torch-threads", "1", "--no-progress"]
    run("gaitspan", "export", "--policy", str(out / "policy.pt"), "--robot", robot, "--out", str(out / "policy.onnx"))
    run("gaitspan", "eval", "--robot", robot, "--policy", f"grown={out / 'policy.pt'}", f"seed={seed}",
        "--speeds", *speeds, "--envs", "32", "--seconds", "20", "--out", str(out / "eval"), "--overwrite", *th)
    curves(run_dir, out, ["episode/tracking_error_xy", "episode/episode_length_s", "rollout/episode_return",
                          "episode/rew_flight_time"])
    if report:
        run("gaitspan", "report", "--robot", robot, "--policy", f"gaitspan={out / 'policy.pt'}", "--speeds", *speeds,
            "--envs", "4", "--seconds", "20", "--ramp-to", f"{top + 0.3:g}", "--terrains", "flat", "rough:0.04",
            "friction:0.3", "push:0.6", "--sim2sim", "rl-ready", "official",
            "--out", str(ROOT / "zoo" / "reports" / out.name.removesuffix("_cpu")), "--overwrite", *th)
    return out


def seed_entry(run_dir: Path, out: Path | None, threads: int) -> Path:
    config = json.loads((run_dir / "config.json").read_text())
    robot = config["train_seed"]["robot"]
    out = out or ROOT / "zoo" / f"{robot}_seed_cpu"
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    for name in ("seed.pt", "seed.onnx", "config.json"):
        shutil.copy2(run_dir / name, out / name)
    import torch

    ckpt = torch.load(run_dir / "last.pt", map_location="cpu", weights_only=False)
    steps = int(ckpt["global_step"]) * int(config["train_seed"]["envs"])
    info = {"env_steps": steps, "algo": config["train_seed"]["algo"], "preset": config["train_seed"]["preset"],
            "seed": config["train_seed"]["seed"], "machine": machine(), "run": run_dir.name}
    info["wall_clock_s"] = round(float(ckpt["wall_seconds"]), 1)
    (out / "train.json").write_text(json.dumps(info, indent=2) + "\n")
    th = ["--threads", str(threads), "--torch-threads", "1", "--no-progress"]
    run("gaitspan", "eval", "--robot", robot, "--policy", f"seed_{robot}={out / 'seed.pt'}",
        "--speeds", "0", "0.5", "1.0", "--envs", "32", "--seconds", "20", "--out", str(out / "eval"), "--overwrite", *th)
    curves(run_dir, out, ["episode/tracking_error_xy", "episode/episode_length_s", "rollout/episode_return"])
    return out


def curves(run_dir: Path, out: Path, tags: list[str]) -> None:
    run("gaitspan", "curve", "--log-dir", str(run_dir), "--out", str(out / "curves"), "--tags", *tags)
    for pdf in (out / "curves").glob("*.pdf"):
        pdf.unlink()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="kind", required=True)
    grown = sub.add_parser("grown", help="a grown policy from one of the run's snapshots")
    grown.add_argument("run_dir", type=Path)
    grown.add_argument("snapshot", type=Path)
    grown.add_argument("--no-report", action="store_true", help="skip the HTML report (about 12 min on 2 cores)")
    seed = sub.add_parser("seed", help="a walking seed from a train-seed run")
    seed.add_argument("run_dir", type=Path)
    for p in (grown, seed):
        p.add_argument("--out", type=Path, default=None)
        p.add_argument("--threads", type=int, default=1, help="physics threads of the evals")
    args = parser.parse_args(argv)
    if args.kind == "grown":
        out = grown_entry(args.run_dir, args.snapshot, args.out, not args.no_report, args.threads)
    else:
        out = seed_entry(args.run_dir, args.out, args.threads)
    print(f"zoo entry: {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
