"""Composed-actor passes per env step under PPO, counted with forward hooks on a short real growth run.

    python notes/probes/forward_passes_per_step.py [--envs 8] [--steps 10] [--algo ppo|fastsac]

Builds what `gaitspan grow` trains (the G1-29 env with randomisation on, the released seed, the composed actor,
`GrowthEnv`, the preset's learner with a rollout of ``--steps`` env steps) and runs one iteration of the runner.
Forward hooks on the actor's residual head (run once per `GaitSpanActor.forward_parts`) and on the frozen seed
count their calls; a wrapper on `GrowthEnv.step` marks where each env step starts and ends. Prints the actor
passes and seed calls while acting (before each env step), inside each env step, and after the last one (PPO's
update: its mini-batches of the rollout).
"""

from __future__ import annotations

import argparse
import tempfile

import torch

from gaitspan.config.grow import Grow, replaced
from gaitspan.envs.growth_env import GrowthEnv
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.policies.gaitspan_actor import GaitSpanActor
from gaitspan.train.grow import load_seed, runner_class
from gaitspan.train.objective import CoefficientAnchorLoss
from gaitspan.train.runner_base import RunConfig


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--algo", choices=("ppo", "fastsac"), default="ppo")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    cfg = replaced(Grow(), {"algo": args.algo, "env": {"envs": args.envs, "threads": 1}}).resolved()
    learner = cfg.learner
    if args.algo == "ppo":
        learner = replaced(learner, {"num_steps_per_env": args.steps})
    else:  # no update within the run: every pass is the collection's
        learner = replaced(learner, {"learning_starts": args.steps})
    actor_cfg = cfg.actor_config()
    loco = LocomotionEnv(cfg.env_config(actor_cfg.wave_scales))
    seed = load_seed(None, loco)
    actor = GaitSpanActor(seed, loco.layout, loco.num_obs, loco.num_actions, actor_cfg)
    env = GrowthEnv(loco, actor, cfg.anchor)

    events: list[tuple[str, int]] = []  # ("actor" | "seed" | "step_in" | "step_out", rows)
    actor.residual.register_forward_pre_hook(lambda m, a: events.append(("actor", a[0].shape[0])))
    actor.seed.register_forward_pre_hook(lambda m, a: events.append(("seed", a[0].shape[0])))
    env_step = env.step

    def marked_step(actions, parts=None):
        events.append(("step_in", actions.shape[0]))
        out = env_step(actions, parts)
        events.append(("step_out", actions.shape[0]))
        return out

    env.step = marked_step
    with tempfile.TemporaryDirectory() as out:
        runner = runner_class(args.algo)(env, learner, RunConfig(steps=args.steps, progress_bar=False), out,
                                         actor=actor, auxiliary_loss=CoefficientAnchorLoss(actor, cfg.anchor))
        runner.learn()

    # Phases: acting before env step i (from the end of step i-1, or the start), inside step i, after the last step.
    acting, inside, current = [], [], {"actor": [], "seed": []}
    for kind, n in events:
        if kind in ("step_in", "step_out"):
            (acting if kind == "step_in" else inside).append(current)
            current = {"actor": [], "seed": []}
        else:
            current[kind].append(n)
    after = current

    def count(phases, kind):  # calls per phase
        return [len(p[kind]) for p in phases]

    def rows(phases, kind):  # the batch sizes they ran on
        return sorted({r for p in phases for r in p[kind]})

    print(f"{args.algo}: {len(acting)} env steps of {args.envs} envs (G1-29, randomisation "
          f"{'on' if loco.cfg.randomization.enabled else 'off'}, {actor.num_waves} waves)")
    print(f"acting before each env step: actor passes {count(acting, 'actor')} (rows {rows(acting, 'actor')}), "
          f"seed calls {count(acting, 'seed')} (rows {rows(acting, 'seed')})")
    print(f"inside each env step:        actor passes {count(inside, 'actor')}, seed calls {count(inside, 'seed')} "
          f"(rows {rows(inside, 'seed')}: K x N, the growth env's cached waves)")
    print(f"after the last env step (the update): actor passes {len(after['actor'])} (rows {sorted(set(after['actor']))}),"
          f" seed calls {len(after['seed'])}")
    total = sum(count(acting, "actor")) + sum(count(inside, "actor"))
    print(f"actor passes per env step while collecting: {total / len(acting):g}")


if __name__ == "__main__":
    main()
