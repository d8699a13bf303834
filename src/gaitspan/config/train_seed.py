"""`gaitspan train-seed`'s options, importable without torch (the work is `gaitspan.train.seed_training.train_seed`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from gaitspan.config.robots import RobotName

# The walking objective's action-rate row charges i.i.d. exploration noise |w| * 2 * sum_j sigma_j^2 per second.
# At PPO's grow default (log sigma/s = -2) that is 1.6-2.2 /s on K1, so a robot that stands still under a walking
# command earns <= 0 per second (-0.5 /s at the first iteration) and falling costs PPO nothing; the seed learned
# to stand at command 0 and fell within 0.8 s of any other (notes/probes/k1_reward_rates.py). Half the sigma,
# a quarter of that cost: +1.8 /s.
SEED_PPO_INIT_NOISE_LOG_STD = -2.7
DEFAULT_ENVS = {"fastsac": 128, "ppo": 256}


@dataclass
class TrainSeed:
    """Train a walking seed (the standard walking objective, commands in [-1, 1], randomisation on)."""

    robot: RobotName = "g1_23dof"
    """Robot to train."""
    preset: Literal["cpu", "paper"] = "cpu"
    """Learner hyper-parameters: cpu (sized for a few CPU cores) or paper (the paper's, for a GPU)."""
    algo: Literal["fastsac", "ppo"] = "fastsac"
    """Learner: FastSAC (off-policy, the released seeds' learner) or PPO (rsl_rl's defaults, cpu-sized networks, the
    smaller initial noise of --ppo-init-noise-log-std).
    Both export the same seed interface."""
    seconds: float | None = 600.0
    """Wall-clock budget [s] of the run, resumes included (None: no time limit)."""
    steps: int | None = None
    """Budget in vectorised env steps, resumes included (None: no step limit)."""
    envs: int | None = None
    """Parallel envs (default: fastsac 128, ppo 256)."""
    backend: Literal["cpu", "warp"] = "cpu"
    """Physics backend (warp: MuJoCo Warp, needs the gpu extra)."""
    device: str | None = None
    """Warp backend's device: cuda / cuda:N / cpu (default: this rank's GPU, else the CPU)."""
    threads: int = 0
    """Physics threads (0: all cores). On a small shared CPU use 1, with --torch-threads 1."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default). Oversubscribed threads slowed updates ~20x on 2 cores."""
    seed: int = 0
    """RNG seed of the envs, networks and replay sampling."""
    randomization: bool = True
    """Domain randomisation (masses, friction, gains, delays, pushes)."""
    ppo_init_noise_log_std: float = SEED_PPO_INIT_NOISE_LOG_STD
    """PPO only: log(sigma / s) of the initial exploration noise, s the half-width of each joint's action box
    (up to 4 raw units = 1 rad). -2.7 is sigma = 0.067 s; grow's -2 (0.135 s) costs a standing K1 1.6-2.2
    reward/s in the action-rate row under a walking command, more than alive and tracking pay it (issue #21)."""
    terrain: Literal["flat", "rough"] = "flat"
    """Training ground."""
    progress: bool = True
    """Progress bar."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint."""
    overwrite: bool = False
    """Delete the run already in --out and start a new one (without it, an existing run is refused)."""
    checkpoint_minutes: float = 5.0
    """Minutes between checkpoints (written atomically)."""
    out: Path = Path("runs/seed")
    """Run folder: TensorBoard logs, checkpoints, config.json, seed.pt and seed.onnx."""

    def resolved(self) -> TrainSeed:
        """This config with --envs filled in from the learner's default (`DEFAULT_ENVS`) where none is given."""
        return self if self.envs is not None else dataclasses.replace(self, envs=DEFAULT_ENVS[self.algo])
