"""Does a PD hold at the default pose keep K1 up, started supported? Which way does it fall, and how do Booster's walking
gains / pose (booster_deploy K1WalkControllerCfg, the K1 spec since #21) compare with the spec before?

    python notes/probes/k1_pd_hold.py [--hold 1.0] [--seconds 6]
One MjData, no randomisation: the root is pinned where the feet touch (pose, zero velocity re-imposed each step) for --hold s
while the PD settles the joints at the default pose with the feet on the floor, then released. Prints the fall time
(tilt > 60 deg or root below 0.5 h*), its direction (forward/backward/left/right), and the CoM's horizontal offset from the centre of the feet at release.
"""
import argparse
import dataclasses

import mujoco
import numpy as np

from gaitspan.robots import build_model, get_robot
from gaitspan.robots.model import joint_dof_indices, joint_qpos_indices
from k1_spec_before_21 import k1_spec_before_21

p = argparse.ArgumentParser()
p.add_argument("--robot", default="k1_22dof")
p.add_argument("--hold", type=float, default=1.0)
p.add_argument("--seconds", type=float, default=6.0)
args = p.parse_args()

base = get_robot(args.robot)
variants = {"current spec": base}
if args.robot == "k1_22dof":  # the current spec is Booster's walking config (booster_deploy K1WalkControllerCfg)
    old = k1_spec_before_21()
    variants = {
        "before #21 (K1_CFG gains, T1 pose)": old,
        "walking gains, T1 pose": dataclasses.replace(base, default_pose=old.default_pose),
        "K1_CFG gains, walking pose": dataclasses.replace(base, kp=old.kp, kd=old.kd, joint_armature=old.joint_armature),
        "current (walking gains + pose)": base,
    }

for name, spec in variants.items():
    m = build_model(spec, timestep=0.005)
    d = mujoco.MjData(m)
    qi, vi = joint_qpos_indices(m, spec), joint_dof_indices(m, spec)
    d.qpos[:7] = (0, 0, spec.spawn_height, 1, 0, 0, 0)
    d.qpos[qi] = spec.default_pose
    d.ctrl[:] = spec.default_pose
    mujoco.mj_forward(m, d)
    # pin the root where the feet just touch the floor in the default pose (found by lowering it)
    floor = m.geom("floor").id
    root_z = spec.spawn_height + 0.1
    while root_z > 0.2:
        d.qpos[2] = root_z
        mujoco.mj_forward(m, d)
        if any(floor in (c.geom1, c.geom2) and c.dist < 0 for c in d.contact[: d.ncon]):
            break
        root_z -= 0.001
    for k in range(int(args.hold / m.opt.timestep)):
        d.qpos[0:7] = (0, 0, root_z, 1, 0, 0, 0)
        d.qvel[0:6] = 0.0
        mujoco.mj_step(m, d)
    com = d.subtree_com[m.body(spec.root_body).id].copy()
    feet = np.array([d.xpos[m.body(b).id] for b in spec.foot_bodies])
    offset = com[:2] - feet[:, :2].mean(0)
    fell_at, direction = None, ""
    for k in range(int(args.seconds / m.opt.timestep)):
        mujoco.mj_step(m, d)
        rot = d.xmat[m.body(spec.root_body).id].reshape(3, 3)
        g = rot.T @ np.array([0, 0, -1.0])
        if g[2] > -0.5 or d.qpos[2] < 0.5 * spec.base_height_target:
            fell_at = k * m.opt.timestep
            direction = ("forward" if g[0] < 0 else "backward") if abs(g[0]) > abs(g[1]) else ("left" if g[1] > 0 else "right")
            break
    print(f"{name:36s} root pinned at z {root_z:.3f}; CoM - feet centre (x, y) at release ({offset[0]:+.3f}, {offset[1]:+.3f}) m;"
          f" {'fell at %.2f s after release, %s' % (fell_at, direction) if fell_at is not None else 'stood %.0f s' % args.seconds}")
