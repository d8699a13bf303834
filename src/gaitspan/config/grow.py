"""`gaitspan grow`'s config: light (no torch, no MuJoCo), so the CLI parses and prints help fast.

Fields whose default is None are set by the preset (`PRESETS`); a value given on the command line wins.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gaitspan.config.rewards import AnchorConfig
from gaitspan.config.robots import RobotName

Variant = Literal["gaitspan", "vanilla", "single_scale_16", "global", "hard_partition", "hardcoded_phase_scaling"]

# What each preset sets. paper: the paper's training setup (Appendix, General Training Setup), meant for a GPU.
# cpu: a 2-core machine; every value here that differs from paper is a CPU-stability or CPU-speed choice.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": dict(algo="fastsac", envs=4096, actor_lr=3e-4, critic_lr=3e-4, alpha_lr=3e-4, actor_warmup_updates=0,
                  residual_range=None, residual_range_run=None, residual_log_std_init=None,
                  tracking_sigma_speed_ref=0.0, feet_phase="always", ppo_symmetry="off"),
    "cpu": dict(algo="ppo", envs=256, actor_lr=1e-4, critic_lr=3e-4, alpha_lr=3e-4, actor_warmup_updates=300,
                residual_range=0.5, residual_range_run=1.5, residual_log_std_init=-4.0,
                tracking_sigma_speed_ref=1.0, feet_phase="walking", ppo_symmetry="off"),
}


def preset_help(name: str) -> str:
    """'cpu: X, paper: Y' as each field's help spells it (tests/policies/test_composition.py checks they agree)."""
    return ", ".join(f"{preset}: {values[name]}" for preset, values in PRESETS.items())


@dataclass
class Grow:
    """Grow a walking seed into one policy spanning walking, jogging and running."""

    robot: RobotName = "g1_29dof"
    """Embodiment."""
    seed_policy: Path | None = None
    """Seed policy (.onnx or a project seed .pt); default: the robot's released Holosoma seed."""
    seed: int = 0
    """RNG seed of the env and the learner (fixes a CPU run)."""
    preset: Literal["cpu", "paper"] = "cpu"
    """Learner and growth settings; the fields marked (cpu: ..., paper: ...) take the preset's value unless given."""
    algo: Literal["fastsac", "ppo"] | None = None
    """Learner: FastSAC (the paper's) or PPO on the same composed actor; PPO grows fastest on a 2-core CPU
    (benchmarks/learning_speed.py) (paper: fastsac, cpu: ppo)."""
    seconds: float | None = 300.0
    """Wall-clock budget of the run, resumes included."""
    steps: int | None = None
    """Step budget of the run (vectorised env steps), resumes included."""
    envs: int | None = None
    """Parallel envs (paper: 4096, cpu: 256)."""
    backend: Literal["cpu", "warp"] = "cpu"
    """Physics: mujoco.batch on the CPU, or MuJoCo Warp (GPU)."""
    device: str | None = None
    """Warp backend: cuda / cuda:N / cpu (default: this rank's GPU, else the CPU)."""
    threads: int = 0
    """Physics threads (0: all cores). On a 2-core machine next to other work: 1."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default). On a 2-core machine next to other work: 1."""
    max_speed: float = 2.2
    """Top commanded forward speed (m/s): the command range and the memory's speed range [0, max_speed]."""
    terrain: Literal["flat", "mixed"] = "flat"
    """Training ground: flat, or flat plus mildly uneven patches (the paper trains on both)."""
    variant: Variant = "gaitspan"
    """Composition: gaitspan (full memory), vanilla (seed + residual), single_scale_16, global, hard_partition,
    hardcoded_phase_scaling (fixed speed schedule of the phase scale, no memory)."""
    ablation: Literal["full", "gaitwave_only", "hslip_only"] = "full"
    """Objective parts: full; gaitwave_only (no H-SLIP); hslip_only (H-SLIP on the vanilla architecture)."""
    composition: Literal["additive", "normalised"] = "additive"
    """Wave composition: additive (seed + signed coefficients, starts as the seed) or normalised (convex blend)."""
    retrieval: Literal["linear", "softmax", "hard"] = "linear"
    """Within-resolution retrieval: the paper's linear two-neighbour blend, the older softmax, or hard bins."""
    resolution_weights: Literal["head", "constant"] = "head"
    """Across resolutions: a command/state-conditioned softmax head (tau 0.08), or constant learned weights."""
    hslip_levels: tuple[Literal["global", "upper", "lower"], ...] = ("global", "upper", "lower")
    """H-SLIP virtual-leg levels (slip1: global; slip2: upper lower; slip3: all)."""
    anchor: AnchorConfig = field(default_factory=AnchorConfig)
    """Self-anchored terms; set a weight to 0 to switch a term off."""
    actor_lr: float | None = None
    """FastSAC actor learning rate (paper: 0.0003, cpu: 0.0001)."""
    critic_lr: float | None = None
    """FastSAC critic learning rate (paper: 0.0003, cpu: 0.0003)."""
    alpha_lr: float | None = None
    """FastSAC entropy-temperature learning rate (paper: 0.0003, cpu: 0.0003)."""
    batch_size: int | None = None
    """FastSAC transitions per gradient step before mirroring (None: the learner preset's: cpu 1024, paper 8192)."""
    updates_per_step: int | None = None
    """FastSAC critic steps per vectorised env step (None: the learner preset's: cpu 2, paper 8)."""
    ppo_noise: Literal["bound", "absolute"] = "bound"
    """PPO exploration noise: relative to the residual's bound (grows with speed) or in absolute raw units."""
    ppo_noise_log_std: float | None = None
    """PPO initial log of the noise std (None: -2.0, i.e. 0.135 x the bound or raw units)."""
    ppo_desired_kl: float | None = None
    """PPO target KL of the adaptive learning rate (None: rsl_rl's 0.01). The policy's drift away from the seed
    is bounded by it: measured on 2 cores, the lr sits at 1-2e-5 with KL 0.013 and the residual grows linearly."""
    ppo_symmetry: Literal["off", "augment", "loss", "both"] | None = None
    """PPO left/right symmetry (rsl_rl's extension): augment trains on every mini-batch's mirror image too, loss
    adds ||mu(mirror(s)) - mirror(mu(s))||^2 (weight 1), both does both (paper: off, cpu: off)."""
    actor_warmup_updates: int | None = None
    """FastSAC critic-only updates before the actor moves (paper: 0, cpu: 300)."""
    residual_range: float | None = None
    """|a_res| bound while walking, raw action units, None = the action box. PPO's noise scales with it, so a
    tight bound lets walking rows use up the KL budget: 0.1 ran at 2 m/s without flight in 2.5 h, 0.5 flew
    at 1.84 h (benchmarks/learning_speed.py) (paper: None, cpu: 0.5)."""
    residual_range_run: float | None = None
    """|a_res| bound at running speed, reached through g_dyn (paper: None, cpu: 1.5)."""
    residual_log_std_init: float | None = None
    """FastSAC: initial log-std of the residual, None = mid-range (paper: None, cpu: -4.0)."""
    tracking_sigma_speed_ref: float | None = None
    """Relative velocity tracking: sigma x max(1, |v_cmd| / ref)^2 above ref m/s; 0 = the table's constant sigma
    (paper: 0.0, cpu: 1.0)."""
    feet_phase: Literal["always", "walking"] | None = None
    """Feet-phase term: always (the table) or faded out with g_dyn, so its 1 Hz swing template does not fight
    flight and a faster cadence (paper: always, cpu: walking)."""
    randomization: bool = True
    """Domain randomisation (the paper's table)."""
    resume: bool = False
    """Continue the run in --out from its last checkpoint (buffer, curves, curriculum and RNG included)."""
    overwrite: bool = False
    """Delete the run already in --out and start a new one (without it, an existing run is refused)."""
    checkpoint_minutes: float = 5.0
    """Minutes between checkpoints."""
    snapshot_minutes: float = 5.0
    """Minutes between policy snapshots under OUT/snapshots (for benchmarks/learning_speed.py; 0: none)."""
    progress: bool = True
    """Progress bar."""
    snapshot_probe: bool = True
    """At each snapshot, print the speed the policy reaches at cmd 2.0 (4 envs, 6 s, ~1 s)."""
    summary: bool = True
    """At the end, evaluate grown vs seed at 0.5 / 1.0 / 1.5 / 2.0 m/s and print the table."""
    out: Path = Path("runs/grow")
    """Run folder: checkpoints, TensorBoard logs, config.json, policy.pt."""

    def resolved(self) -> Grow:
        """This config with the preset's values filled into the fields left at None."""
        values = {k: v for k, v in PRESETS[self.preset].items() if getattr(self, k) is None}
        return dataclasses.replace(self, **values)

    def run(self) -> int:
        from gaitspan.train.grow import run_grow

        return run_grow(self.resolved())
