"""Robots layer: the five specs, and the MjSpec-built models (layout, PD actuators, mirror map, standing)."""

import copy
import functools
import json

import mujoco
import numpy as np
import pytest

from gaitspan.assets import MissingAssetError, find_asset
from gaitspan.robots import (
    ROBOTS,
    UnknownRobotError,
    build_model,
    get_robot,
    model_summary,
    robots_table,
)
from gaitspan.robots.configs import (
    G1_29_ARMATURE,
    T1_HAND_JOINTS,
    holosoma_pd_gains,
    pose_table_row,
)
from gaitspan.robots.model import (
    home_qpos,
    joint_dof_indices,
    joint_qpos_indices,
    rough_heights,
)

EXPECTED_DOF = {"g1_23dof": 23, "g1_29dof": 29, "t1_23dof": 23, "t1_29dof": 29, "k1_22dof": 22}


def _need(rel):
    try:
        return find_asset(rel)
    except MissingAssetError as err:
        pytest.skip(str(err))


@functools.cache
def _model(name, official=False, terrain="flat"):
    spec = ROBOTS[name]
    _need(spec.official_file if official else spec.model_file)
    # The T1 URDF has no armature: explicit PD at 5 ms diverges there, implicit damping does not.
    integrator = "implicitfast" if official and name == "t1_29dof" else "euler"
    return build_model(spec, official=official, terrain=terrain, integrator=integrator)


def _onnx_meta(robot):
    onnx = pytest.importorskip("onnx")
    model = onnx.load(str(_need(f"seeds/holosoma/fastsac_{robot}.onnx")))
    return {p.key: json.loads(p.value) for p in model.metadata_props}


# ------------------------------------------------------------------------------------------ registry


def test_registry_and_unknown_robot_message():
    assert set(ROBOTS) == set(EXPECTED_DOF)
    assert get_robot("t1_23dof") is ROBOTS["t1_23dof"]
    with pytest.raises(UnknownRobotError) as info:
        get_robot("nope")
    assert isinstance(info.value, ValueError)
    message = str(info.value)
    assert "\n" not in message and "'nope'" in message
    assert all(name in message for name in EXPECTED_DOF)


def test_g1_29_matches_seed_metadata():
    meta, spec = _onnx_meta("g1_29dof"), ROBOTS["g1_29dof"]
    assert spec.joint_names == tuple(meta["dof_names"])
    assert spec.kp == tuple(meta["kp"]) and spec.kd == tuple(meta["kd"])


def test_t1_29_matches_seed_metadata_and_t1_23_is_its_subset():
    meta, t29, t23 = _onnx_meta("t1_29dof"), ROBOTS["t1_29dof"], ROBOTS["t1_23dof"]
    assert t29.joint_names == tuple(meta["dof_names"])
    assert t29.kp == tuple(meta["kp"]) and t29.kd == tuple(meta["kd"])
    assert t23.joint_names == tuple(j for j in t29.joint_names if j not in T1_HAND_JOINTS)
    gains = dict(zip(t29.joint_names, zip(t29.kp, t29.kd)))
    assert all(gains[j] == (p, d) for j, p, d in zip(t23.joint_names, t23.kp, t23.kd))


def test_holosoma_gain_rule_reproduces_g1_seed_and_uses_the_model_armature():
    kp, kd = holosoma_pd_gains(G1_29_ARMATURE)
    spec = ROBOTS["g1_29dof"]
    np.testing.assert_allclose(kp, spec.kp, rtol=1e-8)
    np.testing.assert_allclose(kd, spec.kd, rtol=1e-8)
    holosoma = _model("g1_29dof")  # the holosoma model, armature untouched
    np.testing.assert_allclose(holosoma.dof_armature[joint_dof_indices(holosoma, spec)], G1_29_ARMATURE)
    g23, m23 = ROBOTS["g1_23dof"], _model("g1_23dof")
    by_name = dict(zip(spec.joint_names, zip(spec.kp, spec.kd, G1_29_ARMATURE)))
    for joint, p, d, dof in zip(g23.joint_names, g23.kp, g23.kd, joint_dof_indices(m23, g23)):
        assert np.allclose((p, d, m23.dof_armature[dof]), by_name[joint], rtol=1e-8), joint


def test_pose_weights_follow_the_paper_table():
    def w(robot, joint):
        spec = ROBOTS[robot]
        return spec.pose_weights[spec.joint_names.index(joint)]

    assert w("t1_29dof", "Left_Shoulder_Roll") == 0.12 and w("t1_23dof", "Right_Elbow_Yaw") == 0.22
    assert w("t1_23dof", "Waist") == 5.0 and w("t1_29dof", "Left_Hand_Roll") == 50.0
    assert w("k1_22dof", "ALeft_Shoulder_Pitch") == 50.0 and w("k1_22dof", "AAHead_yaw") == 50.0
    assert w("g1_29dof", "waist_yaw_joint") == 50.0 and w("g1_23dof", "left_wrist_roll_joint") == 50.0
    for spec in ROBOTS.values():
        for joint, weight in zip(spec.joint_names, spec.pose_weights):
            expected = {"hip_pitch": 0.01, "knee": 0.01, "hip_roll": 1.0, "hip_yaw": 5.0}.get(pose_table_row(joint))
            assert expected is None or weight == expected, (spec.name, joint)


# ---------------------------------------------------------------------------------------- mirror map


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_mirror_map_is_an_involution_pairing_left_with_right(name):
    spec = ROBOTS[name]
    perm, sign = np.array(spec.mirror_perm), np.array(spec.mirror_sign)
    assert (perm[perm] == np.arange(spec.num_dof)).all() and (sign[perm] == sign).all()
    for i, joint in enumerate(spec.joint_names):
        other = spec.joint_names[perm[i]].lower()
        low = joint.lower()
        swapped = low.replace("left", "RIGHT").replace("right", "left").replace("RIGHT", "right")
        assert other == swapped  # centre joints (no side in the name) map to themselves
    # The default pose is left/right symmetric (the arms' roll and yaw angles are opposite).
    pose = np.array(spec.default_pose)
    np.testing.assert_allclose(pose, sign * pose[perm], atol=1e-12)


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_mirror_map_mirrors_the_kinematics(name):
    """Mirroring q with (perm, sign) must reflect every body frame through the sagittal (xz) plane."""
    spec, model = ROBOTS[name], _model(name)
    data, qi = mujoco.MjData(model), joint_qpos_indices(model, spec)
    perm, sign = np.array(spec.mirror_perm), np.array(spec.mirror_sign)
    q = np.random.default_rng(0).uniform(-0.4, 0.4, spec.num_dof)

    def frame_points(joint_q):
        data.qpos[:] = home_qpos(model, spec)
        data.qpos[qi] = joint_q
        mujoco.mj_kinematics(model, data)
        pos, rot = data.xpos[1:], data.xmat[1:].reshape(-1, 3, 3)
        # points on each body's x, z and +-y axes: the y-reflected frame of a mirrored body has them too
        ends = [pos + 0.1 * rot[:, :, k] * s for k, s in ((0, 1), (2, 1), (1, 1), (1, -1))]
        return np.concatenate([pos, *ends])

    reflected = frame_points(q) * np.array([1.0, -1.0, 1.0])
    mirrored = frame_points(sign * q[perm])
    gaps = np.linalg.norm(reflected[:, None] - mirrored[None], axis=-1).min(axis=1)
    assert gaps.max() < 2e-3


# -------------------------------------------------------------------------------------------- models


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_model_layout_and_pd_actuators(name):
    spec, model = ROBOTS[name], _model(name)
    assert model.nu == EXPECTED_DOF[name] == spec.num_dof and model.nq == 7 + model.nu
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and model.body(model.jnt_bodyid[0]).name == spec.root_body
    for i, joint in enumerate(spec.joint_names):
        assert model.joint(model.actuator_trnid[i, 0]).name == joint
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], spec.kp)
    kp, kd, tau = np.array(spec.kp), np.array(spec.kd), np.array(spec.torque_limit)
    np.testing.assert_allclose(model.actuator_biasprm[:, :3], np.stack([0 * kp, -kp, -kd], 1))
    np.testing.assert_allclose(model.actuator_forcerange, np.stack([-tau, tau], 1))
    assert not model.actuator_ctrllimited.any() and model.actuator_forcelimited.all()
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER and model.opt.timestep == 0.005
    assert model.geom("floor").type == mujoco.mjtGeom.mjGEOM_PLANE
    home = model.key("home")
    np.testing.assert_allclose(home.qpos[:7], [0, 0, spec.spawn_height, 1, 0, 0, 0])
    np.testing.assert_allclose(home.qpos[joint_qpos_indices(model, spec)], spec.default_pose)
    np.testing.assert_allclose(home.ctrl, spec.default_pose)
    # PD law: with q = q* and qdot = 0 the actuator force is zero; a 0.1 rad error gives kp * 0.1 (or the limit).
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] += 0.1
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.actuator_force, np.minimum(0.1 * kp, tau), rtol=1e-9)


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_torque_limits_are_the_source_model_limits(name):
    """min(motor ctrlrange / forcerange, joint actuatorfrcrange), read independently from the source file."""
    spec = ROBOTS[name]
    mjs = mujoco.MjSpec.from_file(str(_need(spec.model_file)))
    mjs.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1, 1, 1])  # for G1's pairs
    source = mjs.compile()
    for joint, limit in zip(spec.joint_names, spec.torque_limit):
        jid = source.joint(joint).id
        bounds = [source.jnt_actfrcrange[jid, 1]] if source.jnt_actfrclimited[jid] else []
        for a in np.flatnonzero(source.actuator_trnid[:, 0] == jid):
            bounds += [source.actuator_ctrlrange[a, 1]] if source.actuator_ctrllimited[a] else []
            bounds += [source.actuator_forcerange[a, 1]] if source.actuator_forcelimited[a] else []
        assert limit == min(bounds), joint


def _flat_feet(spec):
    """The default pose with each sole parallel to the pelvis (ankle pitch = -(hip pitch + knee))."""
    pose = dict(zip(spec.joint_names, spec.default_pose))
    for hip, knee, ankle in (("hip_pitch", "knee", "ankle_pitch"),):
        for side in ("left", "right"):
            names = {pose_table_row(j): j for j in spec.joint_names if side in j.lower()}
            pose[names[ankle]] = -(pose[names[hip]] + pose[names[knee]])
    return np.array([pose[j] for j in spec.joint_names])


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_stands_under_stiff_pd_for_five_seconds(name):
    """Fixed targets cannot balance at the seeds' gains (2 * kp_ankle < m g h_com on every robot but K1, whose
    walking gains just exceed it, and there the knees and hips still give: the policy balances), so this checks the assembled model with the pitch/roll joints' kp x 8 (yaw joints keep theirs:
    they carry no weight and 8x chatters at 5 ms) and flat soles. Also checks the foot sensors: both feet
    report contact and together carry the weight."""
    spec, model = ROBOTS[name], copy.deepcopy(_model(name))
    stiff = [i for i, joint in enumerate(spec.joint_names) if not pose_table_row(joint).endswith("yaw")]
    model.actuator_gainprm[stiff, 0] *= 8.0
    model.actuator_biasprm[stiff, 1] *= 8.0
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.ctrl[:] = _flat_feet(spec)
    root = model.body(spec.root_body).id
    lowest, least_upright = np.inf, np.inf
    for _ in range(int(5.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        lowest, least_upright = min(lowest, data.qpos[2]), min(least_upright, data.xmat[root][8])
    assert lowest > 0.6 * spec.spawn_height and least_upright > 0.95 and np.abs(data.qvel).max() < 0.5
    assert data.sensor("left_foot_contact").data[0] > 0 and data.sensor("right_foot_contact").data[0] > 0
    load = -(data.sensor("left_foot_force").data[2] + data.sensor("right_foot_force").data[2])
    weight = model.body_subtreemass[root] * -model.opt.gravity[2]
    assert abs(load - weight) < 0.05 * weight
    data.qpos[2] += 0.5  # lifted clear of the floor: no contact
    mujoco.mj_forward(model, data)
    assert data.sensor("left_foot_contact").data[0] == 0 and data.sensor("right_foot_contact").data[0] == 0


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_explicit_pd_damping_is_stable_at_the_rl_timestep(name):
    """Euler integrates the actuators' -kd qdot explicitly: a joint whose kd dt / M_jj (M_jj its diagonal inertia,
    armature included, at the home pose) reaches 2 oscillates with a growing amplitude. The RL builds' armature
    keeps every joint well below (K1's elbows at kd = 2 would be 1.8 with the shoulders' 0.005)."""
    spec, model = ROBOTS[name], _model(name)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    inertia = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, inertia)
    diagonal = inertia[joint_dof_indices(model, spec), joint_dof_indices(model, spec)]
    assert (np.array(spec.kd) * model.opt.timestep / diagonal).max() < 1.5


def test_k1_holds_its_walking_pose_longer_than_a_zero_action_fall():
    """Issue #21: under Booster's walking gains and pose the K1 stands 2.6 s on PD alone once released from a
    supported start (the former K1_CFG gains and T1 leg pose: 1.1 s, about every robot's zero-action fall)."""
    spec, model = ROBOTS["k1_22dof"], _model("k1_22dof")
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    data.qpos[2] = 0.547  # the feet just touch the floor (notes/probes/k1_pd_hold.py)
    pinned = data.qpos[:7].copy()
    for _ in range(int(1.0 / model.opt.timestep)):  # supported: the root held while the PD settles
        data.qpos[:7], data.qvel[:6] = pinned, 0.0
        mujoco.mj_step(model, data)
    root = model.body(spec.root_body).id
    for step in range(int(2.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        assert data.xmat[root][8] > 0.5, f"tilted past 60 deg {step * model.opt.timestep:.2f} s after release"


def test_reduced_models_drop_locked_joints_and_g1_23_collides_like_holosoma():
    g23 = _model("g1_23dof")
    names = {g23.joint(j).name for j in range(g23.njnt)}
    assert not names & set(ROBOTS["g1_23dof"].locked_joints)
    root = g23.body("pelvis").id
    assert all(g23.body_rootid[b] == root for b in range(1, g23.nbody))  # the 6 world-level dummies are gone
    colliding = [g for g in range(g23.ngeom) if g23.geom_contype[g] or g23.geom_conaffinity[g]]
    assert all(g23.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH for g in colliding)
    floor = g23.geom("floor").id
    feet = [g23.body(b).id for b in ROBOTS["g1_23dof"].foot_bodies]
    pairs = np.stack([g23.pair_geom1, g23.pair_geom2], 1)
    assert g23.npair == 14 and ((pairs == floor).sum(1) == 1).all()
    assert all(g23.geom_bodyid[g] in feet for g in pairs[pairs != floor])


def test_rough_terrain_is_a_deterministic_hfield_named_floor():
    model = _model("g1_29dof", terrain="rough")
    floor = model.geom("floor")
    assert floor.type == mujoco.mjtGeom.mjGEOM_HFIELD
    assert ((model.pair_geom1 == floor.id) | (model.pair_geom2 == floor.id)).all()
    a, b, c = rough_heights(0)[0], rough_heights(0)[0], rough_heights(1)[0]
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert 0.02 <= a.max() - a.min() <= 0.03


@pytest.mark.parametrize("name", sorted(EXPECTED_DOF))
def test_official_models_get_the_same_treatment(name):
    spec, model = ROBOTS[name], _model(name, official=True)
    assert model.nu == spec.num_dof and model.nq == 7 + spec.num_dof
    assert model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE and model.geom("floor") is not None
    assert [model.joint(model.actuator_trnid[i, 0]).name for i in range(model.nu)] == list(spec.joint_names)


def test_summary_and_table():
    for spec in ROBOTS.values():
        _need(spec.model_file)
    summary = model_summary(ROBOTS["t1_23dof"])
    assert summary["dof"] == 23 and 30.0 < summary["mass_kg"] < 33.0
    table = robots_table()
    rows = table.split("\n\nkp/kd sources:")[0].splitlines()
    assert all(name in table for name in EXPECTED_DOF) and len(rows) == 2 + len(EXPECTED_DOF)
    assert "kp/kd sources:" in table and table.count("ONNX metadata") >= 2  # every embodiment's gains documented


def test_settings_table_shows_the_papers_per_robot_values():
    from gaitspan.commands.utilities import robot_settings_table

    rows = {line.split()[0]: line.split() for line in robot_settings_table().splitlines()[3:]}
    assert set(rows) == set(EXPECTED_DOF)
    # The paper's Robot-specific configurations table: h*, d*, iterations (T1 0.68/0.15/100K, K1 0.58/0.15/100K,
    # G1 0.75/0.20/50K), and the cpu budget in proportion to the iterations.
    assert rows["t1_29dof"][1:5] == ["0.68", "0.15", "100K", "8"]
    assert rows["k1_22dof"][1:5] == ["0.58", "0.15", "100K", "8"]
    assert rows["g1_23dof"][1:5] == ["0.75", "0.20", "50K", "4"]
    assert "released" in " ".join(rows["g1_29dof"]) and "released" not in " ".join(rows["k1_22dof"])
    # The zoo's grown policies (run from the repository root, where zoo/ is): G1-29 has one, K1 none yet.
    assert rows["g1_29dof"][6] == "zoo/g1_29dof_gaitspan_cpu" and rows["k1_22dof"][6] == "-"


@pytest.mark.parametrize(("name", "reference_speed"), [("g1_29dof", 0.74), ("t1_29dof", 0.77)])
def test_released_seed_walks_as_documented(name, reference_speed):
    """The seed, run with the conventions of seeds/README.md, walks at the speed measured there (cmd 1 m/s,
    20 s, mean forward speed after 5 s): the RL-ready model reproduces the seed's training physics."""
    ort = pytest.importorskip("onnxruntime")
    spec, model = ROBOTS[name], _model(name)
    options = ort.SessionOptions()
    options.intra_op_num_threads = 1  # the machine's cores are shared
    policy = ort.InferenceSession(str(_need(f"seeds/holosoma/fastsac_{name}.onnx")), options)
    data, qi, di = mujoco.MjData(model), joint_qpos_indices(model, spec), joint_dof_indices(model, spec)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    q_default, action, phase, speeds = np.array(spec.default_pose), np.zeros(spec.num_dof), np.array([0.0, np.pi]), []
    for step in range(1000):  # 50 Hz control, 4 physics steps each
        rot = data.xmat[1].reshape(3, 3)
        obs = np.concatenate([
            action, data.qvel[3:6] * spec.ang_vel_obs_scale, [0.0], [1.0, 0.0], np.cos(phase),
            data.qpos[qi] - q_default, data.qvel[di] * spec.dof_vel_obs_scale, rot.T @ [0.0, 0.0, -1.0], np.sin(phase),
        ])  # fmt: skip
        action = np.clip(policy.run(None, {"actor_obs": obs[None].astype(np.float32)})[0][0], -100.0, 100.0)
        data.ctrl[:] = q_default + spec.action_scale * action
        for _ in range(4):
            mujoco.mj_step(model, data)
        phase = np.mod(phase + 2 * np.pi * 0.02 + np.pi, 2 * np.pi) - np.pi
        speeds += [(rot.T @ data.qvel[:3])[0]] if step >= 250 else []
        assert data.qpos[2] > 0.5 * spec.spawn_height, f"fell at step {step}"
    assert abs(np.mean(speeds) - reference_speed) < 0.05
