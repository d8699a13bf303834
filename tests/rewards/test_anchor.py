"""Self-anchored regularization: each term on hand cases, the EMA prototypes, gradients."""

import math

import pytest
import torch

from gaitspan.rewards.anchor import (
    AnchorConfig,
    AnchorInputs,
    PhasePrototypes,
    as_reward_terms,
    coefficient_anchor,
    coefficient_weight,
    cosine_similarity,
    phase_bin,
    residual_compactness,
    seed_anchor,
    self_anchored_loss,
    self_similarity_features,
    temporal_consistency,
)
from gaitspan.rewards.hslip import dynamic_gate

BETA = torch.tensor([1.0, 0.25, 0.10, 0.05])


def test_seed_anchor_zero_on_the_seed_and_gated():
    a_seed = torch.tensor([[0.3, -0.2, 0.1]] * 3)
    assert torch.equal(seed_anchor(a_seed, a_seed, torch.ones(3)), torch.zeros(3))
    a = a_seed + torch.tensor([0.1, 0.0, -0.2])  # ||a - a_seed||^2 = 0.05
    g_seed = torch.tensor([1.0, 0.5, 0.0])
    assert torch.allclose(seed_anchor(a, a_seed, g_seed), torch.tensor([0.05, 0.025, 0.0]))


def test_seed_gate_is_one_minus_dynamic_gate():
    g_seed = 1.0 - dynamic_gate(torch.tensor([[0.5, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    assert g_seed[0] > 0.99 and g_seed[1] < 0.01


def test_residual_compactness():
    assert torch.allclose(residual_compactness(torch.tensor([[3.0, -4.0], [0.0, 0.0]])), torch.tensor([25.0, 0.0]))


def test_cosine_similarity_with_eps_is_zero_for_zero_vectors():
    x = torch.tensor([[1.0, 0.0], [0.0, 0.0], [1.0, 1.0]])
    y = torch.tensor([[2.0, 0.0], [0.0, 0.0], [-1.0, -1.0]])
    assert torch.allclose(cosine_similarity(x, y), torch.tensor([1.0, 0.0, -1.0]), atol=1e-5)


def test_temporal_consistency_zero_when_as_smooth_as_the_seed_positive_when_less():
    seed_prev = torch.tensor([[1.0, 0.0, 0.0]])
    seed_now = torch.tensor([[math.cos(0.2), math.sin(0.2), 0.0]])  # seed turns by 0.2 rad
    # policy that evolves exactly like the seed (scaled): zero
    assert temporal_consistency(2 * seed_now, 2 * seed_prev, seed_now, seed_prev).item() == pytest.approx(0.0, abs=1e-6)
    # smoother than the seed (no change at all): still zero, ReLU
    assert temporal_consistency(seed_prev, seed_prev, seed_now, seed_prev).item() == 0.0
    # policy flips its action while the seed barely changes: sim 1-ish vs -1
    flip = temporal_consistency(-seed_prev, seed_prev, seed_now, seed_prev).item()
    assert flip == pytest.approx(math.cos(0.2) + 1.0, abs=1e-5)


def test_coefficient_anchor_zero_at_beta_and_stronger_at_low_speed():
    alpha = BETA.expand(2, 4)
    w = coefficient_weight(torch.tensor([0.0, 1.0]), 0.1)
    assert torch.equal(coefficient_anchor(alpha, BETA, w), torch.zeros(2))
    off = alpha + torch.tensor([0.0, 0.2, 0.0, 0.0])
    g = dynamic_gate(torch.tensor([[0.3, 0.0, 0.0], [2.0, 0.0, 0.0]]))
    loss = coefficient_anchor(off, BETA, coefficient_weight(g, 0.1))
    assert loss[0] > 5 * loss[1] > 0
    assert loss[0].item() == pytest.approx((1.0 - g[0].item() + 0.1) * 0.04, rel=1e-5)


def test_phase_bins():
    b = phase_bin(torch.tensor([-math.pi, -math.pi + 1e-4, 0.0, math.pi - 1e-4, math.pi]), 8)
    assert b.tolist() == [0, 0, 4, 7, 0]


def test_prototypes_ema_hand_case():
    mu = 0.1
    protos = PhasePrototypes(num_bins=4, feature_dim=2, momentum=mu)
    phase = torch.tensor([-math.pi + 0.1, -math.pi + 0.2, 0.1])  # bins 0, 0, 2
    f = torch.tensor([[1.0, 0.0], [3.0, 2.0], [5.0, 5.0]])
    assert torch.equal(protos.loss(f, phase), torch.zeros(3))  # nothing seen yet
    protos.update(f, phase)
    assert torch.allclose(protos.prototypes[0], torch.tensor([2.0, 1.0]))  # first update: batch mean
    assert torch.allclose(protos.prototypes[2], torch.tensor([5.0, 5.0]))
    assert protos.initialized.tolist() == [True, False, True, False]
    protos.update(torch.tensor([[4.0, 3.0]]), torch.tensor([-math.pi + 0.3]))
    expected = (1 - mu) * torch.tensor([2.0, 1.0]) + mu * torch.tensor([4.0, 3.0])
    assert torch.allclose(protos.prototypes[0], expected)
    assert torch.allclose(protos.prototypes[2], torch.tensor([5.0, 5.0]))  # untouched bin
    # several envs in one bin: one EMA step towards their mean
    protos.update(torch.tensor([[0.0, 0.0], [2.0, 2.0]]), torch.tensor([0.1, 0.2]))
    assert torch.allclose(protos.prototypes[2], (1 - mu) * torch.tensor([5.0, 5.0]) + mu * torch.tensor([1.0, 1.0]))
    assert set(protos.state_dict()) == {"prototypes", "initialized"}  # saved with checkpoints


def test_prototype_loss_gradient_flows_to_features_only():
    protos = PhasePrototypes(num_bins=2, feature_dim=3, momentum=0.5)
    phase = torch.tensor([-1.0, 1.0])
    protos.update(torch.tensor([[1.0, 2.0, 3.0], [0.0, -1.0, 0.5]]), phase)
    f = torch.tensor([[0.0, 2.0, 5.0], [1.0, 1.0, 1.0]], requires_grad=True)
    loss = protos.loss(f, phase)
    assert torch.allclose(loss, torch.tensor([1.0 + 0.0 + 4.0, 1.0 + 4.0 + 0.25]))
    loss.sum().backward()
    proto = protos.prototypes[protos.bins(phase)]
    assert torch.allclose(f.grad, 2 * (f.detach() - proto))
    assert not protos.prototypes.requires_grad
    protos.update(f, phase)  # updating from a grad-requiring feature builds no graph
    assert protos.prototypes.grad_fn is None


def test_self_similarity_features_layout():
    q, dq, g = torch.ones(2, 3), torch.full((2, 3), 10.0), torch.tensor([[0.0, 0.0, -1.0]] * 2)
    f = self_similarity_features(q, dq, g, default_pose=torch.full((3,), 0.5), dof_vel_scale=0.05)
    assert f.shape == (2, 9)
    assert torch.allclose(f[0], torch.tensor([0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0, 0.0, -1.0]))


def _inputs(n: int = 3, d: int = 4) -> AnchorInputs:
    torch.manual_seed(0)
    return AnchorInputs(
        actions=torch.randn(n, d),
        seed_actions=torch.randn(n, d),
        residual=torch.randn(n, d),
        last_actions=torch.randn(n, d),
        last_seed_actions=torch.randn(n, d),
        alpha=BETA + 0.1 * torch.randn(n, 4),
        g_dyn=torch.tensor([0.0, 0.5, 1.0])[:n],
        features=torch.randn(n, 5),
        phase=torch.tensor([-2.0, 0.0, 2.0])[:n],
    )


def test_self_anchored_loss_sums_weighted_parts():
    x, cfg = _inputs(), AnchorConfig(lambda_sa=2.0)
    protos = PhasePrototypes(cfg.num_phase_bins, 5, cfg.prototype_momentum)
    protos.update(x.features + 1.0, x.phase)
    total, terms = self_anchored_loss(x, cfg, protos)
    assert set(terms) == {"seed_anchor", "residual", "self_similarity", "temporal", "coefficient"}
    assert torch.allclose(total, sum(terms.values()))
    assert torch.allclose(terms["residual"], 2.0 * cfg.residual * residual_compactness(x.residual))
    assert torch.allclose(terms["self_similarity"], torch.full((3,), 2.0 * cfg.self_similarity * 5.0))
    assert terms["seed_anchor"][2] == 0.0  # g_seed = 0 at full dynamic gate


def test_switched_off_terms_are_skipped():
    x = _inputs()
    cfg = AnchorConfig(self_similarity=0.0, temporal=0.0)
    _, terms = self_anchored_loss(x, cfg)  # no prototypes needed when self-similarity is off
    assert set(terms) == {"seed_anchor", "residual", "coefficient"}
    with pytest.raises(ValueError):
        self_anchored_loss(x, AnchorConfig())


def test_actions_get_gradients_and_reward_terms_are_negative_dt_scaled():
    x = _inputs()
    x.actions.requires_grad_(True)
    total, terms = self_anchored_loss(x, AnchorConfig(self_similarity=0.0))
    total.sum().backward()
    assert x.actions.grad is not None and x.actions.grad.abs().sum() > 0
    rewards = as_reward_terms(terms, dt=0.02)
    assert set(rewards) == {f"sa_{k}" for k in terms}
    assert torch.allclose(rewards["sa_residual"], -0.02 * terms["residual"].detach())
