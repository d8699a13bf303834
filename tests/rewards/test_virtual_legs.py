"""Virtual legs (paper Sec. 3, H-SLIP): global root->foot, upper root->knee, lower knee->foot, where "foot" is
the sole centre. Each length must change with the motion it stands for, on every robot.

The rigid-link reading the first sessions used (upper hip->knee, lower knee->ankle-body origin) is measured
beside it: those lengths barely move, so two of H-SLIP's three levels rewarded almost nothing.
"""

from __future__ import annotations

import mujoco
import pytest
import torch

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv, sole_offsets
from gaitspan.envs.math import quat_rotate
from gaitspan.robots import build_model, get_robot
from gaitspan.rewards.state import leg_lengths

ROBOTS = ("g1_29dof", "g1_23dof", "t1_29dof", "t1_23dof", "k1_22dof")


def _joint(spec, part: str, side: int) -> str:
    names = [j for j in spec.joint_names if part in j.lower()]
    return sorted(names, key=lambda j: "right" in j.lower())[side]  # left first


def _lengths_at(model, data, spec, deltas: dict[str, float]) -> tuple[torch.Tensor, torch.Tensor]:
    """(3,) new and (3,) rigid-link lengths of the left leg at default pose + deltas (root fixed, kinematics)."""
    data.qpos[:] = 0.0
    data.qpos[2], data.qpos[3] = 1.0, 1.0
    for name, value in zip(spec.joint_names, spec.default_pose):
        data.qpos[model.jnt_qposadr[model.joint(name).id]] = value + deltas.get(name, 0.0)
    mujoco.mj_kinematics(model, data)
    body = lambda names: torch.tensor(data.xpos[[model.body(b).id for b in names]])  # noqa: E731
    feet = [model.body(b).id for b in spec.foot_bodies]
    foot, knee, hip = body(spec.foot_bodies), body(spec.knee_bodies), body(spec.hip_bodies)
    root = torch.tensor(data.xpos[model.body(spec.root_body).id])
    sole = foot + quat_rotate(torch.tensor(data.xquat[feet]), sole_offsets(model, feet).double())
    new = leg_lengths(root[None], knee[None], sole[None])[0, :, 0]
    rigid = torch.stack([(root - foot[0]).norm(), (hip[0] - knee[0]).norm(), (knee[0] - foot[0]).norm()])
    return new, rigid


def _scripted(spec, phase: float) -> dict[str, float]:
    """A stride-like joint excursion of the left leg (phase in [0, 1]): hip pitch/roll, knee, ankle pitch."""
    import math

    s, c = math.sin(2 * math.pi * phase), math.cos(2 * math.pi * phase)
    return {_joint(spec, "hip_pitch", 0): -0.3 + 0.45 * s, _joint(spec, "hip_roll", 0): 0.12 * c,
            _joint(spec, "knee", 0): 0.5 + 0.5 * c, _joint(spec, "ankle_pitch", 0): -0.1 + 0.35 * s}


@pytest.mark.parametrize("robot", ROBOTS)
def test_every_level_changes_over_a_scripted_stride_and_the_global_leg_shortens_in_a_squat(robot):
    spec = get_robot(robot)
    model = build_model(spec)
    data = mujoco.MjData(model)
    new, rigid = zip(*(_lengths_at(model, data, spec, _scripted(spec, p / 20)) for p in range(20)))
    new, rigid = torch.stack(new), torch.stack(rigid)
    new_range = new.amax(0) - new.amin(0)
    assert (new_range >= 0.01).all(), f"{robot}: virtual-leg ranges (global, upper, lower) {new_range.tolist()} m"
    knee_bent, knee_bent_rigid = _lengths_at(model, data, spec, {_joint(spec, "knee", 0): 0.8})
    straight, straight_rigid = _lengths_at(model, data, spec, {})
    # The old rigid-link legs do not see knee flexion at all; the new global leg does.
    assert (knee_bent_rigid[1:] - straight_rigid[1:]).abs().max() < 2e-3
    assert straight[0] - knee_bent[0] >= 0.03

    stand, _ = _lengths_at(model, data, spec, {})
    squat, _ = _lengths_at(model, data, spec, {_joint(spec, "hip_pitch", 0): -0.5, _joint(spec, "knee", 0): 1.0,
                                               _joint(spec, "ankle_pitch", 0): -0.5})
    assert stand[0] - squat[0] >= 0.03, f"{robot}: the global leg shortened by {float(stand[0] - squat[0]):.3f} m"


# Least range (m) of each level (global, upper, lower) over the released seed's stride at 1 m/s. Whether a level
# *can* move is the leg definition's, judged above over the scripted stride on every robot; how much it moves
# under a seed is that seed's gait. T1's seed walks flat-footed with a nearly fixed knee angle at 1 m/s, so its
# knee->sole length moves 0.94-1.01 cm (global 6.5 cm, upper 3.2 cm), against 3.0 cm on the G1.
SEED_STRIDE_MIN_RANGE = {"g1_29dof": (0.01, 0.01, 0.01), "t1_29dof": (0.01, 0.01, 0.008)}


@pytest.mark.parametrize("robot", tuple(SEED_STRIDE_MIN_RANGE))
def test_every_level_changes_over_the_released_seeds_stride_at_1_m_s(robot):
    from gaitspan.assets import find_asset
    from gaitspan.policies.seed import SeedPolicy

    torch.set_num_threads(1)
    cfg = EnvConfig(robot=robot, num_envs=1, nthread=1)
    cfg.randomization.enabled = False
    env = LocomotionEnv(cfg)
    env.set_fixed_command(torch.tensor([[1.0, 0.0, 0.0]]))
    obs, _ = env.reset()
    seed = SeedPolicy.from_onnx(find_asset(f"seeds/holosoma/fastsac_{robot}.onnx"), layout=env.layout)
    lengths = []
    for step in range(200):
        with torch.no_grad():
            obs, _, _, done, _ = env.step(seed(obs))
        assert not done.any()
        if step >= 100:  # two gait cycles after the start-up
            k = env._kin
            lengths.append(leg_lengths(k["root_pos"], k["knee_pos"], k["sole_pos"])[0])
    lengths = torch.stack(lengths)  # (T, 3 levels, 2 legs)
    ranges = lengths.amax(0) - lengths.amin(0)
    least = torch.tensor(SEED_STRIDE_MIN_RANGE[robot], dtype=ranges.dtype)[:, None]
    assert (ranges >= least).all(), f"{robot}: ranges (levels x legs) {ranges.tolist()} m"
