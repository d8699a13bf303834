"""The growth env's reward tables from config alone (issue #23 item 1): an SA term added in `AnchorConfig.extra` is
in the total the learner sees and in the episode logs (episode/rew_<name>); terms switched off by name on the grow
command line (--task-disabled, --hslip-disabled, --anchor.disabled) are not computed, and each manager names them
(an unknown name is one line at parse time: tests/cli/test_grow_config.py)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from gaitspan import cli
from gaitspan.config.rewards import SA_TERM_NAMES
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.rewards.anchor import AnchorInputs
from gaitspan.rewards.manager import RewardTerm, active_terms
from gaitspan.rewards.task import reward_terms
from gaitspan.train.grow import load_seed
from gaitspan.train.runner_base import IntervalStats

pytestmark = pytest.mark.usefixtures("assets", "single_thread")
ENVS, EPISODE_STEPS = 2, 5  # 0.1 s episodes at 50 Hz: both envs end on the fifth step


def growth_env(*flags: str, anchor_extra: dict | None = None) -> GrowthEnv:
    """The growth env `gaitspan grow FLAGS` trains on (2 envs, no randomisation, 0.1 s episodes), its anchor config
    given ``anchor_extra`` terms."""
    cfg = cli.parse(["grow", "--envs", str(ENVS), "--threads", "1", "--no-randomization",
                     "--residual-hidden-dims", "16", *flags])
    if anchor_extra is not None:
        cfg = dataclasses.replace(cfg, anchor=dataclasses.replace(cfg.anchor, extra=anchor_extra))
    actor_cfg = cfg.actor_config()
    loco = LocomotionEnv(dataclasses.replace(cfg.env_config(actor_cfg.wave_scales), episode_s=0.1))
    actor = GaitSpanActor(load_seed(None, loco), loco.layout, loco.num_obs, loco.num_actions, actor_cfg)
    return GrowthEnv(loco, actor, cfg.anchor)


def act(growth: GrowthEnv, obs: torch.Tensor, gen: torch.Generator) -> tuple[torch.Tensor, dict]:
    """The actor's parts of ``obs`` and an action a_wave + a residual of N(0, 0.2^2) (raw units)."""
    with torch.no_grad():
        parts = growth.actor.forward_parts(obs, obs)
    residual = 0.2 * torch.randn(parts["a_wave"].shape, generator=gen)
    return parts["a_wave"] + residual, parts


def _residual_l1(x: AnchorInputs) -> torch.Tensor:
    """A term a user adds: ||a_res||_1 (rad), a sparser residual than the table's ||a_res||^2."""
    return x.residual.abs().sum(-1)


def test_an_sa_term_added_through_config_alone_is_in_the_total_and_the_episode_logs():
    growth = growth_env(anchor_extra={"sa_residual_l1": RewardTerm(_residual_l1, -0.2)})
    gen, scale, dt = torch.Generator().manual_seed(0), growth.action_scale, growth.dt
    obs, _ = growth.reset()
    episode_sum = torch.zeros(ENVS)
    for step in range(EPISODE_STEPS):
        actions, parts = act(growth, obs, gen)
        obs, _, total, done, info = growth.step(actions, parts)
        terms = info["reward_terms"]
        # -0.2 x lambda_SA (1) x dt x ||a - a_wave||_1 in radians, beside the table's SA terms and the env's
        expected = -0.2 * dt * ((actions - parts["a_wave"]) * scale).abs().sum(-1)
        torch.testing.assert_close(terms["sa_residual_l1"], expected)
        assert set(SA_TERM_NAMES) <= set(terms) and "tracking_lin_vel" in terms
        torch.testing.assert_close(total, torch.stack(list(terms.values())).sum(0))
        episode_sum += expected
        assert bool(done.all()) == (step == EPISODE_STEPS - 1)
    episode = info["episode"]
    assert episode["rew_sa_residual_l1"] == pytest.approx(float(episode_sum.mean()), rel=1e-5)
    assert episode["rew_sa_residual_l1"] < 0.0 and "rew_sa_temporal" in episode
    stats = IntervalStats(torch.device("cpu"))  # what the runner writes to TensorBoard
    stats.add_episodes(torch.zeros(ENVS), torch.full((ENVS,), float(EPISODE_STEPS)), done.float(), episode)
    assert stats.pop_means()["episode/rew_sa_residual_l1"] == pytest.approx(episode["rew_sa_residual_l1"])


def test_terms_switched_off_on_the_grow_command_line_are_not_computed_and_named():
    off = ("feet_orientation", "touchdown", "sa_temporal")
    growth = growth_env("--task-disabled", "feet_orientation", "--hslip-disabled", "touchdown",
                        "--anchor.disabled", "sa_temporal")
    assert growth.env.rewards.disabled == ("feet_orientation", "touchdown")
    assert growth.sa_terms.manager.disabled == ("sa_temporal",)
    # Without the flags each would be computed: the default growth run's terms, less these three.
    default = set(active_terms(reward_terms(cli.parse(["grow"]).task_rewards()))) | set(SA_TERM_NAMES)
    assert set(off) <= default
    obs, _ = growth.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(EPISODE_STEPS):
        actions, parts = act(growth, obs, gen)
        obs, _, total, done, info = growth.step(actions, parts)
        assert set(info["reward_terms"]) == default - set(off)
        torch.testing.assert_close(total, torch.stack(list(info["reward_terms"].values())).sum(0))
    assert bool(done.all()) and not {f"rew_{name}" for name in off} & set(info["episode"])
    assert {"rew_feet_phase", "rew_global_slip_comp", "rew_sa_seed_anchor"} <= set(info["episode"])
