"""The mirror maps are the physical left/right mirror (y -> -y) of every robot, not just an involution.

Joint signs come from the model's joint axes (a rotation about axis a reflects to one about -S a); the observation
maps are checked against the env's own observation of the physically mirrored state. Probe with the full report
(every block, growth wave scales): notes/probes/physical_mirror_check.py.
"""

import re

import mujoco
import numpy as np
import pytest
import torch

from gaitspan.config.env import EnvConfig
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.robots import ROBOTS, build_model

S = np.diag([1.0, -1.0, 1.0])  # the reflection y -> -y


def _mirror_body(name: str) -> str:
    swap = {"left": "right", "right": "left", "Left": "Right", "Right": "Left", "AL": "AR", "AR": "AL"}
    return re.sub(r"left|right|Left|Right|^A[LR](?=\d)", lambda m: swap[m.group(0)], name, count=1)


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_joint_mirror_signs_follow_the_joint_axes(robot):
    spec = ROBOTS[robot]
    model = build_model(spec)
    data = mujoco.MjData(model)
    data.qpos[3] = 1.0
    mujoco.mj_forward(model, data)
    ids = [model.joint(n).id for n in spec.joint_names]
    for i, j in enumerate(ids):
        jm = ids[spec.mirror_perm[i]]
        assert np.abs(S @ data.xanchor[j] - data.xanchor[jm]).max() < 1e-3, spec.joint_names[i]
        physical_sign = -(S @ data.xaxis[j]) @ data.xaxis[jm]
        assert physical_sign == pytest.approx(spec.mirror_sign[i], abs=1e-3), spec.joint_names[i]


def _mirrored_state(env: LocomotionEnv, qpos: np.ndarray, qvel: np.ndarray):
    qp, qv = qpos.copy(), qvel.copy()
    qp[1], qv[1] = -qp[1], -qv[1]
    qp[3:7] *= np.array([1.0, -1.0, 1.0, -1.0])  # roll and yaw negated
    qv[3:6] *= np.array([-1.0, 1.0, -1.0])  # angular velocity is a pseudo-vector
    qi, vi = env.qpos_idx.numpy(), env.qvel_idx.numpy()
    perm, sign = np.array(env.spec.mirror_perm), np.array(env.spec.mirror_sign)
    qp[qi], qv[vi] = qpos[qi][perm] * sign, qvel[vi][perm] * sign
    return qp, qv


@pytest.mark.parametrize("robot", ["g1_29dof", "t1_23dof"])
def test_observations_of_the_mirrored_state_are_the_mirrored_observations(robot):
    cfg = EnvConfig(robot=robot, num_envs=2, nthread=1, seed=0, wave_scales=(1.0,))
    cfg.randomization.enabled = False
    env = LocomotionEnv(cfg)
    m, gen = env.model, np.random.default_rng(1)
    qpos, qvel = np.zeros(m.nq), np.zeros(m.nv)
    mujoco.mju_euler2Quat(qpos[3:7], np.array([0.12, -0.08, 0.4]), "xyz")
    qpos[0:3] = [0.3, 0.17, env.spec.spawn_height]
    qvel[0:6] = [0.8, 0.35, -0.1, 0.5, -0.3, 0.7]
    rng = m.jnt_range[[m.joint(n).id for n in env.spec.joint_names]]
    qpos[env.qpos_idx.numpy()] = gen.uniform(rng[:, 0], rng[:, 1])
    qvel[env.qvel_idx.numpy()] = gen.uniform(-3.0, 3.0, len(env.qvel_idx))
    qpos_m, qvel_m = _mirrored_state(env, qpos, qvel)

    # Physics: every body's COM in m(s) is the reflected COM of its mirror body in s (up to the model's ~5 mm
    # own asymmetry; a wrong sign on any joint moves a link by centimetres).
    coms = []
    for qp in (qpos, qpos_m):
        data = mujoco.MjData(m)
        data.qpos[:] = qp
        mujoco.mj_forward(m, data)
        coms.append(data.xipos.copy())
    mirror_of = [m.body(_mirror_body(m.body(b).name)).id for b in range(m.nbody)]
    assert np.abs(coms[1][1:] - coms[0][mirror_of][1:] @ S).max() < 0.01

    env.sim.set_state(torch.arange(2), torch.tensor(np.stack([qpos, qpos_m])), torch.tensor(np.stack([qvel, qvel_m])))
    env.command[:] = torch.tensor([[0.9, 0.3, -0.45], [0.9, -0.3, 0.45]])
    env.gait.standing[:] = False
    env.gait.cycles[:] = torch.tensor([2.37, 2.87])  # half a cycle on: the (left, right) clocks swap
    a = torch.tensor(gen.uniform(-1.5, 1.5, env.num_actions), dtype=torch.float32)
    env.actions[:] = torch.stack([a, env.mirror_actions(a[None])[0]])
    env.foot_contact[:] = torch.tensor([[True, False], [False, True]])
    obs, priv = env._observations(env._kinematics())
    torch.testing.assert_close(obs[1:], env.mirror_obs(obs[:1]), atol=1e-4, rtol=0)
    torch.testing.assert_close(priv[1:], env.mirror_priv_obs(priv[:1]), atol=1e-4, rtol=0)
    # the PD target of the mirrored action is the mirrored target (the default pose is mirror-symmetric)
    target = env.default_pose_f32 + env.spec.action_scale * env.actions
    torch.testing.assert_close(target[1:], env.mirror_actions(target[:1]))
