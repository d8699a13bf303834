"""GaitWave and the composed GaitSpan actor: phase accumulators, coefficient memory, seed queries, variants."""

from __future__ import annotations

import math

import onnxruntime as ort
import pytest
import torch

from gaitspan.envs.gait import (
    GaitClock,
    mirror_wave_phase_features,
    scaled_phases,
    wave_phase_features,
)
from gaitspan.envs.math import wrap_to_pi
from gaitspan.policies.gaitspan_actor import (
    GaitSpanActor,
    GaitSpanActorConfig,
    gaitspan_payload,
)
from gaitspan.policies.gaitwave import CoefficientMemory, MemoryConfig
from gaitspan.policies.loading import load_gaitspan_policy
from gaitspan.policies.seed import MLPSpec, ObsLayout, SeedPolicy, save_seed_checkpoint

SCALES = (1.0, 1.25, 1.5, 2.0)
PI = math.pi
pytestmark = pytest.mark.usefixtures("single_thread")  # conftest: one torch thread per test


# ------------------------------------------------------------------------------------ phase accumulators
def test_scaled_phases_hand_values():
    cycles = torch.tensor([0.1, 0.5, 0.0])
    standing = torch.tensor([False, False, True])
    phases = scaled_phases(cycles, standing, SCALES)
    assert phases.shape == (3, 4, 2)
    expected = torch.tensor([
        # c = 0.1: left 2 pi rho 0.1, right that + pi (wrapped)
        [[0.2 * PI, -0.8 * PI], [0.25 * PI, -0.75 * PI], [0.3 * PI, -0.7 * PI], [0.4 * PI, -0.6 * PI]],
        # c = 0.5: rho 1 -> (pi, 2 pi) wraps to (-pi, 0); rho 1.5 -> (1.5 pi, 2.5 pi) = (-0.5 pi, 0.5 pi)
        [[-PI, 0.0], [-0.75 * PI, 0.25 * PI], [-0.5 * PI, 0.5 * PI], [0.0, -PI]],
        # standing: pi for both feet at every scale
        [[PI, PI]] * 4,
    ])
    # Phases on the wrap (+-pi) may land on either side: compare on the circle.
    assert (wrap_to_pi(phases - expected).abs() < 1e-5).all()
    assert (phases[2] == PI).all()
    # The offset is added after scaling: at rho = 2 the feet stay in anti-phase.
    assert torch.allclose(torch.cos(phases[:2, 3, 0] - phases[:2, 3, 1]), torch.tensor(-1.0), atol=1e-5)


def test_scale_one_is_the_gait_clock():
    clock = GaitClock(64, dt=0.02, device="cpu", period=1.0)
    command = torch.zeros(64, 3)
    command[:48, 0] = torch.linspace(0.1, 2.0, 48)  # the last 16 envs stand
    clock.reset(torch.arange(64), command)
    clock.period = torch.linspace(0.8, 1.25, 64)
    for _ in range(137):  # past several wraps
        clock.advance(command)
    phases = scaled_phases(clock.cycles, clock.standing, SCALES)
    assert torch.equal(phases[:, 0], clock.phase)
    assert (phases[48:] == PI).all() and clock.standing[48:].all()


def test_no_jump_when_the_base_phase_wraps():
    cycles = torch.linspace(0.0, 3.0, 30001)  # step 1e-4 cycles, crosses many wraps of the rho = 1 phase
    standing = torch.zeros_like(cycles, dtype=torch.bool)
    features = wave_phase_features(scaled_phases(cycles, standing, SCALES))
    step = (features[1:] - features[:-1]).abs().max()
    assert step < 2 * PI * 2.0 * 1e-4 * 1.01  # Lipschitz bound of sin/cos at the fastest scale
    # The paper's literal rho * wrap(phi) does jump at the wrap (what the accumulators avoid).
    naive = 1.25 * wrap_to_pi(2 * PI * cycles)
    assert (torch.sin(naive[1:]) - torch.sin(naive[:-1])).abs().max() > 0.5


def test_wave_phase_feature_order_and_mirror():
    phases = torch.tensor([[[0.3, -1.2], [2.0, 0.7]]])  # (N=1, K=2, 2)
    features = wave_phase_features(phases)
    s, c = torch.sin(phases[0]), torch.cos(phases[0])
    assert torch.equal(features[0], torch.stack([s[0, 0], s[0, 1], c[0, 0], c[0, 1],
                                                 s[1, 0], s[1, 1], c[1, 0], c[1, 1]]))
    assert torch.equal(mirror_wave_phase_features(features), wave_phase_features(phases.flip(-1)))


# ------------------------------------------------------------------------------------------- the memory
def randomised(memory: CoefficientMemory, scale: float = 0.3, seed: int = 0) -> CoefficientMemory:
    """Units whose outputs differ by O(scale) from each other (the init makes them all ~beta)."""
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in memory.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * scale)
    return memory


def forward_command(speeds: torch.Tensor) -> torch.Tensor:
    return torch.stack([speeds, torch.zeros_like(speeds), torch.zeros_like(speeds)], dim=-1)


def test_memory_starts_at_beta_and_seed():
    state = torch.randn(32, 10)
    command = forward_command(torch.linspace(0.0, 2.5, 32))
    beta = CoefficientMemory(10, 4, MemoryConfig(init="beta"))(state, command)
    seed = CoefficientMemory(10, 4, MemoryConfig(init="seed"))(state, command)
    assert (beta - torch.tensor([1.0, 0.25, 0.10, 0.05])).abs().max() < 1e-2
    assert (seed - torch.tensor([1.0, 0.0, 0.0, 0.0])).abs().max() < 1e-2
    assert CoefficientMemory(10, 4).num_units == 14
    assert torch.allclose(CoefficientMemory(10, 4).level_weights(), torch.full((3,), 1 / 3))


def test_grouped_units_equal_a_loop_over_units():
    memory = randomised(CoefficientMemory(7, 4, MemoryConfig(hidden_dims=(16, 8))))
    state, command = torch.randn(5, 7), forward_command(torch.rand(5) * 2.2)
    grouped = memory.unit_outputs(state, command)
    x = torch.cat([state, command], -1)
    for j in range(memory.num_units):
        h = x @ memory.weights[0][j] + memory.biases[0][j]
        for w, b in zip(memory.weights[1:], memory.biases[1:]):
            h = torch.nn.functional.silu(h) @ w[j] + b[j]
        assert torch.allclose(grouped[j], h, atol=1e-5)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_retrieval_is_continuous_in_speed(seed):
    memory = randomised(CoefficientMemory(6, 4), seed=seed)
    speeds = torch.arange(0, 2201) * 1e-3  # 1 mm/s grid over [0, 2.2]
    state = torch.randn(1, 6, generator=torch.Generator().manual_seed(seed))
    alpha = memory.field(speeds, state)
    spread = (alpha.max(0).values - alpha.min(0).values).max()
    assert spread > 0.5  # the units really disagree, so a switch between them would show
    # Steepest blend (8 bins, at an edge): d w / d u = 2 L / (4 tau) = 50, i.e. 2.3e-2 per mm/s, times
    # omega = 1/3; the three levels together stay below ~2e-2 of the units' spread per mm/s.
    assert (alpha[1:] - alpha[:-1]).abs().max() < 3e-2 * spread
    # The hard-partition ablation with the same weights jumps at bin edges.
    memory.cfg = MemoryConfig(retrieval="hard")
    hard = memory.field(speeds, state)
    assert (hard[1:] - hard[:-1]).abs().max() > 0.3 * spread


def test_retrieval_weights_at_centres_and_edges():
    memory = CoefficientMemory(3, 4)
    weights = memory.retrieval_weights(forward_command(torch.tensor([0.55, 1.1])))  # u = 0.25 and 0.5
    assert torch.allclose(weights.sum(-1), torch.ones(2))
    third = 1 / 3
    # u = 0.25: centre of the first 2-bin unit; between units 1 and 2 of the 8-bin level (0.1875, 0.3125).
    assert abs(weights[0, 0] - third) < 1e-5 and abs(weights[0, 1]) < 1e-5
    assert abs(weights[0, 6 + 1] - third / 2) < 1e-5 and abs(weights[0, 6 + 2] - third / 2) < 1e-5
    # u = 0.5: the edge of the 2-bin level, 50/50.
    assert abs(weights[1, 0] - third / 2) < 1e-5 and abs(weights[1, 1] - third / 2) < 1e-5


def test_memory_reduces_to_coarse_bins_at_their_centres():
    memory = randomised(CoefficientMemory(5, 4, MemoryConfig(resolution_weights="constant")))
    with torch.no_grad():
        memory.level_logits.copy_(torch.tensor([100.0, -100.0, -100.0]))  # only resolution 2 weighted
    state = torch.randn(2, 5)
    command = forward_command(torch.tensor([0.25 * 2.2, 0.75 * 2.2]))
    alpha = memory(state, command)
    units = memory.unit_outputs(state, command)
    assert (alpha[0] - units[0, 0]).abs().max() < 1e-3
    assert (alpha[1] - units[1, 1]).abs().max() < 1e-3
    assert (units[0, 0] - units[1, 0]).abs().max() > 0.05  # the two coarse units are distinguishable


# --------------------------------------------------------------------------------------- the actor
G1_LAYOUT = ObsLayout.for_seed(29, 0.25, 0.05)  # as conftest loads g1_seed with


def g1_obs_and_clock(n: int, scales=SCALES, vx=None, seed: int = 0):
    """Raw actor observations as the env builds them (seed layout, phase from a GaitClock, then wave_phase),
    with the clock's (cycles, standing)."""
    gen = torch.Generator().manual_seed(seed)
    command = torch.zeros(n, 3)
    command[:, 0] = torch.rand(n, generator=gen) * 2 - 1
    command[:, 2] = (torch.rand(n, generator=gen) - 0.5) * 0.5
    if vx is not None:
        command[:, 0] = vx
    command[: n // 8] = 0.0  # a few standing
    clock = GaitClock(n, 0.02, "cpu")
    clock.reset(torch.arange(n), command)
    for _ in range(int(torch.randint(10, 60, (), generator=gen))):
        clock.advance(command)
    obs = G1_LAYOUT.build(
        actions=torch.randn(n, 29, generator=gen) * 0.5, base_ang_vel=torch.randn(n, 3, generator=gen) * 0.3,
        command=command, phase=clock.phase, dof_pos_rel=torch.randn(n, 29, generator=gen) * 0.1,
        dof_vel=torch.randn(n, 29, generator=gen), projected_gravity=torch.tensor([0.0, 0.0, -1.0]).expand(n, 3),
    )
    if scales:
        obs = torch.cat([obs, wave_phase_features(scaled_phases(clock.cycles, clock.standing, scales))], -1)
    return obs, clock.cycles, clock.standing


def g1_obs(n: int, scales=SCALES, vx=None, seed: int = 0) -> torch.Tensor:
    return g1_obs_and_clock(n, scales, vx, seed)[0]


def make_actor(seed, variant="gaitspan", **kw) -> GaitSpanActor:
    cfg = GaitSpanActorConfig(variant=variant, residual_hidden_dims=(64, 32), **kw)
    return GaitSpanActor(seed, G1_LAYOUT, G1_LAYOUT.dim + 4 * len(cfg.wave_scales), 29, cfg)


def test_actor_reproduces_the_seed_with_alpha_one_hot_and_no_residual(g1_seed):
    actor = make_actor(g1_seed, memory=MemoryConfig(init="seed"), composition="normalised")
    with torch.no_grad():
        actor.memory.weights[-1].zero_()  # alpha exactly (1, 0, 0, 0)
    obs, cycles, standing = g1_obs_and_clock(32)
    bounds = (torch.full((29,), -100.0), torch.full((29,), 100.0))
    with torch.no_grad():
        parts = actor.forward_parts(torch.randn_like(obs), obs)
        action = actor.deterministic_action(torch.randn_like(obs), obs, bounds)
        reference = g1_seed(obs[:, : G1_LAYOUT.dim])
        # Each wave is the seed at its scaled phase, built independently through the layout.
        phases = scaled_phases(cycles, standing, SCALES)
        for k in range(4):
            wave = g1_seed(G1_LAYOUT.with_phase(obs[:, :100], phases[:, k]))
            assert torch.allclose(parts["a_seed"][k], wave, atol=1e-5)
    # alpha is a convex blend of units that all output (1, 0, 0, 0): exact up to the rounding of the weights.
    assert (parts["alpha"] - torch.tensor([1.0, 0.0, 0.0, 0.0])).abs().max() < 1e-6
    assert torch.equal(parts["mean"], torch.zeros(32, 29))
    assert torch.equal(parts["a_seed"][0], reference)  # the seed sees its own observation bit for bit
    assert (action - reference).abs().max() < 1e-5 * reference.abs().max()
    assert (parts["a_seed"][3] - reference).abs().max() > 0.1  # the rho = 2 wave is a different action


def test_seed_is_frozen_under_an_optimiser_step(g1_seed):
    actor = make_actor(g1_seed)
    seed_before = {k: v.clone() for k, v in actor.seed.state_dict().items()}
    trainable_before = {n: p.detach().clone() for n, p in actor.named_parameters()}
    assert trainable_before and not any(n.startswith("seed.") for n in trainable_before)
    optimiser = torch.optim.AdamW(actor.parameters(), lr=1e-2)
    obs = g1_obs(16)
    mean, log_std, base = actor(obs * 0.5, obs)
    assert base.requires_grad and not actor.forward_parts(obs, obs)["a_seed"].requires_grad
    (mean.square().sum() + log_std.sum() + base.square().sum()).backward()
    optimiser.step()
    actor.train()
    assert all(torch.equal(v, seed_before[k]) for k, v in actor.seed.state_dict().items())
    assert not actor.seed.training
    moved = [n for n, p in actor.named_parameters() if not torch.equal(p, trainable_before[n])]
    assert any(n.startswith("memory.") for n in moved) and any(n.startswith("residual.") for n in moved)


def test_command_is_clamped_for_the_seed_only(g1_seed):
    actor = make_actor(g1_seed)
    randomised(actor.memory)
    seen = {}
    actor.seed.register_forward_pre_hook(lambda _, args: seen.update(seed=args[0].clone()))
    actor.memory.register_forward_pre_hook(lambda _, args: seen.update(memory=args[1].clone()))
    fast, at_limit = g1_obs(8, vx=2.0), g1_obs(8, vx=1.0)
    with torch.no_grad():
        alpha_fast = actor.forward_parts(fast, fast)["alpha"]
        seed_fast, memory_fast = seen["seed"], seen["memory"]
        alpha_limit = actor.forward_parts(at_limit, at_limit)["alpha"]
    vx = G1_LAYOUT.slice("command_lin_vel").start
    moving = fast[:, vx] != 0
    assert torch.equal(seed_fast[:, vx], torch.where(moving, 1.0, 0.0).repeat(4))  # K * N rows, all clamped
    assert torch.equal(memory_fast[:, 0], fast[:, vx])  # the memory sees 2.0
    assert torch.equal(seed_fast, seen["seed"])  # same seed input at 1.0 and 2.0 commanded
    assert (alpha_fast[moving] - alpha_limit[moving]).abs().max() > 0  # but different coefficients


def test_vanilla_is_seed_plus_residual(g1_seed):
    actor = make_actor(g1_seed, variant="vanilla")
    assert actor.memory is None and actor.obs_dim == G1_LAYOUT.dim
    with torch.no_grad():
        actor.residual.mean_head.weight.normal_(0.0, 0.1)
    obs = g1_obs(16, scales=(), vx=1.6)
    obs_norm = torch.randn_like(obs)
    low, high = torch.full((29,), -3.0), torch.full((29,), 4.0)
    with torch.no_grad():
        action = actor.deterministic_action(obs_norm, obs, (low, high))
        lin, yaw = obs[:, G1_LAYOUT.slice("command_lin_vel")], obs[:, G1_LAYOUT.slice("command_ang_vel")]
        seed_obs = G1_LAYOUT.with_command(obs, torch.cat([lin.clamp(-1, 1), yaw], -1))
        a_seed = g1_seed(seed_obs)
        mean, _ = actor.residual(torch.cat([obs_norm, 0.25 * a_seed], -1))
        parts = actor.forward_parts(obs_norm, obs)
    assert parts["a_seed"].shape == (1, 16, 29) and torch.equal(parts["alpha"], torch.ones(16, 1))
    assert mean.abs().max() > 0.01
    assert torch.allclose(action, (a_seed + 3.5 * torch.tanh(mean)).clamp(low, high), atol=1e-6)


def test_variants_build_their_memories(g1_seed):
    assert make_actor(g1_seed, variant="hardcoded_phase_scaling").memory is None
    for variant, units, hard in (("single_scale_16", 16, False), ("global", 1, False), ("hard_partition", 8, True)):
        actor = make_actor(g1_seed, variant=variant)
        assert actor.memory.num_units == units and (actor.memory.cfg.retrieval == "hard") == hard
        obs = g1_obs(4)
        with torch.no_grad():
            assert actor(obs, obs)[2].shape == (4, 29)


# --------------------------------------------------------------------------------------- checkpoint
def test_payload_round_trip_with_onnx_seed(g1_seed, g1_seed_path, tmp_path):
    actor = make_actor(g1_seed)
    with torch.no_grad():
        for p in actor.residual.mean_head.parameters():
            p.normal_(0.0, 0.05)
    obs = g1_obs(8)
    mean, std = obs.mean(0), obs.std(0) + 0.1
    bounds = (torch.full((29,), -5.0), torch.full((29,), 5.0))
    payload = gaitspan_payload(actor, {"mean": mean, "var": std.square()}, bounds, seed_file=g1_seed_path)
    torch.save(payload, tmp_path / "policy.pt")
    policy = load_gaitspan_policy(torch.load(tmp_path / "policy.pt", weights_only=True))
    with torch.no_grad():
        expected = actor.deterministic_action(((obs - mean) / (std + 1e-2)).clamp(-10, 10), obs, bounds)
        assert torch.allclose(policy(obs), expected, atol=1e-6)
    assert policy.metadata.source == "fastsac_g1_29dof.onnx"
    # One exported graph (normaliser + 4 seed queries + memory + residual) that onnxruntime runs alike.
    path = policy.export_onnx(tmp_path / "policy.onnx", dynamic_batch=True)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    with torch.no_grad():
        ours = policy(obs).numpy()
    assert abs(session.run(None, {"actor_obs": obs.numpy()})[0] - ours).max() < 1e-4


def test_payload_round_trip_with_project_seed(tmp_path):
    layout = ObsLayout.for_seed(3, 1.0, 1.0)
    spec = MLPSpec(layout.dim, 3, (16,))
    gen = torch.Generator().manual_seed(0)
    weights = {"layers.0.weight": torch.randn(16, layout.dim, generator=gen), "layers.0.bias": torch.zeros(16),
               "norms.0.weight": torch.ones(16), "norms.0.bias": torch.zeros(16),
               "layers.1.weight": torch.randn(3, 16, generator=gen), "layers.1.bias": torch.zeros(3)}
    seed = SeedPolicy.from_checkpoint(save_seed_checkpoint(tmp_path / "s.pt", spec, weights, {}, layout))
    cfg = GaitSpanActorConfig(residual_hidden_dims=(8,), memory=MemoryConfig(hidden_dims=(4,)))
    actor = GaitSpanActor(seed, None, layout.dim + 16, 3, cfg)
    payload = gaitspan_payload(actor, None, (torch.full((3,), -2.0), torch.full((3,), 2.0)))  # no seed file
    policy = load_gaitspan_policy(payload)
    obs = torch.randn(5, layout.dim + 16)
    with torch.no_grad():
        assert torch.equal(policy(obs), actor.deterministic_action(obs, obs, (policy.action_low, policy.action_high)))
