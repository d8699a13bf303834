"""Make an RL-ready MuJoCo model of an embodiment, by MjSpec edits on the source file (never a new XML).

build_model(spec) gives: a floor geom named "floor" (the holosoma G1 model's contact pairs name it),
the root on a free joint first in qpos, the locked joints of a reduced-DoF variant removed, one PD
actuator per joint in `spec.joint_names` order (ctrl = joint-position target, MuJoCo computes
tau = kp (q* - q) - kd qdot every physics step, clipped to +-torque_limit), Euler integration at the
given timestep, per-foot contact sensors and a "home" keyframe at the default pose.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from gaitspan.robots.spec import RobotSpec

FLOOR = "floor"
HOME_KEY = "home"
SIDES = ("left", "right")
# Floor contact properties of Holosoma's MuJoCo scene (the seeds were trained on it): contype 2 /
# conaffinity 1 collides with every robot geom of contype 1.
_FLOOR_FRICTION = (0.7, 0.005, 0.001)
_FLOOR_SOLREF = (0.001, 1.0)
_FLOOR_SOLIMP = (0.99, 0.99, 0.01, 0.5, 2.0)
_CONTACT_FOUND, _CONTACT_FORCE, _REDUCE_NONE, _REDUCE_NETFORCE = 1, 2, 0, 3  # contact-sensor intprm codes
_INTEGRATORS = {"euler": mujoco.mjtIntegrator.mjINT_EULER, "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST}


def _source_path(rel: str, assets_root: str | os.PathLike | None) -> Path:
    if assets_root is not None:
        return Path(assets_root) / rel
    from gaitspan.assets import find_asset

    return find_asset(rel)


# ------------------------------------------------------------------------------------ small edits


def _strip_scene(mjs: mujoco.MjSpec) -> None:
    """Drop what the source brings for its own scene: ground geoms, keyframes, actuators."""
    for geom in list(mjs.worldbody.geoms):
        if geom.type in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_HFIELD) or geom.name in ("floor", "ground"):
            mjs.delete(geom)
    for key in list(mjs.keys):
        mjs.delete(key)
    for sensor in list(mjs.sensors):  # they would dangle once the actuators are replaced
        if sensor.objtype == mujoco.mjtObj.mjOBJ_ACTUATOR:
            mjs.delete(sensor)
    for actuator in list(mjs.actuators):
        mjs.delete(actuator)


def _remove_joints(mjs: mujoco.MjSpec, names: tuple[str, ...]) -> None:
    """Delete joints (their bodies weld to the parent), sensors on them, and bodies left as empty dummies."""
    for sensor in list(mjs.sensors):
        if sensor.objtype == mujoco.mjtObj.mjOBJ_JOINT and sensor.objname in names:
            mjs.delete(sensor)
    for name in names:
        joint = mjs.joint(name)
        if joint is None:
            raise ValueError(f"locked joint {name!r} is not in the model")
        body = joint.parent
        mjs.delete(joint)
        # g1_23dof parks its 6 absent joints on 1 g world-level dummy bodies: remove those entirely.
        if body.parent == mjs.worldbody and not body.joints and not body.geoms and not body.bodies:
            mjs.delete(body)


def _ensure_free_root(mjs: mujoco.MjSpec, spec: RobotSpec) -> mujoco.MjsBody:
    root = mjs.body(spec.root_body)
    if root is None:
        raise ValueError(f"{spec.name}: root body {spec.root_body!r} not in the model")
    if not any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in root.joints):
        root.add_freejoint()  # the URDF T1 is fixed-base
    root.pos = [0.0, 0.0, spec.spawn_height]
    return root


def _add_floor(mjs: mujoco.MjSpec, terrain: str, seed: int) -> None:
    common = dict(
        name=FLOOR,
        contype=2,
        conaffinity=1,
        friction=list(_FLOOR_FRICTION),
        solref=list(_FLOOR_SOLREF),
        solimp=list(_FLOOR_SOLIMP),
        rgba=[0.35, 0.45, 0.5, 1.0],
    )
    if terrain == "flat":
        mjs.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0.0, 0.0, 0.05], **common)
    elif terrain == "rough":
        heights, half_size, amplitude = rough_heights(seed)
        n = heights.shape[0]
        hfield = mjs.add_hfield(name=FLOOR, nrow=n, ncol=n, size=[half_size, half_size, amplitude, 0.1])
        hfield.userdata = (heights / amplitude).astype(np.float32).ravel().tolist()
        # Heights span [0, amplitude]; centre them on z = 0 so the spawn height keeps its meaning.
        mjs.worldbody.add_geom(
            type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=FLOOR, pos=[0.0, 0.0, -0.5 * amplitude], **common
        )
    elif terrain == "mixed":
        heights, half_size = mixed_heights(seed)
        lo, hi = float(heights.min()), float(heights.max())
        n = heights.shape[0]
        hfield = mjs.add_hfield(name=FLOOR, nrow=n, ncol=n, size=[half_size, half_size, hi - lo, 0.1])
        # MuJoCo rescales hfield data to [0, 1]; store it so, with the geom at z = lo: flat patches land on z = 0.
        hfield.userdata = ((heights - lo) / (hi - lo)).astype(np.float32).ravel().tolist()
        mjs.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname=FLOOR, pos=[0.0, 0.0, lo], **common)
    else:
        raise ValueError(f"unknown terrain {terrain!r}: choose 'flat', 'rough' or 'mixed'")
    if not mjs.worldbody.lights:
        mjs.worldbody.add_light(
            pos=[0.0, 0.0, 5.0], dir=[0.0, 0.0, -1.0], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, diffuse=[0.6] * 3
        )


def rough_heights(seed: int = 0, *, half_size: float = 10.0, cell: float = 0.1, amplitude: float = 0.025):
    """A mildly uneven ground: bilinearly smoothed noise on a 0.5 m lattice plus 10 cm jitter, in [0, amplitude]."""
    rng = np.random.default_rng(seed)
    n = int(round(2 * half_size / cell)) + 1
    coarse = rng.uniform(size=(int(2 * half_size / 0.5) + 2,) * 2)
    u = np.linspace(0.0, coarse.shape[0] - 1.001, n)
    i0, t = np.floor(u).astype(int), u - np.floor(u)
    rows = coarse[i0] * (1 - t)[:, None] + coarse[i0 + 1] * t[:, None]
    smooth = rows[:, i0] * (1 - t)[None, :] + rows[:, i0 + 1] * t[None, :]
    field = 0.8 * smooth + 0.2 * rng.uniform(size=(n, n))
    field = (field - field.min()) / (field.max() - field.min())
    return amplitude * field, half_size, amplitude


def mixed_heights(
    seed: int = 0, *, half_size: float = 50.0, cell: float = 0.2, patch: float = 2.0, amplitude: float = 0.025,
    ramp: float = 0.4,
) -> tuple[np.ndarray, float]:
    """Training's "flat and mildly uneven" ground: a checkerboard of patch x patch m squares, alternately
    exactly flat (height 0) and `rough_heights` bumps centred on 0 (peak-to-peak <= amplitude), faded to 0
    over `ramp` m at their borders (no steps). The square holding the spawn point (origin) is flat, where
    the env measures its foot rest height. half_size 50 m: a robot at 2.2 m/s for a 20 s episode (44 m)
    stays on it; off it there is no ground, it falls and the fall check ends the episode.
    cell 0.2 m (rough's is 0.1): every hfield prism under a foot adds a contact; on the G1 with its seed
    walking, physics costs 1.5-1.7x flat's at 0.2 m cells, 1.8-2.1x at 0.1 m.
    Returns (heights (n, n) [m] on a `cell` grid, row = y, column = x as MuJoCo's hfield, half_size)."""
    bumps, half_size, _ = rough_heights(seed, half_size=half_size, cell=cell, amplitude=amplitude)
    x = np.linspace(-half_size, half_size, bumps.shape[0])
    shifted = x + 0.5 * patch  # square k spans [k - 1/2, k + 1/2] patches: square 0 is centred on the origin
    index = np.floor(shifted / patch).astype(int)
    edge = np.minimum(shifted - index * patch, (index + 1) * patch - shifted)  # distance to the square's border
    fade = np.clip(edge / ramp, 0.0, 1.0)
    uneven = (index[:, None] + index[None, :]) % 2 == 1
    weight = np.where(uneven, np.minimum(fade[:, None], fade[None, :]), 0.0)
    return weight * (bumps - 0.5 * amplitude), half_size


def _add_pd_actuators(mjs: mujoco.MjSpec, spec: RobotSpec) -> None:
    for name, kp, kd, tau in zip(spec.joint_names, spec.kp, spec.kd, spec.torque_limit, strict=True):
        if mjs.joint(name) is None:
            raise ValueError(f"{spec.name}: joint {name!r} is not in the model")
        gain, bias = np.zeros(10), np.zeros(10)
        gain[0], bias[1], bias[2] = kp, -kp, -kd
        mjs.add_actuator(
            name=name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            gaintype=mujoco.mjtGain.mjGAIN_FIXED,
            gainprm=gain,
            biastype=mujoco.mjtBias.mjBIAS_AFFINE,
            biasprm=bias,
            ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
            forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
            forcerange=[-tau, tau],
        )


def _add_foot_sensors(mjs: mujoco.MjSpec, spec: RobotSpec) -> None:
    """Per foot: '<side>_foot_contact' (number of contacts between the foot's subtree and the floor: > 0 is
    touching) and '<side>_foot_force' (net contact force, world frame, as MuJoCo reports it: z = -load on
    that foot). Contact sensors read d.contact, so the G1's explicit <pair> contacts count too."""
    for side, body in zip(SIDES, spec.foot_bodies, strict=True):
        for suffix, data, reduce in (
            ("contact", _CONTACT_FOUND, _REDUCE_NONE),
            ("force", _CONTACT_FORCE, _REDUCE_NETFORCE),
        ):
            mjs.add_sensor(
                name=f"{side}_foot_{suffix}",
                type=mujoco.mjtSensor.mjSENS_CONTACT,
                objtype=mujoco.mjtObj.mjOBJ_XBODY,  # XBODY = the body's subtree
                objname=body,
                reftype=mujoco.mjtObj.mjOBJ_GEOM,
                refname=FLOOR,
                intprm=[data, reduce, 1],
            )


def _set_armature(mjs: mujoco.MjSpec, spec: RobotSpec) -> None:
    for name, armature in zip(spec.joint_names, spec.joint_armature, strict=True):
        mjs.joint(name).armature = armature


def _disable_mesh_collisions(mjs: mujoco.MjSpec) -> None:
    for geom in mjs.geoms:
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            geom.contype, geom.conaffinity = 0, 0


# ------------------------------------------------------------------------- collisions from a donor


def _zero_pose_frames(mjs: mujoco.MjSpec, root: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Body name -> (pos, quat) relative to the root body at q = 0, from the spec's pos/quat chain."""
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {root: (np.zeros(3), np.array([1.0, 0, 0, 0]))}

    def visit(body: mujoco.MjsBody) -> None:
        pos, quat = frames[body.name]
        for child in body.bodies:
            if child.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
                raise ValueError(f"body {child.name!r}: only pos/quat frames are supported here")
            cpos, cquat = np.zeros(3), np.zeros(4)
            mujoco.mju_rotVecQuat(cpos, np.asarray(child.pos, float), quat)
            mujoco.mju_mulQuat(cquat, quat, np.asarray(child.quat, float))
            mujoco.mju_normalize4(cquat)
            frames[child.name] = (pos + cpos, cquat)
            visit(child)

    visit(mjs.body(root))
    return frames


def _adopt_collisions(mjs: mujoco.MjSpec, spec: RobotSpec, assets_root) -> None:
    """Replace the model's collision geoms by the donor's primitive ones (and its floor pairs).

    A donor geom goes to the body carrying the joint that moves it: the nearest donor ancestor whose
    joint (by name) survives here, or the root. Poses are mapped through both models' zero-pose frames,
    exact because joints absent here (locked) sit at zero.
    """
    donor = mujoco.MjSpec.from_file(str(_source_path(spec.collision_donor, assets_root)))
    donor_root = next(j.parent for j in donor.joints if j.type == mujoco.mjtJoint.mjJNT_FREE)
    ours = _zero_pose_frames(mjs, spec.root_body)
    theirs = _zero_pose_frames(donor, donor_root.name)

    for geom in mjs.geoms:  # switch off our own collisions (geoms stay for display)
        if geom.parent != mjs.worldbody:
            geom.contype, geom.conaffinity = 0, 0

    def target_body(body: mujoco.MjsBody) -> mujoco.MjsBody:
        while body.name != donor_root.name:
            for joint in body.joints:
                if mjs.joint(joint.name) is not None:
                    return mjs.joint(joint.name).parent
            body = body.parent
        return mjs.body(spec.root_body)

    copied = set()
    for geom in donor.geoms:
        if geom.contype == 0 and geom.conaffinity == 0 or geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            continue
        if geom.parent == donor.worldbody:
            continue
        target = target_body(geom.parent)
        dpos, dquat = theirs[geom.parent.name]
        tpos, tquat = ours[target.name]
        inv = np.zeros(4)
        mujoco.mju_negQuat(inv, tquat)

        def to_target(p_local: np.ndarray) -> np.ndarray:
            world, out = np.zeros(3), np.zeros(3)
            mujoco.mju_rotVecQuat(world, p_local, dquat)
            mujoco.mju_rotVecQuat(out, world + dpos - tpos, inv)
            return out

        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, dquat, np.asarray(geom.quat, float))
        mujoco.mju_mulQuat(quat, inv, quat.copy())
        kwargs = dict(
            name=geom.name, type=geom.type, size=list(geom.size), contype=geom.contype, conaffinity=geom.conaffinity,
            condim=geom.condim, priority=geom.priority, friction=list(geom.friction), solref=list(geom.solref),
            solimp=list(geom.solimp), solmix=geom.solmix, margin=geom.margin, gap=geom.gap, group=geom.group,
            rgba=list(geom.rgba),
        )  # fmt: skip
        if np.isnan(geom.fromto[0]):
            kwargs.update(pos=to_target(np.asarray(geom.pos, float)).tolist(), quat=quat.tolist())
        else:
            fromto = np.asarray(geom.fromto, float)
            kwargs["fromto"] = [*to_target(fromto[:3]), *to_target(fromto[3:])]
        target.add_geom(**kwargs)
        copied.add(geom.name)

    for pair in donor.pairs:
        if pair.geomname1 in copied or pair.geomname2 in copied:
            mjs.add_pair(
                name=pair.name, geomname1=pair.geomname1, geomname2=pair.geomname2, condim=pair.condim,
                friction=list(pair.friction), solref=list(pair.solref), solreffriction=list(pair.solreffriction),
                solimp=list(pair.solimp), margin=pair.margin, gap=pair.gap,
            )  # fmt: skip


# ----------------------------------------------------------------------------------------- public


def build_spec(
    spec: RobotSpec,
    *,
    terrain: str = "flat",
    timestep: float = 0.005,
    assets_root: str | os.PathLike | None = None,
    official: bool = False,
    terrain_seed: int = 0,
    integrator: str = "euler",
) -> mujoco.MjSpec:
    """The edited MjSpec (compile it yourself, or use build_model, which also fills the home key).

    integrator="implicitfast" integrates the PD damping implicitly: for sim-to-sim on manufacturer
    models without armature (the T1 URDF), where explicit PD at 5 ms is unstable.
    """
    path = _source_path(spec.official_file if official else spec.model_file, assets_root)
    mjs = mujoco.MjSpec.from_file(str(path))
    if path.suffix == ".urdf":
        mjs.compiler.fusestatic = False  # keep the trunk a body so it can carry the free joint
    _strip_scene(mjs)
    if spec.locked_joints:
        _remove_joints(mjs, spec.locked_joints)
    _ensure_free_root(mjs, spec)
    if not official:
        if spec.joint_armature:
            _set_armature(mjs, spec)
        if spec.collision_donor:
            _adopt_collisions(mjs, spec, assets_root)
        if not spec.mesh_collisions:
            _disable_mesh_collisions(mjs)
    _add_floor(mjs, terrain, terrain_seed)
    _add_pd_actuators(mjs, spec)
    _add_foot_sensors(mjs, spec)
    mjs.option.integrator = _INTEGRATORS[integrator]
    mjs.option.timestep = timestep
    mjs.add_key(name=HOME_KEY)  # filled after compile, when joint addresses are known
    return mjs


def build_model(
    spec: RobotSpec,
    *,
    terrain: str = "flat",
    timestep: float = 0.005,
    assets_root: str | os.PathLike | None = None,
    official: bool = False,
    terrain_seed: int = 0,
    integrator: str = "euler",
) -> mujoco.MjModel:
    """Compiled RL-ready model (official=True: the manufacturer's model with the same treatment)."""
    mjs = build_spec(
        spec,
        terrain=terrain,
        timestep=timestep,
        assets_root=assets_root,
        official=official,
        terrain_seed=terrain_seed,
        integrator=integrator,
    )
    return compile_with_home(mjs, spec)


def compile_with_home(mjs: mujoco.MjSpec, spec: RobotSpec) -> mujoco.MjModel:
    """Compile an edited `build_spec` result, check its layout and fill its home keyframe."""
    model = mjs.compile()
    check_layout(model, spec)
    key = model.key(HOME_KEY)
    key.qpos[:] = home_qpos(model, spec)
    key.ctrl[:] = spec.default_pose
    return model


def check_layout(model: mujoco.MjModel, spec: RobotSpec) -> None:
    """The conventions the rest of the package relies on; raises if the model breaks one."""
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.root_body)
    if model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or model.jnt_bodyid[0] != root:
        raise ValueError(f"{spec.name}: the first joint must be the root's free joint")
    if model.nq != 7 + spec.num_dof or model.nu != spec.num_dof:
        raise ValueError(f"{spec.name}: nq={model.nq}, nu={model.nu}, expected {7 + spec.num_dof}, {spec.num_dof}")
    for i, name in enumerate(spec.joint_names):
        if model.joint(model.actuator_trnid[i, 0]).name != name:
            raise ValueError(f"{spec.name}: actuator {i} does not drive {name}")


def home_qpos(model: mujoco.MjModel, spec: RobotSpec) -> np.ndarray:
    """qpos of the robot standing in its default pose at its spawn height."""
    qpos = model.qpos0.copy()
    qpos[:7] = (0.0, 0.0, spec.spawn_height, 1.0, 0.0, 0.0, 0.0)
    qpos[joint_qpos_indices(model, spec)] = spec.default_pose
    return qpos


def joint_qpos_indices(model: mujoco.MjModel, spec: RobotSpec) -> np.ndarray:
    """qpos address of each joint in spec.joint_names order (the policy order)."""
    return np.array([model.jnt_qposadr[model.joint(n).id] for n in spec.joint_names])


def joint_dof_indices(model: mujoco.MjModel, spec: RobotSpec) -> np.ndarray:
    """qvel address of each joint in spec.joint_names order."""
    return np.array([model.jnt_dofadr[model.joint(n).id] for n in spec.joint_names])


def model_summary(spec: RobotSpec, *, assets_root: str | os.PathLike | None = None) -> dict:
    """One robot's row of `gaitspan robots`: DoF, nq, mass, foot bodies, model files, gains source."""
    model = build_model(spec, assets_root=assets_root)
    root = model.body(spec.root_body).id
    return {
        "name": spec.name,
        "dof": spec.num_dof,
        "nq": model.nq,
        "mass_kg": float(model.body_subtreemass[root]),
        "foot_bodies": spec.foot_bodies,
        "source": spec.model_file,
        "official": spec.official_file,
        "gains_source": spec.gains_source,
    }


def robots_table(*, assets_root: str | os.PathLike | None = None) -> str:
    """The `gaitspan robots` table of every robot (builds each model)."""
    from gaitspan.robots.configs import ROBOTS

    rows = [model_summary(s, assets_root=assets_root) for s in ROBOTS.values()]
    feet = [" / ".join(r["foot_bodies"]) for r in rows]
    width = max(len(f) for f in feet)
    head = f"{'robot':<10} {'dof':>3} {'mass kg':>7}  {'foot bodies':<{width}}  source model"
    lines = [head, "-" * len(head)]
    for r, f in zip(rows, feet):
        lines.append(f"{r['name']:<10} {r['dof']:>3} {r['mass_kg']:>7.1f}  {f:<{width}}  {r['source']}")
    lines += ["", "kp/kd sources:"] + [f"  {s.name}: {s.gains_source}" for s in ROBOTS.values()]
    return "\n".join(lines)
