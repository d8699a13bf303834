"""Lengths of a policy's contact and lift runs per foot at one commanded speed: is each touchdown a stride, or
does a stance chatter (a foot leaving the ground for a step or two inside it)?

    python notes/probes/contact_runs.py ROBOT POLICY [SPEED] [--envs N]

Randomisation on, as the eval; 20 s, the first 5 s dropped. Prints, per foot, the share of lifts of 1, 2, 3 and
more control steps (20 ms each), touchdowns per second with every lift counted (eval's stride_frequency) and with
lifts under 0.05 s merged into the stance.
"""
import sys

import numpy as np
import torch

from gaitspan.config.eval import SweepConfig
from gaitspan.eval.sweep import run_sweep
from gaitspan.policies.loading import load_policy
from gaitspan.eval.sweep import sweep_env


def runs(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(values, lengths) of the maximal runs of a 1-D boolean array."""
    edges = np.flatnonzero(np.diff(x.astype(np.int8))) + 1
    starts = np.r_[0, edges]
    lengths = np.diff(np.r_[starts, x.size])
    return x[starts], lengths


def main() -> None:
    robot, path = sys.argv[1], sys.argv[2]
    speed = float(sys.argv[3]) if len(sys.argv) > 3 and not sys.argv[3].startswith("--") else 2.0
    envs = int(sys.argv[sys.argv.index("--envs") + 1]) if "--envs" in sys.argv else 8
    torch.set_num_threads(1)
    cfg = SweepConfig(robot=robot, speeds=(speed,), envs_per_speed=envs, seconds=20.0, nthread=1)
    env = sweep_env(cfg)
    out = run_sweep(load_policy(path, env), cfg, env, progress=False)
    r = out["rollouts"][speed]
    first = int(round(5.0 / r.dt))
    contact, fallen = r.contact[first:], r.fallen[first:]
    for foot, name in enumerate(("L", "R")):
        lifts, onsets_all, onsets_merged, seconds = [], 0, 0, 0.0
        for e in range(contact.shape[1]):
            if fallen[:, e].any():
                continue
            values, lengths = runs(contact[:, e, foot])
            inner = slice(1, -1)  # runs cut by the window are dropped
            lift = lengths[inner][~values[inner]]
            lifts += list(lift)
            onsets_all += lift.size
            onsets_merged += int((lift * r.dt >= 0.05).sum())
            seconds += contact.shape[0] * r.dt
        lifts = np.array(lifts)
        share = [np.mean(lifts == k) for k in (1, 2, 3)] + [np.mean(lifts > 3)]
        print(f"{name}: {lifts.size} lifts; 1/2/3/>3 steps: " + " / ".join(f"{s:.2f}" for s in share)
              + f"; touchdowns/s every lift {onsets_all / seconds:.2f}, lifts >= 0.05 s {onsets_merged / seconds:.2f}")


if __name__ == "__main__":
    main()
