"""The typed description of one embodiment: everything the env, rewards and policies need."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RobotSpec:
    """One humanoid embodiment.

    Per-joint tuples are in ``joint_names`` order, which is the policy's observation and
    action order (for the released seeds: the ONNX ``dof_names`` metadata).
    """

    name: str
    model_file: str  # RL-ready source model, relative to the assets root
    official_file: str  # manufacturer's model (sim-to-sim evaluation), relative to the assets root
    root_body: str  # body carrying the free joint (pelvis / Trunk)
    joint_names: tuple[str, ...]
    default_pose: tuple[float, ...]  # rad
    kp: tuple[float, ...]  # N m / rad
    kd: tuple[float, ...]  # N m s / rad
    torque_limit: tuple[float, ...]  # N m, |tau| clip applied every physics substep
    pose_weights: tuple[float, ...]  # w_j^dof of the paper's per-joint table
    mirror_perm: tuple[int, ...]  # joint i mirrors joint mirror_perm[i]
    mirror_sign: tuple[float, ...]  # sign flip of joint i under left/right mirroring
    foot_bodies: tuple[str, str]  # (left, right)
    knee_bodies: tuple[str, str]
    hip_bodies: tuple[str, str]
    base_height_target: float  # h* (m)
    close_feet_threshold: float  # d* (m)
    spawn_height: float  # root z at reset (m)
    gains_source: str  # where kp/kd come from, for the docs and `gaitspan robots`
    locked_joints: tuple[str, ...] = ()  # joints of the source model removed for a reduced-DoF variant
    action_scale: float = 0.25
    ang_vel_obs_scale: float = 1.0  # base_ang_vel scale in the seed observation convention
    dof_vel_obs_scale: float = 0.05  # dof_vel scale in the seed observation convention
    ankle_roll_joints: tuple[str, str] = ("", "")  # (left, right), for the ankle-roll action penalty
    # RL-ready build only (build_model(official=False)); the manufacturer build keeps the source as is.
    joint_armature: tuple[float, ...] = ()  # per-joint armature written into the model; () keeps the source's
    collision_donor: str = ""  # model (assets-relative) whose primitive collision geoms + floor pairs replace ours
    mesh_collisions: bool = True  # False: mesh geoms stop colliding (primitives only)

    @property
    def num_dof(self) -> int:
        """Number of actuated joints (the policy's actions)."""
        return len(self.joint_names)

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        for field in ("default_pose", "kp", "kd", "torque_limit", "pose_weights", "mirror_perm", "mirror_sign"):
            if len(getattr(self, field)) != n:
                raise ValueError(f"{self.name}: {field} has {len(getattr(self, field))} entries, expected {n}")
        if self.joint_armature and len(self.joint_armature) != n:
            raise ValueError(f"{self.name}: joint_armature has {len(self.joint_armature)} entries, expected {n}")
