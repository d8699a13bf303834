"""GaitSpan as the paper builds it: linear retrieval, a composition that starts as the seed and can lengthen the
stride, a residual bound that grows with speed, the SA terms from the step's pre-reset state, and the presets."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from gaitspan import cli
from gaitspan.config.grow import PRESETS, replaced
from gaitspan.config.rewards import AnchorConfig
from gaitspan.envs.growth_env import ENV_REWARD_TERM, GrowthEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor, GaitSpanPolicy, phase_schedule_weights
from gaitspan.policies.gaitwave import CoefficientMemory, MemoryConfig
from gaitspan.train.grow import grow_command


def forward_command(speeds: torch.Tensor) -> torch.Tensor:
    return torch.stack([speeds, torch.zeros_like(speeds), torch.zeros_like(speeds)], dim=-1)


# ------------------------------------------------------------------------------------------- retrieval
def test_linear_blend_between_neighbouring_centres_at_eight_bins():
    memory = CoefficientMemory(3, 4, MemoryConfig(resolutions=(8,)))
    width = 2.2 / 8
    centre = lambda j: (j + 0.5) * width  # noqa: E731
    speeds = torch.tensor([0.5 * (centre(2) + centre(3)), centre(2) + 0.25 * width, centre(0) / 2, 2.2])
    w = memory.bin_weights(memory.speed_fraction(forward_command(speeds)))
    assert torch.allclose(w[0, 2:4], torch.tensor([0.5, 0.5]), atol=1e-6)  # midpoint
    assert torch.allclose(w[1, 2:4], torch.tensor([0.75, 0.25]), atol=1e-6)  # a quarter of the way
    assert torch.allclose(w[2, 0], torch.tensor(1.0)) and torch.allclose(w[3, 7], torch.tensor(1.0))  # margins
    assert torch.allclose(w.sum(-1), torch.ones(4))


def _memory_with_spread(retrieval: str) -> CoefficientMemory:
    """A full memory (2/4/8 bins, resolution head) whose units disagree by ~0.2, a learned coefficient's scale."""
    memory = CoefficientMemory(6, 4, MemoryConfig(retrieval=retrieval))
    gen = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in memory.parameters():
            p.copy_(torch.randn(p.shape, generator=gen) * 0.1)
    return memory


def test_alpha_is_continuous_in_speed_and_hard_partition_jumps():
    state = torch.randn(1, 6, generator=torch.Generator().manual_seed(1))
    linear, hard = _memory_with_spread("linear"), _memory_with_spread("hard")
    steps = {}
    for h in (1e-2, 1e-3):
        speeds = torch.arange(0.0, 2.2 + 1e-9, h)
        steps[h] = [(m.field(speeds, state)[1:] - m.field(speeds, state)[:-1]).abs().max() for m in (linear, hard)]
    assert steps[1e-2][0] < 1e-2  # the bound: no jump above 1e-2 over a 0.01 m/s step
    assert steps[1e-3][0] < 0.2 * steps[1e-2][0]  # continuous: a 10x smaller step changes alpha ~10x less
    assert steps[1e-3][1] > 0.5 * steps[1e-2][1] > 0.01  # hard partition: the jump stays whatever the step


def test_resolution_weights_sum_to_one_and_start_uniform():
    memory = CoefficientMemory(5, 4)
    state, command = torch.randn(7, 5), forward_command(torch.rand(7) * 2.2)
    omega = memory.level_weights(state, command)
    assert omega.shape == (7, 3) and torch.allclose(omega, torch.full((7, 3), 1 / 3))
    with torch.no_grad():
        for p in memory.resolution_head.parameters():
            p.normal_()
    omega = memory.level_weights(state, command)
    assert torch.allclose(omega.sum(-1), torch.ones(7)) and omega.std() > 0.01  # conditioned on the input


def test_hardcoded_phase_schedule_follows_speed():
    w = phase_schedule_weights(torch.tensor([0.5, 1.0, 1.6, 2.2]), (1.0, 1.25, 1.5, 2.0))
    assert torch.allclose(w[0], torch.tensor([1.0, 0, 0, 0])) and torch.allclose(w[1], torch.tensor([1.0, 0, 0, 0]))
    assert torch.allclose(w[2], torch.tensor([0.0, 0, 1.0, 0]), atol=1e-6)  # rho(1.6) = 1.5
    assert torch.allclose(w[3], torch.tensor([0.0, 0, 0, 1.0]))
    assert torch.allclose(w.sum(-1), torch.ones(4))


# ------------------------------------------------------------------------------------------- composition
@pytest.fixture(scope="module")
def g1(make_grow_setup):
    return make_grow_setup(envs=2, residual_hidden_dims=(64, 32))


def _walk(env, policy, speed: float, seconds: float) -> tuple[float, bool]:
    """Mean forward speed after 5 s, and whether any env fell."""
    env.set_fixed_command(torch.tensor([[speed, 0.0, 0.0]] * env.num_envs))
    obs, _ = env.reset()
    velocities, fell = [], False
    for step in range(int(seconds / env.dt)):
        with torch.no_grad():
            obs, _, _, done, info = env.step(policy(obs))
        fell |= bool(info["fell"].any())
        if step * env.dt >= 5.0:
            velocities.append(env._kin["base_lin_vel"][:, 0].mean())
    return float(torch.stack(velocities).mean()), fell


def test_composed_actor_starts_as_the_seed_and_walks_like_it(g1):
    env, seed, actor = g1
    policy = GaitSpanPolicy(actor, None, None, *env.action_bounds)
    low, high = env.action_bounds
    env.set_fixed_command(torch.tensor([[0.8, 0.0, 0.0]] * env.num_envs))
    obs, _ = env.reset()
    for _ in range(50):
        with torch.no_grad():
            a, reference = policy(obs), seed(obs[:, : env.layout.dim]).clamp(low, high)
        # <= 1e-6 up to float32 rounding (the seed runs on K * N rows inside the actor: other matmul blocking)
        assert torch.allclose(a, reference, rtol=1e-6, atol=1e-6)
        obs, *_ = env.step(a)
    seed_only = lambda o: seed(o[:, : env.layout.dim])  # noqa: E731
    for speed in (0.5, 1.0):
        grown_v, grown_fell = _walk(env, policy, speed, 20.0)
        seed_v, seed_fell = _walk(env, seed_only, speed, 20.0)
        assert not grown_fell and not seed_fell
        assert abs(grown_v - seed_v) <= 0.05, (speed, grown_v, seed_v)


def test_coefficients_and_the_running_residual_can_lengthen_the_hip_swing(g1):
    env, seed, actor = g1
    env.set_fixed_command(torch.tensor([[1.0, 0.0, 0.0]] * env.num_envs))
    obs, _ = env.reset()
    states = []
    for _ in range(100):  # two gait cycles of the seed's own states
        with torch.no_grad():
            obs, *_ = env.step(seed(obs[:, : env.layout.dim]))
        states.append(obs)
    states = torch.cat(states)
    hip = env.spec.joint_names.index("left_hip_pitch_joint")
    bounds = (torch.full((29,), -100.0), torch.full((29,), 100.0))
    swing = lambda a: float(a[:, hip].max() - a[:, hip].min())  # noqa: E731
    with torch.no_grad():
        seed_swing = swing(seed(states[:, : env.layout.dim]))
        grown = dataclasses.replace(actor.cfg)
        longer = GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, grown)
        longer.memory.biases[-1][:, 0] = 0.3  # alpha_0 = 0.3: the seed's own wave weighted 1.3
        assert swing(longer.deterministic_action(states, states, bounds)) >= 1.3 * seed_swing - 1e-6
        # The normalised blend of walking waves cannot exceed the seed's swing with the same coefficient.
        normalised = GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions,
                                   dataclasses.replace(grown, composition="normalised"))
        normalised.memory.biases[-1][:, 0] = 1.3
        assert swing(normalised.deterministic_action(states, states, bounds)) < 1.3 * seed_swing
        # At running speed the residual may add +-r_run around a_wave: far beyond the seed's extra swing.
        run = states.clone()
        run[:, actor.command_columns[0]] = 2.2 * actor.command_obs_scale[0]
        r_run = PRESETS["cpu"].actor.residual_range_run
        assert float(actor.forward_parts(run, run)["residual_scale"].min()) > 0.9 * r_run > 2.5 * 0.5
        walk = states.clone()
        walk[:, actor.command_columns[0]] = 0.5 * actor.command_obs_scale[0]
        r_walk = PRESETS["cpu"].actor.residual_range
        assert float(actor.forward_parts(walk, walk)["residual_scale"].max()) < r_walk + 0.01


# -------------------------------------------------------------------------------------- SA pre-reset
def test_sa_terms_read_the_pre_reset_state_and_the_actors_g_dyn(g1, monkeypatch):
    env, seed, actor = g1
    cfg = AnchorConfig(seed_anchor=0.0, residual=0.0, temporal=0.0, coefficient=0.0, self_similarity=1.0)
    obs, priv = env.reset()
    with torch.no_grad():
        parts = actor.forward_parts(obs, obs)
    n, d = env.num_envs, env.num_actions
    pre = {"dof_pos": torch.zeros(n, d), "dof_vel": torch.zeros(n, d),
           "projected_gravity": torch.tensor([[0.0, 0.0, -1.0]] * n), "gait_phase": torch.zeros(n, 2)}
    reported = {"step_state": pre}
    done = torch.ones(n, dtype=torch.bool)
    # The wrapped env's step reports this pre-reset state and no named terms (its reward, 0, enters as one term).
    monkeypatch.setattr(env, "step", lambda actions, parts=None: (obs, priv, torch.zeros(n), done, dict(reported)))
    # GrowthEnv gets an actor of its own (it tells it to read cached waves); the parts are the fixture actor's.
    growth = GrowthEnv(env, GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, actor.cfg), cfg)
    actions = parts["a_wave"]
    growth.step(actions, parts)  # the first step fills the prototypes
    # The env has meanwhile reset to other states (env._kin differs): the SA terms must not look there.
    env._kin = {k: v + 1.0 for k, v in env._kin.items()}
    moved = dict(pre, dof_pos=torch.full((n, d), 0.1))
    reported["step_state"] = moved
    _, _, reward, _, info = growth.step(actions, parts)
    expected = -env.dt * (0.1**2 * d)  # ||f - prototype||^2 with the prototype at the first state
    assert torch.allclose(reward, torch.full((n,), expected), atol=1e-6)
    assert set(info["reward_terms"]) == {ENV_REWARD_TERM, "sa_self_similarity"}

    # g_dyn: the actor's, from the command in its observation, not the env's (resampled) command.
    growth = GrowthEnv(env, GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, actor.cfg),
                       dataclasses.replace(cfg, self_similarity=0.0, seed_anchor=1.0))
    env.command[:] = 2.0
    a_seed = parts["a_seed"][0]
    actions = a_seed + 0.5
    _, _, reward, _, _ = growth.step(actions, parts)
    gap = ((actions - a_seed) * env.spec.action_scale).square().sum(-1)
    assert torch.allclose(reward, -env.dt * (1.0 - parts["g_dyn"]) * gap, atol=1e-5)


# ------------------------------------------------------------------------------------------- presets
def test_paper_preset_is_the_papers_setup():
    paper = PRESETS["paper"].resolved()
    fastsac = paper.fastsac
    assert (paper.env.envs, fastsac.actor_lr, fastsac.critic_lr, fastsac.alpha_lr) == (4096, 3e-4, 3e-4, 3e-4)
    assert fastsac.actor_warmup_updates == 0 and paper.actor.residual_range is None
    cpu = cli.parse(["grow", "--preset", "cpu", "--envs", "32"]).resolved()
    assert cpu.env.envs == 32 and cpu.fastsac.actor_lr == 1e-4  # a given value wins, the rest is the preset's
    # (what --help says of each preset: tests/train/test_paper_preset.py)


@pytest.mark.parametrize("variant", ["gaitspan", "vanilla", "single_scale_16", "global", "hard_partition",
                                     "hardcoded_phase_scaling"])
def test_every_variant_trains_a_few_steps(variant, tmp_path):
    torch.set_num_threads(1)
    cfg = replaced(PRESETS["cpu"], {"steps": 4, "seconds": None, "summary": False, "snapshot_minutes": 0,
                                    "checkpoint_minutes": 100, "out": tmp_path / variant,
                                    "env": {"envs": 2, "threads": 1}, "actor": {"variant": variant},
                                    "fastsac": {"actor_warmup_updates": 2}})
    assert grow_command(cfg) == 0 and (tmp_path / variant / "policy.pt").exists()
