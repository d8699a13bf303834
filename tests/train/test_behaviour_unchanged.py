"""The growth objective's data path keeps its numbers: a fixed rollout (seed 0, G1-29, released seed, 16 envs,
50 steps, randomisation on) gives the per-term rewards, totals and actions recorded before the reward-manager
redesign (`tests/growth_rollout.py`), within 1e-6."""

import numpy as np
import pytest

from tests.growth_rollout import GOLDEN, growth_rollout

pytestmark = pytest.mark.usefixtures("assets")


@pytest.fixture(scope="module")
def rollout():
    return growth_rollout()


def test_every_recorded_term_is_still_computed(rollout):
    golden = np.load(GOLDEN)
    assert sorted(rollout) == sorted(golden.files)


@pytest.mark.parametrize("name", sorted(np.load(GOLDEN).files))
def test_term_matches_recording(rollout, name):
    golden = np.load(GOLDEN)[name]
    assert rollout[name].shape == golden.shape
    np.testing.assert_allclose(rollout[name], golden, rtol=0.0, atol=1e-6)


def test_recording_is_not_trivial():
    golden = np.load(GOLDEN)
    # The rollout exercises the terms: walking rewards pay, SA penalties bite, the policy explores.
    assert golden["tracking_lin_vel"].mean() > 0.0 and golden["sa_seed_anchor"].mean() < 0.0
    assert golden["actions"].std(axis=1).mean() > 1e-3
    np.testing.assert_allclose(golden["total"], sum(golden[n] for n in golden.files if n not in ("total", "actions")),
                               atol=1e-5)
