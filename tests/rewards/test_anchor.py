"""Self-anchored regularization: each term on hand cases, the EMA prototypes, gradients, and the SA table's
terms switched off and added in AnchorConfig alone."""

import math

import pytest
import torch

from gaitspan.rewards.anchor import (
    AnchorConfig,
    AnchorInputs,
    PhasePrototypes,
    coefficient_anchor,
    coefficient_weight,
    cosine_similarity,
    phase_bin,
    residual_compactness,
    sa_reward_terms,
    seed_anchor,
    self_similarity_features,
    temporal_consistency,
)
from gaitspan.errors import ConfigError
from gaitspan.rewards.objective import SelfAnchorTerms
from gaitspan.rewards.manager import RewardManager, RewardTerm, dynamic_gate, regime_gates

BETA = torch.tensor([1.0, 0.25, 0.10, 0.05])


def test_seed_anchor_zero_on_the_seed_and_gated():
    a_seed = torch.tensor([[0.3, -0.2, 0.1]] * 3)
    assert torch.equal(seed_anchor(a_seed, a_seed), torch.zeros(3))
    a = a_seed + torch.tensor([0.1, 0.0, -0.2])  # ||a - a_seed||^2 = 0.05
    assert torch.allclose(seed_anchor(a, a_seed), torch.full((3,), 0.05))
    # As a reward term it is gated by g_seed = 1 - g_dyn: -w dt g_seed ||a - a_seed||^2.
    x = AnchorInputs(actions=a, seed_actions=a_seed, residual=a, last_actions=a, last_seed_actions=a_seed,
                     alpha=torch.zeros(3, 1), g_dyn=torch.tensor([0.0, 0.5, 1.0]))
    cfg = AnchorConfig(residual=0.0, self_similarity=0.0, temporal=0.0)
    manager = RewardManager(sa_reward_terms(cfg, PhasePrototypes(4, 1)), dt=0.02, num_envs=3)
    _, terms = manager.compute(x, regime_gates(x.g_dyn))
    expected = -cfg.seed_anchor * 0.02 * torch.tensor([0.05, 0.025, 0.0])
    assert torch.allclose(terms["sa_seed_anchor"], expected)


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


def _sa(x: AnchorInputs, cfg: AnchorConfig, protos: PhasePrototypes | None = None, dt: float = 0.02):
    protos = protos if protos is not None else PhasePrototypes(cfg.num_phase_bins, 5, cfg.prototype_momentum)
    return RewardManager(sa_reward_terms(cfg, protos), dt, num_envs=x.actions.shape[0]).compute(x, regime_gates(x.g_dyn))


def test_sa_terms_are_negative_dt_weighted_and_sum_to_the_total():
    x, cfg = _inputs(), AnchorConfig(lambda_sa=2.0)
    protos = PhasePrototypes(cfg.num_phase_bins, 5, cfg.prototype_momentum)
    protos.update(x.features + 1.0, x.phase)
    total, terms = _sa(x, cfg, protos)
    assert set(terms) == {"sa_seed_anchor", "sa_residual", "sa_self_similarity", "sa_temporal"}
    assert torch.allclose(total, sum(terms.values()))
    assert torch.allclose(terms["sa_residual"], -0.02 * 2.0 * cfg.residual * residual_compactness(x.residual))
    # every feature is 1 away from its bin's prototype: ||f - fbar||^2 = 5
    assert torch.allclose(terms["sa_self_similarity"], torch.full((3,), -0.02 * 2.0 * cfg.self_similarity * 5.0))
    assert terms["sa_seed_anchor"][2] == 0.0  # g_seed = 0 at full dynamic gate
    assert all(bool((value <= 0).all()) for value in terms.values())  # penalties


def test_switched_off_terms_are_skipped():
    x = _inputs()
    _, terms = _sa(x, AnchorConfig(self_similarity=0.0, temporal=0.0))
    assert set(terms) == {"sa_seed_anchor", "sa_residual"}
    _, none = _sa(x, AnchorConfig(lambda_sa=0.0))
    assert none == {}


def test_a_term_is_switched_off_by_name():
    x, cfg = _inputs(), AnchorConfig()
    manager = RewardManager(sa_reward_terms(cfg, PhasePrototypes(16, 5)), 0.02, 3, disabled=("sa_temporal",))
    assert "sa_temporal" not in manager.terms and "sa_residual" in manager.terms
    assert manager.disabled == ("sa_temporal",)
    with pytest.raises(KeyError, match="no reward term named sa_tempo"):
        RewardManager(sa_reward_terms(cfg, PhasePrototypes(16, 5)), 0.02, 3, disabled=("sa_tempo",))


def _wave_overshoot(x: AnchorInputs) -> torch.Tensor:
    """A term a user adds: sum of |a| beyond 0.5 rad (0 inside the band)."""
    return torch.relu(x.actions.abs() - 0.5).sum(-1)


def test_an_sa_term_added_and_one_switched_off_in_config_alone():
    """What the growth env builds (`SelfAnchorTerms`) from an AnchorConfig with an extra term and a disabled one."""
    x, n, d = _inputs(), 3, 4
    cfg = AnchorConfig(lambda_sa=2.0, extra={"sa_overshoot": RewardTerm(_wave_overshoot, -0.3, "dyn")},
                       disabled=("sa_temporal",))
    step_state = {"dof_pos": torch.zeros(n, d), "dof_vel": torch.zeros(n, d), "projected_gravity": torch.zeros(n, 3),
                  "gait_phase": torch.zeros(n, 2)}

    def step(sa: SelfAnchorTerms) -> dict[str, torch.Tensor]:
        return sa(x.actions, x.seed_actions, torch.zeros(n, d), x.alpha, x.g_dyn, step_state)

    sa = SelfAnchorTerms(cfg, 0.02, n, d, torch.zeros(d))
    terms = step(sa)
    assert set(terms) == {"sa_seed_anchor", "sa_residual", "sa_self_similarity", "sa_overshoot"}
    assert sa.manager.disabled == ("sa_temporal",)
    # its weight is the reward's, times lambda_SA as the table's; gated by g_dyn = (0, 0.5, 1)
    expected = -0.3 * 2.0 * 0.02 * torch.tensor([0.0, 0.5, 1.0]) * torch.relu(x.actions.abs() - 0.5).sum(-1)
    assert torch.allclose(terms["sa_overshoot"], expected) and bool(expected[2] < 0)
    assert torch.allclose(sa.manager.sums.sums["sa_overshoot"], expected)  # in the episode sums (rew_sa_overshoot)
    off = step(SelfAnchorTerms(AnchorConfig(lambda_sa=2.0, extra=cfg.extra, disabled=("sa_overshoot",)), 0.02, n, d,
                               torch.zeros(d)))
    assert "sa_overshoot" not in off and "sa_temporal" in off
    with pytest.raises(ConfigError, match="^extra SA terms sa_residual: already terms of the SA table"):
        AnchorConfig(extra={"sa_residual": RewardTerm(_wave_overshoot, -0.3)})


def test_sa_terms_are_differentiable_in_the_actions():
    x = _inputs()
    x.actions.requires_grad_(True)
    manager = RewardManager(sa_reward_terms(AnchorConfig(self_similarity=0.0), PhasePrototypes(16, 5)), 0.02, 3)
    total = sum(manager.contributions(x, regime_gates(x.g_dyn)).values())
    total.sum().backward()
    assert x.actions.grad is not None and x.actions.grad.abs().sum() > 0
