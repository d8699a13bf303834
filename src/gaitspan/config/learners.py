"""The learners' hyper-parameters, PPO and FastSAC, and their presets: light (no torch), so `gaitspan grow` nests them
(`--ppo.*`, `--fastsac.*`) and its help shows each preset's values.

Run by ``gaitspan.algos.ppo`` and ``gaitspan.algos.fastsac``, which re-export these.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Literal

from gaitspan.errors import ConfigError


@dataclass
class PPOConfig:
    """PPO hyper-parameters; defaults are rsl_rl's (`ppo_preset("paper")`)."""

    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Hidden layers of a plain Gaussian actor (a composed actor brings its own)."""
    actor_layer_norm: bool = True
    """Layer norm in a plain actor's hidden layers."""
    critic_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Hidden layers of the ELU critic on the normalised privileged observation."""
    noise_std_type: Literal["parameter", "actor"] = "parameter"
    """parameter: a learned per-action log std (rsl_rl's); actor: the actor's log_std head."""
    init_noise_log_std: float = -2.0
    """log(sigma / s) at the start (noise_std_type parameter): -2 is 0.135 x the bound s."""
    noise_log_std_bounds: tuple[float, float] = (-7.0, 1.0)
    """Clamp of log(sigma / s): no collapse, no blow-up."""
    noise_reference: Literal["bound", "absolute"] = "bound"
    """bound: sigma = s exp(log_std), exploration grows with the residual's bound s (8x from walking to
    running under the cpu preset); absolute: sigma = exp(log_std) raw units at every speed (session 3: the
    grown policy fell at >= 1.5 m/s with s = 4 and stood with s capped at 2, so the bound's growth is suspect)."""
    num_steps_per_env: int = 24
    """Rollout length per env and iteration."""
    gamma: float = 0.99
    """Discount."""
    lam: float = 0.95
    """GAE lambda."""
    num_learning_epochs: int = 5
    """Passes over each rollout."""
    num_mini_batches: int = 4
    """Mini-batches per pass."""
    clip_param: float = 0.2
    """Clip range of the probability ratio (and of the clipped value loss)."""
    value_loss_coef: float = 1.0
    """Weight of the value loss."""
    use_clipped_value_loss: bool = True
    """Clip the value update as the policy's."""
    entropy_coef: float = 0.01
    """Entropy bonus (0.005 is typical when fine-tuning a walking policy)."""
    learning_rate: float = 1e-3
    """Adam's initial learning rate."""
    schedule: Literal["adaptive", "fixed"] = "adaptive"
    """adaptive: the KL-driven learning rate; fixed: learning_rate throughout."""
    desired_kl: float = 0.01
    """Target KL of the adaptive learning rate (rsl_rl's). The policy's drift away from the seed is bounded by it:
    measured on 2 cores, the lr sits at 1-2e-5 with KL 0.013 and the residual grows linearly."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    obs_normalization: bool = True
    """Empirical normalisation of the observations."""
    obs_clip: float = 10.0
    """Clip of the normalised observations."""
    symmetry_augmentation: bool = False
    """Left/right symmetry (rsl_rl's extension; an env with mirror maps): every mini-batch also trains on its
    mirror image."""
    symmetry_loss_coef: float = 0.0
    """Weight of the mirror loss ||mu(mirror(s)) - mirror(mu(s))||^2 (raw units); 0: off."""

    def __post_init__(self) -> None:
        if self.noise_std_type not in ("parameter", "actor"):
            raise ConfigError(f"noise_std_type must be 'parameter' or 'actor', got {self.noise_std_type!r}")
        if self.noise_reference not in ("bound", "absolute"):
            raise ConfigError(f"noise_reference must be 'bound' or 'absolute', got {self.noise_reference!r}")
        if self.schedule not in ("adaptive", "fixed"):
            raise ConfigError(f"schedule must be 'adaptive' or 'fixed', got {self.schedule!r}")
        if self.symmetry_loss_coef < 0:
            raise ConfigError(f"symmetry_loss_coef must be >= 0, got {self.symmetry_loss_coef}")

    @property
    def uses_symmetry(self) -> bool:
        """Whether either symmetry extension (augmentation or the mirror loss) is on."""
        return self.symmetry_augmentation or self.symmetry_loss_coef > 0


def ppo_preset(name: str) -> PPOConfig:
    """`paper`: rsl_rl's defaults (thousands of envs on a GPU). `cpu`: 256-128-64 actor and critic for a
    2-core machine with ~64-256 envs; the rest unchanged (PPO's update is already a small share there)."""
    if name == "paper":
        return PPOConfig()
    if name == "cpu":
        return replace(PPOConfig(), actor_hidden_dims=(256, 128, 64), critic_hidden_dims=(256, 128, 64))
    raise ConfigError(f"unknown PPO preset {name!r} (choose 'paper' or 'cpu')")


@dataclass
class FastSACConfig:
    """FastSAC hyper-parameters. Defaults are the paper's (`fastsac_preset("paper")`)."""

    actor_hidden_dims: tuple[int, ...] = (512, 256, 128)
    """Hidden layers of a plain Gaussian actor (a composed actor brings its own)."""
    critic_hidden_dims: tuple[int, ...] = (768, 384, 192)
    """Hidden layers of each distributional critic."""
    layer_norm: bool = True
    """Layer norm in actor and critics."""
    num_critics: int = 2
    """Critics of the ensemble (the minimum is the target)."""
    num_atoms: int = 101
    """Atoms of the C51 value distribution."""
    v_min: float = -20.0
    """Lower end of the value support."""
    v_max: float = 20.0
    """Upper end of the value support."""
    log_std_min: float = -5.0
    """Lower clamp of a plain actor's log-std."""
    log_std_max: float = 0.0
    """Upper clamp of a plain actor's log-std."""
    actor_lr: float = 3e-4
    """AdamW learning rate of the actor."""
    critic_lr: float = 3e-4
    """AdamW learning rate of the critics."""
    alpha_lr: float = 3e-4
    """AdamW learning rate of the entropy temperature."""
    weight_decay: float = 1e-3
    """AdamW weight decay."""
    adam_betas: tuple[float, float] = (0.9, 0.95)
    """AdamW betas."""
    max_grad_norm: float = 0.0
    """Gradient-norm clip; 0: none."""
    batch_size: int = 8192
    """Transitions per gradient step, before symmetry doubling."""
    num_updates_per_step: int = 8
    """Critic gradient steps per vectorised env step."""
    policy_frequency: int = 4
    """One actor (and temperature) step every this many critic steps."""
    actor_warmup_updates: int = 0
    """Critic steps before the first actor step. 0 from scratch; when the actor starts from a working policy (the
    seed's waves), a random critic would steer it away from walking before it knows better."""
    gamma: float = 0.97
    """Discount."""
    tau: float = 0.125
    """Polyak factor of the target critics, after every critic step."""
    alpha_init: float = 1e-3
    """Initial entropy temperature."""
    autotune_alpha: bool = True
    """Tune the temperature toward the target entropy."""
    target_entropy_per_action: float = 0.0
    """Target entropy = actions x this (Holosoma: 0)."""
    buffer_size_per_env: int = 1024
    """Replay transitions kept per env."""
    learning_starts: int = 10
    """Env steps collected before the first update."""
    obs_normalization: bool = True
    """Empirical normalisation of the observations."""
    obs_clip: float = 10.0
    """Clip of the normalised observations."""
    use_symmetry: bool = True
    """Mirror-augment every batch, where the env provides mirror maps."""
    bf16: bool = True
    """bf16 autocast on CUDA; ignored on the CPU."""
    compile: bool = False
    """torch.compile the loss functions."""

    @property
    def actor_layer_norm(self) -> bool:
        """The actor's layer norm under PPOConfig's name, so callers read one field whatever the learner."""
        return self.layer_norm


def fastsac_preset(name: str) -> FastSACConfig:
    """`paper`: the paper's setup (meant for 4096 envs on a GPU).

    `cpu`: for a 2-core machine with ~64-256 envs: smaller networks (actor and critic 256-128-64), batch
    1024 (2048 with mirrored copies), 2 critic steps per env step with an actor step every 2 (the paper's
    actor:critic ratio 1:4 becomes 1:2 so the few updates still move the policy). All other values as in
    the paper. About 10 env steps/s on 2 cores (updates dominate).
    """
    if name == "paper":
        return FastSACConfig()
    if name == "cpu":
        return replace(FastSACConfig(), actor_hidden_dims=(256, 128, 64), critic_hidden_dims=(256, 128, 64),
                       batch_size=1024, num_updates_per_step=2, policy_frequency=2)
    raise ConfigError(f"unknown FastSAC preset {name!r} (choose 'paper' or 'cpu')")
