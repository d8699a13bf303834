"""Are the env's mirror maps the physical left/right mirror? (issue 20 item 1, PPO symmetry)

For every robot:
1. joint axes at the zero pose: under the y-reflection S, joint j's anchor must land on its mirror joint's anchor
   and the physical sign is -(S a_j) . a_j' (a rotation about a maps to one about -S a); compared with
   spec.mirror_sign. Also limits, gains, torque limits and the default pose under the map.
2. a random asymmetric state s and its mirror m(s) (joints by mirror_perm/sign, root y, roll, yaw, vy, wx, wz
   negated): every body's COM in m(s) against the reflected COM of its mirror body in s (the map is physical
   iff these agree up to the model's own asymmetry).
3. obs(m(s)) against mirror_obs(obs(s)), priv likewise, block by block (the env's own _kinematics/_observations),
   with the growth wave scales (1, 1.25, 1.5, 2); the mirrored clock is the reachable one, cycles + 1/2 (and
   cycles - 1/2: both swap the rho = 1 clocks).
4. PD targets: target(mirror_actions(a)) against the mirror of target(a).

    python notes/probes/physical_mirror_check.py
"""
import math
import re

import mujoco
import numpy as np
import torch

from gaitspan.config.env import EnvConfig
from gaitspan.envs.gait import scaled_phases
from gaitspan.envs.locomotion import PRIVILEGED_TERMS, LocomotionEnv
from gaitspan.robots import ROBOTS

S = np.diag([1.0, -1.0, 1.0])
WAVE_SCALES = (1.0, 1.25, 1.5, 2.0)


def swap_side(name: str) -> str:
    """Mirror body/joint name: left <-> right in any spelling (T1's arm links are AL1..AL6 / AR1..AR6)."""
    swap = {"left": "right", "right": "left", "Left": "Right", "Right": "Left", "AL": "AR", "AR": "AL"}
    return re.sub(r"left|right|Left|Right|^A[LR](?=\d)", lambda m: swap[m.group(0)], name, count=1)


def mirror_root(qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    qp, qv = qpos.copy(), qvel.copy()
    qp[1] = -qp[1]
    qp[3:7] = qp[3:7] * np.array([1.0, -1.0, 1.0, -1.0])  # (w, x, y, z): S R S = roll, yaw negated
    qv[1] = -qv[1]  # world linear velocity
    qv[3:6] = qv[3:6] * np.array([-1.0, 1.0, -1.0])  # local angular velocity, a pseudo-vector
    return qp, qv


def axis_check(env: LocomotionEnv) -> list[str]:
    m, spec = env.model, env.spec
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    jids = [m.joint(n).id for n in spec.joint_names]
    problems, worst_anchor = [], 0.0
    for i, name in enumerate(spec.joint_names):
        j, jm = jids[i], jids[spec.mirror_perm[i]]
        anchor_err = np.abs(S @ d.xanchor[j] - d.xanchor[jm]).max()
        worst_anchor = max(worst_anchor, anchor_err)
        dot = float(-(S @ d.xaxis[j]) @ d.xaxis[jm])
        if abs(abs(dot) - 1.0) > 1e-3:
            problems.append(f"{name}: reflected axis not (anti)parallel to its mirror's (dot {dot:+.3f})")
        elif round(dot) != spec.mirror_sign[i]:
            problems.append(f"{name}: physical sign {dot:+.0f}, mirror_sign {spec.mirror_sign[i]:+.0f}")
        lo, hi = m.jnt_range[j]
        mlo, mhi = sorted(spec.mirror_sign[i] * m.jnt_range[jm])
        if m.jnt_limited[j] and max(abs(lo - mlo), abs(hi - mhi)) > 1e-3:
            problems.append(f"{name}: range [{lo:.3f}, {hi:.3f}] vs mirrored mirror range [{mlo:.3f}, {mhi:.3f}]")
    perm, sign = np.array(spec.mirror_perm), np.array(spec.mirror_sign)
    for what in ("kp", "kd", "torque_limit"):
        v = np.array(getattr(spec, what))
        if np.abs(v[perm] - v).max() > 1e-9:
            problems.append(f"{what} not mirror-symmetric")
    dflt = np.array(spec.default_pose)
    if np.abs(dflt[perm] * sign - dflt).max() > 1e-9:
        problems.append(f"default pose not mirror-symmetric: max {np.abs(dflt[perm] * sign - dflt).max():.3f}")
    lo, hi = (b.numpy() for b in env.action_bounds)
    if np.abs(lo[perm] - lo).max() > 1e-6 or np.abs(hi[perm] - hi).max() > 1e-6:
        problems.append("action bounds not mirror-symmetric")
    print(f"  joint anchors: worst |S p_j - p_j'| = {worst_anchor:.2e} m")
    return problems


def random_states(env: LocomotionEnv, gen: np.random.Generator):
    m, spec = env.model, env.spec
    qpos, qvel = np.zeros(m.nq), np.zeros(m.nv)
    qpos[0:3] = [0.3, 0.17, spec.spawn_height]
    rpy = np.array([0.12, -0.08, 0.4])  # roll, pitch, yaw
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, rpy, "xyz")
    qpos[3:7] = quat
    qvel[0:6] = [0.8, 0.35, -0.1, 0.5, -0.3, 0.7]
    qi, vi = env.qpos_idx.numpy(), env.qvel_idx.numpy()
    rng = m.jnt_range[[m.joint(n).id for n in spec.joint_names]]
    q = gen.uniform(rng[:, 0], rng[:, 1])
    dq = gen.uniform(-3.0, 3.0, size=len(qi))
    qpos[qi], qvel[vi] = q, dq
    # lower the root until exactly one foot touches, so the foot_contact swap is tested too
    d = mujoco.MjData(m)
    for z in np.arange(spec.spawn_height, 0.2, -0.005):
        d.qpos[:], d.qpos[2] = qpos, z
        mujoco.mj_forward(m, d)
        if int((d.sensordata[env.contact_adr.numpy()] > 0).sum()) == 1:
            qpos[2] = z
            break
    qpos_m, qvel_m = mirror_root(qpos, qvel)
    perm, sign = np.array(spec.mirror_perm), np.array(spec.mirror_sign)
    qpos_m[qi], qvel_m[vi] = q[perm] * sign, dq[perm] * sign
    return qpos, qvel, qpos_m, qvel_m


def com_check(env: LocomotionEnv, qpos, qvel, qpos_m, qvel_m) -> tuple[float, float]:
    """Worst body-COM mismatch (m) and COM-velocity mismatch (m/s) of m(s) against the reflected s."""
    m = env.model
    names = [m.body(b).name for b in range(1, m.nbody)]
    mirror_of = [m.body(swap_side(n)).id for n in names]
    out = []
    for qp, qv in ((qpos, qvel), (qpos_m, qvel_m)):
        d = mujoco.MjData(m)
        d.qpos[:], d.qvel[:] = qp, qv
        mujoco.mj_forward(m, d)
        vel = np.zeros((m.nbody, 6))
        for b in range(m.nbody):
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel[b], 0)  # world frame, at the body origin
        out.append((d.xipos.copy(), d.xpos.copy(), vel[:, 3:].copy()))
    (c, p, v), (cm, pm, vm) = out
    pos_err = max(np.abs(cm[b] - S @ c[mb]).max() for b, mb in zip(range(1, m.nbody), mirror_of))
    pos_err = max(pos_err, max(np.abs(pm[b] - S @ p[mb]).max() for b, mb in zip(range(1, m.nbody), mirror_of)))
    vel_err = max(np.abs(vm[b] - S @ v[mb]).max() for b, mb in zip(range(1, m.nbody), mirror_of))
    return pos_err, vel_err


def obs_check(env: LocomotionEnv, qpos, qvel, qpos_m, qvel_m, half_cycle: float, gen) -> dict[str, float]:
    spec, n = env.spec, 2
    env.sim.set_state(torch.arange(n), torch.tensor(np.stack([qpos, qpos_m])), torch.tensor(np.stack([qvel, qvel_m])))
    perm, sign = env.mirror_perm, env.mirror_sign
    command = torch.tensor([0.9, 0.3, -0.45])
    env.command[:] = torch.stack([command, command * torch.tensor([1.0, -1.0, -1.0])])
    env.gait.standing[:] = False
    cycles = 2.37
    env.gait.cycles[:] = torch.tensor([cycles, cycles + half_cycle])
    a = torch.tensor(gen.uniform(-1.5, 1.5, size=spec.num_dof), dtype=torch.float32)
    env.actions[:] = torch.stack([a, a[perm] * sign])
    contact = env.sim.sensordata[:, env.contact_adr] > 0
    env.foot_contact[:] = contact
    obs, priv = env._observations(env._kinematics())
    want, want_priv = env.mirror_obs(obs[0:1])[0], env.mirror_priv_obs(priv[0:1])[0]
    got, got_priv = obs[1], priv[1]
    errors = {}
    for name, sl in env.layout.slices.items():
        errors[name] = float((got[sl] - want[sl]).abs().max())
    wave = env.obs_blocks.wave_phase
    for k, rho in enumerate(env.cfg.wave_scales):
        sl = slice(wave.start + 4 * k, wave.start + 4 * k + 4)
        errors[f"wave_phase[rho={rho}]"] = float((got[sl] - want[sl]).abs().max())
    off = env.obs_blocks.privileged.start
    for t in PRIVILEGED_TERMS.terms:
        sl = PRIVILEGED_TERMS.slice(t.name)
        sl = slice(off + sl.start, off + sl.stop)
        errors[f"priv.{t.name}"] = float((got_priv[sl] - want_priv[sl]).abs().max())
    errors["priv.actor_part"] = float((got_priv[env.obs_blocks.actor] - want[env.obs_blocks.actor]).abs().max())
    # foot contacts of s / m(s): the test is informative only if s has an asymmetric contact
    errors["_contacts"] = contact.int().tolist()
    return errors


def pd_check(env: LocomotionEnv, gen) -> float:
    perm, sign = env.mirror_perm, env.mirror_sign
    a = torch.tensor(gen.uniform(-2, 2, size=(4, env.num_actions)), dtype=torch.float32)
    target = lambda x: env.default_pose_f32 + env.rand.dof_bias[0].float() + env.spec.action_scale * x  # noqa: E731
    return float((target(env.mirror_actions(a)) - target(a)[:, perm] * sign).abs().max())


def main() -> None:
    torch.set_num_threads(1)
    gen = np.random.default_rng(0)
    for name in ROBOTS:
        cfg = EnvConfig(robot=name, num_envs=2, nthread=1, seed=0, wave_scales=WAVE_SCALES)
        cfg.randomization.enabled = False
        env = LocomotionEnv(cfg)
        print(f"== {name}")
        problems = axis_check(env)
        print("  axis/limits/gains:", "OK" if not problems else "")
        for p in problems:
            print("   ", p)
        s = random_states(env, gen)
        zero = np.zeros(env.model.nq)
        zero[3] = 1.0
        base_pos, _ = com_check(env, zero, np.zeros(env.model.nv), zero, np.zeros(env.model.nv))
        pos_err, vel_err = com_check(env, *s)
        print(f"  body COM/origin m(s) vs S s(mirror body): {pos_err:.2e} m (model's own at q=0: {base_pos:.2e}),"
              f" velocity {vel_err:.2e} m/s")
        for half in (0.5, -0.5):
            errs = obs_check(env, *s, half, gen)
            contacts = errs.pop("_contacts")
            bad = {k: v for k, v in errs.items() if v > 1e-4}
            print(f"  obs/priv (mirrored clock = cycles {half:+}), contacts s/m(s) {contacts}: "
                  + ("all blocks agree (max %.1e)" % max(errs.values()) if not bad else
                     "; ".join(f"{k} {v:.3f}" for k, v in bad.items())))
        print(f"  PD target map error: {pd_check(env, gen):.1e} rad")


if __name__ == "__main__":
    main()
