"""A toy walking seed (3 joints, an MLP of 16) and a toy grown policy around it, for the recursive-growth tests:
no MuJoCo, so they run in a second."""

from __future__ import annotations

from pathlib import Path

import torch

from gaitspan.envs.gait import GaitClock, scaled_phases, wave_phase_features
from gaitspan.envs.observations import ObsLayout
from gaitspan.policies.gaitspan_actor import GaitSpanActor, GaitSpanActorConfig, GaitSpanPolicy, gaitspan_payload
from gaitspan.policies.gaitwave import MemoryConfig
from gaitspan.policies.seed import MLPSpec, SeedPolicy, save_seed_checkpoint

LAYOUT = ObsLayout.for_seed(3, 0.25, 0.05)  # 22 columns
JOINTS = ("hip", "knee", "ankle")
ROBOT = "toy"
BOUNDS = (torch.full((3,), -2.0), torch.full((3,), 2.0))
WALK_BOX = {"lin_vel_x": [-1.0, 1.0], "lin_vel_y": [-1.0, 1.0], "ang_vel_yaw": [-1.0, 1.0]}
STAGE1_BOX = {"lin_vel_x": [0.0, 2.2], "lin_vel_y": [-0.3, 0.3], "ang_vel_yaw": [-0.5, 0.5]}
STAGE2_BOX = {"lin_vel_x": [0.0, 3.0], "lin_vel_y": [-0.3, 0.3], "ang_vel_yaw": [-0.5, 0.5]}


def walking_seed_file(folder: Path) -> Path:
    """A project seed .pt of the toy robot, trained (it says) on the walking box."""
    spec = MLPSpec(LAYOUT.dim, 3, (16,))
    gen = torch.Generator().manual_seed(0)
    weights = {"layers.0.weight": 0.5 * torch.randn(16, LAYOUT.dim, generator=gen), "layers.0.bias": torch.zeros(16),
               "norms.0.weight": torch.ones(16), "norms.0.bias": torch.zeros(16),
               "layers.1.weight": torch.randn(3, 16, generator=gen), "layers.1.bias": torch.zeros(3)}
    meta = {"dof_names": list(JOINTS), "command_ranges": WALK_BOX}
    return save_seed_checkpoint(Path(folder) / "walk.pt", spec, weights, meta, LAYOUT)


def actor_cfg(scales: tuple[float, ...] = (1.0, 1.25, 1.5, 2.0), **kw) -> GaitSpanActorConfig:
    """A small composed actor (residual 8, memory 4) over ``scales``."""
    memory = MemoryConfig(hidden_dims=(4,), init="zero", init_output_weight_scale=0.0,
                          beta=(1.0,) + (0.1,) * (len(scales) - 1))  # beta: one per scale (unused by 'zero')
    return GaitSpanActorConfig(scales=scales, residual_hidden_dims=(8,), memory=memory, **kw)


def trained(actor: GaitSpanActor, seed: int = 1) -> GaitSpanActor:
    """``actor`` with its memory and residual moved off their initial values (as after training)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in actor.parameters():
            p.add_(0.2 * torch.randn(p.shape, generator=gen))
    return actor


def grown_payload(seed, scales=(1.0, 1.25, 1.5, 2.0), box=STAGE1_BOX, train: bool = True) -> dict:
    """The payload of a grown policy around ``seed`` (a SeedPolicy or a GrownSeed) with a normaliser and ``box`` as
    its trained command box."""
    cfg = actor_cfg(scales)
    sigma = tuple(getattr(seed, "wave_scales", ()))
    width = LAYOUT.dim + 4 * len(cfg.observed_wave_scales(sigma))
    actor = GaitSpanActor(seed, LAYOUT, width, 3, cfg)
    actor = trained(actor) if train else actor
    gen = torch.Generator().manual_seed(2)
    norm = {"mean": 0.1 * torch.randn(width, generator=gen), "var": 0.5 + torch.rand(width, generator=gen),
            "eps": 1e-2, "clip": 10.0}
    return gaitspan_payload(actor, norm if train else None, BOUNDS, command_ranges=box, robot=ROBOT)


def observations(n: int, scales: tuple[float, ...], seed: int = 0) -> torch.Tensor:
    """Raw actor observations as the env builds them (seed layout with a GaitClock's phase, then the wave_phase
    block of ``scales``); the state is the same for every ``scales`` with the same ``seed``. Commands stay inside
    STAGE1_BOX (a grown seed then sees the true command)."""
    gen = torch.Generator().manual_seed(seed)
    command = torch.stack([2.0 * torch.rand(n, generator=gen), 0.5 * (torch.rand(n, generator=gen) - 0.5),
                           0.8 * (torch.rand(n, generator=gen) - 0.5)], -1)
    command[: n // 8] = 0.0  # a few standing
    clock = GaitClock(n, 0.02, "cpu")
    clock.reset(torch.arange(n), command)
    for _ in range(37):
        clock.advance(command)
    obs = LAYOUT.build(actions=torch.randn(n, 3, generator=gen), base_ang_vel=torch.randn(n, 3, generator=gen),
                       command=command, phase=clock.phase, dof_pos_rel=0.1 * torch.randn(n, 3, generator=gen),
                       dof_vel=torch.randn(n, 3, generator=gen),
                       projected_gravity=torch.tensor([0.0, 0.0, -1.0]).expand(n, 3))
    return torch.cat([obs, wave_phase_features(scaled_phases(clock.cycles, clock.standing, scales))], -1)


def load_walking_seed(path: Path) -> SeedPolicy:
    """The toy walking seed, checked for the toy robot."""
    seed = SeedPolicy.from_checkpoint(path)
    seed.check_robot(JOINTS, ROBOT)
    return seed


def stage_policy(actor: GaitSpanActor) -> GaitSpanPolicy:
    """``actor`` as a deployable policy (no normaliser) in the toy box."""
    return GaitSpanPolicy(actor, None, None, *BOUNDS)
