"""ONNX export of every policy kind: released/project seeds and grown GaitSpan policies (seed, waves and
memory inside one graph), deterministic action, with the metadata a deployment needs.

The metadata states the whole deployment recipe (`deployment_metadata`), so a controller that reads only
the ONNX file and a MuJoCo model can run the policy (examples/run_onnx_mujoco.py is such a controller,
using numpy, onnxruntime and mujoco alone). Every value is a JSON string. Keys, besides the seed's own
(dof_names, kp, kd; command_ranges = the box the exported policy was trained on, a grown policy's seed box
is seed_command_ranges) and robot, default_pose, action_scale,
phase_scales, gait_period_s, control_dt_s, source, obs_layout:

    obs_input, obs_dim    what the graph's input is (raw scaled terms; any normaliser is in the graph)
    obs_terms             ordered input columns: name, start, dim, scale, what the raw value is
    gait_clock            the per-foot clock behind sin_phase / cos_phase (offsets, rate, standing hold, wrap)
    wave_phase            grown policies: per scale the order sin L, sin R, cos L, cos R at scaled rates
    action_map            target = default_pose + action_scale * clip(action, -100, 100); bounds in the graph
    pd_control            tau = kp (target - q) - kd qdot per physics step, clipped to +-torque_limit
    physics_dt_s, substeps    physics step and physics steps per control step
    train_command_ranges  the command box the policy itself was trained on (grown: lin_vel_x [0, max_speed])
    lineage               grown policies: the frozen ancestors, walking seed first (policies.lineage)
    seed_wave_scales, query_scales   grown from a grown seed: the seed's own scales sigma_k and the rho_j it is
                          queried at (wave_phase.scales is their composite rho_j * sigma_k, j-major)
    reset_state           the state the policy starts from (root pose, joints at default_pose, zero velocity)
    termination           the fall test of the project's env
    mujoco_scene          the edits that turn the robot's MJCF into the simulated model (floor, actuators, ...)
    deployment_recipe     the version of this key set
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import torch

from gaitspan.config.env import EnvConfig
from gaitspan.envs.gait import PHASE_OFFSET, STANDING_THRESHOLD
from gaitspan.envs.observations import WAVE_PHASE_PER_SCALE, ObsLayout
from gaitspan.policies.gaitspan_actor import GaitSpanPolicy
from gaitspan.policies.grown_seed import FIX_RANGES
from gaitspan.policies.lineage import trained_command_ranges
from gaitspan.policies.loading import PolicyLoadError, _read_checkpoint, load_gaitspan_policy
from gaitspan.policies.seed import SeedPolicy
from gaitspan.robots import RobotSpec, get_robot
from gaitspan.robots import model as robot_model

DEPLOYMENT_RECIPE = "gaitspan-deploy-v1"
ACTION_CLIP = 100.0  # LocomotionEnv.step: a = clip(action, -100, 100)

# What the raw (unscaled) value of each observation term is; the input column is raw * scale.
TERM_VALUES = {
    "actions": "the previous policy output after the +-100 clip (before action_scale); zeros at reset",
    "base_ang_vel": "root angular velocity in the root frame: qvel[3:6] of the root free joint",
    "command_ang_vel": "yaw-rate command [rad/s]",
    "command_lin_vel": "(vx, vy) command [m/s], root frame",
    "cos_phase": "cos of the (left, right) gait_clock phases",
    "dof_pos": "q - default_pose, joints in dof_names order",
    "dof_vel": "qdot, joints in dof_names order",
    "projected_gravity": "world (0, 0, -1) rotated into the root frame: quat_rotate_inverse(root quat, (0, 0, -1))",
    "sin_phase": "sin of the (left, right) gait_clock phases",
    "wave_phase": "per scale in wave_phase.scales: sin L, sin R, cos L, cos R of the wave_phase phases",
}


def load_for_export(path: Path, robot: str) -> torch.nn.Module:
    """The policy at ``path`` (an ONNX seed, a project seed or a grown policy .pt) for ``robot``, ready to trace."""
    spec = get_robot(robot)
    if path.suffix == ".onnx":
        return SeedPolicy.from_onnx(path, layout=ObsLayout.for_seed(spec.num_dof, spec.ang_vel_obs_scale,
                                                                     spec.dof_vel_obs_scale))
    payload = _read_checkpoint(path)
    if payload.get("kind") == "gaitspan":
        return load_gaitspan_policy(payload)
    if payload.get("kind") == "seed":
        return SeedPolicy.from_checkpoint(path)
    raise PolicyLoadError(f"{path}: not an exportable policy (kind {payload.get('kind')!r})")


def training_env(path: Path, policy: torch.nn.Module) -> tuple[dict[str, Any], str]:
    """(EnvConfig fields the policy was trained with, where its command box came from).

    A grown policy records its box in payload["command_ranges"] (files from before: payload["env"]["commands"]) and
    the rest in payload["env"] (control_dt, ...; the defaults where absent). A grown policy that records no box is
    refused (PolicyLoadError naming the probe that writes it): the box is what a deployer and a later growth stage
    (its R_seed) rely on, so it is read from the file, never guessed. A seed: its metadata's box.
    """
    defaults = dataclasses.asdict(EnvConfig())
    if path.suffix != ".onnx":
        payload = _read_checkpoint(path)
        if payload.get("kind") == "gaitspan":
            ranges, where = trained_command_ranges(payload)
            if ranges is None:
                raise PolicyLoadError(f"{path}: cannot state the command box this grown policy was trained on ({where});"
                                      f" record it with `python {FIX_RANGES} {path} --config RUN/config.json`")
            recorded = dict(payload.get("env") or {})
            commands = {**defaults["commands"], **dict(recorded.get("commands") or {}), **ranges}
            return {**defaults, **recorded, "commands": commands}, f"policy file ({where})"
    ranges = policy.metadata.command_ranges or {}
    commands = {**defaults["commands"], **{k: list(v) for k, v in ranges.items()}}
    return {**defaults, "commands": commands}, "seed metadata (command_ranges)"


def _observation_layout(policy: torch.nn.Module) -> ObsLayout:
    if isinstance(policy, GaitSpanPolicy):  # seed terms, then wave_phase
        return policy.actor.obs_layout()
    return policy.layout


def deployment_metadata(policy: SeedPolicy | GaitSpanPolicy, spec: RobotSpec, env: dict[str, Any], env_source: str
                        ) -> dict[str, Any]:
    """The recipe keys (see the module docstring) for `policy` on `spec`, trained in `env` (EnvConfig fields)."""
    layout = _observation_layout(policy)
    if layout.dim != policy.obs_dim:
        raise ValueError(f"observation layout width {layout.dim} != policy input {policy.obs_dim}")
    scales = [float(s) for s in policy.wave_scales]
    control_dt, substeps = float(env["control_dt"]), int(env["substeps"])
    period = float(env["gait_period"])
    terms = []
    for term in layout.terms:
        sl = layout.slice(term.name)
        terms.append({"name": term.name, "start": sl.start, "dim": term.dim, "scale": term.scale,
                      "value": TERM_VALUES.get(term.name, "")})
    commands = env["commands"]
    ranges = {k: [float(v) for v in commands[k]] for k in ("lin_vel_x", "lin_vel_y", "ang_vel_yaw")}
    offsets = [float(o) for o in PHASE_OFFSET]
    gait_clock = {
        "period_s": period,
        "period_range_s": env.get("gait_period_range"),
        "offsets": offsets,
        "cycles_at_reset": 0.0,
        "advance": "after each control step: cycles += control_dt_s / period_s",
        "phase": "wrap(2 * pi * cycles + offsets), wrap(x) = ((x + pi) mod 2 pi) - pi, in [-pi, pi)",
        "standing_threshold": STANDING_THRESHOLD,
        "standing": ("while |(vx, vy, yaw rate)| < standing_threshold both phases are pi (not wrapped) and "
                     "cycles is 0; when motion resumes cycles restarts at 0"),
        "order": ["left", "right"],
    }
    wave = {
        "scales": scales,
        "per_scale": WAVE_PHASE_PER_SCALE,
        "order": ["sin_left", "sin_right", "cos_left", "cos_right"],
        "phase": "wrap(2 * pi * scale * cycles + offsets), cycles and offsets of gait_clock",
        "standing": "pi for both feet while gait_clock is standing",
    }
    # a grown policy clips into a box in the graph; a seed's bounds are its own output affine
    low, high = (policy.action_low, policy.action_high) if isinstance(policy, GaitSpanPolicy) else (None, None)
    action_map = {
        "target": "default_pose + action_scale * clip(action, -clip, clip)",
        "clip": ACTION_CLIP,
        "bounds_in_graph": None if low is None else {"low": low.tolist(), "high": high.tolist()},
        "delay_steps": 0,
        "last_action_obs": "the clipped action (obs term 'actions')",
    }
    pd = {
        "law": "tau = kp * (target - q) - kd * qdot, every physics step, clipped to +-torque_limit",
        "kp": list(spec.kp), "kd": list(spec.kd), "torque_limit": list(spec.torque_limit),
        "target_held_for_substeps": substeps,
    }
    scene = {
        "model_file": spec.model_file,
        "root_body": spec.root_body,
        "remove": "world plane/hfield geoms and geoms named floor or ground, keyframes, actuators and "
                  "sensors on actuators",
        "free_root": "the root body gets a free joint if it has none (first joint in qpos)",
        "floor": {"name": robot_model.FLOOR, "type": "plane", "size": [0.0, 0.0, 0.05], "contype": 2,
                  "conaffinity": 1, "friction": list(robot_model._FLOOR_FRICTION),
                  "solref": list(robot_model._FLOOR_SOLREF), "solimp": list(robot_model._FLOOR_SOLIMP)},
        "actuators": "one per joint in dof_names order, on the joint: gain kp, bias (0, -kp, -kd) (ctrl = "
                     "joint target, MuJoCo computes the pd_control law), ctrl unlimited, force range "
                     "+-torque_limit",
        "joint_armature": list(spec.joint_armature) or None,
        "disable_mesh_collisions": not spec.mesh_collisions,
        "collision_donor": spec.collision_donor or None,
        "locked_joints": list(spec.locked_joints),
        "integrator": "euler",
        "timestep": control_dt / substeps,
    }
    return {
        "deployment_recipe": DEPLOYMENT_RECIPE,
        "obs_dim": layout.dim,
        "obs_input": ("float32 [N, obs_dim]: the obs_terms concatenated in order, each raw value * scale; "
                      "the observation normaliser (if any) is inside the graph"),
        "obs_terms": terms,
        "gait_clock": gait_clock,
        "wave_phase": wave,
        "action_map": action_map,
        "pd_control": pd,
        "physics_dt_s": control_dt / substeps,
        "substeps": substeps,
        "train_command_ranges": ranges,
        "train_command_source": env_source,
        "reset_state": {"root_pos": [0.0, 0.0, spec.spawn_height], "root_quat_wxyz": [1.0, 0.0, 0.0, 0.0],
                        "joint_pos": "default_pose", "qvel": 0.0, "actions": 0.0},
        "termination": {"min_base_height": env["min_base_height_frac"] * spec.base_height_target,
                        "max_projected_gravity_z": -float(env["max_tilt_cos"]),
                        "rule": "fallen when root z < min_base_height or projected_gravity z > "
                                "max_projected_gravity_z"},
        "mujoco_scene": scene,
    }


def export_policy(path: str | Path, robot: str, out: str | Path) -> Path:
    """Write ``out`` (.onnx): input ``actor_obs`` [N, obs], output ``action`` [N, dof] (raw, before the scale).

    The metadata holds the whole deployment recipe (module docstring, `deployment_metadata`)."""
    path, spec = Path(path), get_robot(robot)
    policy = load_for_export(path, robot)
    policy.check_robot(spec.joint_names, spec.name)
    policy.eval()
    env, env_source = training_env(path, policy)
    extra = {
        "robot": spec.name, "default_pose": list(spec.default_pose), "action_scale": spec.action_scale,
        "phase_scales": list(policy.wave_scales), "gait_period_s": float(env["gait_period"]),
        "control_dt_s": float(env["control_dt"]), "source": path.name,
        **deployment_metadata(policy, spec, env, env_source),
    }
    # command_ranges is the box the exported policy was trained on (a grown policy's, not its seed's [-1, 1]);
    # its seed's own box (R_seed) stays readable as seed_command_ranges, and its frozen ancestors as lineage.
    grown = isinstance(policy, GaitSpanPolicy)
    seed_ranges = dict(policy.metadata.command_ranges or {}) if grown else None
    extra["command_ranges"] = extra["train_command_ranges"]
    if seed_ranges:
        extra["seed_command_ranges"] = seed_ranges
    if grown and policy.lineage is not None:
        extra["lineage"] = policy.lineage
    if grown and policy.actor.seed_scales:  # a grown seed: the block it reads per query, and where it is queried
        extra["seed_wave_scales"] = list(policy.actor.seed_scales)
        extra["query_scales"] = list(policy.actor.query_scales)
    return policy.export_onnx(Path(out), extra_metadata=extra, dynamic_batch=True)
