"""The objective in one place: r_task + lambda_H r_H-SLIP - lambda_SA L_SA as named per-step contributions, the
reward the learners see unchanged by the refactor, every SA term summed per episode and logged by both runners."""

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
from gaitspan.rewards.anchor import ActionHistory
from gaitspan.rewards.manager import EpisodeSums, assemble_objective
from gaitspan.train.hooks import TrainingHook
from gaitspan.train.objective import ENV_REWARD_TERM, GrowthObjective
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


class PartsAgent:
    """A learner stand-in holding the actor parts it "acted with" (as FastSAC's last_parts)."""

    def __init__(self):
        self.last_parts = None


def stand_in_actor(num_waves: int = 4):
    """What GrowthObjective reads of an actor when the learner gives the parts: a memory-less additive one."""
    return SimpleNamespace(cfg=SimpleNamespace(composition="additive"), num_waves=num_waves, memory=None)


def g1_objective_rollout(steps: int = 5, num_envs: int = 4, waves: int = 4):
    """Seeded parts and actions on a tiny G1 env; env 1's episode is ended by hand after step 2 (its last
    actions restart). Yields per step (env reward, r_total, objective, done)."""
    from gaitspan.envs.locomotion import LocomotionEnv

    torch.set_num_threads(1)
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=num_envs, nthread=1, commands=CommandConfig.growth(),
                                  rewards=TaskRewardConfig()))
    agent, d = PartsAgent(), env.num_actions
    objective = GrowthObjective(stand_in_actor(waves), AnchorConfig(), env)
    objective.bind(agent)
    gen = torch.Generator().manual_seed(7)
    obs, _ = env.reset()
    objective.on_reset()
    for t in range(steps):
        a_seed = 0.5 * torch.randn(waves, num_envs, d, generator=gen)
        alpha = 0.2 * torch.randn(num_envs, waves, generator=gen)
        a_wave = a_seed[0] + torch.einsum("nk,kna->na", alpha, a_seed)
        g_dyn = torch.rand(num_envs, generator=gen)
        actions = a_wave + 0.3 * torch.randn(num_envs, d, generator=gen)
        agent.last_parts = {"a_seed": a_seed, "alpha": alpha, "a_wave": a_wave, "g_dyn": g_dyn}
        next_obs, _, reward, done, info = env.step(actions)
        done = done.clone()
        done[1] |= t == 2
        total, scalars = objective.on_step(obs, actions, next_obs, reward, done, info)
        yield reward, total, scalars, objective, done
        obs = next_obs


def test_the_reward_the_learner_sees_is_the_recorded_one():
    totals = []
    for reward, total, scalars, _, _ in g1_objective_rollout():
        totals.append(total)
        assert set(SA_TERMS) <= set(scalars) and all(float(scalars[name]) >= 0.0 for name in SA_TERMS)
    torch.testing.assert_close(torch.stack(totals), torch.tensor(RECORDED_TOTAL), rtol=0.0, atol=1e-7)


def test_the_total_is_the_sum_of_named_contributions_each_weight_dt_term():
    # The residual term by hand: -dt lambda_SA w ||a_res||^2, a_res in joint-target radians.
    cfg = AnchorConfig(seed_anchor=0.0, self_similarity=0.0, temporal=0.0, lambda_sa=2.0, residual=0.5)
    env = SimpleNamespace(spec=SimpleNamespace(action_scale=0.25), cfg=SimpleNamespace(commands=CommandConfig()),
                          dt=0.02, num_envs=2, num_actions=3, default_pose=torch.zeros(3), device="cpu")
    hook = GrowthObjective(stand_in_actor(1), cfg, env)
    parts = {"a_seed": torch.zeros(1, 2, 3), "a_wave": torch.zeros(2, 3), "alpha": torch.zeros(2, 1),
             "g_dyn": torch.zeros(2)}
    actions = torch.tensor([[4.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # a_res = 1 rad on one joint of env 0
    step = {"dof_pos": torch.zeros(2, 3), "dof_vel": torch.zeros(2, 3), "projected_gravity": torch.zeros(2, 3),
            "gait_phase": torch.zeros(2, 2)}
    sa = hook.sa_contributions(parts, actions, {"step_state": step})
    assert set(sa) == {"sa_residual"}
    torch.testing.assert_close(sa["sa_residual"], torch.tensor([-0.02 * 2.0 * 0.5 * 1.0, 0.0]))
    env_terms = {"tracking_lin_vel": torch.tensor([0.06, 0.03]), "alive": torch.tensor([0.004, 0.004])}
    # An env that publishes its named parts: the objective takes them by name, otherwise its reward as one term.
    assert hook.env_contributions(torch.tensor([9.0, 9.0]), {"reward_terms": env_terms}) is env_terms
    assert set(hook.env_contributions(torch.ones(2), {})) == {ENV_REWARD_TERM}
    total, terms = assemble_objective(env_terms, sa)
    assert list(terms) == ["tracking_lin_vel", "alive", "sa_residual"]
    torch.testing.assert_close(total, torch.tensor([0.06 + 0.004 - 0.02, 0.03 + 0.004]))
    with pytest.raises(KeyError, match="alive"):
        assemble_objective(env_terms, {"alive": torch.zeros(2)})


def test_stateful_terms_restart_per_env():
    history = ActionHistory(3, 2)
    history.update(torch.ones(3, 2), 2 * torch.ones(3, 2))
    history.reset(torch.tensor([1]))
    assert history.actions[:, 0].tolist() == [1.0, 0.0, 1.0] and history.seed_actions[:, 0].tolist() == [2.0, 0.0, 2.0]
    # temporal term: the seed keeps its direction (sim 1), the policy reverses it (sim -1): ReLU(1 - (-1)) = 2,
    # unless the episode restarted (a_{t-1} = 0 for both: sims 0, term 0).
    cfg = AnchorConfig(seed_anchor=0.0, residual=0.0, self_similarity=0.0, temporal=1.0)
    env = SimpleNamespace(spec=SimpleNamespace(action_scale=1.0), cfg=SimpleNamespace(commands=CommandConfig()),
                          dt=0.02, num_envs=2, num_actions=2, default_pose=torch.zeros(2), device="cpu")
    hook = GrowthObjective(stand_in_actor(1), cfg, env)
    step = {"step_state": {"dof_pos": torch.zeros(2, 2), "dof_vel": torch.zeros(2, 2),
                           "projected_gravity": torch.zeros(2, 3), "gait_phase": torch.zeros(2, 2)}}
    seed = torch.tensor([[1.0, 0.0], [1.0, 0.0]])
    parts = {"a_seed": seed[None], "a_wave": torch.zeros(2, 2), "alpha": torch.zeros(2, 1), "g_dyn": torch.zeros(2)}
    hook.sa_contributions(parts, torch.tensor([[1.0, 1.0], [1.0, 1.0]]), step)
    hook.sa_terms.reset(torch.tensor([0]))
    sa = hook.sa_contributions(parts, torch.tensor([[-1.0, -1.0], [-1.0, -1.0]]), step)
    torch.testing.assert_close(sa["sa_temporal"], torch.tensor([0.0, -0.02 * 2.0]), atol=1e-6, rtol=0)


def test_every_sa_term_is_summed_per_episode_and_restarts():
    log, ended_at = None, None
    for _, _, _, objective, done in g1_objective_rollout(steps=4):
        if done.any():
            log, ended_at = objective.pop_episode_log(), int(done.nonzero()[0])
        assert objective.pop_episode_log() == {}  # popped: each ended episode is logged once
    assert ended_at == 1 and set(log) == {f"rew_{name}" for name in SA_TERMS}
    assert all(value <= 0.0 for value in log.values()) and log["rew_sa_seed_anchor"] < 0.0
    sums = EpisodeSums(2)
    sums.add({"sa_residual": torch.tensor([-1.0, -2.0])})
    sums.add({"sa_residual": torch.tensor([-1.0, -2.0])})
    assert sums.pop(torch.tensor([1])) == {"rew_sa_residual": -4.0}
    sums.add({"sa_residual": torch.tensor([-1.0, -2.0])})
    assert sums.pop(torch.tensor([0, 1])) == {"rew_sa_residual": pytest.approx((-3.0 - 2.0) / 2)}


class EpisodeLogHook(TrainingHook):
    """Ends-of-episode values like GrowthObjective's, from a toy env: 1.5 per ended episode; counts resets."""

    def __init__(self):
        self.resets, self._log = 0, {}

    def on_step(self, obs, actions, next_obs, reward, done, info):
        if done.any():
            self._log = {"rew_sa_toy": 1.5}
        return reward, {}

    def on_reset(self):
        self.resets += 1

    def pop_episode_log(self):
        log, self._log = self._log, {}
        return log


@pytest.mark.parametrize("algo", ["fastsac", "ppo"])
def test_both_runners_log_the_hooks_episode_terms(algo, tmp_path):
    torch.set_num_threads(1)
    hook, run_cfg = EpisodeLogHook(), RunConfig(steps=48, progress_bar=False, log_every_steps=24)
    env = PointMassReach(8, episode_length=10)
    if algo == "fastsac":
        cfg = dataclasses.replace(fastsac_preset("cpu"), actor_hidden_dims=(16,), critic_hidden_dims=(16,),
                                  batch_size=32)
        runner = OffPolicyRunner(env, cfg, run_cfg, tmp_path, hook=hook)
    else:
        cfg = dataclasses.replace(ppo_preset("cpu"), num_steps_per_env=8, actor_hidden_dims=(16,),
                                  critic_hidden_dims=(16,))
        runner = OnPolicyRunner(env, cfg, run_cfg, tmp_path, hook=hook)
    runner.learn()
    assert runner.last_log["episode/rew_sa_toy"] == 1.5 and "episode/final_distance" in runner.last_log
    assert hook.resets == 1  # once per learn() call, after its env.reset()


if __name__ == "__main__":  # re-record RECORDED_TOTAL (only after a deliberate change of the objective or env)
    torch.set_printoptions(precision=10)
    print([total.tolist() for _, total, _, _, _ in g1_objective_rollout()])
