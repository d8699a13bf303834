"""The K1 spec of main before issue #21, for re-running the #21 probes on the run trained with it
(runs/seed_k1_ppo_s0): booster_deploy K1_CFG gains (legs 80/2, ankles 30/2, head and arms 4/1), the T1's leg
pose (-0.2, 0.4, -0.25) with the arms straight down, head/arm armature 0.005. Imported by the k1_* probes."""
import dataclasses

from gaitspan.robots import RobotSpec, get_robot


def k1_spec_before_21() -> RobotSpec:
    spec = get_robot("k1_22dof")
    return dataclasses.replace(
        spec,
        default_pose=(0, 0, 0, -1.3, 0, 0, 0, 1.3, 0, 0, *(-0.2, 0, 0, 0.4, -0.25, 0) * 2),
        kp=(*(4.0,) * 10, *(80.0, 80.0, 80.0, 80.0, 30.0, 30.0) * 2),
        kd=(*(1.0,) * 10, *(2.0,) * 12),
        joint_armature=(*(0.005,) * 10, *spec.joint_armature[10:]),
    )
