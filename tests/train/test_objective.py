"""The objective in one place, the growth env: r_task + lambda_H r_H-SLIP - lambda_SA L_SA as named per-step
contributions, the reward the learners see unchanged by the refactors, every SA term summed per episode, and both
runners logging what an env publishes (episode values, step metrics) and what their loggers give."""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import pytest
import torch
from toy_envs import PointMassReach

from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.algos.ppo import ppo_preset
from gaitspan.config.env import CommandConfig, EnvConfig
from gaitspan.config.rewards import AnchorConfig, TaskRewardConfig
from gaitspan.envs.growth_env import ENV_REWARD_TERM, GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.envs.observations import ObsBlocks
from gaitspan.rewards.anchor import ActionHistory
from gaitspan.rewards.manager import EpisodeSums, assemble_objective
from gaitspan.train.onpolicy_runner import OnPolicyRunner
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.runner_base import RunConfig

# r_total per step (5 steps x 4 envs), recorded with the pre-refactor code (the env's reward, then
# train.objective.SelfAnchorHook subtracting dt * L_SA) by `PYTHONPATH=tests python tests/train/test_objective.py`.
RECORDED_TOTAL = [
    [0.021031226962804794, -0.020964592695236206, -0.0057064746506512165, 0.0027992455288767815],
    [-0.03397461026906967, 0.0073848264291882515, -0.011629054322838783, -0.0383378304541111],
    [0.015856288373470306, -0.04386398568749428, -0.025289690122008324, -0.02830154448747635],
    [0.019632747396826744, -0.05543120577931404, -0.0134755102917552, -0.039466485381126404],
    [-0.030012812465429306, -0.050199057906866074, -0.0003238464705646038, 0.03614213317632675],
]
SA_TERMS = ("sa_seed_anchor", "sa_residual", "sa_self_similarity", "sa_temporal")


def stand_in_actor(num_waves: int = 4, num_actions: int = 29):
    """What GrowthEnv reads of an actor when the learner hands over the parts: the seed's waves for the cache
    block (zeros here: the SA terms read the parts, not the cache) and the cache switch."""
    return SimpleNamespace(num_waves=num_waves, expect_wave_cache=lambda enabled: None,
                           seed_waves=lambda obs: torch.zeros(num_waves, obs.shape[0], num_actions))


class EnvOneEndsAfterStep2(LocomotionEnv):
    """The G1 env, with env 1's episode ended by hand after step 2 (done, not reset): its SA state restarts."""

    steps = 0

    def step(self, actions, parts=None):
        obs, priv, reward, done, info = super().step(actions, parts)
        done = done.clone()
        done[1] |= self.steps == 2
        self.steps += 1
        return obs, priv, reward, done, info


def g1_objective_rollout(steps: int = 5, num_envs: int = 4, waves: int = 4):
    """Seeded parts and actions through a GrowthEnv on a tiny G1 env (`EnvOneEndsAfterStep2`). Yields per step
    (r_total, info, done)."""
    torch.set_num_threads(1)
    env = EnvOneEndsAfterStep2(EnvConfig(robot="g1_29dof", num_envs=num_envs, nthread=1,
                                         commands=CommandConfig.growth(), rewards=TaskRewardConfig()))
    growth, d = GrowthEnv(env, stand_in_actor(waves), AnchorConfig()), env.num_actions
    gen = torch.Generator().manual_seed(7)
    growth.reset()
    for _ in range(steps):
        a_seed = 0.5 * torch.randn(waves, num_envs, d, generator=gen)
        alpha = 0.2 * torch.randn(num_envs, waves, generator=gen)
        a_wave = a_seed[0] + torch.einsum("nk,kna->na", alpha, a_seed)
        g_dyn = torch.rand(num_envs, generator=gen)
        actions = a_wave + 0.3 * torch.randn(num_envs, d, generator=gen)
        _, _, total, done, info = growth.step(actions, {"a_seed": a_seed, "alpha": alpha, "a_wave": a_wave,
                                                        "g_dyn": g_dyn})
        yield total, info, done


def test_the_reward_the_learner_sees_is_the_recorded_one():
    totals = []
    for total, info, _ in g1_objective_rollout():
        totals.append(total)
        metrics = info["metrics"]
        assert set(SA_TERMS) <= set(metrics) and all(float(metrics[name]) >= 0.0 for name in SA_TERMS)
        assert {"alpha_mean_wave1", "residual_abs_mean"} <= set(metrics)
        torch.testing.assert_close(total, torch.stack(list(info["reward_terms"].values())).sum(0))
    torch.testing.assert_close(torch.stack(totals), torch.tensor(RECORDED_TOTAL), rtol=0.0, atol=1e-7)


class FixedStepEnv:
    """A stand-in for the wrapped env: each step returns reward 1, the given named terms (None: none published),
    the next of ``dones`` and a zero pre-reset state; no physics."""

    def __init__(self, num_envs: int, num_actions: int, action_scale: float, terms=None, dones=()):
        self.num_envs, self.num_actions, self.dt, self.device = num_envs, num_actions, 0.02, torch.device("cpu")
        self.spec = SimpleNamespace(action_scale=action_scale)
        self.default_pose = torch.zeros(num_actions)
        self.obs_blocks = ObsBlocks.stacked(seed_dim=num_actions)
        self.terms, self.dones = terms, list(dones)

    def step(self, actions, parts=None):
        n, d = self.num_envs, self.num_actions
        done = self.dones.pop(0) if self.dones else torch.zeros(n, dtype=torch.bool)
        info = {"step_state": {"dof_pos": torch.zeros(n, d), "dof_vel": torch.zeros(n, d),
                               "projected_gravity": torch.zeros(n, 3), "gait_phase": torch.zeros(n, 2)}}
        if self.terms is not None:
            info["reward_terms"] = dict(self.terms)
        obs = torch.zeros(n, self.obs_blocks.num_obs)
        return obs, obs, torch.ones(n), done, info

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


def _parts(seed: torch.Tensor) -> dict[str, torch.Tensor]:
    n = seed.shape[0]
    return {"a_seed": seed[None], "a_wave": torch.zeros_like(seed), "alpha": torch.zeros(n, 1), "g_dyn": torch.zeros(n)}


def test_the_total_is_the_sum_of_named_contributions_each_weight_dt_term():
    # The residual term by hand: -dt lambda_SA w ||a_res||^2, a_res in joint-target radians.
    cfg = AnchorConfig(seed_anchor=0.0, self_similarity=0.0, temporal=0.0, lambda_sa=2.0, residual=0.5)
    env_terms = {"tracking_lin_vel": torch.tensor([0.06, 0.03]), "alive": torch.tensor([0.004, 0.004])}
    growth = GrowthEnv(FixedStepEnv(2, 3, 0.25, env_terms), stand_in_actor(1, 3), cfg)
    actions = torch.tensor([[4.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # a_res = 1 rad on one joint of env 0
    _, _, total, _, info = growth.step(actions, _parts(torch.zeros(2, 3)))
    terms = info["reward_terms"]
    assert list(terms) == ["tracking_lin_vel", "alive", "sa_residual"]  # the env's terms by name, then the SA group
    torch.testing.assert_close(terms["sa_residual"], torch.tensor([-0.02 * 2.0 * 0.5 * 1.0, 0.0]))
    torch.testing.assert_close(total, torch.tensor([0.06 + 0.004 - 0.02, 0.03 + 0.004]))
    # An env that publishes no named parts (rewards clipped at zero): its reward enters as one term.
    growth = GrowthEnv(FixedStepEnv(2, 3, 0.25, terms=None), stand_in_actor(1, 3), cfg)
    _, _, total, _, info = growth.step(actions, _parts(torch.zeros(2, 3)))
    assert list(info["reward_terms"]) == [ENV_REWARD_TERM, "sa_residual"]
    torch.testing.assert_close(total, torch.tensor([1.0 - 0.02, 1.0]))
    with pytest.raises(KeyError, match="alive"):
        assemble_objective(env_terms, {"alive": torch.zeros(2)})
    with pytest.raises(ValueError, match="parts"):  # the SA terms need what the actor acted with
        growth.step(actions, None)


def test_stateful_terms_restart_per_env():
    history = ActionHistory(3, 2)
    history.update(torch.ones(3, 2), 2 * torch.ones(3, 2))
    history.reset(torch.tensor([1]))
    assert history.actions[:, 0].tolist() == [1.0, 0.0, 1.0] and history.seed_actions[:, 0].tolist() == [2.0, 0.0, 2.0]
    # temporal term: the seed keeps its direction (sim 1), the policy reverses it (sim -1): ReLU(1 - (-1)) = 2,
    # unless the episode restarted (env 0 ended at the first step: a_{t-1} = 0 for both, sims 0, term 0).
    cfg = AnchorConfig(seed_anchor=0.0, residual=0.0, self_similarity=0.0, temporal=1.0)
    env = FixedStepEnv(2, 2, 1.0, {}, dones=[torch.tensor([True, False])])
    growth = GrowthEnv(env, stand_in_actor(1, 2), cfg)
    parts = _parts(torch.tensor([[1.0, 0.0], [1.0, 0.0]]))
    _, _, _, _, info = growth.step(torch.tensor([[1.0, 1.0], [1.0, 1.0]]), parts)
    assert set(info["episode"]) == {"rew_sa_temporal"}  # env 0's episode sum
    _, _, _, _, info = growth.step(torch.tensor([[-1.0, -1.0], [-1.0, -1.0]]), parts)
    torch.testing.assert_close(info["reward_terms"]["sa_temporal"], torch.tensor([0.0, -0.02 * 2.0]), atol=1e-6, rtol=0)
    # The SA state is the env's: a copy loaded from its state_dict continues where it stands.
    copy = GrowthEnv(FixedStepEnv(2, 2, 1.0, {}), stand_in_actor(1, 2), cfg)
    copy.load_state_dict(growth.state_dict())
    torch.testing.assert_close(copy.sa_terms.history.actions, growth.sa_terms.history.actions, rtol=0, atol=0)


def test_every_sa_term_is_summed_per_episode_and_restarts():
    log, ended_at = None, None
    for _, info, done in g1_objective_rollout(steps=4):
        episode = {k: v for k, v in info.get("episode", {}).items() if k.startswith("rew_sa_")}
        assert bool(episode) == bool(done.any())  # each ended episode is logged once, at its end
        if done.any():
            log, ended_at = episode, int(done.nonzero()[0])
    assert ended_at == 1 and set(log) == {f"rew_{name}" for name in SA_TERMS}
    assert all(value <= 0.0 for value in log.values()) and log["rew_sa_seed_anchor"] < 0.0
    sums = EpisodeSums(2)
    sums.add({"sa_residual": torch.tensor([-1.0, -2.0])})
    sums.add({"sa_residual": torch.tensor([-1.0, -2.0])})
    assert sums.pop(torch.tensor([1])) == {"rew_sa_residual": -4.0}
    sums.add({"sa_residual": torch.tensor([-1.0, -2.0])})
    assert sums.pop(torch.tensor([0, 1])) == {"rew_sa_residual": pytest.approx((-3.0 - 2.0) / 2)}


class PublishingReach(PointMassReach):
    """Publishes what the growth env does: an episode value at each end, a step metric; records the actor parts
    it is handed and counts its resets."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.resets, self.parts = 0, []

    def reset(self):
        self.resets += 1
        return super().reset()

    def step(self, actions, parts=None):
        obs, priv, reward, done, info = super().step(actions)
        self.parts.append(parts)
        if done.any():
            info["episode"] = {**info.get("episode", {}), "rew_sa_toy": 1.5}
        info["metrics"] = {"toy_metric": torch.tensor(2.0)}
        return obs, priv, reward, done, info


@pytest.mark.parametrize("algo", ["fastsac", "ppo"])
def test_both_runners_log_what_the_env_publishes_and_their_loggers(algo, tmp_path):
    torch.set_num_threads(1)
    run_cfg = RunConfig(steps=48, progress_bar=False, log_every_steps=24)
    env, loggers = PublishingReach(8, episode_length=10), [lambda: {"coefficients/toy": 3.0}]
    if algo == "fastsac":
        cfg = dataclasses.replace(fastsac_preset("cpu"), actor_hidden_dims=(16,), critic_hidden_dims=(16,),
                                  batch_size=32)
        runner = OffPolicyRunner(env, cfg, run_cfg, tmp_path, loggers=loggers)
    else:
        cfg = dataclasses.replace(ppo_preset("cpu"), num_steps_per_env=8, actor_hidden_dims=(16,),
                                  critic_hidden_dims=(16,))
        runner = OnPolicyRunner(env, cfg, run_cfg, tmp_path, loggers=loggers)
    runner.learn()
    log = runner.last_log
    assert log["episode/rew_sa_toy"] == 1.5 and "episode/final_distance" in log
    assert log["train/toy_metric"] == 2.0 and log["coefficients/toy"] == 3.0
    assert env.resets == 1  # once per learn() call
    assert len(env.parts) == 48 and all(parts is None for parts in env.parts)  # a plain actor has no parts


if __name__ == "__main__":  # re-record RECORDED_TOTAL (only after a deliberate change of the objective or env)
    torch.set_printoptions(precision=10)
    print([total.tolist() for total, _, _ in g1_objective_rollout()])
