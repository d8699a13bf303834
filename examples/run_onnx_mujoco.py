"""Reference controller: run an ONNX policy exported by `gaitspan export` from its metadata alone.

Imports only numpy, onnxruntime and mujoco (no torch, no gaitspan). Everything about the policy -- the
observation terms, their order and scales, the gait clock and GaitWave phase columns, the action -> joint
target map, the PD gains and torque limits, the control and physics rates, the reset state, the fall test
and the edits that turn the robot's MJCF into the simulated scene -- is read from the ONNX metadata
(keys listed in gaitspan/policies/export.py).

--model is the robot's source MJCF the policy was trained on, as named by the metadata key
``mujoco_scene.model_file`` relative to the assets folder (for the G1-29: robots/holosoma/g1/g1_29dof.xml).
The script applies the edits ``mujoco_scene`` states (drop the source's ground, keyframes and actuators;
add the ``floor`` plane with its contact parameters; one joint-position PD actuator per joint with kp, kd and
+-torque_limit; Euler integration at physics_dt_s) and compiles the result. A compiled model with the
actuators already in place is not accepted: the point is that the metadata, not a second file, says how the
robot is actuated.

    python examples/run_onnx_mujoco.py POLICY.onnx --model MODEL.xml --speed 0.5 --seconds 20

(onnxruntime comes with the test extra, ``pip install -e ".[test]"``, or on its own: ``pip install onnxruntime``.)

prints the mean forward velocity (root frame) after the warm-up and whether the robot fell.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import mujoco
import numpy as np
import onnxruntime as ort

F32 = np.float32


# ------------------------------------------------------------------------------------------------ metadata
def read_policy(path: str, threads: int = 1) -> tuple[ort.InferenceSession, dict]:
    """The onnxruntime session and the JSON-decoded metadata of an exported policy."""
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = threads
    session = ort.InferenceSession(path, sess_options=options, providers=["CPUExecutionProvider"])
    meta = {}
    for key, value in session.get_modelmeta().custom_metadata_map.items():
        try:
            meta[key] = json.loads(value)
        except ValueError:
            meta[key] = value
    missing = [k for k in ("deployment_recipe", "obs_terms", "gait_clock", "wave_phase", "action_map",
                           "pd_control", "mujoco_scene", "dof_names", "default_pose") if k not in meta]
    if missing:
        raise SystemExit(f"{path}: metadata lacks {missing}; re-export it with a current `gaitspan export`")
    return session, meta


# ------------------------------------------------------------------------------------------------ scene
def build_model(xml_path: str, meta: dict) -> mujoco.MjModel:
    """The simulated model: the source MJCF with the edits of meta['mujoco_scene']."""
    scene, pd = meta["mujoco_scene"], meta["pd_control"]
    if scene.get("collision_donor") or scene.get("locked_joints"):
        raise SystemExit("this reference controller does not implement collision donors or locked joints")
    mjs = mujoco.MjSpec.from_file(xml_path)
    if xml_path.endswith(".urdf"):
        mjs.compiler.fusestatic = False
    for geom in list(mjs.worldbody.geoms):  # the source's own ground
        if geom.type in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD) or geom.name in ("floor", "ground"):
            mjs.delete(geom)
    for key in list(mjs.keys):
        mjs.delete(key)
    for sensor in list(mjs.sensors):
        if sensor.objtype == mujoco.mjtObj.mjOBJ_ACTUATOR:
            mjs.delete(sensor)
    for actuator in list(mjs.actuators):
        mjs.delete(actuator)
    root = mjs.body(scene["root_body"])
    if not any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in root.joints):
        root.add_freejoint()
    root.pos = meta["reset_state"]["root_pos"]
    names = meta["dof_names"]
    if scene.get("joint_armature"):
        for name, armature in zip(names, scene["joint_armature"], strict=True):
            mjs.joint(name).armature = armature
    if scene.get("disable_mesh_collisions"):
        for geom in mjs.geoms:
            if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
                geom.contype, geom.conaffinity = 0, 0
    floor = scene["floor"]
    if floor["type"] != "plane":
        raise SystemExit(f"floor type {floor['type']!r} is not implemented here (flat plane only)")
    mjs.worldbody.add_geom(
        name=floor["name"], type=mujoco.mjtGeom.mjGEOM_PLANE, size=floor["size"], contype=floor["contype"],
        conaffinity=floor["conaffinity"], friction=floor["friction"], solref=floor["solref"], solimp=floor["solimp"],
    )
    for name, kp, kd, tau in zip(names, pd["kp"], pd["kd"], pd["torque_limit"], strict=True):
        gain, bias = np.zeros(10), np.zeros(10)
        gain[0], bias[1], bias[2] = kp, -kp, -kd  # ctrl = joint target: tau = kp (ctrl - q) - kd qdot
        mjs.add_actuator(
            name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=gain, biastype=mujoco.mjtBias.mjBIAS_AFFINE, biasprm=bias,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE, forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-tau, tau],
        )
    integrators = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}
    mjs.option.integrator = integrators[scene["integrator"]]
    mjs.option.timestep = float(meta["physics_dt_s"])
    return mjs.compile()


# ------------------------------------------------------------------------------------------------ observation
def wrap_to_pi(x: np.ndarray) -> np.ndarray:
    """((x + pi) mod 2 pi) - pi, in [-pi, pi), in float32 as the policy was trained."""
    return np.remainder(x + F32(math.pi), F32(2 * math.pi)) - F32(math.pi)


def quat_rotate_inverse(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vector v into the frame of unit quaternion q (w, x, y, z)."""
    w, xyz = q[0], q[1:]
    t = F32(2.0) * np.cross(xyz, v)
    return v - w * t + np.cross(xyz, t)


def projected_gravity(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q
    return np.array([2 * (w * y - x * z), -2 * (y * z + w * x), 2 * (x * x + y * y) - 1], dtype=F32)


class GaitClock:
    """meta['gait_clock']: phases wrap(2 pi cycles + offsets), cycles += control_dt / period per step, pi
    while standing; wave_phase phases at 2 pi scale cycles."""

    def __init__(self, meta: dict, command: np.ndarray):
        clock = meta["gait_clock"]
        if clock.get("period_range_s"):
            print("note: the policy was trained with a gait period range; using period_s", file=sys.stderr)
        self.step_cycles = F32(meta["control_dt_s"]) / F32(clock["period_s"])
        self.offsets = np.asarray(clock["offsets"], dtype=F32)
        self.threshold = float(clock["standing_threshold"])
        self.scales = np.asarray(meta["wave_phase"]["scales"], dtype=F32)
        self.cycles = F32(clock["cycles_at_reset"])
        self.standing = bool(np.linalg.norm(command) < self.threshold)

    def phases(self, scale: np.float32 | None = None) -> np.ndarray:
        if self.standing:
            return np.full(2, math.pi, dtype=F32)
        rate = F32(2 * math.pi) if scale is None else F32(2 * math.pi) * scale
        return wrap_to_pi(rate * self.cycles + self.offsets)

    def wave_phase(self) -> np.ndarray:
        """Per scale: sin L, sin R, cos L, cos R."""
        out = []
        for scale in self.scales:
            p = self.phases(scale)
            out += [np.sin(p), np.cos(p)]
        return np.concatenate(out).astype(F32) if out else np.zeros(0, F32)

    def advance(self, command: np.ndarray) -> None:
        standing = bool(np.linalg.norm(command) < self.threshold)
        restarted = self.standing and not standing
        self.cycles = F32(0.0) if (standing or restarted) else F32(self.cycles + self.step_cycles)
        self.standing = standing


class Observer:
    """Builds the policy input from MjData per meta['obs_terms']."""

    def __init__(self, model: mujoco.MjModel, meta: dict):
        self.meta = meta
        joints = [model.joint(n) for n in meta["dof_names"]]
        self.qpos_idx = np.array([model.jnt_qposadr[j.id] for j in joints])
        self.qvel_idx = np.array([model.jnt_dofadr[j.id] for j in joints])
        self.default_pose = np.asarray(meta["default_pose"], dtype=F32)
        self.terms = meta["obs_terms"]
        self.dim = sum(t["dim"] for t in self.terms)

    def __call__(self, data: mujoco.MjData, command: np.ndarray, last_action: np.ndarray, clock: GaitClock
                 ) -> np.ndarray:
        q, v = data.qpos.astype(F32), data.qvel.astype(F32)
        phase = clock.phases()
        values = {
            "actions": last_action,
            "base_ang_vel": v[3:6],  # the free joint's angular velocity is in the root frame
            "command_ang_vel": command[2:3],
            "command_lin_vel": command[0:2],
            "cos_phase": np.cos(phase),
            "dof_pos": q[self.qpos_idx] - self.default_pose,
            "dof_vel": v[self.qvel_idx],
            "projected_gravity": projected_gravity(q[3:7]),
            "sin_phase": np.sin(phase),
            "wave_phase": clock.wave_phase(),
        }
        pieces = []
        for term in self.terms:
            value = np.asarray(values[term["name"]], dtype=F32)
            if value.shape != (term["dim"],):
                raise SystemExit(f"obs term {term['name']}: built {value.shape}, metadata says {term['dim']}")
            pieces.append(value if term["scale"] == 1.0 else value * F32(term["scale"]))
        obs = np.concatenate(pieces)
        assert obs.shape == (self.dim,), obs.shape
        return obs[None]


# ------------------------------------------------------------------------------------------------ rollout
def run(policy: str, model_xml: str, speed: float, seconds: float = 20.0, warmup_s: float = 5.0,
        threads: int = 1) -> dict:
    """Roll the policy out at a constant forward command; returns mean_forward_velocity, fell, fell_at_s."""
    session, meta = read_policy(policy, threads)
    model = build_model(model_xml, meta)
    data = mujoco.MjData(model)
    observer = Observer(model, meta)
    input_name = session.get_inputs()[0].name
    if session.get_inputs()[0].shape[-1] != observer.dim:
        raise SystemExit(f"policy input {session.get_inputs()[0].shape} does not match the obs_terms ({observer.dim})")

    reset = meta["reset_state"]
    data.qpos[0:3] = reset["root_pos"]
    data.qpos[3:7] = reset["root_quat_wxyz"]
    data.qpos[observer.qpos_idx] = meta["default_pose"]
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)

    act = meta["action_map"]
    clip, scale = float(act["clip"]), float(meta["action_scale"])
    actuator_ids = np.array([model.actuator(n).id for n in meta["dof_names"]])
    default_pose = np.asarray(meta["default_pose"], dtype=np.float64)
    substeps = int(meta["substeps"])
    dt = float(meta["control_dt_s"])
    if not math.isclose(model.opt.timestep * substeps, dt):
        raise SystemExit(f"physics dt {model.opt.timestep} x {substeps} substeps != control dt {dt}")
    term = meta["termination"]

    command = np.array([speed, 0.0, 0.0], dtype=F32)
    clock = GaitClock(meta, command)
    last_action = np.zeros(len(meta["dof_names"]), dtype=F32)
    steps, warmup = int(round(seconds / dt)), int(round(warmup_s / dt))
    velocities, fell_at = [], None
    for step in range(steps):
        obs = observer(data, command, last_action, clock)
        action = session.run(None, {input_name: obs})[0][0].astype(F32)
        action = np.clip(action, -clip, clip)
        data.ctrl[actuator_ids] = default_pose + scale * action.astype(np.float64)
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        last_action = action
        q, v = data.qpos.astype(F32), data.qvel.astype(F32)
        gravity = projected_gravity(q[3:7])
        if q[2] < term["min_base_height"] or gravity[2] > term["max_projected_gravity_z"]:
            fell_at = (step + 1) * dt
            break
        if step >= warmup:
            velocities.append(float(quat_rotate_inverse(q[3:7], v[0:3])[0]))
        clock.advance(command)
    mean = float(np.mean(velocities)) if velocities else float("nan")
    return {"mean_forward_velocity": mean, "fell": fell_at is not None, "fell_at_s": fell_at,
            "steps_measured": len(velocities)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("policy", help="ONNX file written by `gaitspan export`")
    parser.add_argument("--model", required=True, help="the robot's source MJCF (metadata mujoco_scene.model_file)")
    parser.add_argument("--speed", type=float, default=0.5, help="constant forward command [m/s]")
    parser.add_argument("--seconds", type=float, default=20.0, help="rollout length [s]")
    parser.add_argument("--warmup", type=float, default=5.0, help="seconds skipped before measuring [s]")
    parser.add_argument("--threads", type=int, default=1, help="onnxruntime threads")
    args = parser.parse_args(argv)
    out = run(args.policy, args.model, args.speed, args.seconds, args.warmup, args.threads)
    print(f"command {args.speed:g} m/s: mean forward velocity {out['mean_forward_velocity']:.3f} m/s "
          f"(after {args.warmup:g} s), fell: {'yes at %.2f s' % out['fell_at_s'] if out['fell'] else 'no'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
