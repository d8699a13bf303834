"""`gaitspan grow`'s config: light (no torch, no MuJoCo), so the CLI parses and prints help fast.

A `Grow` is nested, one part per thing a run builds: `env` (where and on what it trains), `rewards` (the growth
options of the reward table), `actor` (the composed actor), `anchor` (the self-anchored terms), and `ppo` /
`fastsac` (the learners' own configs, `config.learners`). `env_config`, `actor_config` and `learner` give what the
run builds from them, for GaitSpan and the baselines alike.

A preset is a whole `Grow` (`PRESETS`): `--preset` picks the instance every other flag overrides, so `--help` shows
that preset's values. The env, rewards and actor options keep the flags they had before the parts existed (--robot,
--envs, --variant, ...); the learners' are --ppo.* / --fastsac.*, and their older flat spellings still parse
(`LEGACY_FLAGS`: run folders' config.json commands are replayed by --resume). The budget alone stays open: with
neither --seconds nor --steps, the preset's (`preset_budget`: cpu 4 h on G1, 8 h on T1 and K1; paper the paper's
iterations as steps).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from tyro.conf import OmitArgPrefixes

from gaitspan.config.actor import Composition, GaitSpanActorConfig, MemoryConfig, Retrieval, Variant
from gaitspan.config.env import CommandConfig, EnvConfig
from gaitspan.config.learners import FastSACConfig, PPOConfig, fastsac_preset, ppo_preset
from gaitspan.config.rewards import AnchorConfig, GateConfig, HSlipConfig, TaskRewardConfig, check_term_names
from gaitspan.config.robots import RobotName
from gaitspan.errors import ConfigError

PresetName = Literal["cpu", "paper"]
HSlipLevel = Literal["global", "upper", "lower"]

# The paper's training iterations per robot (Appendix, "Robot-specific configurations": T1 100K, K1 100K, G1 50K).
# One FastSAC iteration is one step of every parallel env (with its updates), so they are --steps here.
PAPER_ITERATIONS: dict[str, int] = {"g1": 50_000, "t1": 100_000, "k1": 100_000}
# The cpu preset's budget: its measured time-to-run on 2 cores. Three RNG seeds of the README's command met the
# running target (32 envs x 20 s, walking check included) at 2.61, 3.88 and 4.00 h, two runs sharing the cores
# (zoo/learning_speed/time_to_run.json). `--seconds 300` is the quick look. It was measured on G1; another robot
# gets it scaled by the paper's iterations against G1's (T1 and K1: 100K / 50K, so 8 h), a per-robot value of the
# paper's table, not a tuning (`cpu_seconds`).
CPU_SECONDS = 14400.0


def cpu_seconds(robot: str) -> float:
    """The cpu preset's budget for ``robot``: G1's measured time to run x the paper's iterations ratio to G1."""
    return CPU_SECONDS * PAPER_ITERATIONS[robot.split("_")[0]] / PAPER_ITERATIONS["g1"]


@dataclass(frozen=True)
class GrowEnv:
    """Where and on what the policy trains: the growth env (`Grow.env_config`)."""

    robot: RobotName = "g1_29dof"
    """Embodiment."""
    envs: int = 256
    """Parallel envs."""
    threads: int = 0
    """Physics threads (0: all cores). On a 2-core machine next to other work: 1."""
    backend: Literal["cpu", "warp", "auto"] = "cpu"
    """Physics: mujoco.batch on the CPU, MuJoCo Warp (GPU), or auto: warp where MuJoCo Warp is installed and torch
    sees a CUDA GPU, else cpu with a note."""
    device: str | None = None
    """Warp backend: cuda / cuda:N / cpu (default: this rank's GPU, else the CPU)."""
    terrain: Literal["flat", "mixed"] = "flat"
    """Training ground: flat, or flat plus mildly uneven patches, as the paper trains."""
    randomization: bool = True
    """Domain randomisation (the paper's table)."""
    max_speed: float = 2.2
    """Top commanded forward speed (m/s): the command range and the memory's speed range [0, max_speed]; the
    snapshot probe and the closing summary go up to max_speed - 0.2 (`running_target`)."""


@dataclass(frozen=True)
class GrowRewards:
    """The growth options of the reward table (`TaskRewardConfig`, the paper's table with H-SLIP)."""

    tracking_sigma_speed_ref: float = 1.0
    """Relative velocity tracking: sigma x max(1, |v_cmd| / ref)^2 above ref m/s; 0 = the table's constant sigma."""
    feet_phase: Literal["always", "walking"] = "walking"
    """Feet-phase term: always (the table) or faded out with g_dyn, so its 1 Hz swing template does not fight
    flight and a faster cadence."""
    hslip_levels: tuple[HSlipLevel, ...] = ("global", "upper", "lower")
    """H-SLIP virtual-leg levels (slip1: global; slip2: upper lower; slip3: all)."""
    task_disabled: tuple[str, ...] = ()
    """Task-table terms switched off by name, e.g. feet_orientation (config.rewards.TASK_TERM_NAMES)."""
    hslip_disabled: tuple[str, ...] = ()
    """H-SLIP terms switched off by name, e.g. touchdown (config.rewards.HSLIP_TERM_NAMES)."""
    hslip_comp_share: float = 1.0
    """H-SLIP compression weight per level as a share of the table's W_x (rebound keeps W_x): below 1, a stance
    leg that shortens without lengthening again before lift-off earns less than one that rebounds."""
    hslip_stance_after_flight: bool = True
    """H-SLIP compression and rebound count only in stances that began from a flight phase (cpu preset; paper: off,
    the table as written). The paper's terms pay leg-length change in every stance, so per second they pay cadence,
    and a fast shuffle earns them like a run: under them the T1 shuffled, under this it runs
    (notes/DESIGN-NOTES.md, "One preset for every body")."""

    def __post_init__(self) -> None:
        check_term_names("task", "--task-disabled", self.task_disabled)
        check_term_names("H-SLIP", "--hslip-disabled", self.hslip_disabled)


@dataclass(frozen=True)
class GrowActor:
    """The composed actor (`Grow.actor_config` builds its `GaitSpanActorConfig`)."""

    variant: Variant = "gaitspan"
    """Composition: gaitspan (full memory), vanilla (seed + residual), single_scale_16, global, hard_partition,
    hardcoded_phase_scaling (fixed speed schedule of the phase scale, no memory)."""
    composition: Composition = "additive"
    """Wave composition: additive (seed + signed coefficients, starts as the seed) or normalised (convex blend)."""
    retrieval: Retrieval = "linear"
    """Within-resolution retrieval: the paper's linear two-neighbour blend, the older softmax, or hard bins."""
    resolution_weights: Literal["head", "constant"] = "head"
    """Across resolutions: a command/state-conditioned softmax head (tau 0.08), or constant learned weights."""
    residual_range: float | None = 0.5
    """|a_res| bound while walking, raw action units; None: the whole action box. PPO's noise scales with it, so a
    tight bound lets walking rows use up the KL budget: 0.1 ran at 2 m/s without flight in 2.5 h, 0.5 flew at
    1.84 h (benchmarks/learning_speed.py)."""
    residual_range_run: float | None = 1.5
    """|a_res| bound at running speed, reached through g_dyn; None: residual_range at every speed."""
    residual_log_std_init: float | None = -4.0
    """FastSAC: initial log-std of the residual; None: mid-range."""
    residual_hidden_dims: tuple[int, ...] = (256, 128, 64)
    """Hidden layers of the residual head (the learners' actor_hidden_dims size a plain actor only)."""

    def __post_init__(self) -> None:
        for name in ("residual_range", "residual_range_run"):
            value = getattr(self, name)
            if value is not None and not value > 0:
                raise ConfigError(f"--{name.replace('_', '-')} must be positive (or None: the whole box), got {value}")
        if self.residual_range is None and self.residual_range_run is not None:
            raise ConfigError("--residual-range-run needs a walking bound: pass --residual-range too (None there "
                              "is the whole action box at every speed)")


def cpu_fastsac() -> FastSACConfig:
    """FastSAC of the cpu preset: `fastsac_preset("cpu")`, the actor's lr 1e-4 and 300 critic-only updates first
    (the actor starts as the walking seed: without them early steps on a random critic push the residual to its
    bounds, notes/DESIGN-NOTES.md, "Actor warm-up")."""
    return dataclasses.replace(fastsac_preset("cpu"), actor_lr=1e-4, actor_warmup_updates=300)


@dataclass(frozen=True)
class Grow:
    """Grow a walking seed into one policy spanning walking, jogging and running."""

    preset: PresetName = "cpu"
    """The values every other option starts from (config.grow.PRESETS; --help shows the chosen preset's).
    paper is the paper's whole setup: FastSAC, 4096 envs, learning rates 3e-4, the warp backend where CUDA
    and MuJoCo Warp are present (else cpu, with a note), mixed terrain, the paper's iterations as the budget
    (G1 50,000 steps, T1 and K1 100,000) and the 1 rad action cap (kept; notes/DESIGN-NOTES.md, "The paper
    preset, whole"). cpu: PPO, 256 envs, flat ground, 4 h (its time-to-run), and the CPU-budget reward and residual options."""
    seed_policy: Path | None = None
    """Seed policy (.onnx or a project seed .pt; or a grown policy.pt, frozen whole as the seed of a new growth
    stage, its R_seed the box it was trained on); default: the robot's released Holosoma seed."""
    seed: int = 0
    """RNG seed of the env and the learner (fixes a CPU run)."""
    algo: Literal["fastsac", "ppo"] = "ppo"
    """Learner: FastSAC (the paper's) or PPO on the same composed actor; PPO grows fastest on a 2-core CPU
    (benchmarks/learning_speed.py)."""
    seconds: float | None = None
    """Wall-clock budget of the run, resumes included. With neither --seconds nor --steps, the preset's budget:
    cpu 14,400 s for G1 (4 h: the measured time-to-run on 2 cores; --seconds 300 is a quick look), 28,800 s for T1
    and K1 (x the paper's iterations ratio, 100K / 50K), paper the paper's
    iterations as --steps (G1 50,000, T1 and K1 100,000). With one of them given, only that one."""
    steps: int | None = None
    """Step budget of the run (vectorised env steps; one FastSAC iteration each), resumes included."""
    ablation: Literal["full", "gaitwave_only", "hslip_only"] = "full"
    """Objective parts: full; gaitwave_only (no H-SLIP); hslip_only (H-SLIP on the vanilla architecture, whatever
    --variant says)."""
    torch_threads: int = 0
    """Torch intra-op threads (0: torch's default). On a 2-core machine next to other work: 1."""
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
    env: Annotated[GrowEnv, OmitArgPrefixes] = field(default_factory=GrowEnv)
    rewards: Annotated[GrowRewards, OmitArgPrefixes] = field(default_factory=GrowRewards)
    actor: Annotated[GrowActor, OmitArgPrefixes] = field(default_factory=GrowActor)
    anchor: AnchorConfig = field(default_factory=AnchorConfig)
    """Self-anchored terms: their weights, and --anchor.disabled to switch terms off by name."""
    ppo: PPOConfig = field(default_factory=lambda: ppo_preset("cpu"))
    """PPO's hyper-parameters (--algo ppo). The older --ppo-symmetry off|augment|loss|both, --ppo-noise,
    --ppo-noise-log-std and --ppo-desired-kl still set them (`LEGACY_FLAGS`)."""
    fastsac: FastSACConfig = field(default_factory=cpu_fastsac)
    """FastSAC's hyper-parameters (--algo fastsac). The older --actor-lr, --critic-lr, --alpha-lr, --batch-size,
    --updates-per-step and --actor-warmup-updates still set them (`LEGACY_FLAGS`)."""

    def __post_init__(self) -> None:
        if not self.rewards.hslip_levels and self.ablation != "gaitwave_only":
            raise ConfigError("--hslip-levels needs at least one of global, upper, lower (no H-SLIP at all: "
                              "--ablation gaitwave_only)")
        if self.rewards.hslip_disabled and self.ablation == "gaitwave_only":
            raise ConfigError("--hslip-disabled: --ablation gaitwave_only has no H-SLIP terms to switch off")

    @property
    def learner(self) -> PPOConfig | FastSACConfig:
        """The config of the learner `algo` names."""
        return self.ppo if self.algo == "ppo" else self.fastsac

    def task_rewards(self) -> TaskRewardConfig:
        """The env's reward: the paper's table with the rewards options, H-SLIP at its levels unless the ablation is
        gaitwave_only, the terms each switches off by name, and the one g_dyn gate (`GateConfig`) the actor's
        residual bound uses too."""
        rewards, levels = self.rewards, self.rewards.hslip_levels
        hslip = None if self.ablation == "gaitwave_only" else HSlipConfig(
            use_global="global" in levels, use_upper="upper" in levels, use_lower="lower" in levels,
            comp_share=rewards.hslip_comp_share, stance_after_flight=rewards.hslip_stance_after_flight,
            disabled=rewards.hslip_disabled)
        return TaskRewardConfig(hslip=hslip, lin_vel_sigma_speed_ref=rewards.tracking_sigma_speed_ref,
                                feet_phase_seed_gated=rewards.feet_phase == "walking", gate=GateConfig(),
                                disabled=rewards.task_disabled)

    def env_config(self, wave_scales: tuple[float, ...] = ()) -> EnvConfig:
        """The growth env (rank 0's: `train.grow.rank_env_config` offsets seed and device per rank): the env options,
        growth commands up to max_speed, `task_rewards`, and the wave_phase block for ``wave_scales`` (none: the
        seed's own layout, as the baselines observe)."""
        env = self.env
        if env.backend == "auto":
            raise ConfigError("--backend auto is settled by the command before an env is built "
                              "(gaitspan.commands.grow.settled_backend): give cpu or warp here")
        cfg = EnvConfig(robot=env.robot, num_envs=env.envs, nthread=env.threads, seed=self.seed, backend=env.backend,
                        device=env.device, terrain=env.terrain, commands=CommandConfig.growth(env.max_speed),
                        rewards=self.task_rewards(), wave_scales=tuple(wave_scales))
        cfg.randomization.enabled = env.randomization
        return cfg

    def actor_config(self) -> GaitSpanActorConfig:
        """The composed actor: the actor options, the memory over [0, max_speed] (zero-initialised for the additive
        composition, so the actor starts as the seed; beta for the normalised one), the vanilla architecture for
        hslip_only, and the g_dyn gate of `task_rewards`."""
        actor, additive, gate = self.actor, self.actor.composition == "additive", self.task_rewards().gate
        memory = MemoryConfig(speed_max=self.env.max_speed, retrieval=actor.retrieval,
                              resolution_weights=actor.resolution_weights, init="zero" if additive else "beta",
                              init_output_weight_scale=0.0 if additive else 1e-2)
        return GaitSpanActorConfig(
            variant="vanilla" if self.ablation == "hslip_only" else actor.variant, memory=memory,
            composition=actor.composition, residual_hidden_dims=actor.residual_hidden_dims,
            residual_log_std_init=actor.residual_log_std_init, residual_range=actor.residual_range,
            residual_range_run=actor.residual_range_run, gate_center=gate.center, gate_width=gate.width)

    def resolved(self) -> Grow:
        """This config with, where no budget is given, the preset's (`preset_budget`). --backend auto is not
        settled here: what it means depends on the machine, which the command asks
        (`gaitspan.commands.grow.settled_backend`) before anything reads this config."""
        if self.seconds is None and self.steps is None:
            return dataclasses.replace(self, **preset_budget(self.preset, self.env.robot))
        return self

    def preset_notes(self) -> list[str]:
        """What the preset chose that a user may not expect, printed before the run: either preset's budget (auto's
        fall-back to the CPU backend is noted where auto is settled, `gaitspan.commands.grow.settled_backend`)."""
        cfg, notes = self.resolved(), []
        if self.seconds is None and self.steps is None and self.preset == "paper":
            family = cfg.env.robot.split("_")[0].upper()
            notes.append(f"note: --preset paper: {cfg.steps:,} steps of {cfg.env.envs} envs, the paper's {family} "
                         "training iterations (--seconds or --steps to change)")
        if self.seconds is None and self.steps is None and self.preset == "cpu":
            family = cfg.env.robot.split("_")[0]
            scaled = "" if family == "g1" else (
                f" (G1's {CPU_SECONDS / 3600:g} h x the paper's {family.upper()} / G1 iterations, "
                f"{PAPER_ITERATIONS[family] // 1000}K / {PAPER_ITERATIONS['g1'] // 1000}K)")
            notes.append(f"note: --preset cpu: {cfg.seconds / 3600:g} h, its measured time to run on 2 cores{scaled} "
                         "(--seconds 300 for a 5-minute look; Ctrl-C saves, --resume continues)")
        return notes


# The presets, whole. cpu (a 2-core machine) is Grow's defaults; every value paper sets differently is a
# CPU-stability or CPU-speed choice of cpu's. paper: the paper's training setup (Appendix, General Training Setup),
# meant for a GPU: the warp backend where CUDA and MuJoCo Warp are present ("auto"), flat and mildly uneven ground
# ("mixed"), the table's reward as written, the residual over the whole action box at every speed, the learners'
# paper presets and the per-robot iteration budget (`PAPER_ITERATIONS`). Both keep the 1 rad action cap
# (notes/DESIGN-NOTES.md, "The paper preset, whole").
PRESETS: dict[str, Grow] = {
    "cpu": Grow(),
    "paper": Grow(
        preset="paper", algo="fastsac",
        env=GrowEnv(envs=4096, backend="auto", terrain="mixed"),
        rewards=GrowRewards(tracking_sigma_speed_ref=0.0, feet_phase="always", hslip_stance_after_flight=False),
        actor=GrowActor(residual_range=None, residual_range_run=None, residual_log_std_init=None,
                        residual_hidden_dims=(512, 256, 128)),
        ppo=ppo_preset("paper"), fastsac=fastsac_preset("paper"),
    ),
}


def replaced(cfg: Any, changes: Mapping[str, Any]) -> Any:
    """A dataclass config with ``changes`` applied: a field given a dict keeps its part and changes that part's
    fields (recursively), any other value replaces the field. ``replaced(PRESETS["paper"], {"env": {"robot":
    "t1_29dof"}})`` is the paper preset on the T1."""
    values = {name: replaced(getattr(cfg, name), value) if isinstance(value, Mapping) else value
              for name, value in changes.items()}
    return dataclasses.replace(cfg, **values)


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
    """The budget a run gets when given neither --seconds nor --steps: cpu the time-to-run in wall-clock seconds
    (`cpu_seconds`: G1 14,400, T1 and K1 28,800); paper the paper's iterations for the robot's family as env steps
    (G1 50,000, T1 and K1 100,000)."""
    if preset == "paper":
        return {"steps": PAPER_ITERATIONS[robot.split("_")[0]]}
    return {"seconds": cpu_seconds(robot)}


# The flat options of `gaitspan grow` before its learner parts, as run folders' config.json commands spell them
# (--resume replays those): old flag -> the flag now. "None" was "the preset's value", which is now the default, so
# an old flag given None is dropped. --ppo-symmetry set two PPO fields at once (`PPO_SYMMETRY`).
LEGACY_FLAGS: dict[str, str] = {
    "--actor-lr": "--fastsac.actor-lr", "--critic-lr": "--fastsac.critic-lr", "--alpha-lr": "--fastsac.alpha-lr",
    "--batch-size": "--fastsac.batch-size", "--updates-per-step": "--fastsac.num-updates-per-step",
    "--actor-warmup-updates": "--fastsac.actor-warmup-updates", "--ppo-noise": "--ppo.noise-reference",
    "--ppo-noise-log-std": "--ppo.init-noise-log-std", "--ppo-desired-kl": "--ppo.desired-kl",
}
PPO_SYMMETRY: dict[str, tuple[bool, float]] = {  # --ppo-symmetry: (symmetry_augmentation, symmetry_loss_coef)
    "off": (False, 0.0), "augment": (True, 0.0), "loss": (False, 1.0), "both": (True, 1.0)}
NONE_MEANT_PRESET = ("--algo", "--envs", "--backend", "--terrain", "--feet-phase", "--tracking-sigma-speed-ref")


def current_flags(args: list[str]) -> list[str]:
    """``gaitspan grow`` arguments with every legacy spelling (`LEGACY_FLAGS`, --ppo-symmetry, an old flag given
    None) in today's; anything else as given. ConfigError for an --ppo-symmetry value it never took."""
    out, i = [], 0
    while i < len(args):
        flag, eq, value = args[i].partition("=")
        known = flag in LEGACY_FLAGS or flag == "--ppo-symmetry" or flag in NONE_MEANT_PRESET
        if not flag.startswith("--") or not known or (not eq and i + 1 >= len(args)):
            out.append(args[i])
            i += 1
            continue
        if not eq:
            value, i = args[i + 1], i + 1
        i += 1
        if value == "None":
            continue
        if flag == "--ppo-symmetry":
            if value not in PPO_SYMMETRY:
                raise ConfigError(f"--ppo-symmetry {value!r}: choose one of {', '.join(PPO_SYMMETRY)}")
            augment, coef = PPO_SYMMETRY[value]
            out += ["--ppo.symmetry-augmentation" if augment else "--ppo.no-symmetry-augmentation",
                    "--ppo.symmetry-loss-coef", str(coef)]
        else:
            out += [LEGACY_FLAGS.get(flag, flag), value]
    return out
