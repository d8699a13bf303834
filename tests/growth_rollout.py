"""A fixed short growth rollout (seed 0, G1-29, released seed, randomisation on): every named reward term, the
total reward the learner sees and the actions, step by step. `tests/train/test_behaviour_unchanged.py` compares
it with `tests/data/growth_rollout_g1_29dof.npz`, recorded before the reward-manager redesign.

Re-record only for an intended change of the objective: `python tests/growth_rollout.py` (then say why in the
commit message).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import torch

GOLDEN = Path(__file__).parent / "data" / "growth_rollout_g1_29dof.npz"
STEPS, ENVS = 50, 16


def growth_rollout(steps: int = STEPS, envs: int = ENVS) -> dict[str, np.ndarray]:
    """name -> (steps, envs) float64 of each named term, 'total', and 'actions' (steps, envs, A)."""
    from gaitspan.config.grow import Grow, replaced
    from gaitspan.envs.growth_env import GrowthEnv
    from gaitspan.envs.locomotion import LocomotionEnv
    from gaitspan.policies.gaitspan_actor import GaitSpanActor
    from gaitspan.train.checkpoint import seed_everything
    from gaitspan.train.grow import load_seed, rank_env_config, runner_class
    from gaitspan.train.objective import CoefficientAnchorLoss
    from gaitspan.train.runner_base import RunConfig

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as out:
        cfg = replaced(Grow(), {"seed": 0, "torch_threads": 1, "steps": steps, "progress": False,
                                "snapshot_minutes": 0.0, "summary": False, "out": Path(out),
                                "env": {"robot": "g1_29dof", "envs": envs, "threads": 1},
                                # recorded before stance-after-flight joined the cpu preset (session 12): the
                                # recording pins the reading it was made with; test_hslip covers the new one
                                "rewards": {"hslip_stance_after_flight": False}}).resolved()
        # As run_grow builds a run.
        seed_everything(cfg.seed)
        agent_cfg, runner_cls = cfg.learner, runner_class(cfg.algo)
        actor_cfg = cfg.actor_config()
        loco = LocomotionEnv(rank_env_config(cfg, actor_cfg.wave_scales))
        actor = GaitSpanActor(load_seed(None, loco), loco.layout, loco.num_obs, loco.num_actions, actor_cfg)
        env = GrowthEnv(loco, actor, cfg.anchor)
        runner = runner_cls(env, agent_cfg, RunConfig(steps=steps, seed=cfg.seed, progress_bar=False), cfg.out,
                            actor=actor, auxiliary_loss=CoefficientAnchorLoss(actor, cfg.anchor))
        agent = runner.agent
        rows: dict[str, list] = {}
        loco.set_training_progress(0.0)
        obs, priv = env.reset()
        agent.observe(obs, priv)
        for _ in range(steps):
            actions, parts = agent.explore(obs, priv)
            next_obs, next_priv, total, done, info = env.step(actions, parts)
            # info["reward_terms"]: the env's task + H-SLIP terms and the SA group, which sum to the total.
            for name, value in {**info["reward_terms"], "total": total, "actions": actions}.items():
                rows.setdefault(name, []).append(value.double().numpy().copy())
            agent.observe(next_obs, next_priv)
            obs, priv = next_obs, next_priv
    return {name: np.stack(values) for name, values in rows.items()}


if __name__ == "__main__":
    import os

    os.environ.setdefault("GAITSPAN_ASSETS", str(Path(__file__).resolve().parents[2] / "shared"))
    data = growth_rollout()
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **data)
    print(f"{GOLDEN}: {len(data)} arrays, terms: {', '.join(sorted(data))}")
