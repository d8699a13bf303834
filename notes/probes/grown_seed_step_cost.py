"""What a grown seed costs per env step: the growth env step with the seed waves (GrowthEnv) and the composed
actor's action, over the released seed and over the zoo's grown policy, interleaved in one process.

    python notes/probes/grown_seed_step_cost.py [--envs 256] [--rounds 8] [--steps 10]

Two `gaitspan grow` smokes one after the other on a shared 2-core machine measure the load of the moment as much
as the run (two pairs of 60 s runs gave stage 2 / plain = 0.81 and 1.11), so this alternates blocks of --steps
steps between the two set-ups and reports the median time per step of each: the env (physics, rewards), the seed
waves (one plain seed call of 4 x N rows, or one grown-policy call of 4 x N rows, itself 4 seed calls of 4 x N)
and the actor's action from the cached waves. PPO's update is left out (the same networks, 164 instead of 116
inputs). One torch thread, one physics thread, randomisation off, cmd 1.5 m/s.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import torch

from gaitspan.config.grow import Grow, replaced
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.train.grow import load_seed, observe_seed_scales

ZOO = Path(__file__).resolve().parents[2] / "zoo" / "g1_29dof_gaitspan_cpu" / "policy.pt"


def setup(seed_path: Path | None, envs: int):
    cfg = replaced(Grow(), {"env": {"envs": envs, "threads": 1, "max_speed": 3.0}}).resolved()
    actor_cfg = cfg.actor_config()  # the cpu preset's actor (residual 256-128-64)
    env_cfg = cfg.env_config(actor_cfg.wave_scales)
    env_cfg.randomization.enabled = False
    env = LocomotionEnv(env_cfg)
    seed = load_seed(seed_path, env)
    observe_seed_scales(env, actor_cfg, seed)
    actor = GaitSpanActor(seed, env.layout, env.num_obs, env.num_actions, actor_cfg)
    env.set_fixed_command(torch.tensor([[1.5, 0.0, 0.0]] * envs))
    wrapped = GrowthEnv(env, actor, cfg.anchor)
    obs, _ = wrapped.reset()
    return wrapped, actor, obs, env.action_bounds


def block(state, steps: int) -> dict[str, float]:
    env, actor, obs, bounds = state["env"], state["actor"], state["obs"], state["bounds"]
    times = {"env": 0.0, "waves": 0.0, "actor": 0.0}
    for _ in range(steps):
        t0 = time.perf_counter()
        with torch.no_grad():
            action = actor.deterministic_action(obs, obs, bounds)
        t1 = time.perf_counter()
        raw, *_ = env.env.step(action)
        t2 = time.perf_counter()
        obs = env._with_waves(raw)
        t3 = time.perf_counter()
        times["actor"] += t1 - t0
        times["env"] += t2 - t1
        times["waves"] += t3 - t2
    state["obs"] = obs
    return {k: v / steps for k, v in times.items()}


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--rounds", type=int, default=8)
    parser.add_argument("--steps", type=int, default=10)
    args = parser.parse_args()
    torch.set_num_threads(1)
    states = {}
    for name, path in (("plain seed", None), ("grown seed", ZOO)):
        env, actor, obs, bounds = setup(path, args.envs)
        states[name] = {"env": env, "actor": actor, "obs": obs, "bounds": bounds, "rows": []}
        block(states[name], 2)  # warm-up
    for _ in range(args.rounds):
        for state in states.values():
            state["rows"].append(block(state, args.steps))
    medians = {}
    for name, state in states.items():
        med = {k: statistics.median(r[k] for r in state["rows"]) for k in ("env", "waves", "actor")}
        medians[name] = sum(med.values())
        print(f"{name}: {1e3 * medians[name]:.1f} ms per step of {args.envs} envs = "
              f"{args.envs / medians[name]:.0f} env steps/s (env {1e3 * med['env']:.1f}, seed waves "
              f"{1e3 * med['waves']:.1f}, actor {1e3 * med['actor']:.1f} ms; median of {args.rounds} blocks of "
              f"{args.steps})")
    print(f"grown / plain env steps/s: {medians['plain seed'] / medians['grown seed']:.2f}")


if __name__ == "__main__":
    main()
