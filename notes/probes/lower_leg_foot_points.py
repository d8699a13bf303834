"""How much the knee->foot length moves over the released seed's stride at 1 m/s for three readings of "foot":
the sole centre (today's), and a smooth contact point: the softmin(z / tau)-weighted mean of the sole's
heel/toe corner points (the point that rolls from heel to toe), for two temperatures."""
import sys

import mujoco
import torch

from gaitspan.assets import find_asset
from gaitspan.config.env import EnvConfig
from gaitspan.envs.locomotion import LocomotionEnv, _in_pair
from gaitspan.policies.seed import SeedPolicy
from gaitspan.rewards.state import leg_lengths
from gaitspan.envs.math import quat_rotate


def sole_corners(model, body):
    pts = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] != body or not (model.geom_contype[g] or model.geom_conaffinity[g] or _in_pair(model, g)):
            continue
        p, s, t = model.geom_pos[g], model.geom_size[g], model.geom_type[g]
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            for dx in (-1, 1):
                for dy in (-1, 1):
                    pts.append([p[0] + dx * s[0], p[1] + dy * s[1], p[2] - s[2]])
        else:
            pts.append([p[0], p[1], p[2] - s[0]])
    return torch.tensor(pts, dtype=torch.float32)


torch.set_num_threads(1)
for robot in sys.argv[1:] or ("g1_29dof", "t1_29dof"):
    cfg = EnvConfig(robot=robot, num_envs=1, nthread=1)
    cfg.randomization.enabled = False
    env = LocomotionEnv(cfg)
    env.set_fixed_command(torch.tensor([[1.0, 0.0, 0.0]]))
    obs, _ = env.reset()
    seed = SeedPolicy.from_onnx(find_asset(f"seeds/holosoma/fastsac_{robot}.onnx"), layout=env.layout)
    corners = [sole_corners(env.model, int(b)) for b in env.foot_ids.cpu()]
    rows = {"sole centre": [], "contact tau 5 mm": [], "contact tau 10 mm": []}
    for step in range(200):
        with torch.no_grad():
            obs, _, _, done, _ = env.step(seed(obs))
        if step < 100:
            continue
        k = env._kin
        rows["sole centre"].append(leg_lengths(k["root_pos"], k["knee_pos"], k["sole_pos"])[0][2])
        quats = env.sim.xquat[:, env.foot_ids].float()[0]
        for tau, name in ((0.005, "contact tau 5 mm"), (0.010, "contact tau 10 mm")):
            pts = []
            for leg in range(2):
                c = corners[leg]
                world = k["foot_pos"][0, leg] + quat_rotate(quats[leg].expand(len(c), 4), c)
                w = torch.softmax(-world[:, 2] / tau, 0)
                pts.append((w[:, None] * world).sum(0))
            contact = torch.stack(pts)[None]
            rows[name].append(leg_lengths(k["root_pos"], k["knee_pos"], contact)[0][2])
    for name, values in rows.items():
        v = torch.stack(values)
        print(f"{robot:10s} {name:18s} lower-leg range (L, R) = {(v.amax(0) - v.amin(0)).tolist()} m, "
              f"max |d/dt| = {(v.diff(dim=0).abs().amax() / env.dt).item():.2f} m/s")
