"""Zero-action (PD hold at the default pose) survival of K1 vs G1-23 / T1-23, and K1's standing root height vs h*.

    python notes/probes/k1_zero_action.py [--robots k1_22dof g1_23dof t1_23dof] [--seconds 4]
Per robot: root height at rest with the root held (free joint pinned, feet on the floor after settling),
then unsupported zero action from the spawn pose: time of the height (< 0.5 h*) and tilt (> 60 deg) terminations,
nominal physics and randomised physics (16 envs through LocomotionEnv).
"""
import argparse

import mujoco
import numpy as np
import torch

from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.robots import build_model, get_robot
from gaitspan.robots.model import joint_qpos_indices

p = argparse.ArgumentParser()
p.add_argument("--robots", nargs="+", default=["k1_22dof", "g1_23dof", "t1_23dof"])
p.add_argument("--seconds", type=float, default=4.0)
p.add_argument("--envs", type=int, default=16)
args = p.parse_args()
torch.set_num_threads(1)


def standing_height(name: str) -> tuple[float, float, float]:
    """Root z where the feet just touch in the default pose (kinematic), and the lowest foot-geom point then."""
    spec = get_robot(name)
    m = build_model(spec, timestep=0.005)
    d = mujoco.MjData(m)
    d.qpos[:7] = (0, 0, spec.spawn_height, 1, 0, 0, 0)
    d.qpos[joint_qpos_indices(m, spec)] = spec.default_pose
    mujoco.mj_kinematics(m, d)
    # lowest point of any collision geom (aabb-free estimate: geom centre minus its bounding radius is too crude,
    # so move the robot down until the first floor contact appears)
    z = spec.spawn_height + 0.1
    while z > 0.2:
        d.qpos[2] = z
        mujoco.mj_forward(m, d)
        floor = m.geom("floor").id
        if any(floor in (c.geom1, c.geom2) and c.dist < 0 for c in d.contact[: d.ncon]):
            break
        z -= 0.001
    return z, spec.spawn_height, spec.base_height_target


def survival(name: str, randomize: bool) -> None:
    cfg = EnvConfig(robot=name, num_envs=args.envs, nthread=1, seed=0)
    cfg.randomization.enabled = randomize
    cfg.randomization.push_interval_s = (1e9, 1e9)  # no pushes: the zero-action fall alone
    env = LocomotionEnv(cfg)
    env.reset()
    h_star = env.spec.base_height_target
    first_height, first_tilt = torch.full((args.envs,), np.nan), torch.full((args.envs,), np.nan)
    zs = []
    for t in range(int(args.seconds / env.dt)):
        k = env._kinematics()
        z, gz = k["root_pos"][:, 2], k["projected_gravity"][:, 2]
        zs.append(z.clone())
        low, tilt = z < cfg.min_base_height_frac * h_star, gz > -cfg.max_tilt_cos
        first_height = torch.where(low & first_height.isnan(), torch.tensor(t * env.dt), first_height)
        first_tilt = torch.where(tilt & first_tilt.isnan(), torch.tensor(t * env.dt), first_tilt)
        env.sim.set_ctrl(env.default_pose + env.rand.dof_bias)
        env.sim.step(cfg.substeps)
    zs = torch.stack(zs)
    fell = torch.fmin(first_height, first_tilt)
    print(f"  {'rand' if randomize else 'nominal'}: first fall {np.nanmin(fell.numpy()):.2f}..{np.nanmax(fell.numpy()):.2f} s,"
          f" height-term first in {int((first_height <= torch.nan_to_num(first_tilt, nan=1e9)).sum())}/{args.envs},"
          f" tilt-term first in {int((first_tilt < torch.nan_to_num(first_height, nan=1e9)).sum())}/{args.envs};"
          f" root z at 0.5 s {zs[25].mean():.3f}, min over the first 0.3 s {zs[:15].min():.3f}")


for robot in args.robots:
    z_touch, spawn, h_star = standing_height(robot)
    print(f"{robot}: root z with feet touching (default pose) {z_touch:.3f} m, spawn {spawn:.3f}, h* {h_star:.3f},"
          f" height termination below {0.5 * h_star:.3f}")
    for randomize in (False, True):
        survival(robot, randomize)
