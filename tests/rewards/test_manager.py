"""The reward manager: weight x dt x gate x term on hand cases, switches by name, episode sums, and a term
added through config alone reaching the env's reward and its per-episode logs; every table's config refuses an
unknown name in one line (the growth env's SA table from config: tests/envs/test_growth_env_terms.py)."""

import dataclasses

import pytest
import torch

from gaitspan.config.rewards import (
    HSLIP_TERM_NAMES,
    SA_TERM_NAMES,
    TASK_TERM_NAMES,
    AnchorConfig,
    GateConfig,
    HSlipConfig,
    TaskRewardConfig,
)
from gaitspan.errors import ConfigError
from gaitspan.rewards.manager import RewardManager, RewardTerm, dynamic_gate, regime_gates


def _ones(state, scale: float = 1.0):
    return torch.full((3,), scale)


def test_weight_dt_gate_and_params():
    g_dyn = torch.tensor([0.0, 0.5, 1.0])
    terms = {"plain": RewardTerm(_ones, 2.0), "running": RewardTerm(_ones, 2.0, "dyn"),
             "walking": RewardTerm(_ones, 2.0, "seed", {"scale": 3.0}), "off": RewardTerm(_ones, 0.0)}
    manager = RewardManager(terms, dt=0.1, num_envs=3)
    total, parts = manager.compute(None, regime_gates(g_dyn))
    assert set(parts) == {"plain", "running", "walking"}  # zero weights are not computed
    assert torch.allclose(parts["plain"], torch.full((3,), 0.2))
    assert torch.allclose(parts["running"], torch.tensor([0.0, 0.1, 0.2]))
    assert torch.allclose(parts["walking"], torch.tensor([0.6, 0.3, 0.0]))
    assert torch.allclose(total, parts["plain"] + parts["running"] + parts["walking"])


def test_episode_sums_are_means_of_the_ended_envs_and_restart():
    manager = RewardManager({"plain": RewardTerm(_ones, 1.0)}, dt=0.5, num_envs=3)
    for _ in range(4):
        manager.compute(None, regime_gates(torch.zeros(3)))
    assert manager.pop_episode(torch.tensor([0, 2])) == {"rew_plain": 2.0}
    manager.compute(None, regime_gates(torch.zeros(3)))
    assert torch.allclose(manager.sums.sums["plain"], torch.tensor([0.5, 2.5, 0.5]))


def test_the_gate_is_half_at_its_centre():
    command = torch.tensor([[1.1, 0.0, 0.0], [0.0, 2.0, 0.3], [0.2, 0.0, 0.0]])
    g = dynamic_gate(command, GateConfig(center=1.1, width=0.1))
    assert torch.isclose(g[0], torch.tensor(0.5)) and g[1] > 0.99 and g[2] < 1e-3


def _upright(state):
    """A term a user adds: 1 - |g_xy|^2 of the root (1 when level)."""
    return 1.0 - state.projected_gravity[:, :2].square().sum(-1)


@pytest.mark.usefixtures("assets")
def test_a_term_added_through_config_alone_is_summed_and_logged():
    from gaitspan.config.env import EnvConfig
    from gaitspan.envs.locomotion import LocomotionEnv

    rewards = dataclasses.replace(TaskRewardConfig.walking(), extra={"upright": RewardTerm(_upright, 0.5)})
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=2, nthread=1, episode_s=0.1, rewards=rewards))
    env.reset()
    episode = None
    for _ in range(5):  # 0.1 s episodes of 5 steps: the last step ends both
        _, _, reward, done, info = env.step(torch.zeros(2, env.num_actions))
        assert "upright" in info["reward_terms"]
        assert torch.allclose(reward, sum(info["reward_terms"].values()))
        assert torch.all(info["reward_terms"]["upright"] > 0.4 * env.dt)
        episode = info.get("episode", episode)
    assert bool(done.all()) and "rew_upright" in episode  # the runner writes episode/rew_upright to TensorBoard
    assert 0.4 * 5 * env.dt < episode["rew_upright"] <= 0.5 * 5 * env.dt + 1e-6
    with pytest.raises(ConfigError, match="^extra task terms alive: already terms of the task table"):
        dataclasses.replace(rewards, extra={"alive": RewardTerm(_upright, 1.0)})  # refused before any env is built


def test_the_config_knows_each_tables_names():
    """The configs check `disabled` against name lists (no torch at config time): they are the declared terms."""
    from gaitspan.rewards.anchor import PhasePrototypes, sa_reward_terms
    from gaitspan.rewards.hslip import hslip_reward_terms
    from gaitspan.rewards.task import reward_terms

    assert tuple(reward_terms(TaskRewardConfig.general())) == TASK_TERM_NAMES
    assert tuple(reward_terms(TaskRewardConfig())) == TASK_TERM_NAMES + HSLIP_TERM_NAMES
    assert tuple(hslip_reward_terms(HSlipConfig())) == HSLIP_TERM_NAMES
    assert tuple(sa_reward_terms(AnchorConfig(), PhasePrototypes(4, 3))) == SA_TERM_NAMES


@pytest.mark.parametrize("make, message", [
    (lambda: TaskRewardConfig(disabled=("feet_orient",)), "TaskRewardConfig.disabled: no task term named feet_orient;"
     " the task terms are tracking_lin_vel, tracking_ang_vel, feet_phase,"),
    (lambda: HSlipConfig(disabled=("sa_temporal",)), "HSlipConfig.disabled: no H-SLIP term named sa_temporal "
     "(sa_temporal is in the SA table); the H-SLIP terms are global_slip_comp,"),
    (lambda: AnchorConfig(disabled=("temporal",)), "--anchor.disabled: no SA term named temporal; the SA terms are "
     "sa_seed_anchor, sa_residual, sa_self_similarity, sa_temporal"),
    (lambda: AnchorConfig(extra={"mine": RewardTerm(_upright, -1.0)}, disabled=("mine", "yours")),
     "--anchor.disabled: no SA term named yours; the SA terms are sa_seed_anchor, sa_residual, sa_self_similarity, "
     "sa_temporal, mine"),
])
def test_an_unknown_name_is_one_line_at_config_time(make, message):
    with pytest.raises(ConfigError) as err:
        make()
    assert str(err.value).startswith(message) and "\n" not in str(err.value)
