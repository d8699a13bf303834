"""PPO and its on-policy runner: learns a toy task, the composed-actor distribution, bookkeeping, resume."""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from toy_envs import PointMassReach, evaluate_return
from torch import nn

from gaitspan.algos.ppo import PPO, PPOConfig, gaussian_log_prob, ppo_preset
from gaitspan.train.checkpoint import load_checkpoint, save_checkpoint
from gaitspan.train.onpolicy_runner import OnPolicyRunner
from gaitspan.train.checkpoint import CHECKPOINT_NAME
from gaitspan.envs.vec_env import REWARD_STATE_KEY
from gaitspan.train.runner_base import RunConfig


pytestmark = pytest.mark.usefixtures("single_thread")  # conftest: one torch thread per test


def tiny_cfg(**kw) -> PPOConfig:
    return dataclasses.replace(ppo_preset("cpu"), actor_hidden_dims=(64, 64), critic_hidden_dims=(64, 64), **kw)


def run_cfg(**kw) -> RunConfig:
    return RunConfig(progress_bar=False, log_every_steps=48, **kw)


class FakeComposedActor(nn.Module):
    """a_wave = gain * tanh(raw obs @ W) with W fixed (the 'seed waves' blended by a one-number 'memory');
    a zero-initialised residual head; a state-dependent residual bound."""

    def __init__(self, num_obs: int, num_actions: int) -> None:
        super().__init__()
        weights = torch.linspace(-1.0, 1.0, num_obs * num_actions).reshape(num_obs, num_actions)
        self.register_buffer("wave_weights", weights)
        self.gain = nn.Parameter(torch.ones(()))
        self.head = nn.Linear(num_obs, 2 * num_actions)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def a_wave(self, obs_raw):
        return self.gain * torch.tanh(obs_raw @ self.wave_weights)

    def bound(self, obs_raw):
        return 0.2 + 0.1 * obs_raw[:, :2].abs().clamp(max=1.0)

    def forward_parts(self, obs_norm, obs_raw):
        mean, log_std = self.head(obs_norm).chunk(2, dim=-1)
        return {"a_wave": self.a_wave(obs_raw), "mean": mean, "log_std": log_std - 1.0,
                "residual_scale": self.bound(obs_raw)}


def test_ppo_learns_point_mass_reach_and_beats_random(tmp_path):
    torch.manual_seed(0)
    runner = OnPolicyRunner(PointMassReach(64), tiny_cfg(init_noise_log_std=0.0), run_cfg(steps=480), tmp_path)
    result = runner.learn()
    assert result.status == "steps" and runner.global_step == 480 and runner.iteration == 480 // 24
    assert set(runner.timer_shares()) == {"env", "act", "update", "other"}
    assert {"rollout/episode_return", "train/surrogate_loss", "train/value_loss", "train/approx_kl",
            "perf/env_steps_per_s", "perf/share_update"} <= set(runner.last_log)
    env = PointMassReach(256, random_start_progress=False)
    learned = evaluate_return(env, lambda obs: runner.agent.act(obs))
    random = evaluate_return(env, lambda obs: torch.rand(obs.shape[0], 2) * 2 - 1)
    oracle = evaluate_return(env, lambda obs: (4 * obs[:, 4:6] - obs[:, 2:4]).clamp(-1, 1))  # PD towards the goal
    assert learned > random + 0.6 * (oracle - random), (learned, random, oracle)


def test_composed_mean_is_the_wave_plus_bounded_residual_and_sigma_scales_with_the_bound():
    env = PointMassReach(8)
    actor = FakeComposedActor(env.num_obs, env.num_actions)
    agent = PPO.from_env(env, tiny_cfg(init_noise_log_std=-2.0), actor)
    obs, _ = env.reset()
    obs_norm = agent.normalize(obs)
    mu, sigma = agent.distribution(obs_norm, obs)
    torch.testing.assert_close(mu, actor.a_wave(obs))  # residual mean 0: exactly the waves
    torch.testing.assert_close(sigma, actor.bound(obs) * math.exp(-2.0))
    with torch.no_grad():
        actor.head.bias[:2] = 0.5
    mu, _ = agent.distribution(obs_norm, obs)
    torch.testing.assert_close(mu, actor.a_wave(obs) + actor.bound(obs) * math.tanh(0.5))
    # A bound wider than the action box is capped at half the box (here 1).
    actor.bound = lambda obs_raw: torch.full_like(obs_raw[:, :2], 5.0)
    _, sigma = agent.distribution(obs_norm, obs)
    torch.testing.assert_close(sigma, torch.full_like(sigma, math.exp(-2.0)))
    # "actor" noise: the head's own log std (here head output 0 - 1) times the bound.
    actor.bound = lambda obs_raw: torch.full_like(obs_raw[:, :2], 0.3)
    agent_head = PPO.from_env(env, tiny_cfg(noise_std_type="actor"), actor)
    _, sigma = agent_head.distribution(agent_head.normalize(obs), obs)
    torch.testing.assert_close(sigma, torch.full_like(sigma, 0.3 * math.exp(-1.0)))
    # "absolute" noise: the same sigma whatever the bound (raw units), while the mean still spans the bound.
    absolute = PPO.from_env(env, tiny_cfg(init_noise_log_std=-2.0, noise_reference="absolute"), actor)
    for bound in (0.3, 0.9):
        actor.bound = lambda obs_raw, b=bound: torch.full_like(obs_raw[:, :2], b)
        mu, sigma = absolute.distribution(absolute.normalize(obs), obs)
        torch.testing.assert_close(sigma, torch.full_like(sigma, math.exp(-2.0)))
        torch.testing.assert_close(mu, actor.a_wave(obs) + bound * math.tanh(0.5))


def collect(agent: PPO, env: PointMassReach) -> torch.Tensor:
    obs, priv = env.reset()
    env_actions = []
    for _ in range(agent.cfg.num_steps_per_env):
        actions, parts = agent.explore(obs, priv)
        env_actions.append(actions)
        obs, priv, reward, done, info = env.step(actions, parts)
        agent.process_env_step(reward, done, info["time_outs"], info["observations_next"][1])
        agent.observe(obs, priv)
    agent.compute_returns(priv)
    return torch.stack(env_actions)


def test_composed_rollout_ratio_is_one_before_the_first_step_and_env_gets_clipped_actions():
    torch.manual_seed(0)
    env = PointMassReach(16)
    actor = FakeComposedActor(env.num_obs, env.num_actions)
    cfg = tiny_cfg(init_noise_log_std=1.5, num_steps_per_env=8, num_learning_epochs=1, num_mini_batches=1)
    nn.init.normal_(actor.head.weight, std=0.3)  # the normalised observation matters for mu
    agent = PPO.from_env(env, cfg, actor)
    env_actions = collect(agent, env)
    st = agent.storage
    # Stored samples are unclipped (the log-prob is theirs); the env received them clipped into [-1, 1].
    assert (st.actions.abs() > 1).any()
    torch.testing.assert_close(env_actions, st.actions.clamp(-1, 1))
    # Normalised observations changed over the rollout, yet the recomputed log-probs match the stored ones.
    assert int(agent.obs_normalizer.count) == 16 * 8
    mu, sigma = agent.distribution(st.obs_norm.flatten(0, 1), st.obs_raw.flatten(0, 1))
    torch.testing.assert_close(gaussian_log_prob(st.actions.flatten(0, 1), mu, sigma), st.log_probs.flatten(0, 1))
    metrics = agent.update()  # one epoch, one mini-batch: evaluated before any gradient step
    assert float(metrics["approx_kl"]) == pytest.approx(0.0, abs=1e-6)
    assert float(metrics["clip_fraction"]) == 0.0
    assert actor.gain.grad is not None and actor.gain.grad.abs() > 0  # the 'memory' learns through mu


def test_time_outs_bootstrap_with_the_final_state_value_and_gae_stops_at_dones():
    env = PointMassReach(3)
    gamma, lam, c = 0.9, 0.5, 2.0
    agent = PPO.from_env(env, tiny_cfg(num_steps_per_env=2, gamma=gamma, lam=lam))
    with torch.no_grad():  # V(s) = c everywhere
        for p in agent.critic.parameters():
            p.zero_()
        agent.critic[-1].bias.fill_(c)
    obs, priv = env.reset()
    reward = torch.ones(3)
    agent.explore(obs, priv)  # env 0 runs on, env 1 times out, env 2 falls
    agent.process_env_step(reward, torch.tensor([False, True, True]), torch.tensor([False, True, False]), priv)
    agent.explore(obs, priv)
    agent.process_env_step(reward, torch.zeros(3, dtype=torch.bool), torch.zeros(3, dtype=torch.bool), priv)
    st = agent.storage
    torch.testing.assert_close(st.rewards[0], torch.tensor([1.0, 1 + gamma * c, 1.0]))
    agent.compute_returns(priv)
    # Step 1 (every env alive, bootstrapped from V = c): delta = 1 + gamma c - c, return = 1 + gamma c.
    d1 = 1 + gamma * c - c
    torch.testing.assert_close(st.returns[1], torch.full((3,), 1 + gamma * c))
    # Step 0: env 0 continues (A0 = d + gamma lam A1); env 1 timed out (return r + gamma V(final)); env 2 fell.
    expected0 = torch.tensor([c + d1 * (1 + gamma * lam), 1 + gamma * c, 1.0])
    torch.testing.assert_close(st.returns[0], expected0)


def test_auxiliary_loss_gets_both_observations_and_acts_on_the_actor():
    env = PointMassReach(16)
    actor = FakeComposedActor(env.num_obs, env.num_actions)
    seen = []

    class PullGainToThree(nn.Module):
        def forward(self, obs_norm, obs_raw):
            seen.append((obs_norm.shape, obs_raw.shape))
            return 100.0 * (actor.gain - 3.0).square()

    agent = PPO.from_env(env, tiny_cfg(num_steps_per_env=8, schedule="fixed", learning_rate=1e-2), actor,
                         auxiliary_loss=PullGainToThree())
    collect(agent, env)
    metrics = agent.update()
    assert seen and all(shape == (16 * 8 // 4, env.num_obs) for pair in seen for shape in pair)
    assert float(metrics["auxiliary_loss"]) > 0 and 1.0 < float(actor.gain.detach()) <= 3.0


class ActionPenaltyReach(PointMassReach):
    """Reshapes its reward from the actions it executes (as the growth env's SA terms do) and keeps a reward state
    of its own (its step count) under REWARD_STATE_KEY of its state_dict, as the growth env keeps the SA state."""

    def __init__(self, num_envs: int):
        super().__init__(num_envs)
        self.calls = 0

    def step(self, actions, parts=None):
        obs, priv, reward, done, info = super().step(actions)
        self.calls += 1
        penalty = 0.01 * actions.square().sum(-1)
        info["metrics"] = {"penalty": penalty.mean()}
        return obs, priv, reward - penalty, done, info

    def state_dict(self):
        return {**super().state_dict(), REWARD_STATE_KEY: {"calls": self.calls}}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.calls = int(state[REWARD_STATE_KEY]["calls"])


def test_resume_continues_and_matches_an_uninterrupted_two_call_run_exactly(tmp_path):
    cfg = tiny_cfg(init_noise_log_std=0.0, desired_kl=0.002)  # a small KL target: the learning rate adapts
    first = OnPolicyRunner(ActionPenaltyReach(16), cfg, run_cfg(steps=96, seed=3), tmp_path / "a")
    assert first.learn().global_step == 96 and "train/penalty" in first.last_log
    saved = load_checkpoint(tmp_path / "a" / CHECKPOINT_NAME)
    assert saved["algo"] == "ppo" and saved["global_step"] == 96 and saved["iteration"] == 4
    assert saved["env"] == {"total_steps": 96, REWARD_STATE_KEY: {"calls": 96}} and "hook" not in saved
    assert saved["agent"]["learning_rate"] < cfg.learning_rate
    assert isinstance(saved["agent_cfg"]["critic_hidden_dims"], list)  # weights_only-safe types only

    env = ActionPenaltyReach(16)
    resumed = OnPolicyRunner(env, cfg, run_cfg(steps=192, seed=3, resume=True), tmp_path / "a")
    assert resumed.global_step == 96 and env.calls == 96
    iterations = []
    resumed.callbacks.append(lambda runner: iterations.append(runner.iteration))
    assert resumed.learn().global_step == 192 and env.total_steps == 192 and env.calls == 192
    assert iterations == [5, 6, 7, 8]

    # The same run without the interruption: one runner, two learn() calls (each starts with env.reset()).
    straight = OnPolicyRunner(ActionPenaltyReach(16), cfg, run_cfg(steps=96, seed=3), tmp_path / "b")
    straight.learn()
    straight.run_cfg.steps = 192
    straight.learn()
    a, b = resumed.agent.state_dict(), straight.agent.state_dict()
    for key in ("actor", "critic", "obs_normalizer", "priv_obs_normalizer"):
        torch.testing.assert_close(a[key], b[key], rtol=0, atol=0)
    torch.testing.assert_close(a["noise_log_std"], b["noise_log_std"], rtol=0, atol=0)
    assert a["learning_rate"] == b["learning_rate"] and a["num_gradient_steps"] == b["num_gradient_steps"] == 8 * 20
    assert resumed.wall_seconds > first.wall_seconds  # wall-clock is counted over resumes


def test_a_checkpoint_written_before_issue_23_hands_its_hook_state_to_the_env(tmp_path):
    """Until issue #23 a runner hook held the reward state and last.pt kept it under "hook": such a checkpoint
    resumes with that state in the env (under REWARD_STATE_KEY) and continues as the same run."""
    cfg = tiny_cfg()
    OnPolicyRunner(ActionPenaltyReach(16), cfg, run_cfg(steps=48, seed=3), tmp_path).learn()
    saved = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    saved["hook"] = saved["env"].pop(REWARD_STATE_KEY)  # the layout such a checkpoint has
    save_checkpoint(tmp_path / CHECKPOINT_NAME, saved)
    env = ActionPenaltyReach(16)
    resumed = OnPolicyRunner(env, cfg, run_cfg(steps=96, seed=3, resume=True), tmp_path)
    assert resumed.global_step == 48 and env.total_steps == 48 and env.calls == 48
    assert resumed.learn().global_step == 96 and env.calls == 96
    rewritten = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    assert "hook" not in rewritten and rewritten["env"][REWARD_STATE_KEY] == {"calls": 96}


def test_resume_refuses_a_checkpoint_of_another_algorithm(tmp_path):
    save_checkpoint(tmp_path / CHECKPOINT_NAME, {"format": 1, "agent": {}, "global_step": 5})
    with pytest.raises(ValueError, match="not a PPO checkpoint"):
        OnPolicyRunner(PointMassReach(4), tiny_cfg(), run_cfg(steps=10, resume=True), tmp_path)


def test_nan_guard_stops_cleanly(tmp_path):
    runner = OnPolicyRunner(PointMassReach(8, nan_at_step=30), tiny_cfg(), run_cfg(steps=200), tmp_path)
    result = runner.learn()
    assert result.status == "nan" and result.global_step < 48 and result.checkpoint.exists()


# ---------------------------------------------------------------- symmetry
class IdentityMirror(PointMassReach):
    """Mirror functions that return their input: augmentation then only duplicates every mini-batch."""

    def mirror_obs(self, obs):
        return obs.clone()

    def mirror_priv_obs(self, priv):
        return priv.clone()

    def mirror_actions(self, actions):
        return actions.clone()


def _one_update(env, cfg, seed=0):
    torch.manual_seed(seed)
    agent = PPO.from_env(env, cfg)
    obs, priv = env.reset()
    agent.observe(obs, priv)
    for _ in range(cfg.num_steps_per_env):
        actions, parts = agent.explore(obs, priv)
        obs, priv, reward, done, info = env.step(actions, parts)
        agent.process_env_step(reward, done, info["time_outs"])
        agent.observe(obs, priv)
    agent.compute_returns(priv)
    metrics = agent.update()
    return agent, metrics


def test_augmentation_with_an_identity_mirror_is_the_plain_update():
    """Duplicated rows leave every mean loss, hence every gradient and parameter, unchanged. (Without
    normalisation: the mirrored half is normalised with the rollout's final statistics, not each step's.)"""
    cfg = tiny_cfg(init_noise_log_std=0.0, num_steps_per_env=8, obs_normalization=False)
    plain, _ = _one_update(IdentityMirror(16), cfg)
    augmented, metrics = _one_update(IdentityMirror(16), dataclasses.replace(cfg, symmetry_augmentation=True))
    for a, b in zip(plain.actor.parameters(), augmented.actor.parameters()):
        torch.testing.assert_close(a, b, atol=1e-6, rtol=1e-5)
    assert float(metrics["symmetry_loss"]) < 1e-10  # an identity mirror: the policy is trivially symmetric


def test_mirrored_half_starts_at_ratio_one_and_mirrors_the_actions():
    env = PointMassReach(16)
    cfg = tiny_cfg(init_noise_log_std=0.0, num_steps_per_env=8, symmetry_augmentation=True)
    torch.manual_seed(0)
    agent = PPO.from_env(env, cfg)
    obs, priv = env.reset()
    for _ in range(cfg.num_steps_per_env):
        actions, parts = agent.explore(obs, priv)
        obs, priv, reward, done, info = env.step(actions, parts)
        agent.process_env_step(reward, done, info["time_outs"])
    flat = agent.storage.flat()
    mirrored = agent._mirrored_rollout(flat)
    torch.testing.assert_close(mirrored["actions"], env.mirror_actions(flat["actions"]))
    mu, sigma = agent.distribution(mirrored["obs_norm"], mirrored["obs_raw"])
    log_prob = gaussian_log_prob(mirrored["actions"], mu, sigma)
    torch.testing.assert_close(log_prob, mirrored["log_probs"])  # ratio exactly 1 before the first step
    torch.testing.assert_close(mirrored["advantages"], flat["advantages"])
    # The y -> -y mirror flips the lateral action: mirrored actions differ from the original ones.
    assert not torch.allclose(mirrored["actions"], flat["actions"])


def test_symmetry_loss_makes_the_policy_mirror_symmetric(tmp_path):
    """An untrained actor is not symmetric under y -> -y; the mirror loss alone drives its asymmetry down."""
    env = PointMassReach(64)
    base = tiny_cfg(init_noise_log_std=0.0, num_steps_per_env=8, entropy_coef=0.0)

    def asymmetry(agent):
        obs, _ = PointMassReach(256).reset()
        obs_m = env.mirror_obs(obs)
        mu = agent.distribution(agent.normalize(obs), obs)[0]
        mu_m = agent.distribution(agent.normalize(obs_m), obs_m)[0]
        return float((mu_m - env.mirror_actions(mu)).square().mean().detach())

    results = {}
    for coef in (0.0, 10.0):
        torch.manual_seed(0)
        runner = OnPolicyRunner(PointMassReach(64), dataclasses.replace(base, symmetry_loss_coef=coef),
                                run_cfg(steps=160), tmp_path / str(coef))
        runner.learn()
        results[coef] = asymmetry(runner.agent)
    assert results[10.0] < 0.3 * results[0.0], results


def test_symmetry_without_mirror_functions_is_refused():
    class NoMirror(PointMassReach):
        mirror_obs = mirror_priv_obs = mirror_actions = None

    env = NoMirror(4)
    with pytest.raises(ValueError, match="mirror"):
        PPO(env.num_obs, env.num_privileged_obs, env.num_actions, 4, tiny_cfg(symmetry_augmentation=True))


def test_explore_returns_the_parts_it_acted_with_for_the_env():
    """explore() hands back the composed actor's parts of the very pass the actions came from (the growth env's SA
    terms read them), so the actor runs once per env step."""
    env = PointMassReach(8)
    actor = FakeComposedActor(env.num_obs, env.num_actions)
    agent = PPO.from_env(env, tiny_cfg(), actor)
    obs, priv = env.reset()
    agent.observe(obs, priv)
    calls = []
    original = actor.forward_parts
    actor.forward_parts = lambda *a: calls.append(1) or original(*a)
    actions, parts = agent.explore(obs, priv)
    assert len(calls) == 1
    expected = original(agent.normalize(obs), obs)
    for key, value in expected.items():
        torch.testing.assert_close(parts[key], value)
    torch.testing.assert_close(actions, agent.clip_actions(agent._pending["actions"]))
    assert agent._pending["mu"].shape == expected["a_wave"].shape
    plain = PPO.from_env(env, tiny_cfg())
    assert plain.explore(obs, priv)[1] is None  # a plain actor has no parts