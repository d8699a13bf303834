"""Range (cm) of each virtual-leg level (global root->sole, upper root->knee, lower knee->sole) over a policy's
stride at one forward command, left and right leg: a seed (ONNX) or a grown policy (policy.pt).

    python notes/probes/leg_range_at_speed.py ROBOT POLICY [SPEED] [--envs N]

Randomisation off, fixed command, the first 5 s dropped (start-up), 5 s measured; every env's range, then the
mean and least over envs. Issue 21.4: does the grown T1's gait move its lower leg more than its flat-footed seed?
"""
import sys

import torch

from gaitspan.envs.commands import CommandConfig
from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
from gaitspan.eval.sweep import match_observation
from gaitspan.policies.loading import load_policy
from gaitspan.rewards.state import leg_lengths


def fixed_command_env(robot: str, policy_path: str, speed: float, envs: int):
    """A randomisation-free env holding forward command ``speed``, the policy loaded for it; returns (env, policy)."""
    torch.set_num_threads(1)
    cfg = EnvConfig(robot=robot, num_envs=envs, nthread=1, episode_s=20.0,
                    commands=CommandConfig(resample_s=float("inf"), standing_prob=0.0))
    cfg.randomization.enabled = False
    env = LocomotionEnv(cfg)
    policy = load_policy(policy_path, env)
    match_observation(env, policy)
    command = torch.zeros(envs, 3)
    command[:, 0] = speed
    env.set_fixed_command(command)
    return env, policy


def parse_args(argv: list[str]) -> tuple[str, str, float, int]:
    """ROBOT POLICY [SPEED] [--envs N]"""
    args = [a for a in argv if not a.startswith("--")]
    n = int(argv[argv.index("--envs") + 1]) if "--envs" in argv else 8
    if "--envs" in argv:
        args.remove(str(n))
    return args[0], args[1], float(args[2]) if len(args) > 2 else 2.0, n


def main(robot: str, policy_path: str, speed: float, envs: int) -> None:
    env, policy = fixed_command_env(robot, policy_path, speed, envs)
    obs, _ = env.reset()
    lengths, fell, vel = [], torch.zeros(envs, dtype=torch.bool), []
    steps, skip = int(round(10.0 / env.dt)), int(round(5.0 / env.dt))
    with torch.no_grad():
        for step in range(steps):
            obs, _, _, _, info = env.step(policy(obs))
            fell |= info["fell"]
            if step >= skip:
                k = env._kin
                lengths.append(leg_lengths(k["root_pos"], k["knee_pos"], k["sole_pos"]))
                vel.append(k["base_lin_vel"][:, 0])
    lengths = torch.stack(lengths)  # (T, envs, 3 levels, 2 legs)
    ranges = 100 * (lengths.amax(0) - lengths.amin(0))[~fell]  # cm, envs that stood
    print(f"{robot} {policy_path} at cmd {speed:g}: v_fwd {torch.stack(vel)[:, ~fell].mean():.3f} m/s, "
          f"{int(fell.sum())}/{envs} fell")
    for i, level in enumerate(("global", "upper", "lower")):
        r = ranges[:, i]
        print(f"  {level:<7} range: mean {r.mean():.2f} cm (L {r[:, 0].mean():.2f}, R {r[:, 1].mean():.2f}), "
              f"least {r.min():.2f} cm")


if __name__ == "__main__":
    main(*parse_args(sys.argv[1:]))
