"""`gaitspan compare`'s options and its method table: light (no torch, no MuJoCo), so the CLI parses fast.

Every method is one name. The GaitSpan ablations are `gaitspan grow` flag sets (`GROW_FLAGS`); the baselines
(`BASELINES`) are trained by ``gaitspan.train.baselines`` / ``gaitspan.train.amp``. The command is
``gaitspan.eval.comparison.run_compare``: each method's training run (``gaitspan.train.comparison_runs``), its
evaluation and the results (summary.csv, figures, HTML).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, get_args

from gaitspan.config.eval import REPORT_SPEEDS
from gaitspan.config.rewards import SA_TERM_NAMES
from gaitspan.config.robots import RobotName

MethodName = Literal[
    "seed", "scratch", "scratch_residual", "finetune", "multi_experts", "amp",
    "gaitspan", "vanilla", "gaitwave_only", "hslip_only",
    "hardcoded_phase_scaling", "single_scale_16", "global", "hard_partition",
    "slip1", "slip2", "slip3",
    "no_seed_anchor", "no_residual_compactness", "no_self_similarity", "no_temporal", "no_sa",
]
METHOD_NAMES: tuple[str, ...] = get_args(MethodName)

# The `Grow` each ablation trains, as changes to the preset's (`config.grow.replaced`: a dict changes that part's
# fields); gaitspan is the preset itself.
GROW_FLAGS: dict[str, dict[str, Any]] = {
    "gaitspan": {},
    # The components group's vanilla is the paper's seed-residual baseline: no memory *and* no H-SLIP (with
    # H-SLIP on, the vanilla architecture is hslip_only). `gaitspan grow --variant vanilla` alone keeps H-SLIP:
    # that is the composition variant of the supplementary figure.
    "vanilla": {"actor": {"variant": "vanilla"}, "ablation": "gaitwave_only"},
    "gaitwave_only": {"ablation": "gaitwave_only"},
    "hslip_only": {"ablation": "hslip_only"},
    "hardcoded_phase_scaling": {"actor": {"variant": "hardcoded_phase_scaling"}},
    "single_scale_16": {"actor": {"variant": "single_scale_16"}},
    "global": {"actor": {"variant": "global"}},
    "hard_partition": {"actor": {"variant": "hard_partition"}},
    "slip1": {"rewards": {"hslip_levels": ("global",)}},
    "slip2": {"rewards": {"hslip_levels": ("upper", "lower")}},
    "slip3": {"rewards": {"hslip_levels": ("global", "upper", "lower")}},  # = gaitspan's configuration
    # The SA ablations switch terms off by name (the coefficient anchor is an actor loss, not a reward term: its
    # weight goes to 0).
    "no_seed_anchor": {"anchor": {"disabled": ("sa_seed_anchor",)}},
    "no_residual_compactness": {"anchor": {"disabled": ("sa_residual",)}},
    "no_self_similarity": {"anchor": {"disabled": ("sa_self_similarity",)}},
    "no_temporal": {"anchor": {"disabled": ("sa_temporal",)}},
    "no_sa": {"anchor": {"disabled": SA_TERM_NAMES, "coefficient": 0.0}},
}
BASELINES: tuple[str, ...] = ("seed", "scratch", "scratch_residual", "finetune", "multi_experts", "amp")
# Methods that never read the walking seed (all others do: the GaitSpan ablations compose it, finetune starts
# from it, amp records it as motion data, seed is it); a comparison of only these needs no seed.
SEEDLESS: tuple[str, ...] = ("scratch", "scratch_residual", "multi_experts")
# Methods whose run is another's (same flags): trained once when both are asked for.
SAME_RUN: dict[str, str] = {"slip3": "gaitspan"}

# The paper's figure groups; gaitspan is the reference line where it is not the subject.
GROUPS: dict[str, tuple[str, ...]] = {
    "components": ("vanilla", "gaitwave_only", "hslip_only", "gaitspan"),
    "expansion strategies": ("scratch", "scratch_residual", "finetune", "gaitspan"),
    "composition variants": ("hardcoded_phase_scaling", "single_scale_16", "global", "hard_partition", "gaitspan"),
    "SLIP levels": ("slip1", "slip2", "slip3"),
    "SA terms": ("no_seed_anchor", "no_residual_compactness", "no_self_similarity", "no_temporal", "no_sa",
                 "gaitspan"),
    "baselines": ("seed", "multi_experts", "amp", "gaitspan"),
}
REFERENCE_METHOD = "gaitspan"

# Energy-based multi-experts: one expert per forward-speed band, switched by the commanded forward speed.
# Three bands, the paper's walking / jogging / running regimes over GaitSpan's training range [0, 2.2] m/s.
MULTI_EXPERT_BANDS: tuple[tuple[float, float], ...] = ((0.0, 0.8), (0.8, 1.5), (1.5, 2.2))

METHOD_INFO: dict[str, str] = {
    "seed": "the frozen walking seed, evaluated over the whole command range (no training)",
    "scratch": "plain Gaussian actor, random init, growth objective (task + H-SLIP), no seed",
    "scratch_residual": "trainable random base MLP + bounded residual head (GaitSpan's residual architecture "
                        "without a seed), both trained on the growth objective",
    "finetune": "the seed's network unfrozen (exactly the seed at init) and trained on the growth objective; "
                "its exploration noise scales with GaitSpan's residual bound",
    "multi_experts": "energy-based multi-experts (Fu et al. 2021): 3 experts for 0-0.8 / 0.8-1.5 / 1.5-2.2 m/s, "
                     "the general table (flight-time row and the preset's reward options included, no H-SLIP) + "
                     "mechanical-energy penalty, switched by commanded forward speed",
    "amp": "AMP (least-squares discriminator with gradient penalty on (s, s')) with the seed's own walking "
           "rollouts as motion data: a self-imitation AMP, weaker than one with human clips",
    "gaitspan": "full GaitSpan (GaitWave memory + H-SLIP + self-anchoring)",
    "vanilla": "the seed-residual baseline: seed + residual, no GaitWave memory, no H-SLIP (SA on)",
    "gaitwave_only": "GaitWave memory, no H-SLIP",
    "hslip_only": "H-SLIP on the vanilla seed-residual architecture",
    "hardcoded_phase_scaling": "fixed speed schedule of the phase scale instead of the memory",
    "single_scale_16": "one memory resolution of 16 bins",
    "global": "one memory unit over the whole speed range",
    "hard_partition": "8 bins, one-hot retrieval",
    "slip1": "H-SLIP with the global virtual leg only",
    "slip2": "H-SLIP with the upper and lower legs",
    "slip3": "H-SLIP with all three levels (gaitspan's configuration)",
    "no_seed_anchor": "SA without the seed anchor",
    "no_residual_compactness": "SA without residual compactness",
    "no_self_similarity": "SA without phase self-similarity",
    "no_temporal": "SA without temporal consistency",
    "no_sa": "no self-anchoring (every SA term off, coefficient anchor 0)",
}


@dataclass
class Compare:
    """Train methods in turn at an equal budget, evaluate each on the same speed sweep, write summary.csv,
    one figure pair per group and one HTML report. Resumable: finished methods are skipped."""

    methods: tuple[MethodName, ...] = ("vanilla", "gaitwave_only", "hslip_only", "gaitspan")
    """Methods to train and evaluate (see METHOD_INFO in gaitspan.config.compare)."""
    robot: RobotName = "g1_29dof"
    """Embodiment."""
    seed_policy: Path | None = None
    """Seed policy (.onnx or a project seed .pt) of every method that uses one (the GaitSpan ablations, finetune,
    amp's motion data, the seed's own evaluation); default: the robot's released Holosoma seed."""
    seconds: float | None = None
    """Training wall-clock per method [s] (multi_experts: split over its experts); resumes included."""
    steps: int | None = None
    """Training budget per method in vectorised env steps instead (or as well), e.g. for smoke tests."""
    preset: Literal["cpu", "paper"] = "cpu"
    """Learner preset of every method (gaitspan grow's presets)."""
    algo: Literal["fastsac", "ppo"] | None = None
    """Learner of every method (default: the preset's; cpu: ppo, paper: fastsac)."""
    envs: int | None = None
    """Parallel training envs (default: the preset's)."""
    threads: int = 0
    """Physics threads (0: all cores). On a 2-core machine next to other work: 1."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default)."""
    terrain: Literal["flat", "mixed"] = "flat"
    """Training ground of every method: flat, or flat plus mildly uneven patches (the eval sweep stays flat)."""
    backend: Literal["cpu", "warp"] = "cpu"
    """Physics of every method's training: mujoco.batch on the CPU, or MuJoCo Warp (GPU, the gpu extra); the
    eval sweep runs on the CPU backend."""
    device: str | None = None
    """Warp backend: cuda / cuda:N / cpu of every method's training (default: this rank's GPU, else the CPU)."""
    seed: int = 0
    """RNG seed of every training run (with repeats: of repeat 0; repeat k trains with this seed + k)."""
    repeats: int = 1
    """Training runs per method: repeat k = 0..N-1 trains with RNG seed (--seed) + k, repeat 0 in DIR/METHOD/,
    repeat k in DIR/METHOD_rK/; summary.csv and the figures then give the mean and the min-max range."""
    actor_warmup_updates: int | None = None
    """FastSAC critic-only updates before the actor moves, for every method (default: the preset's; PPO: unused)."""
    speeds: tuple[float, ...] = REPORT_SPEEDS
    """Commanded forward speeds of the eval sweep [m/s]; above 2.2 is OOD."""
    eval_envs: int = 4
    """Eval envs per speed."""
    eval_seconds: float = 20.0
    """Eval rollout length [s]."""
    eval_warmup: float = 5.0
    """Seconds of each eval rollout skipped before metrics are taken."""
    eval_seed: int = 0
    """RNG seed of the eval envs: every method meets the same randomised robots and pushes."""
    energy_weight: float = 0.005
    """multi_experts: penalty per joule of sum_j |tau_j qdot_j| dt, per step."""
    amp_style_weight: float = 2.0
    """amp: style reward weight per second (reward += weight * dt * max(0, 1 - (D - 1)^2 / 4))."""
    amp_reference_seconds: float = 20.0
    """amp: seconds of seed rollouts recorded as the motion data (not counted in the budget)."""
    amp_reference_envs: int = 16
    """amp: envs of the seed rollouts."""
    keep_pdf: bool = False
    """Also keep each figure's PDF next to its PNG."""
    progress: bool = True
    """Progress bars."""
    resume: bool = False
    """Continue the comparison in --out: finished methods are skipped, interrupted ones resume, a larger budget
    trains on."""
    overwrite: bool = False
    """Delete the comparison already in --out and start a new one (without it, an existing one is refused)."""
    out: Path = Path("runs/compare")
    """Comparison folder: one subfolder per method (and repeat), summary.csv, figures/, report.html."""
