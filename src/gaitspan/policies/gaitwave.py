"""GaitWave (paper Sec. 3.2): phase-scaled seed queries and the hierarchical coefficient memory.

Rhythm transform. The paper writes (sin phi, cos phi) -> (sin rho_k phi, cos rho_k phi). Scaling the wrapped
phase would jump at every wrap, so we scale the phase *rate*: one accumulator per scale,

    phi_k = wrap(2 pi rho_k cycles + offset),   offset = (0, pi) for (left, right),

with `cycles` the unwrapped gait cycles of `GaitClock`. The offset is added after scaling (rho (2 pi c + pi)
would put both feet in phase at rho = 2), and both phases are pi while standing, as for the seed's own clock.
At rho = 1 this is exactly `GaitClock.phase`.

Coefficient memory. Resolutions L in (2, 4, 8) split the speed range [0, v_max] into L bins (14 units in
all). Each unit is a small MLP m_j(s, v) -> R^K; all units run as one grouped matmul. Within a resolution,
retrieval is the paper's linear two-neighbour blend alpha^(L) = (1 - lambda) m_{j-} + lambda m_{j+} between the
two bin centres around u = speed / v_max (c_j = (j + 0.5) / L; below the first / above the last centre the end
bin takes it all), so alpha is piecewise linear, hence continuous, in speed. Across resolutions the weights
omega_t = softmax(h(s, v) / tau) come from a small command/state-conditioned head h (tau = 0.08; uniform at
start, the head's last layer is zero) and sum to 1: alpha = sum_L omega_L alpha^(L). This is our reading of
the paper's "temperature-scaled softmax blending" (notes/DESIGN-NOTES.md).

Kept as options: retrieval 'softmax' (a softmax over -((u - c_j) L)^2 / tau, an earlier reading of the paper,
which switches within +-0.05 m/s of a bin edge at L = 8; notes/DESIGN-NOTES.md, "Memory retrieval"), 'hard'
(one-hot bin: the hard-partition ablation), and resolution_weights 'constant' (omega = softmax of learned,
state-independent logits).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from gaitspan.config.actor import DEFAULT_BETA, DEFAULT_SCALES, RETRIEVALS, MemoryConfig  # noqa: F401 (re-exported)


# ------------------------------------------------------------------------------------------- phase waves
class CoefficientMemory(nn.Module):
    """Multi-resolution bank of coefficient units; `forward(state, command) -> alpha (N, K)`.

    `state` (N, F) are normalised state features, `command` (N, 3) the true (vx, vy, yaw rate) command; a unit
    sees concat(state, command). Unit weights are stacked: layer i has weight (U, fan_in, fan_out).
    """

    def __init__(self, state_dim: int, num_scales: int, cfg: MemoryConfig | None = None) -> None:
        super().__init__()
        self.cfg = cfg = cfg or MemoryConfig()
        self.state_dim, self.num_scales = state_dim, num_scales
        self.resolutions = tuple(int(r) for r in cfg.resolutions)
        self.num_units = sum(self.resolutions)
        level = torch.cat([torch.full((r,), i) for i, r in enumerate(self.resolutions)])
        bins = torch.cat([torch.arange(r) for r in self.resolutions])
        size = torch.tensor(self.resolutions, dtype=torch.float32)[level]
        self.register_buffer("unit_level", level, persistent=False)  # (U,) which resolution a unit belongs to
        self.register_buffer("unit_bin", bins, persistent=False)  # (U,) bin index j within its resolution
        self.register_buffer("unit_resolution", size, persistent=False)  # (U,) L of its resolution
        self.register_buffer("unit_centre", (bins + 0.5) / size, persistent=False)  # (U,) c_j on u in [0, 1]
        self.level_logits = nn.Parameter(torch.zeros(len(self.resolutions)))  # 'constant' omega: uniform at start
        self.resolution_head = None
        if cfg.resolution_weights == "head" and len(self.resolutions) > 1:
            layers: list[nn.Module] = []
            last = state_dim + 3
            for width in cfg.resolution_hidden_dims:
                layers += [nn.Linear(last, width), nn.SiLU()]
                last = width
            layers.append(nn.Linear(last, len(self.resolutions)))
            self.resolution_head = nn.Sequential(*layers)
            with torch.no_grad():  # zero logits: omega uniform at start, whatever the input
                layers[-1].weight.zero_()
                layers[-1].bias.zero_()

        dims = [state_dim + 3, *cfg.hidden_dims, num_scales]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in zip(dims[:-1], dims[1:]):
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default, per unit
            self.weights.append(nn.Parameter(torch.empty(self.num_units, fan_in, fan_out).uniform_(-bound, bound)))
            self.biases.append(nn.Parameter(torch.empty(self.num_units, fan_out).uniform_(-bound, bound)))
        if len(cfg.beta) != num_scales:
            raise ValueError(f"memory beta {cfg.beta} has {len(cfg.beta)} entries for {num_scales} wave scales")
        start = {"beta": torch.tensor(cfg.beta), "seed": F.one_hot(torch.tensor(0), num_scales).float(),
                 "zero": torch.zeros(num_scales)}[cfg.init]
        with torch.no_grad():
            # scale 0: alpha starts exactly at `start` (the composed actor then equals the seed to the last bit)
            self.weights[-1].uniform_(-1.0, 1.0).mul_(cfg.init_output_weight_scale / math.sqrt(dims[-2]))
            self.biases[-1].copy_(start.expand(self.num_units, num_scales))

    # ---------------------------------------------------------------------------------------- pieces
    def unit_outputs(self, state: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """(U, N, K): every unit on every row, as grouped matmuls (no loop over units)."""
        x = torch.cat([state, command], dim=-1)
        w0, b0 = self.weights[0], self.biases[0]
        u, fan_in, fan_out = w0.shape
        # The first layer shares its input across units: one (N, F) x (F, U * H) matmul.
        h = (x @ w0.permute(1, 0, 2).reshape(fan_in, u * fan_out)).unflatten(-1, (u, fan_out)).transpose(0, 1)
        h = h + b0[:, None, :]
        for w, b in zip(self.weights[1:], self.biases[1:]):
            h = torch.baddbmm(b[:, None, :], F.silu(h), w)
        return h

    def speed_fraction(self, command: torch.Tensor) -> torch.Tensor:
        """(N,) u = clamp(||(vx, vy)|| / v_max, 0, 1)."""
        return (torch.linalg.vector_norm(command[..., 0:2], dim=-1) / self.cfg.speed_max).clamp(0.0, 1.0)

    def bin_weights(self, u: torch.Tensor) -> torch.Tensor:
        """(N, U) retrieval weights within each resolution (each resolution's block sums to 1)."""
        size = self.unit_resolution
        if self.cfg.retrieval == "hard":
            index = (u[:, None] * size).floor().clamp(max=size - 1)
            return (index == self.unit_bin).to(u.dtype)
        if self.cfg.retrieval == "linear":
            # x in bin-centre coordinates: the two nearest centres are floor(x) and floor(x) + 1, lambda = frac(x);
            # the tent max(0, 1 - |x - j|) is exactly that blend, clamped so the end bins take the margins.
            x = (u[:, None] * size - 0.5).clamp(min=0.0).minimum(size - 1)
            return (1.0 - (x - self.unit_bin).abs()).clamp(min=0.0)
        logits = -((u[:, None] - self.unit_centre) * size).square() / self.cfg.temperature
        # Softmax per resolution block. No max subtraction needed: the nearest centre is at most half a bin
        # away, so each block's largest logit is >= -0.25 / tau (see MemoryConfig) and its sum cannot underflow.
        weights = logits.exp()
        level = self.unit_level.expand_as(weights)
        block_sum = weights.new_zeros(u.shape[0], len(self.resolutions)).scatter_add(1, level, weights)
        return weights / block_sum.gather(1, level)

    def level_weights(self, state: torch.Tensor | None = None, command: torch.Tensor | None = None) -> torch.Tensor:
        """omega: (N, R) from the resolution head, or (R,) from the constant logits (or with one resolution)."""
        if self.resolution_head is None or state is None:
            return torch.softmax(self.level_logits, dim=0)
        logits = self.resolution_head(torch.cat([state, command], dim=-1))
        return torch.softmax(logits / self.cfg.temperature, dim=-1)

    def retrieval_weights(self, command: torch.Tensor, state: torch.Tensor | None = None) -> torch.Tensor:
        """(N, U) total weight of each unit: omega_L(j) * within-resolution weight; rows sum to 1."""
        omega = self.level_weights(state, command)
        omega = omega[..., self.unit_level]
        return self.bin_weights(self.speed_fraction(command)) * omega

    # ---------------------------------------------------------------------------------------- outputs
    def forward(self, state: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """alpha (N, K) = sum_L omega_L sum_j w_Lj(speed) m_Lj(state, command)."""
        weights = self.retrieval_weights(command, state)
        return torch.einsum("nu,unk->nk", weights.to(state.dtype), self.unit_outputs(state, command))

    def coefficients(self, state: torch.Tensor, command: torch.Tensor) -> torch.Tensor:
        """alpha (N, K), the same as calling the memory."""
        return self(state, command)

    def field(self, speeds: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """(S, K) alpha for forward commands (speed, 0, 0) at fixed state features (1 or S, F): the heatmap."""
        command = torch.zeros(speeds.shape[0], 3, dtype=state.dtype, device=state.device)
        command[:, 0] = speeds
        return self(state.expand(speeds.shape[0], -1), command)
