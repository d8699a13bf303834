"""Recursive growth: a grown policy frozen whole as the seed of a new stage (issue #25), on a toy 3-joint seed.

The composite wave_phase block (hand-computed), the grown seed at rho = 1 acting as the stage-1 policy bit for bit,
a stage-2 actor at initialisation acting as stage 1, a plain seed's layout unchanged, the lineage recorded and
loadable with weights_only=True, and the refusals (no trained box, another robot)."""

from __future__ import annotations

import pytest
import torch
from grown_seeds import (
    BOUNDS,
    JOINTS,
    LAYOUT,
    ROBOT,
    STAGE1_BOX,
    STAGE2_BOX,
    WALK_BOX,
    actor_cfg,
    grown_payload,
    load_walking_seed,
    observations,
    stage_policy,
    trained,
    walking_seed_file,
)

from gaitspan.config.actor import composite_scales
from gaitspan.envs.gait import mirror_wave_phase_features, scaled_phases, wave_phase_features
from gaitspan.policies.gaitspan_actor import GaitSpanActor, gaitspan_payload
from gaitspan.policies.gaitwave import DEFAULT_SCALES
from gaitspan.policies.grown_seed import GrownSeed, GrownSeedError
from gaitspan.policies.lineage import file_sha256
from gaitspan.policies.loading import load_gaitspan_policy, load_grown_seed
from gaitspan.policies.seed import JointMismatchError

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.fixture
def stage1(tmp_path):
    """(walking seed file, stage-1 policy file, the stage-1 policy as loaded, the grown seed read from its file)."""
    walk = walking_seed_file(tmp_path)
    path = tmp_path / "stage1.pt"
    torch.save(grown_payload(load_walking_seed(walk)), path)
    policy = load_gaitspan_policy(torch.load(path, weights_only=True))
    return walk, path, policy, load_grown_seed(path)


def stage2_actor(grown: GrownSeed, scales=DEFAULT_SCALES) -> GaitSpanActor:
    cfg = actor_cfg(scales)
    width = LAYOUT.dim + 4 * len(cfg.observed_wave_scales(grown.wave_scales))
    return GaitSpanActor(grown, LAYOUT, width, 3, cfg)


# ----------------------------------------------------------------------------------- the composite block
def test_composite_scales_hand_values():
    assert composite_scales((1.0, 1.5), (1.0, 2.0)) == (1.0, 2.0, 1.5, 3.0)  # j-major: slab j = rho_j * sigma
    assert composite_scales((1.0, 1.25, 1.5, 2.0), (1.0, 1.25)) == (1.0, 1.25, 1.25, 1.5625, 1.5, 1.875, 2.0, 2.5)
    assert composite_scales(DEFAULT_SCALES) == DEFAULT_SCALES  # a plain seed: rho itself, bit for bit
    with pytest.raises(ValueError, match="start with 1.0"):
        composite_scales((1.0,), (1.25, 1.5))


# sin/cos of wrap(2 pi s c + (0, pi)) at c = 0.3: the right foot is the left's negative (offset pi).
# s = 1: 108 deg; s = 2: 216 deg; s = 1.5: 162 deg; s = 3: 324 deg.
S108, C108, S216, C216 = 0.9510565, -0.3090170, -0.5877853, -0.8090170
S162, C162, S324, C324 = 0.3090170, -0.9510565, -0.5877853, 0.8090170


def test_composite_wave_phase_features_hand_computed():
    block = wave_phase_features(scaled_phases(torch.tensor([0.3]), torch.tensor([False]),
                                              composite_scales((1.0, 1.5), (1.0, 2.0))))
    expected = [S108, -S108, C108, -C108, S216, -S216, C216, -C216,  # slab 0: rho 1 x sigma (1, 2)
                S162, -S162, C162, -C162, S324, -S324, C324, -C324]  # slab 1: rho 1.5 x sigma (1, 2)
    assert torch.allclose(block[0], torch.tensor(expected), atol=1e-5)
    # The mirror swaps left and right in every scale of the wider block, as in the stage-1 block.
    assert torch.allclose(mirror_wave_phase_features(block)[0], -torch.tensor(expected), atol=1e-5)


def test_each_query_sees_its_phase_and_its_slab(stage1, tmp_path):
    """Stage-1 scales sigma = (1, 2), stage-2 rho = (1, 1.5): query j reads phase (j, k=0) and slab j."""
    walk = stage1[0]
    path = tmp_path / "sigma12.pt"
    torch.save(grown_payload(load_walking_seed(walk), scales=(1.0, 2.0)), path)
    actor = stage2_actor(load_grown_seed(path), scales=(1.0, 1.5))
    assert actor.wave_scales == (1.0, 2.0, 1.5, 3.0) and actor.obs_dim == LAYOUT.dim + 16
    obs = observations(1, actor.wave_scales)
    base = LAYOUT.dim
    obs[:, base:] = wave_phase_features(scaled_phases(torch.tensor([0.3]), torch.tensor([False]), actor.wave_scales))
    seen = actor.seed_observations(obs)  # (2 queries, 1, 22 + 8)
    assert seen.shape == (2, 1, base + 8)
    sin, cos = LAYOUT.slice("sin_phase"), LAYOUT.slice("cos_phase")
    assert torch.allclose(seen[0, 0, sin], torch.tensor([S108, -S108]), atol=1e-5)
    assert torch.allclose(seen[0, 0, cos], torch.tensor([C108, -C108]), atol=1e-5)
    assert torch.allclose(seen[1, 0, sin], torch.tensor([S162, -S162]), atol=1e-5)  # rho 1.5 x sigma_0 = 1.5
    assert torch.allclose(seen[1, 0, cos], torch.tensor([C162, -C162]), atol=1e-5)
    assert torch.equal(seen[0, 0, base:], obs[0, base:base + 8]) and torch.equal(seen[1, 0, base:], obs[0, base + 8:])
    others = [i for i in range(base) if i not in range(sin.start, sin.stop) and i not in range(cos.start, cos.stop)]
    assert torch.equal(seen[1, 0, others], obs[0, others])  # everything else is the state itself


# ------------------------------------------------------------------------------ the grown seed is stage 1
def test_grown_seed_at_rho_one_is_the_stage1_policy(stage1):
    _, _, policy, grown = stage1
    actor = stage2_actor(grown)
    assert grown.wave_scales == DEFAULT_SCALES and grown.obs_dim == LAYOUT.dim + 16
    assert actor.wave_scales == composite_scales(DEFAULT_SCALES, DEFAULT_SCALES) and actor.obs_dim == LAYOUT.dim + 64
    obs2, obs1 = observations(64, actor.wave_scales), observations(64, policy.wave_scales)
    with torch.no_grad():
        query0 = actor.seed_observations(obs2)[0]
        assert torch.equal(query0, obs1)  # rho = 1: the observation stage 1 was trained on, bit for bit
        assert torch.equal(grown(query0), policy(obs1))  # and the same action
        waves = actor.seed_waves(obs2)
    assert torch.allclose(waves[0], policy(obs1), atol=1e-6)  # inside one batched call of 4 x 64 rows
    assert (waves[3] - waves[0]).abs().max() > 0.05  # rho = 2 queries stage 1 at another rhythm


def test_stage2_at_initialisation_acts_as_stage1(stage1):
    _, _, policy, grown = stage1
    stage2 = stage_policy(stage2_actor(grown))  # additive composition, zero-initialised memory and residual head
    obs2, obs1 = observations(64, stage2.wave_scales), observations(64, policy.wave_scales)
    with torch.no_grad():
        assert torch.allclose(stage2(obs2), policy(obs1), rtol=0.0, atol=1e-6)
        moved = stage_policy(trained(stage2_actor(grown)))
        assert (moved(obs2) - policy(obs1)).abs().max() > 1e-2  # a trained stage 2 departs from it


def test_grown_seed_is_frozen_and_clamps_to_its_trained_box(stage1):
    _, _, policy, grown = stage1
    actor = stage2_actor(grown)
    assert not any(n.startswith("seed.") for n, _ in actor.named_parameters())  # no optimiser can reach it
    actor.train()
    assert not grown.training and not grown.policy.actor.training
    # R_seed = stage 1's trained box, not its walking seed's [-1, 1]
    assert torch.equal(actor.command_low, torch.tensor([0.0, -0.3, -0.5]))
    assert torch.equal(actor.command_high, torch.tensor([2.2, 0.3, 0.5]))
    fast = observations(4, actor.wave_scales)
    vx = LAYOUT.slice("command_lin_vel").start
    fast[:, vx] = 2.9
    assert torch.equal(actor.seed_observations(fast)[:, :, vx], torch.full((4, 4), 2.2))


def test_plain_seed_layout_is_unchanged(tmp_path):
    seed = load_walking_seed(walking_seed_file(tmp_path))
    cfg = actor_cfg()
    assert cfg.observed_wave_scales(seed.wave_scales) == cfg.wave_scales == DEFAULT_SCALES
    actor = GaitSpanActor(seed, LAYOUT, LAYOUT.dim + 16, 3, cfg)
    assert actor.wave_scales == DEFAULT_SCALES and actor.query_scales == DEFAULT_SCALES and not actor.seed_scales
    obs = observations(16, DEFAULT_SCALES)
    seen = actor.seed_observations(obs)
    assert seen.shape == (4, 16, LAYOUT.dim)  # no slab appended: the seed reads its own layout only
    sin, cos = LAYOUT.slice("sin_phase"), LAYOUT.slice("cos_phase")
    for k in range(4):  # query k: the base layout with the features of scale k, as before recursive growth
        features = obs[:, LAYOUT.dim + 4 * k: LAYOUT.dim + 4 * k + 4]
        assert torch.equal(seen[k][:, sin], features[:, 0:2]) and torch.equal(seen[k][:, cos], features[:, 2:4])
    vx = LAYOUT.slice("command_lin_vel").start
    clamped = obs[:, : LAYOUT.dim].clone()
    clamped[:, vx] = clamped[:, vx].clamp(-1.0, 1.0)  # the walking seed's own box
    assert torch.equal(seen[0], clamped)  # at rho = 1 the seed sees its own observation


# ------------------------------------------------------------------------------------- lineage, refusals
def test_lineage_is_recorded_and_loads_with_weights_only(stage1, tmp_path):
    walk, path, _, grown = stage1
    actor = trained(stage2_actor(grown), seed=3)
    payload = gaitspan_payload(actor, None, BOUNDS, command_ranges=STAGE2_BOX, robot=ROBOT)
    torch.save(payload, tmp_path / "stage2.pt")
    loaded = torch.load(tmp_path / "stage2.pt", weights_only=True)
    walking = {"kind": "seed", "source": "walk.pt", "sha256": file_sha256(walk), "robot": ROBOT,
               "command_ranges": WALK_BOX}
    stage1_entry = {"kind": "gaitspan", "source": "stage1.pt", "sha256": file_sha256(path), "robot": ROBOT,
                    "command_ranges": STAGE1_BOX}
    assert loaded["lineage"] == [walking, stage1_entry]
    assert loaded["seed_gaitspan"]["lineage"] == [walking]  # the seed's own file, nested as it was read
    assert loaded["command_ranges"] == STAGE2_BOX and loaded["seed_command_ranges"] == STAGE1_BOX
    policy = load_gaitspan_policy(loaded)
    assert isinstance(policy.actor.seed, GrownSeed) and policy.actor.seed.lineage == loaded["lineage"]
    assert policy.lineage == loaded["lineage"] and policy.command_ranges == STAGE2_BOX
    obs = observations(32, policy.wave_scales)
    with torch.no_grad():
        assert torch.equal(policy(obs), stage_policy(actor)(obs))
    # Grown once more: stage 3's lineage continues the chain.
    torch.save(loaded, tmp_path / "stage2.pt")
    stage3 = gaitspan_payload(stage2_actor(load_grown_seed(tmp_path / "stage2.pt"), scales=(1.0, 1.5)), None,
                              BOUNDS, command_ranges=STAGE2_BOX, robot=ROBOT)
    assert [e["source"] for e in stage3["lineage"]] == ["walk.pt", "stage1.pt", "stage2.pt"]
    assert len(load_gaitspan_policy(stage3).wave_scales) == 2 * 16


def test_a_grown_seed_without_its_trained_box_is_refused(stage1, tmp_path):
    payload = torch.load(stage1[1], weights_only=True)
    del payload["command_ranges"]
    torch.save(payload, tmp_path / "old.pt")
    with pytest.raises(GrownSeedError, match="record_trained_command_ranges.py") as err:
        load_grown_seed(tmp_path / "old.pt")
    assert "\n" not in str(err.value)
    payload["env"] = {"commands": {**STAGE1_BOX, "resample_s": 10.0}}  # files from before: the env's commands
    torch.save(payload, tmp_path / "old.pt")
    assert load_grown_seed(tmp_path / "old.pt").metadata.command_ranges["lin_vel_x"] == (0.0, 2.2)


def test_a_grown_seed_of_another_robot_is_refused(stage1):
    grown = stage1[3]
    grown.check_robot(JOINTS, ROBOT)
    with pytest.raises(JointMismatchError, match="grown on robot toy, not g1_29dof"):
        grown.check_robot(JOINTS, "g1_29dof")
    with pytest.raises(JointMismatchError, match="joint 1"):
        grown.check_robot(("hip", "elbow", "ankle"), ROBOT)


def test_the_seeds_own_phase_scales_must_start_at_one(stage1):
    grown = stage1[3]
    grown.wave_scales = (1.25, 1.5, 2.0, 2.5)
    with pytest.raises(ValueError, match="start with 1.0"):
        stage2_actor(grown)
