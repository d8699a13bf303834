"""`gaitspan grow`'s config: light (no torch, no MuJoCo), so the CLI parses and prints help fast.

Fields whose default is None are set by the preset (`PRESETS`); a value given on the command line wins. The budget
too: with neither --seconds nor --steps, the preset's (`preset_budget`: cpu 300 s, paper the paper's per-robot
iterations as env steps).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from gaitspan.config.rewards import AnchorConfig
from gaitspan.config.robots import RobotName

Variant = Literal["gaitspan", "vanilla", "single_scale_16", "global", "hard_partition", "hardcoded_phase_scaling"]

# What each preset sets. paper: the paper's training setup (Appendix, General Training Setup), meant for a GPU:
# the warp backend where CUDA and MuJoCo Warp are present ("auto"), flat and mildly uneven ground ("mixed"), and
# the per-robot iteration budget (`PAPER_ITERATIONS`). cpu: a 2-core machine; every value here that differs from
# paper is a CPU-stability or CPU-speed choice. Both keep the 1 rad action cap (notes/DESIGN-NOTES.md, "The paper
# preset, whole").
PRESETS: dict[str, dict[str, Any]] = {
    "paper": dict(algo="fastsac", envs=4096, actor_lr=3e-4, critic_lr=3e-4, alpha_lr=3e-4, actor_warmup_updates=0,
                  residual_range=None, residual_range_run=None, residual_log_std_init=None,
                  tracking_sigma_speed_ref=0.0, feet_phase="always", ppo_symmetry="off", backend="auto",
                  terrain="mixed"),
    "cpu": dict(algo="ppo", envs=256, actor_lr=1e-4, critic_lr=3e-4, alpha_lr=3e-4, actor_warmup_updates=300,
                residual_range=0.5, residual_range_run=1.5, residual_log_std_init=-4.0,
                tracking_sigma_speed_ref=1.0, feet_phase="walking", ppo_symmetry="off", backend="cpu",
                terrain="flat"),
}
# The paper's training iterations per robot (Appendix, "Robot-specific configurations": T1 100K, K1 100K, G1 50K).
# One FastSAC iteration is one step of every parallel env (with its updates), so they are --steps here.
PAPER_ITERATIONS: dict[str, int] = {"g1": 50_000, "t1": 100_000, "k1": 100_000}
CPU_SECONDS = 300.0  # the cpu preset's budget: the README's 5-minute quick look


def running_target(max_speed: float) -> float:
    """The commanded speed a run is judged at while it grows: 0.2 m/s inside the top of its command range, rounded to
    0.01 m/s (2.0 at the default 2.2, the running target; 2.8 at --max-speed 3); half the range below 0.4 m/s."""
    return round(max_speed - 0.2, 2) if max_speed >= 0.4 else round(max_speed / 2, 2)


def summary_speeds(max_speed: float) -> tuple[float, ...]:
    """The closing summary's speeds: every 0.5 m/s up to `running_target`, then the target itself
    ((0.5, 1.0, 1.5, 2.0) at the default 2.2; (0.5, ..., 2.5, 2.8) at 3.0)."""
    target = running_target(max_speed)
    speeds = [0.5 * i for i in range(1, int(target / 0.5 + 1e-9) + 1)]
    if not speeds or abs(speeds[-1] - target) > 1e-9:
        speeds.append(target)
    return tuple(speeds)


def preset_budget(preset: str, robot: str) -> dict[str, Any]:
    """The budget a run gets when given neither --seconds nor --steps: cpu 300 s of wall-clock; paper the
    paper's iterations for the robot's family as env steps (G1 50,000, T1 and K1 100,000)."""
    if preset == "paper":
        return {"steps": PAPER_ITERATIONS[robot.split("_")[0]]}
    return {"seconds": CPU_SECONDS}


def preset_help(name: str) -> str:
    """'cpu: X, paper: Y' as each field's help spells it (tests/policies/test_composition.py checks they agree)."""
    return ", ".join(f"{preset}: {values[name]}" for preset, values in PRESETS.items())


@dataclass
class Grow:
    """Grow a walking seed into one policy spanning walking, jogging and running."""

    robot: RobotName = "g1_29dof"
    """Embodiment."""
    seed_policy: Path | None = None
    """Seed policy (.onnx or a project seed .pt; or a grown policy.pt, frozen whole as the seed of a new growth
    stage, its R_seed the box it was trained on); default: the robot's released Holosoma seed."""
    seed: int = 0
    """RNG seed of the env and the learner (fixes a CPU run)."""
    preset: Literal["cpu", "paper"] = "cpu"
    """Learner and growth settings; the fields marked (paper: ..., cpu: ...) take the preset's value unless given.
    paper is the paper's whole setup: FastSAC, 4096 envs, learning rates 3e-4, the warp backend where CUDA and
    MuJoCo Warp are present (else cpu, with a note), mixed terrain, the paper's iterations as the budget (G1
    50,000 steps, T1 and K1 100,000) and the 1 rad action cap (kept; notes/DESIGN-NOTES.md, "The paper preset,
    whole"). cpu: PPO, 256 envs, flat ground, 300 s."""
    algo: Literal["fastsac", "ppo"] | None = None
    """Learner: FastSAC (the paper's) or PPO on the same composed actor; PPO grows fastest on a 2-core CPU
    (benchmarks/learning_speed.py) (paper: fastsac, cpu: ppo)."""
    seconds: float | None = None
    """Wall-clock budget of the run, resumes included. With neither --seconds nor --steps, the preset's budget:
    cpu 300 s (a quick look), paper the paper's iterations as --steps (G1 50,000, T1 and K1 100,000). With one of
    them given, only that one."""
    steps: int | None = None
    """Step budget of the run (vectorised env steps; one FastSAC iteration each), resumes included."""
    envs: int | None = None
    """Parallel envs (paper: 4096, cpu: 256)."""
    backend: Literal["cpu", "warp", "auto"] | None = None
    """Physics: mujoco.batch on the CPU, MuJoCo Warp (GPU), or auto: warp where MuJoCo Warp is installed and
    torch sees a CUDA GPU, else cpu with a note (paper: auto, cpu: cpu)."""
    device: str | None = None
    """Warp backend: cuda / cuda:N / cpu (default: this rank's GPU, else the CPU)."""
    threads: int = 0
    """Physics threads (0: all cores). On a 2-core machine next to other work: 1."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default). On a 2-core machine next to other work: 1."""
    max_speed: float = 2.2
    """Top commanded forward speed (m/s): the command range and the memory's speed range [0, max_speed]; the
    snapshot probe and the closing summary go up to max_speed - 0.2 (`running_target`)."""
    terrain: Literal["flat", "mixed"] | None = None
    """Training ground: flat, or flat plus mildly uneven patches, as the paper trains (paper: mixed, cpu: flat)."""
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
    """At each snapshot, print the speed the policy reaches at cmd max_speed - 0.2, 2.0 by default (4 envs, 6 s,
    ~1 s)."""
    summary: bool = True
    """At the end, evaluate grown vs seed every 0.5 m/s up to max_speed - 0.2 (0.5 / 1.0 / 1.5 / 2.0 by default) and
    print the table."""
    out: Path = Path("runs/grow")
    """Run folder: checkpoints, TensorBoard logs, config.json, policy.pt."""

    def resolved(self) -> Grow:
        """This config with the preset's values filled into the fields left at None, backend auto resolved
        (`gaitspan.sim.backends.auto_backend`) and, with no budget given, the preset's (`preset_budget`)."""
        values = {k: v for k, v in PRESETS[self.preset].items() if getattr(self, k) is None}
        cfg = dataclasses.replace(self, **values)
        if cfg.backend == "auto":
            from gaitspan.sim.backends import auto_backend

            cfg = dataclasses.replace(cfg, backend=auto_backend()[0])
        if cfg.seconds is None and cfg.steps is None:
            cfg = dataclasses.replace(cfg, **preset_budget(cfg.preset, cfg.robot))
        return cfg

    def preset_notes(self) -> list[str]:
        """What the preset chose that a user may not expect, printed before the run: the paper's budget, and
        auto's fall-back to the CPU backend (with why)."""
        cfg, notes = self.resolved(), []
        if (self.backend or PRESETS[self.preset]["backend"]) == "auto" and cfg.backend == "cpu":
            from gaitspan.sim.backends import auto_backend

            notes.append(f"note: --preset {self.preset}: {auto_backend()[1]}, so the physics runs on the CPU "
                         f"backend; {cfg.envs} envs there are slow (--envs, --seconds for a look)")
        if self.seconds is None and self.steps is None and self.preset == "paper":
            family = cfg.robot.split("_")[0].upper()
            notes.append(f"note: --preset paper: {cfg.steps:,} steps of {cfg.envs} envs, the paper's {family} training "
                         "iterations (--seconds or --steps to change)")
        return notes
