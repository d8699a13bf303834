"""Everything the reward terms read, as batched torch tensors (N envs).

The env fills one :class:`RewardState` per control step after the physics substeps and before
bookkeeping (i.e. ``last_*`` and ``prev_leg_len`` still hold the previous step). Frames:

* *world*: MuJoCo world frame, z up, flat floor at z = 0.
* *root*: the root body's frame (pelvis / Trunk). Velocities "in the root frame" are world-frame
  velocities rotated by the inverse root orientation (as in the policy observation).
* *command frame*: the command (vx, vy, yaw rate) is expressed in the root's yaw (heading) frame,
  the same frame as ``base_lin_vel[:, :2]`` for a level robot.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import torch
from torch import Tensor

# Virtual-leg levels, in the order of the level axis of leg_lengths().
LEG_LEVELS: tuple[str, str, str] = ("global", "upper", "lower")


@dataclass
class RewardState:
    """One control step of state for all envs. Shapes: N envs, D actuated joints, 2 feet (left, right)."""

    # --- base -------------------------------------------------------------------------------
    base_lin_vel: Tensor  # (N,3) m/s, root linear velocity in the root frame
    base_ang_vel: Tensor  # (N,3) rad/s, root angular velocity in the root frame (x roll, y pitch, z yaw)
    projected_gravity: Tensor  # (N,3) unit gravity direction in the root frame ((0,0,-1) when level)
    base_height: Tensor  # (N,) m, root height above the ground
    root_pos: Tensor  # (N,3) m, root position, world
    root_quat: Tensor  # (N,4) root orientation, world, (w, x, y, z)
    command: Tensor  # (N,3) (vx m/s, vy m/s, yaw rate rad/s), command frame
    # --- joints / actions -------------------------------------------------------------------
    dof_pos: Tensor  # (N,D) rad, joint positions in RobotSpec.joint_names order
    actions: Tensor  # (N,D) raw policy output a_t (before action_scale), the action applied this step
    last_actions: Tensor  # (N,D) raw policy output a_{t-1} (zeros after reset)
    # --- legs (index 0 = left, 1 = right) ----------------------------------------------------
    foot_pos: Tensor  # (N,2,3) m, foot body origin, world
    foot_vel: Tensor  # (N,2,3) m/s, foot body linear velocity, world
    foot_projected_gravity: Tensor  # (N,2,3) unit gravity direction in each foot's frame
    knee_pos: Tensor  # (N,2,3) m, knee body origin, world
    hip_pos: Tensor  # (N,2,3) m, hip body origin (RobotSpec.hip_bodies), world (not a virtual-leg end)
    sole_pos: Tensor  # (N,2,3) m, sole centre of each foot (moves with the ankle), world: the virtual legs' "foot"
    foot_contact: Tensor  # (N,2) bool, foot touches the floor this step
    last_foot_contact: Tensor  # (N,2) bool, foot contact of the previous step (= foot_contact after reset)
    gait_phase: Tensor  # (N,2) rad in [-pi, pi), per-foot gait-clock phase (Holosoma convention: pi = stand)
    flight_time: Tensor  # (N,) s, duration of the current aerial phase (0 while any foot touches)
    prev_leg_len: Tensor  # (N,3,2) m, leg_lengths() of the previous step (= current one right after reset)
    # --- robot constants (from RobotSpec) ----------------------------------------------------
    default_pose: Tensor  # (D,) rad
    pose_weights: Tensor  # (D,) w_j^dof
    ankle_roll_idx: Tensor  # (2,) long, action indices of the (left, right) ankle-roll joints; (0,) if none
    base_height_target: float  # h* (m)
    close_feet_threshold: float  # d* (m)
    dt: float = 0.02  # s, control period
    # (N,2) bool, foot i's current stance began from a flight phase (H-SLIP's stance_after_flight); None: all False
    stance_after_flight: Tensor | None = None
    # (N,2) m, foot height above the ground for the feet-phase term; None = foot_pos z (flat floor at 0)
    foot_height: Tensor | None = None

    @property
    def num_envs(self) -> int:
        return self.base_lin_vel.shape[0]

    @property
    def feet_height(self) -> Tensor:
        return self.foot_pos[..., 2] if self.foot_height is None else self.foot_height

    def leg_lengths(self) -> Tensor:
        """(N,3,2) current virtual-leg lengths, see :func:`leg_lengths`."""
        return leg_lengths(self.root_pos, self.knee_pos, self.sole_pos)

    @functools.cached_property
    def leg_rate(self) -> Tensor:
        """(N,3,2) virtual-leg speed (l_t - l_{t-1}) / dt, m/s (> 0: lengthening); computed once per state."""
        return (self.leg_lengths() - self.prev_leg_len) / self.dt

    def check(self) -> None:
        """Raise on a shape that does not match the documented one (for tests and env debugging)."""
        n, d = self.num_envs, self.dof_pos.shape[-1]
        expected = {
            "base_lin_vel": (n, 3), "base_ang_vel": (n, 3), "projected_gravity": (n, 3), "base_height": (n,),
            "root_pos": (n, 3), "root_quat": (n, 4), "command": (n, 3), "dof_pos": (n, d), "actions": (n, d),
            "last_actions": (n, d), "foot_pos": (n, 2, 3), "foot_vel": (n, 2, 3),
            "foot_projected_gravity": (n, 2, 3), "knee_pos": (n, 2, 3), "hip_pos": (n, 2, 3),
            "sole_pos": (n, 2, 3),
            "foot_contact": (n, 2), "last_foot_contact": (n, 2), "gait_phase": (n, 2), "flight_time": (n,),
            "prev_leg_len": (n, 3, 2), "default_pose": (d,), "pose_weights": (d,),
        }
        for name, shape in expected.items():
            got = tuple(getattr(self, name).shape)
            if got != shape:
                raise ValueError(f"RewardState.{name}: shape {got}, expected {shape}")
        if self.foot_contact.dtype != torch.bool or self.last_foot_contact.dtype != torch.bool:
            raise ValueError("RewardState.foot_contact / last_foot_contact must be bool")
        if self.stance_after_flight is not None and tuple(self.stance_after_flight.shape) != (n, 2):
            raise ValueError(f"RewardState.stance_after_flight: shape {tuple(self.stance_after_flight.shape)}, "
                             f"expected {(n, 2)}")
        if self.foot_height is not None and tuple(self.foot_height.shape) != (n, 2):
            raise ValueError(f"RewardState.foot_height: shape {tuple(self.foot_height.shape)}, expected {(n, 2)}")

    @classmethod
    def standing(
        cls,
        num_envs: int,
        num_dof: int,
        base_height_target: float = 0.7,
        close_feet_threshold: float = 0.15,
        stance_width: float = 0.2,
        device: torch.device | str = "cpu",
    ) -> RewardState:
        """A level robot standing still at the origin, facing +x, both feet flat on the floor.

        Zero command, zero velocities, default pose, zero actions, standing phase (pi), legs
        straight below the hips. Meant for tests and smoke runs; override fields as needed.
        """
        n, dev = num_envs, torch.device(device)
        h = base_height_target
        y = torch.tensor([stance_width / 2, -stance_width / 2], device=dev)  # left foot at +y

        def legs(z: float) -> Tensor:
            p = torch.zeros(n, 2, 3, device=dev)
            p[..., 1] = y
            p[..., 2] = z
            return p

        gravity = torch.tensor([0.0, 0.0, -1.0], device=dev)
        root_pos = torch.zeros(n, 3, device=dev)
        root_pos[:, 2] = h
        root_quat = torch.zeros(n, 4, device=dev)
        root_quat[:, 0] = 1.0
        hip, knee, foot = legs(h - 0.05), legs(h / 2), legs(0.0)
        return cls(
            base_lin_vel=torch.zeros(n, 3, device=dev),
            base_ang_vel=torch.zeros(n, 3, device=dev),
            projected_gravity=gravity.expand(n, 3).clone(),
            base_height=torch.full((n,), h, device=dev),
            root_pos=root_pos,
            root_quat=root_quat,
            command=torch.zeros(n, 3, device=dev),
            dof_pos=torch.zeros(n, num_dof, device=dev),
            actions=torch.zeros(n, num_dof, device=dev),
            last_actions=torch.zeros(n, num_dof, device=dev),
            foot_pos=foot,
            foot_vel=torch.zeros(n, 2, 3, device=dev),
            foot_projected_gravity=gravity.expand(n, 2, 3).clone(),
            knee_pos=knee,
            hip_pos=hip,
            sole_pos=foot.clone(),
            foot_contact=torch.ones(n, 2, dtype=torch.bool, device=dev),
            last_foot_contact=torch.ones(n, 2, dtype=torch.bool, device=dev),
            gait_phase=torch.full((n, 2), math.pi, device=dev),
            flight_time=torch.zeros(n, device=dev),
            prev_leg_len=leg_lengths(root_pos, knee, foot),
            default_pose=torch.zeros(num_dof, device=dev),
            pose_weights=torch.ones(num_dof, device=dev),
            ankle_roll_idx=torch.zeros(0, dtype=torch.long, device=dev),
            base_height_target=base_height_target,
            close_feet_threshold=close_feet_threshold,
        )


def leg_lengths(root_pos: Tensor, knee_pos: Tensor, sole_pos: Tensor) -> Tensor:
    """Virtual-leg lengths (N,3,2): levels (global, upper, lower) x feet (left, right), metres.

    * global: root -> foot, ``|p_root - p_foot_i|`` (root_pos (N,3) is shared by both legs);
    * upper:  root -> knee, ``|p_root - p_knee_i|``;
    * lower:  knee -> foot, ``|p_knee_i - p_foot_i|``.

    As the paper defines them. "Foot" is the sole centre (a point that moves with the ankle), not the ankle
    body's origin: hip -> knee and knee -> ankle joint are rigid links on these robots, so lengths between
    joint origins barely change with the motion they should stand for (tests/rewards/test_virtual_legs.py).
    Positions may be in any common frame (world here).
    """
    root = root_pos.unsqueeze(1)
    global_leg = torch.linalg.vector_norm(root - sole_pos, dim=-1)
    upper_leg = torch.linalg.vector_norm(root - knee_pos, dim=-1)
    lower_leg = torch.linalg.vector_norm(knee_pos - sole_pos, dim=-1)
    return torch.stack((global_leg, upper_leg, lower_leg), dim=1)


def yaw_from_quat(quat_wxyz: Tensor) -> Tensor:
    """(N,) heading angle (rad) of (N,4) (w, x, y, z) quaternions: atan2 of the rotated body x axis."""
    w, x, y, z = quat_wxyz.unbind(-1)
    return torch.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
