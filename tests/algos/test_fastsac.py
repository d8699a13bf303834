"""FastSAC: hand-checked pieces (projection, Polyak, squashing, normaliser, symmetry) and a learning test."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch.distributions import (
    AffineTransform,
    Normal,
    TanhTransform,
    TransformedDistribution,
)
from toy_envs import PointMassReach, evaluate_return

from gaitspan.algos.fastsac import FastSAC, FastSACConfig, fastsac_preset
from gaitspan.algos.networks import GaussianActor, polyak_update, project_categorical
from gaitspan.algos.normalizer import EmpiricalNormalizer
from gaitspan.algos.replay import ReplayBuffer, TransitionBatch
from gaitspan.algos.symmetry import SymmetryAugmenter
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.runner_base import RunConfig

SUPPORT = torch.linspace(-20.0, 20.0, 101)  # paper support: atoms 0.4 apart, atom 50 is 0
pytestmark = pytest.mark.usefixtures("single_thread")  # conftest: one torch thread per test


def tiny_cfg(**overrides) -> FastSACConfig:
    base = dataclasses.replace(
        fastsac_preset("cpu"), actor_hidden_dims=(32, 32), critic_hidden_dims=(32, 32), batch_size=64
    )
    return dataclasses.replace(base, **overrides)


def one_hot(index: int, batch: int = 1) -> torch.Tensor:
    probs = torch.zeros(batch, 101)
    probs[:, index] = 1.0
    return probs


# ---------------------------------------------------------------- categorical projection
def test_projection_reward_shifts_mass_to_the_neighbouring_atoms():
    # All mass on z=0, target r + 0.5 z with r = 1.0 -> value 1.0 = atom 52.5: half on atom 52 (0.8), half on 53 (1.2).
    projected = project_categorical(one_hot(50), 1.0 + 0.5 * SUPPORT[None], -20.0, 20.0)
    assert projected[0, 52].item() == pytest.approx(0.5, abs=1e-5)
    assert projected[0, 53].item() == pytest.approx(0.5, abs=1e-5)
    assert projected.sum().item() == pytest.approx(1.0, abs=1e-6)


def test_projection_onto_an_atom_and_clipping_at_the_ends():
    # Terminal-like target (all atoms collapse to r): r = -3.2 is exactly atom 42.
    onto_atom = project_categorical(torch.full((1, 101), 1 / 101), torch.full((1, 101), -3.2), -20.0, 20.0)
    assert onto_atom[0, 42].item() == pytest.approx(1.0, abs=1e-4)
    above = project_categorical(one_hot(10), torch.full((1, 101), 50.0), -20.0, 20.0)
    below = project_categorical(one_hot(90), torch.full((1, 101), -50.0), -20.0, 20.0)
    assert above[0, 100].item() == pytest.approx(1.0) and below[0, 0].item() == pytest.approx(1.0)


def test_projection_preserves_mass_and_mean_inside_the_support():
    gen = torch.Generator().manual_seed(0)
    probs = torch.softmax(torch.randn(256, 101, generator=gen), dim=-1)
    rewards = torch.rand(256, 1, generator=gen) * 10 - 5
    atoms = rewards + 0.7 * SUPPORT[None]  # inside [-19, 19]
    projected = project_categorical(probs, atoms, -20.0, 20.0)
    torch.testing.assert_close(projected.sum(-1), torch.ones(256))
    torch.testing.assert_close((projected * SUPPORT).sum(-1), (probs * atoms).sum(-1), atol=1e-4, rtol=0)


def test_critic_target_ignores_the_next_state_at_terminals():
    agent = FastSAC(3, 4, 2, tiny_cfg())
    rewards, terminals = torch.tensor([1.0, 1.0]), torch.tensor([1.0, 0.0])
    target, _ = agent.critic_target(rewards, terminals, torch.randn(2, 3), torch.randn(2, 4), torch.tensor(0.1))
    assert target.shape == (2, 2, 101)  # (critics, batch, atoms)
    for critic in range(2):  # terminal: exactly the projection of r = 1.0 (atoms 52/53)
        assert target[critic, 0, 52].item() == pytest.approx(0.5, abs=1e-5)
        assert target[critic, 0, 53].item() == pytest.approx(0.5, abs=1e-5)
    # Non-terminal: the target critics' (near-uniform) distribution shrunk by gamma around r spreads mass widely.
    assert (target[:, 1] > 1e-4).sum(-1).min().item() > 50


# ---------------------------------------------------------------- Polyak
def test_polyak_update_math():
    target, source = [torch.zeros(3), torch.full((2,), 4.0)], [torch.ones(3), torch.zeros(2)]
    polyak_update(target, source, 0.125)
    torch.testing.assert_close(target[0], torch.full((3,), 0.125))
    torch.testing.assert_close(target[1], torch.full((2,), 3.5))
    polyak_update(target, source, 0.125)
    torch.testing.assert_close(target[0], torch.full((3,), 1 - 0.875**2))


def test_agent_update_moves_target_critics_by_tau():
    agent = FastSAC(3, 4, 2, tiny_cfg())
    old_target = [p.clone() for p in agent.target_critic.parameters()]
    batch = TransitionBatch(
        torch.randn(16, 3), torch.randn(16, 4), torch.rand(16, 2) * 2 - 1, torch.rand(16), torch.zeros(16),
        torch.randn(16, 3), torch.randn(16, 4),
    )
    agent.update(batch)
    for old, new_target, online in zip(old_target, agent.target_critic.parameters(), agent.critic.parameters()):
        torch.testing.assert_close(new_target, 0.875 * old + 0.125 * online)


# ---------------------------------------------------------------- policy head
def test_log_std_stays_within_bounds_for_extreme_inputs():
    actor = GaussianActor(5, 3, (16, 16), log_std_min=-5.0, log_std_max=0.0)
    with torch.no_grad():
        for p in actor.parameters():
            p.normal_(0.0, 10.0)
    _, log_std = actor(torch.randn(512, 5) * 100)
    assert log_std.min().item() >= -5.0 and log_std.max().item() <= 0.0
    assert log_std.max().item() > -1.0 and log_std.min().item() < -4.0  # the range is actually used


def test_squashed_actions_stay_within_asymmetric_bounds_and_log_prob_matches_torch():
    low, high = torch.tensor([-1.0, -0.2]), torch.tensor([2.0, 0.5])
    agent = FastSAC(4, 4, 2, tiny_cfg(), action_low=low, action_high=high)
    # Zero-initialised mean head: the deterministic action is the centre of the box.
    torch.testing.assert_close(agent.act(torch.randn(8, 4), deterministic=True), ((low + high) / 2).expand(8, 2))
    with torch.no_grad():
        agent.actor.mean_head.bias.copy_(torch.tensor([30.0, -30.0]))  # saturate the tanh
    actions = agent.act(torch.randn(1000, 4))
    assert (actions >= low).all() and (actions <= high).all()
    with torch.no_grad():
        agent.actor.mean_head.bias.copy_(torch.tensor([0.3, -0.4]))
        torch.manual_seed(0)
        obs = torch.randn(256, 4)
        actions, log_prob, _ = agent._sample(obs)
        mean, log_std = agent.actor(obs)
        reference = TransformedDistribution(
            Normal(mean, log_std.exp()), [TanhTransform(), AffineTransform(agent.action_bias, agent.action_scale)]
        )
        inside = torch.minimum(actions - low, high - actions).min(-1).values > 1e-3  # away from the edges
        expected = reference.log_prob(actions).sum(-1)
        torch.testing.assert_close(log_prob[inside], expected[inside], atol=2e-3, rtol=1e-4)


# ---------------------------------------------------------------- normaliser
def test_normalizer_matches_numpy_over_uneven_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal([1.0, -3.0, 50.0], [0.5, 2.0, 10.0], size=(n, 3)) for n in (7, 100, 1, 333)]
    normalizer = EmpiricalNormalizer(3, eps=1e-2, clip=5.0)
    for batch in batches:
        normalizer.update(torch.tensor(batch, dtype=torch.float32))
    everything = np.concatenate(batches)
    np.testing.assert_allclose(normalizer.mean.numpy(), everything.mean(0), rtol=1e-5)
    np.testing.assert_allclose(normalizer.var.numpy(), everything.var(0), rtol=1e-4)
    assert int(normalizer.count) == len(everything)
    x = torch.tensor([[1.0, -3.0, 50.0], [1e6, -1e6, 0.0]])
    expected = ((x.numpy() - everything.mean(0)) / (everything.std(0) + 1e-2)).clip(-5.0, 5.0)
    np.testing.assert_allclose(normalizer(x).numpy(), expected, rtol=1e-4, atol=1e-5)


# ---------------------------------------------------------------- replay and symmetry
def test_replay_buffer_is_circular_per_env():
    buffer = ReplayBuffer(num_envs=2, capacity_per_env=3, num_obs=1, num_priv_obs=1, num_actions=1)
    for step in range(5):
        x = torch.full((2, 1), float(step))
        buffer.add(x, x, x, x[:, 0], torch.zeros(2), x + 1, x + 1)
    assert len(buffer) == 6
    assert sorted(buffer.obs[:, 0, 0].tolist()) == [2.0, 3.0, 4.0]  # steps 0 and 1 overwritten
    batch = buffer.sample(500)
    assert set(batch.obs[:, 0].tolist()) == {2.0, 3.0, 4.0}
    torch.testing.assert_close(batch.next_obs, batch.obs + 1)  # fields of one transition stay together


def test_symmetry_augmentation_doubles_the_batch_with_mirrored_copies():
    env = PointMassReach(4)
    augmenter = SymmetryAugmenter.from_env(env)
    assert augmenter is not None and SymmetryAugmenter.from_env(object()) is None
    batch = TransitionBatch(
        torch.randn(8, 6), torch.randn(8, 9), torch.randn(8, 2), torch.randn(8), torch.zeros(8),
        torch.randn(8, 6), torch.randn(8, 9),
    )
    out = augmenter.augment(batch)
    assert len(out) == 16
    torch.testing.assert_close(out.obs[:8], batch.obs)
    torch.testing.assert_close(out.obs[8:, 1], -batch.obs[:, 1])  # y position flipped
    torch.testing.assert_close(out.obs[8:, 0], batch.obs[:, 0])  # x position kept
    torch.testing.assert_close(out.actions[8:], batch.actions * torch.tensor([1.0, -1.0]))
    torch.testing.assert_close(out.next_priv_obs[8:, 8], batch.next_priv_obs[:, 8])  # distance is invariant
    torch.testing.assert_close(out.rewards, batch.rewards.repeat(2))


def test_train_step_updates_on_mirrored_doubled_batches():
    env = PointMassReach(4)
    agent = FastSAC.from_env(env, tiny_cfg(batch_size=32, num_updates_per_step=3))
    buffer = agent.make_replay_buffer(env.num_envs)
    obs, priv = env.reset()
    for _ in range(10):
        actions, parts = agent.explore(obs)
        next_obs, next_priv, reward, done, _ = env.step(actions, parts)
        buffer.add(obs, priv, actions, reward, torch.zeros(4), next_obs, next_priv)
        obs, priv = next_obs, next_priv
    seen: list[TransitionBatch] = []
    real_update = agent.update
    agent.update = lambda batch: seen.append(batch) or real_update(batch)
    agent.train_step(buffer)
    assert len(seen) == 3 and all(len(b) == 64 for b in seen)
    for b in seen:  # each batch is [originals; their mirror images], not a split of a mirrored big batch
        torch.testing.assert_close(b.obs[32:], env.mirror_obs(b.obs[:32]))
    assert agent.num_critic_updates == 3


# ---------------------------------------------------------------- learning
def test_fastsac_learns_point_mass_reaching(tmp_path):
    """CPU preset with small networks: 64 envs, 800 env steps (51k transitions, 1580 critic steps), ~40 s."""
    cfg = dataclasses.replace(
        fastsac_preset("cpu"), actor_hidden_dims=(64, 64), critic_hidden_dims=(128, 128), batch_size=512
    )
    runner = OffPolicyRunner(PointMassReach(64), cfg, RunConfig(steps=800, seed=0, progress_bar=False), tmp_path)
    result = runner.learn()
    assert result.status == "steps" and result.global_step == 800

    eval_env = PointMassReach(64, random_start_progress=False)
    torch.manual_seed(123)
    random_return = evaluate_return(eval_env, lambda obs: torch.rand(obs.shape[0], 2) * 2 - 1)
    # Hand-written PD controller towards the goal (obs[:, 4:6] = goal - pos, obs[:, 2:4] = velocity).
    oracle_return = evaluate_return(eval_env, lambda obs: (4.0 * obs[:, 4:6] - 0.5 * obs[:, 2:4]).clamp(-1, 1))
    trained_return = evaluate_return(eval_env, lambda obs: runner.agent.act(obs, deterministic=True))
    print(f"\nreturn: random {random_return:.2f}  trained {trained_return:.2f}  PD oracle {oracle_return:.2f}")
    assert trained_return > 3.0 * random_return
    assert trained_return > 0.7 * oracle_return


class OffsetActor(torch.nn.Module):
    """A composed actor in miniature: a fixed deterministic action plus a learned stochastic residual."""

    def __init__(self, offset: torch.Tensor) -> None:
        super().__init__()
        self.residual = GaussianActor(3, 2, (16,))
        self.register_buffer("offset", offset)

    def forward_parts(self, obs_norm, obs_raw):
        mean, log_std = self.residual(obs_norm)
        return {"a_wave": self.offset.expand(obs_norm.shape[0], -1), "mean": mean, "log_std": log_std,
                "residual_scale": None}


def test_pluggable_actor_with_action_offset():
    agent = FastSAC(3, 4, 2, tiny_cfg(), actor=OffsetActor(torch.tensor([0.5, -0.9])))
    # Zero-initialised residual mean: the deterministic action is the offset itself.
    torch.testing.assert_close(agent.act(torch.randn(5, 3), deterministic=True), torch.tensor([[0.5, -0.9]] * 5))
    actions = agent.act(torch.randn(2000, 3))
    assert (actions >= -1).all() and (actions <= 1).all()  # offset + residual is clipped into the bounds
    assert (actions[:, 1] == -1).any()  # the clip is active near the lower bound
    batch = TransitionBatch(
        torch.randn(16, 3), torch.randn(16, 4), torch.rand(16, 2) * 2 - 1, torch.rand(16), torch.zeros(16),
        torch.randn(16, 3), torch.randn(16, 4),
    )
    before = agent.actor.residual.mean_head.weight.clone()
    for _ in range(tiny_cfg().policy_frequency):
        metrics = agent.update(batch)
    assert not torch.equal(before, agent.actor.residual.mean_head.weight)  # the residual head is trained
    assert all(torch.isfinite(v) for v in metrics.values())


def test_composed_actor_gets_raw_obs_and_acts_within_its_bound_around_its_base():
    seen = []

    class RawActor(GaussianActor):
        def forward_parts(self, obs_norm, obs_raw):
            seen.append(obs_raw)
            mean, log_std = super().forward(obs_norm)
            return {"a_wave": torch.full_like(mean, 0.5), "mean": mean, "log_std": log_std,
                    "residual_scale": torch.full_like(mean, 0.1)}

    agent = FastSAC(3, 4, 2, tiny_cfg(), actor=RawActor(3, 2, (8,)))
    agent.observe(torch.randn(100, 3) * 5 + 7, torch.randn(100, 4))  # non-trivial normaliser stats
    obs = torch.full((2, 3), 7.0)
    actions = agent.act(obs)
    torch.testing.assert_close(seen[-1], obs)
    assert ((actions - 0.5).abs() <= 0.1 + 1e-6).all()


def test_explore_returns_the_parts_of_the_pass_it_acted_with():
    """explore() gives (actions, parts): the composed actor runs once and its parts travel to env.step."""
    calls = []

    class CountingActor(OffsetActor):
        def forward_parts(self, obs_norm, obs_raw):
            calls.append(obs_raw)
            return super().forward_parts(obs_norm, obs_raw)

    agent = FastSAC(3, 4, 2, tiny_cfg(), actor=CountingActor(torch.tensor([0.5, -0.9])))
    obs = torch.randn(6, 3)
    actions, parts = agent.explore(obs)
    assert len(calls) == 1 and calls[0] is obs and actions.shape == (6, 2)
    expected = agent.actor.residual(agent.obs_normalizer(obs))
    torch.testing.assert_close(parts["mean"], expected[0])
    torch.testing.assert_close(parts["a_wave"], torch.tensor([[0.5, -0.9]] * 6))
    assert FastSAC(3, 4, 2, tiny_cfg()).explore(obs)[1] is None  # a plain actor has no parts


def test_actor_warmup_updates_only_the_critic():
    cfg = dataclasses.replace(tiny_cfg(), actor_warmup_updates=4, policy_frequency=1)
    agent = FastSAC(3, 4, 2, cfg)
    actor_before = [p.clone() for p in agent.actor.parameters()]
    critic_before = [p.clone() for p in agent.critic.parameters()]
    batch = TransitionBatch(torch.randn(32, 3), torch.randn(32, 4), torch.rand(32, 2) * 2 - 1, torch.randn(32),
                            torch.zeros(32), torch.randn(32, 3), torch.randn(32, 4))
    for _ in range(4):
        agent.update(batch)
    assert all(torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic_before, agent.critic.parameters()))
    agent.update(batch)  # the fifth critic step is past the warm-up: the actor moves
    assert not all(torch.equal(a, b) for a, b in zip(actor_before, agent.actor.parameters()))
