"""Per stance phase, how much each virtual leg shortens and lengthens (cm) at one forward command: the summed
compression (what H-SLIP's r_comp integrates), the summed rebound (r_reb) and the net change from touchdown to
lift-off. A leg that returns to its length within the stance has net ~0 and compression = rebound; a leg that
shortens in stance and re-extends in the air earns compression with no matching rebound.

    python notes/probes/stance_leg_change.py ROBOT POLICY [SPEED] [--envs N]
"""
import sys

import torch

from gaitspan.rewards.state import leg_lengths
from leg_range_at_speed import fixed_command_env, parse_args  # notes/probes/, run from the repository root


def main(robot: str, policy_path: str, speed: float, envs: int) -> None:
    env, policy = fixed_command_env(robot, policy_path, speed, envs)
    obs, _ = env.reset()
    comp, reb, start = (torch.zeros(envs, 3, 2) for _ in range(3))
    totals = {"comp": torch.zeros(3), "reb": torch.zeros(3), "net": torch.zeros(3), "stances": 0}
    prev_len, prev_contact = None, None
    with torch.no_grad():
        for step in range(int(round(10.0 / env.dt))):
            obs, _, _, _, info = env.step(policy(obs))
            k = env._kin
            length = leg_lengths(k["root_pos"], k["knee_pos"], k["sole_pos"])  # (N, 3, 2)
            contact = env.foot_contact.bool()  # (N, 2)
            if prev_len is not None:
                c = (contact & prev_contact)[:, None, :]  # stance steps of each leg
                dl = length - prev_len
                comp += torch.relu(-dl) * c
                reb += torch.relu(dl) * c
                touchdown = (contact & ~prev_contact)[:, None, :].expand_as(start)
                start = torch.where(touchdown, length, start)
                liftoff = (~contact & prev_contact)[:, None, :].expand_as(start)
                if step * env.dt > 5.0:  # after the start-up
                    count = liftoff[:, 0, :].sum()
                    totals["comp"] += (comp * liftoff).sum((0, 2))
                    totals["reb"] += (reb * liftoff).sum((0, 2))
                    totals["net"] += ((prev_len - start) * liftoff).sum((0, 2))
                    totals["stances"] += int(count)
                comp = torch.where(liftoff | touchdown, torch.zeros_like(comp), comp)
                reb = torch.where(liftoff | touchdown, torch.zeros_like(reb), reb)
            prev_len, prev_contact = length, contact
    n = max(totals["stances"], 1)
    print(f"{robot} {policy_path} at cmd {speed:g}: {totals['stances']} stances (after 5 s)")
    for i, level in enumerate(("global", "upper", "lower")):
        print(f"  {level:<7} per stance: compression {100 * totals['comp'][i] / n:.2f} cm, rebound "
              f"{100 * totals['reb'][i] / n:.2f} cm, net touchdown->lift-off {100 * totals['net'][i] / n:+.2f} cm")


if __name__ == "__main__":
    main(*parse_args(sys.argv[1:]))
