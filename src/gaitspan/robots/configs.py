"""The five embodiments of the paper as `RobotSpec` instances.

Numbers come from the released seeds (ONNX metadata), the source models (torque limits: the
smaller of the motor's ctrl/force range and the joint's actuatorfrcrange), the paper's appendix
tables (h*, d*, per-joint pose weights) and the manufacturers' public configs; `gains_source` of
each spec says which.
"""

from __future__ import annotations

import math
import re

from gaitspan.robots.spec import RobotSpec

# ----------------------------------------------------------------------------- shared derivations

# Paper, "Per-joint pose penalty weights": row -> weight per column, None = not actuated there.
POSE_WEIGHT_COLUMNS = ("t1_23dof", "t1_29dof", "k1_22dof", "g1_23dof", "g1_29dof")
PAPER_POSE_WEIGHTS: dict[str, tuple[float | None, ...]] = {
    "head_yaw": (50.0, 50.0, 50.0, None, None),
    "head_pitch": (50.0, 50.0, 50.0, None, None),
    "shoulder_pitch": (0.04, 0.04, 50.0, 50.0, 50.0),
    "shoulder_roll": (0.12, 0.12, 50.0, 50.0, 50.0),
    "shoulder_yaw": (None, None, None, 50.0, 50.0),
    "elbow_pitch": (0.06, 0.06, 50.0, None, None),
    "elbow_yaw": (0.22, 0.22, 50.0, None, None),
    "elbow": (None, None, None, 50.0, 50.0),
    "wrist_pitch": (None, 50.0, None, None, 50.0),
    "wrist_yaw": (None, 50.0, None, None, 50.0),
    "wrist_roll": (None, 50.0, None, 50.0, 50.0),  # "Hand/wrist roll"
    "waist_yaw": (5.0, 5.0, None, 50.0, 50.0),
    "waist_roll": (None, None, None, None, 50.0),
    "waist_pitch": (None, None, None, None, 50.0),
    "hip_pitch": (0.01,) * 5,
    "hip_roll": (1.0,) * 5,
    "hip_yaw": (5.0,) * 5,
    "knee": (0.01,) * 5,
    "ankle_pitch": (5.0,) * 5,
    "ankle_roll": (5.0,) * 5,
}
_ROW_ALIASES = {"waist": "waist_yaw", "knee_pitch": "knee", "hand_roll": "wrist_roll"}


def pose_table_row(joint: str) -> str:
    """The paper-table row of a joint name of any of the five robots (side and vendor prefixes dropped)."""
    key = joint.lower().removesuffix("_joint")
    key = re.sub(r"^a+(?=head|left|right)", "", key)  # Booster's 'AAHead_yaw', 'ALeft_Shoulder_Pitch'
    key = re.sub(r"^(left|right)_", "", key)
    key = _ROW_ALIASES.get(key, key)
    if key not in PAPER_POSE_WEIGHTS:
        raise KeyError(f"joint {joint!r} has no row in the paper's pose-weight table")
    return key


def pose_weights(joints: tuple[str, ...], column: str) -> tuple[float, ...]:
    """Per joint, the paper's pose-weight table entry in ``column``."""
    col = POSE_WEIGHT_COLUMNS.index(column)
    weights = []
    for joint in joints:
        w = PAPER_POSE_WEIGHTS[pose_table_row(joint)][col]
        if w is None:  # the table says this joint is not actuated on this robot
            raise ValueError(f"{column}: joint {joint!r} is marked '--' in the paper's pose-weight table")
        weights.append(w)
    return tuple(weights)


def _swap_side(joint: str) -> str:
    swap = {"left": "right", "right": "left", "Left": "Right", "Right": "Left"}
    return re.sub(r"left|right|Left|Right", lambda m: swap[m.group(0)], joint, count=1)


def mirror_map(joints: tuple[str, ...]) -> tuple[tuple[int, ...], tuple[float, ...]]:
    """Left/right permutation and signs. Under the y-reflection a rotation about x or z flips sign,
    one about y does not; every roll/yaw joint here turns about its body's x/z axis, pitch about y."""
    index = {name: i for i, name in enumerate(joints)}
    perm = tuple(index[_swap_side(name)] for name in joints)
    sign = tuple(-1.0 if pose_table_row(name).endswith(("roll", "yaw")) else 1.0 for name in joints)
    return perm, sign


# Holosoma's G1 gain rule: a 10 Hz natural frequency, damping ratio 2, on the reflected rotor inertia.
_NATURAL_FREQ = 2.0 * math.pi * 10.0
_DAMPING_RATIO = 2.0


def holosoma_pd_gains(armature: tuple[float, ...]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(kp, kd) per joint from its armature, Holosoma's rule (natural frequency and damping ratio)."""
    kp = tuple(a * _NATURAL_FREQ**2 for a in armature)
    kd = tuple(2.0 * _DAMPING_RATIO * a * _NATURAL_FREQ for a in armature)
    return kp, kd


def _by_name(joints: tuple[str, ...], source: tuple[str, ...], values: tuple[float, ...]) -> tuple[float, ...]:
    table = dict(zip(source, values, strict=True))
    return tuple(table[j] for j in joints)


# ----------------------------------------------------------------------------------- Unitree G1

G1_29_JOINTS = (
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint",
    "left_knee_joint", "left_ankle_pitch_joint", "left_ankle_roll_joint",
    "right_hip_pitch_joint", "right_hip_roll_joint", "right_hip_yaw_joint",
    "right_knee_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint",
    "left_shoulder_pitch_joint", "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_joint",
    "left_wrist_roll_joint", "left_wrist_pitch_joint", "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint", "right_shoulder_roll_joint", "right_shoulder_yaw_joint", "right_elbow_joint",
    "right_wrist_roll_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint",
)  # fmt: skip
# Verbatim from the metadata of seeds/holosoma/fastsac_g1_29dof.onnx (the test re-reads it).
G1_29_KP = (
    40.179238471, 99.098427777, 40.179238471, 99.098427777, 28.501246196, 28.501246196,
    40.179238471, 99.098427777, 40.179238471, 99.098427777, 28.501246196, 28.501246196,
    40.179238471, 28.501246196, 28.501246196,
    14.250623098, 14.250623098, 14.250623098, 14.250623098, 14.250623098, 16.778327481, 16.778327481,
    14.250623098, 14.250623098, 14.250623098, 14.250623098, 14.250623098, 16.778327481, 16.778327481,
)  # fmt: skip
G1_29_KD = (
    2.557889765, 6.308801854, 2.557889765, 6.308801854, 1.814445687, 1.814445687,
    2.557889765, 6.308801854, 2.557889765, 6.308801854, 1.814445687, 1.814445687,
    2.557889765, 1.814445687, 1.814445687,
    0.907222843, 0.907222843, 0.907222843, 0.907222843, 0.907222843, 1.068141502, 1.068141502,
    0.907222843, 0.907222843, 0.907222843, 0.907222843, 0.907222843, 1.068141502, 1.068141502,
)  # fmt: skip
# Joint armature of robots/holosoma/g1/g1_29dof.xml (its joint classes), in G1_29_JOINTS order.
_A_5020, _A_7520_14, _A_7520_22, _A_4010, _A_ANKLE = 0.003609725, 0.01017752004, 0.025101925, 0.00425, 0.00721945
G1_29_ARMATURE = (
    _A_7520_14, _A_7520_22, _A_7520_14, _A_7520_22, _A_ANKLE, _A_ANKLE,
    _A_7520_14, _A_7520_22, _A_7520_14, _A_7520_22, _A_ANKLE, _A_ANKLE,
    _A_7520_14, _A_ANKLE, _A_ANKLE,
    _A_5020, _A_5020, _A_5020, _A_5020, _A_5020, _A_4010, _A_4010,
    _A_5020, _A_5020, _A_5020, _A_5020, _A_5020, _A_4010, _A_4010,
)  # fmt: skip
_G1_LEG_POSE = (-0.312, 0.0, 0.0, 0.669, -0.363, 0.0)
G1_29_DEFAULT = (
    *_G1_LEG_POSE, *_G1_LEG_POSE, 0.0, 0.0, 0.0,
    0.2, 0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
    0.2, -0.2, 0.0, 0.6, 0.0, 0.0, 0.0,
)  # fmt: skip
# min(motor ctrlrange, joint actuatorfrcrange) of the holosoma model (hip roll: 88 < 139).
_G1_LEG_TAU = (88.0, 88.0, 88.0, 139.0, 50.0, 50.0)
_G1_ARM_TAU = (25.0, 25.0, 25.0, 25.0, 25.0, 5.0, 5.0)
G1_29_TORQUE = (*_G1_LEG_TAU, *_G1_LEG_TAU, 88.0, 50.0, 50.0, *_G1_ARM_TAU, *_G1_ARM_TAU)

G1_LOCKED = (
    "waist_roll_joint", "waist_pitch_joint",
    "left_wrist_pitch_joint", "left_wrist_yaw_joint", "right_wrist_pitch_joint", "right_wrist_yaw_joint",
)  # fmt: skip
G1_23_JOINTS = tuple(j for j in G1_29_JOINTS if j not in G1_LOCKED)
G1_23_ARMATURE = _by_name(G1_23_JOINTS, G1_29_JOINTS, G1_29_ARMATURE)
G1_23_KP, G1_23_KD = holosoma_pd_gains(G1_23_ARMATURE)
# Official g1_23dof.xml: ctrlrange == actuatorfrcrange (hip roll 88, knee 139, ankles 50, arms 25).
G1_23_TORQUE = (*_G1_LEG_TAU, *_G1_LEG_TAU, 88.0, *_G1_ARM_TAU[:5], *_G1_ARM_TAU[:5])

_G1_COMMON = dict(
    root_body="pelvis",
    foot_bodies=("left_ankle_roll_link", "right_ankle_roll_link"),
    knee_bodies=("left_knee_link", "right_knee_link"),
    hip_bodies=("left_hip_pitch_link", "right_hip_pitch_link"),
    ankle_roll_joints=("left_ankle_roll_joint", "right_ankle_roll_joint"),
    base_height_target=0.75,
    close_feet_threshold=0.20,
    spawn_height=0.8,
    ang_vel_obs_scale=0.25,
    dof_vel_obs_scale=0.05,
)

g1_29dof = RobotSpec(
    name="g1_29dof",
    model_file="robots/holosoma/g1/g1_29dof.xml",
    official_file="robots/unitree_g1/g1_29dof.xml",
    joint_names=G1_29_JOINTS,
    default_pose=G1_29_DEFAULT,
    kp=G1_29_KP,
    kd=G1_29_KD,
    torque_limit=G1_29_TORQUE,
    pose_weights=pose_weights(G1_29_JOINTS, "g1_29dof"),
    mirror_perm=mirror_map(G1_29_JOINTS)[0],
    mirror_sign=mirror_map(G1_29_JOINTS)[1],
    gains_source="ONNX metadata of the Holosoma FastSAC G1 seed (= armature*(2pi*10)^2, 2*2*armature*2pi*10)",
    **_G1_COMMON,
)

g1_23dof = RobotSpec(
    name="g1_23dof",
    model_file="robots/unitree_g1/g1_23dof.xml",
    official_file="robots/unitree_g1/g1_23dof.xml",
    joint_names=G1_23_JOINTS,
    default_pose=_by_name(G1_23_JOINTS, G1_29_JOINTS, G1_29_DEFAULT),
    kp=G1_23_KP,
    kd=G1_23_KD,
    torque_limit=G1_23_TORQUE,
    pose_weights=pose_weights(G1_23_JOINTS, "g1_23dof"),
    mirror_perm=mirror_map(G1_23_JOINTS)[0],
    mirror_sign=mirror_map(G1_23_JOINTS)[1],
    gains_source=(
        "Holosoma's G1 rule kp=armature*(2pi*10)^2, kd=2*2*armature*2pi*10 on the holosoma G1-29 armature of the"
        " same joints (reproduces the G1 seed's ONNX kp/kd); that armature is also written into the model"
    ),
    locked_joints=G1_LOCKED,
    joint_armature=G1_23_ARMATURE,
    # The official model collides with meshes and 4 point-spheres per foot; the RL build takes the
    # holosoma G1 primitives instead (7 capsules per foot with their floor pairs, legs, torso, arms).
    collision_donor="robots/holosoma/g1/g1_29dof.xml",
    **_G1_COMMON,
)

# ----------------------------------------------------------------------------------- Booster T1

T1_29_JOINTS = (
    "AAHead_yaw", "Head_pitch",
    "Left_Shoulder_Pitch", "Left_Shoulder_Roll", "Left_Elbow_Pitch", "Left_Elbow_Yaw",
    "Left_Wrist_Pitch", "Left_Wrist_Yaw", "Left_Hand_Roll",
    "Right_Shoulder_Pitch", "Right_Shoulder_Roll", "Right_Elbow_Pitch", "Right_Elbow_Yaw",
    "Right_Wrist_Pitch", "Right_Wrist_Yaw", "Right_Hand_Roll",
    "Waist",
    "Left_Hip_Pitch", "Left_Hip_Roll", "Left_Hip_Yaw", "Left_Knee_Pitch", "Left_Ankle_Pitch", "Left_Ankle_Roll",
    "Right_Hip_Pitch", "Right_Hip_Roll", "Right_Hip_Yaw", "Right_Knee_Pitch", "Right_Ankle_Pitch", "Right_Ankle_Roll",
)  # fmt: skip
# Verbatim from the metadata of seeds/holosoma/fastsac_t1_29dof.onnx.
_T1_LEG_KP, _T1_LEG_KD = (200.0, 200.0, 200.0, 200.0, 50.0, 50.0), (5.0, 5.0, 5.0, 5.0, 3.0, 3.0)
T1_29_KP = (5.0, 5.0, *(20.0,) * 14, 200.0, *_T1_LEG_KP, *_T1_LEG_KP)
T1_29_KD = (0.5, 0.5, *(0.5,) * 14, 5.0, *_T1_LEG_KD, *_T1_LEG_KD)
_T1_LEG_POSE = (-0.2, 0.0, 0.0, 0.4, -0.25, 0.0)
T1_29_DEFAULT = (
    0.0, 0.0,
    0.2, -1.35, 0.0, -0.5, 0.0, 0.0, 0.0,
    0.2, 1.35, 0.0, 0.5, 0.0, 0.0, 0.0,
    0.0, *_T1_LEG_POSE, *_T1_LEG_POSE,
)  # fmt: skip
# Motor ctrlrange of robots/holosoma/t1/t1_29dof.xml (no actuatorfrcrange there).
_T1_29_LEG_TAU = (45.0, 45.0, 30.0, 65.0, 24.0, 15.0)
T1_29_TORQUE = (7.0, 7.0, *(18.0,) * 14, 30.0, *_T1_29_LEG_TAU, *_T1_29_LEG_TAU)

T1_HAND_JOINTS = tuple(f"{s}_{j}" for s in ("Left", "Right") for j in ("Wrist_Pitch", "Wrist_Yaw", "Hand_Roll"))
T1_23_JOINTS = tuple(j for j in T1_29_JOINTS if j not in T1_HAND_JOINTS)
# Motor forcerange of the official T1_23dof.xml (its hip roll/yaw, knee and waist motors are weaker).
_T1_23_LEG_TAU = (45.0, 25.0, 25.0, 60.0, 24.0, 15.0)
T1_23_TORQUE = (7.0, 7.0, *(18.0,) * 8, 25.0, *_T1_23_LEG_TAU, *_T1_23_LEG_TAU)
# The official T1_23dof.xml gives armature 0.05 to shoulder/elbow pitch and the ankles, none elsewhere:
# with the seed's hip-yaw kd = 5 explicit PD at 5 ms is then unstable (kd*dt/M = 2.6 > 2). The RL build
# gives the other joints the 0.01 every joint of holosoma's T1 model has (kd*dt/M <= 1.3).
_T1_23_ARMATURE_005 = {
    f"{side}_{joint}"
    for side in ("Left", "Right")
    for joint in ("Shoulder_Pitch", "Elbow_Pitch", "Ankle_Pitch", "Ankle_Roll")
}
T1_23_ARMATURE = tuple(0.05 if j in _T1_23_ARMATURE_005 else 0.01 for j in T1_23_JOINTS)

_T1_COMMON = dict(
    root_body="Trunk",
    foot_bodies=("left_foot_link", "right_foot_link"),
    knee_bodies=("Shank_Left", "Shank_Right"),
    hip_bodies=("Hip_Pitch_Left", "Hip_Pitch_Right"),
    ankle_roll_joints=("Left_Ankle_Roll", "Right_Ankle_Roll"),
    base_height_target=0.68,
    close_feet_threshold=0.15,
    spawn_height=0.68,
    ang_vel_obs_scale=1.0,
    dof_vel_obs_scale=0.1,
)

t1_29dof = RobotSpec(
    name="t1_29dof",
    model_file="robots/holosoma/t1/t1_29dof.xml",
    official_file="robots/booster_t1/T1_29dof.urdf",
    joint_names=T1_29_JOINTS,
    default_pose=T1_29_DEFAULT,
    kp=T1_29_KP,
    kd=T1_29_KD,
    torque_limit=T1_29_TORQUE,
    pose_weights=pose_weights(T1_29_JOINTS, "t1_29dof"),
    mirror_perm=mirror_map(T1_29_JOINTS)[0],
    mirror_sign=mirror_map(T1_29_JOINTS)[1],
    gains_source="ONNX metadata of the Holosoma FastSAC T1 seed",
    **_T1_COMMON,
)

t1_23dof = RobotSpec(
    name="t1_23dof",
    model_file="robots/booster_t1/T1_23dof.xml",
    official_file="robots/booster_t1/T1_23dof.xml",
    joint_names=T1_23_JOINTS,
    default_pose=_by_name(T1_23_JOINTS, T1_29_JOINTS, T1_29_DEFAULT),
    kp=_by_name(T1_23_JOINTS, T1_29_JOINTS, T1_29_KP),
    kd=_by_name(T1_23_JOINTS, T1_29_JOINTS, T1_29_KD),
    torque_limit=T1_23_TORQUE,
    pose_weights=pose_weights(T1_23_JOINTS, "t1_23dof"),
    mirror_perm=mirror_map(T1_23_JOINTS)[0],
    mirror_sign=mirror_map(T1_23_JOINTS)[1],
    gains_source="the T1 seed's ONNX kp/kd for the same joints (the 6 wrist/hand joints dropped)",
    joint_armature=T1_23_ARMATURE,
    # Feet: the official model's box per foot is already a primitive; it is kept.
    **{**_T1_COMMON, "spawn_height": 0.70},  # its feet touch the floor at root z = 0.684
)

# ----------------------------------------------------------------------------------- Booster K1

K1_JOINTS = (
    "AAHead_yaw", "Head_pitch",
    "ALeft_Shoulder_Pitch", "Left_Shoulder_Roll", "Left_Elbow_Pitch", "Left_Elbow_Yaw",
    "ARight_Shoulder_Pitch", "Right_Shoulder_Roll", "Right_Elbow_Pitch", "Right_Elbow_Yaw",
    "Left_Hip_Pitch", "Left_Hip_Roll", "Left_Hip_Yaw", "Left_Knee_Pitch", "Left_Ankle_Pitch", "Left_Ankle_Roll",
    "Right_Hip_Pitch", "Right_Hip_Roll", "Right_Hip_Yaw", "Right_Knee_Pitch", "Right_Ankle_Pitch", "Right_Ankle_Roll",
)  # fmt: skip
# Booster's K1 walking configuration: booster_deploy tasks/locomotion/locomotion.py, K1WalkControllerCfg (the gains
# and default pose Booster's own K1 walking policy runs with; its RobotCfg K1_CFG base, 80/30 legs and 4/1 arms with
# straight legs, is the generic robot entry that the walk task overrides). Legs 100/2, ankles 50/1, arms 20/2,
# head 4/1; bent-knee stance hips -0.15, knees 0.3, ankles -0.15, arms at the sides (shoulder pitch 0.2, roll
# -/+1.25, elbow yaw -/+0.5). Issue #21: with the former 80/30 gains and the T1's leg pose (-0.2, 0.4, -0.25) the
# PD hold fell in 1.1 s and the PPO seed stalled; with these 2 kp_ankle = 100 N m/rad > m g h_com ~ 87 and the
# hold lasts 2.6 s (notes/probes/k1_pd_hold.py).
_K1_LEG_KP, _K1_LEG_KD = (100.0, 100.0, 100.0, 100.0, 50.0, 50.0), (2.0, 2.0, 2.0, 2.0, 1.0, 1.0)
K1_KP = (4.0, 4.0, *(20.0,) * 8, *_K1_LEG_KP, *_K1_LEG_KP)
K1_KD = (1.0, 1.0, *(2.0,) * 8, *_K1_LEG_KD, *_K1_LEG_KD)
_K1_LEG_POSE = (-0.15, 0.0, 0.0, 0.3, -0.15, 0.0)
K1_DEFAULT = (0.0, 0.0, 0.2, -1.25, 0.0, -0.5, 0.2, 1.25, 0.0, 0.5, *_K1_LEG_POSE, *_K1_LEG_POSE)
_K1_LEG_TAU = (30.0, 35.0, 20.0, 40.0, 20.0, 20.0)  # motor forcerange of K1_22dof.xml
K1_TORQUE = (6.0, 6.0, *(14.0,) * 8, *_K1_LEG_TAU, *_K1_LEG_TAU)
# K1_22dof.xml runs at 1 ms; at the RL model's 5 ms its head/arm armature (0.002 / 0.001) makes explicit PD
# unstable (kd*dt/M > 2). The RL build raises the head and shoulders to 0.005 and the elbows, whose links are the
# lightest, to 0.01 (kd = 2: kd*dt/M <= 0.95 on every joint); the leg armature is the model's own.
_K1_ARM_ARMATURE = (0.005, 0.005, 0.01, 0.01)  # shoulder pitch, shoulder roll, elbow pitch, elbow yaw
_K1_LEG_ARMATURE = (0.0478125, 0.0339552, 0.0282528, 0.095625, 0.0565, 0.0565)
K1_ARMATURE = (0.005, 0.005, *_K1_ARM_ARMATURE, *_K1_ARM_ARMATURE, *_K1_LEG_ARMATURE, *_K1_LEG_ARMATURE)

k1_22dof = RobotSpec(
    name="k1_22dof",
    model_file="robots/booster_k1/K1_22dof.xml",
    official_file="robots/booster_k1/K1_22dof.xml",
    root_body="Trunk",
    joint_names=K1_JOINTS,
    default_pose=K1_DEFAULT,
    kp=K1_KP,
    kd=K1_KD,
    torque_limit=K1_TORQUE,
    pose_weights=pose_weights(K1_JOINTS, "k1_22dof"),
    mirror_perm=mirror_map(K1_JOINTS)[0],
    mirror_sign=mirror_map(K1_JOINTS)[1],
    foot_bodies=("left_foot_link", "right_foot_link"),
    knee_bodies=("Left_Shank", "Right_Shank"),
    hip_bodies=("Left_Hip_Pitch", "Right_Hip_Pitch"),
    ankle_roll_joints=("Left_Ankle_Roll", "Right_Ankle_Roll"),
    base_height_target=0.58,
    close_feet_threshold=0.15,
    spawn_height=0.57,
    gains_source=(
        "Booster's K1 walking config (booster_deploy K1WalkControllerCfg: hips/knees 100/2, ankles 50/1,"
        " arms 20/2, head 4/1, and its default pose); no K1 seed exists"
    ),
    ang_vel_obs_scale=1.0,  # no K1 seed: Booster/T1 convention
    dof_vel_obs_scale=0.1,
    joint_armature=K1_ARMATURE,
)

ROBOTS: dict[str, RobotSpec] = {s.name: s for s in (g1_23dof, g1_29dof, t1_23dof, t1_29dof, k1_22dof)}
