"""One growth step top to bottom on the G1 growth env: both runners hand the learner's actor parts to
`GrowthEnv.step`; the composed actor runs once per env step while collecting, under PPO and FastSAC alike, and the
seed once per env step (the cached waves); the actor is told it reads cached waves, not left to guess from widths;
the SA state travels in the env's checkpoint entry, and a checkpoint of the layout before issue #23 (the SA state
under "hook") resumes with it."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from gaitspan.algos.fastsac import fastsac_preset
from gaitspan.algos.ppo import ppo_preset
from gaitspan.config.rewards import AnchorConfig
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.vec_env import REWARD_STATE_KEY
from gaitspan.errors import ObservationSizeError
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.train.checkpoint import CHECKPOINT_NAME, load_checkpoint, save_checkpoint
from gaitspan.train.objective import CoefficientAnchorLoss, CoefficientLog
from gaitspan.train.offpolicy_runner import OffPolicyRunner
from gaitspan.train.onpolicy_runner import OnPolicyRunner
from gaitspan.train.runner_base import RunConfig

pytestmark = pytest.mark.usefixtures("single_thread")
ENVS, STEPS = 2, 6


def tiny(algo: str):
    if algo == "ppo":  # one epoch of two mini-batches after the rollout
        return dataclasses.replace(ppo_preset("cpu"), num_steps_per_env=STEPS, num_learning_epochs=1,
                                   num_mini_batches=2, critic_hidden_dims=(16,))
    # No update within the run (they start after learning_starts steps): every actor pass is the collection's.
    return dataclasses.replace(fastsac_preset("cpu"), critic_hidden_dims=(16,), learning_starts=STEPS)


def build(make_grow_setup, algo: str, log_dir, **run):
    env, seed, actor = make_grow_setup(envs=ENVS, residual_hidden_dims=(16,))
    growth = GrowthEnv(env, actor, AnchorConfig())
    runner_cls = OnPolicyRunner if algo == "ppo" else OffPolicyRunner
    anchor = CoefficientAnchorLoss(actor, AnchorConfig())
    runner = runner_cls(growth, tiny(algo), RunConfig(progress_bar=False, log_every_steps=STEPS, **run), log_dir,
                        actor=actor, auxiliary_loss=anchor,
                        loggers=[CoefficientLog(actor, anchor, env.cfg.commands.lin_vel_x[1])])
    return runner, growth, actor


@pytest.mark.parametrize("algo", ["ppo", "fastsac"])
def test_the_actor_runs_once_per_env_step_and_the_seed_once_per_step(algo, make_grow_setup, tmp_path):
    runner, growth, actor = build(make_grow_setup, algo, tmp_path, steps=STEPS)
    passes, seed_rows, parts_seen = [], [], []
    forward_parts, env_step = actor.forward_parts, growth.step

    def counted_forward(obs_norm, obs_raw):
        passes.append(obs_raw.shape[0])
        return forward_parts(obs_norm, obs_raw)

    def recorded_step(actions, parts=None):
        parts_seen.append((len(passes), parts))
        return env_step(actions, parts)

    actor.forward_parts, growth.step = counted_forward, recorded_step
    actor.seed.register_forward_pre_hook(lambda module, args: seed_rows.append(args[0].shape[0]))
    runner.learn()
    updates = [STEPS * ENVS // 2] * 2 if algo == "ppo" else []  # PPO's mini-batches, after the rollout
    assert passes == [ENVS] * STEPS + updates  # one pass of the N envs per env step while collecting
    # Each env step got the parts of the pass just before it (the learner's explore), no second pass.
    assert [count for count, _ in parts_seen] == list(range(1, STEPS + 1))
    assert all(set(parts) >= {"a_seed", "a_wave", "alpha", "g_dyn"} for _, parts in parts_seen)
    # The seed: K x N rows once at the reset and once per env step (no env ended: nothing else), none in updates.
    assert seed_rows == [actor.num_waves * ENVS] * (STEPS + 1)
    log = runner.last_log
    assert {"train/sa_seed_anchor", "train/residual_abs_mean", "coefficients/alpha1_v2.2"} <= set(log)


def test_the_actor_is_told_it_reads_cached_waves(make_grow_setup):
    env, seed, actor = make_grow_setup(envs=ENVS, residual_hidden_dims=(16,))
    plain = GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, actor.cfg)
    plain.load_state_dict(actor.state_dict())
    growth = GrowthEnv(env, actor, AnchorConfig())
    assert actor.reads_wave_cache and not plain.reads_wave_cache
    obs, _ = growth.reset()
    assert obs.shape[1] == growth.num_obs == env.num_obs + actor.num_waves * env.num_actions
    with torch.no_grad():
        cached, computed = actor.forward_parts(obs, obs), plain.forward_parts(obs[:, :env.num_obs], obs[:, :env.num_obs])
    for key in ("a_seed", "a_wave", "alpha", "mean", "g_dyn"):
        torch.testing.assert_close(cached[key], computed[key], rtol=0, atol=0)
    with pytest.raises(ObservationSizeError, match="with cached seed waves"):
        actor.forward_parts(obs[:, :env.num_obs], obs[:, :env.num_obs])
    with pytest.raises(ObservationSizeError, match="without cached seed waves"):
        plain.forward_parts(obs, obs)


def test_sa_state_resumes_from_the_env_entry_and_from_a_checkpoint_before_issue_23(make_grow_setup, tmp_path):
    runner, growth, _ = build(make_grow_setup, "ppo", tmp_path, steps=STEPS)
    runner.learn()
    saved = load_checkpoint(tmp_path / CHECKPOINT_NAME)
    sa = saved["env"][REWARD_STATE_KEY]
    assert set(sa) == {"prototypes", "last_actions", "last_seed"} and "hook" not in saved
    assert sa["last_actions"].abs().sum() > 0  # the run's last actions, not a fresh state

    def resumed_sa_state():
        runner, growth, _ = build(make_grow_setup, "ppo", tmp_path, steps=2 * STEPS, resume=True)
        assert runner.global_step == STEPS
        return growth.sa_terms.state_dict()

    for state in (resumed_sa_state(), None):
        if state is None:  # the same checkpoint in the layout written before issue #23
            saved["hook"] = saved["env"].pop(REWARD_STATE_KEY)
            save_checkpoint(tmp_path / CHECKPOINT_NAME, saved)
            state = resumed_sa_state()
        torch.testing.assert_close(state["last_actions"], sa["last_actions"], rtol=0, atol=0)
        torch.testing.assert_close(state["prototypes"], sa["prototypes"], rtol=0, atol=0)
