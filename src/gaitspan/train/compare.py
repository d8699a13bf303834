"""`gaitspan compare`: train every method in turn at one budget (resumably), evaluate each, write the results.

Per method, DIR/<method>/ holds its run (checkpoints, TensorBoard logs, config.json, policy.pt) and
compare_budget.json, written when its training finished. A method whose policy.pt and budget mark cover the
asked budget is skipped; any other resumes from its last checkpoint (`--resume` of its run), so an interrupted
comparison continues where it stopped and a larger budget trains on. The seed is evaluated only.
"""

from __future__ import annotations

import dataclasses
import json
import shlex
import sys
import time
from pathlib import Path

from gaitspan.config.compare import BASELINES, GROW_FLAGS, MULTI_EXPERT_BANDS, SAME_RUN, Compare
from gaitspan.config.grow import Grow
from gaitspan.config.rewards import AnchorConfig
from gaitspan.errors import GaitSpanError
from gaitspan.run_folder import FolderLockedError, folder_lock
from gaitspan.safe_io import load_plain
from gaitspan.train.baselines import (
    INTERRUPTED,
    budget_reached,
    budget_spent,
    mark_budget,
    train_finetune,
    train_multi_experts,
    train_scratch,
    train_scratch_residual,
)


class CompareError(GaitSpanError, ValueError):
    """Options no comparison can run with."""


def check_compare(cfg: Compare) -> None:
    if cfg.budget_seconds is None and cfg.steps is None:
        raise CompareError("no budget: give --budget-seconds or --steps (or both)")
    if cfg.budget_seconds is not None and not cfg.budget_seconds > 0:
        raise CompareError(f"--budget-seconds must be positive, got {cfg.budget_seconds:g}")
    if not cfg.methods:
        raise CompareError("--methods needs at least one method")
    if cfg.eval_envs < 1:
        raise CompareError(f"--eval-envs must be positive, got {cfg.eval_envs}")
    if not cfg.eval_seconds > cfg.eval_warmup:
        raise CompareError(f"--eval-seconds {cfg.eval_seconds:g} leaves nothing to measure after the "
                           f"{cfg.eval_warmup:g} s --eval-warmup")


def run_dir(cfg: Compare, method: str) -> Path:
    """The folder a method trains into (a method with another's flags shares that one's, if it runs too)."""
    same = SAME_RUN.get(method)
    return Path(cfg.out) / (same if same in cfg.methods else method)


def grow_config(cfg: Compare, method: str, out: Path) -> Grow:
    """The `gaitspan grow` config of an ablation (the baselines take gaitspan's: same preset, envs, budget)."""
    flags = dict(GROW_FLAGS.get(method, {}))
    anchor = dataclasses.replace(AnchorConfig(), **flags.pop("anchor", {}))
    # One learner for every method, the preset's (cpu: PPO, the fastest CPU path; paper: FastSAC), or --algo.
    return Grow(robot=cfg.robot, seed=cfg.seed, preset=cfg.preset, algo=cfg.algo, seconds=cfg.budget_seconds,
                steps=cfg.steps,
                envs=cfg.envs, threads=cfg.threads, torch_threads=cfg.torch_threads,
                actor_warmup_updates=cfg.actor_warmup_updates, anchor=anchor, summary=False, resume=True, out=out,
                progress=cfg.progress,
                **flags)


def seed_policy_path(robot: str) -> Path:
    from gaitspan.train.grow import released_seed

    return released_seed(robot)


def train_method(cfg: Compare, method: str) -> dict:
    """Train one method unless its budget is spent; {'policy', 'status'}."""
    if method == "seed":
        return {"policy": seed_policy_path(cfg.robot), "status": "frozen seed (evaluated only)"}
    out = run_dir(cfg, method)
    policy = out / "policy.pt"
    if out.name != method and budget_spent(out, cfg.steps, cfg.budget_seconds):
        return {"policy": policy, "status": f"{out.name}'s run (the same flags)"}
    if budget_spent(out, cfg.steps, cfg.budget_seconds):
        return {"policy": policy, "status": "skipped (budget spent)"}
    try:
        with folder_lock(out):  # a second compare process trains other methods meanwhile
            return _train_locked(cfg, method, out, policy)
    except FolderLockedError:
        return {"policy": None, "status": "skipped (another process is training it)"}


def _train_locked(cfg: Compare, method: str, out: Path, policy: Path) -> dict:
    grow = grow_config(cfg, method if method in GROW_FLAGS else "gaitspan", out)
    start = time.perf_counter()
    if method in GROW_FLAGS:
        code = grow.run()
    elif method == "amp":
        from gaitspan.train.amp import AMPConfig, train_amp

        amp = AMPConfig(style_weight=cfg.amp_style_weight, reference_seconds=cfg.amp_reference_seconds,
                        reference_envs=cfg.amp_reference_envs)
        code = train_amp(grow.resolved(), amp)
    elif method == "multi_experts":
        code = train_multi_experts(grow.resolved(), MULTI_EXPERT_BANDS, cfg.energy_weight)
    else:
        trainers = {"scratch": train_scratch, "scratch_residual": train_scratch_residual, "finetune": train_finetune}
        code = trainers[method](grow.resolved())
    if code == INTERRUPTED or (code == 0 and method != "multi_experts" and policy.is_file()
                               and not budget_reached(_train_entry(policy), cfg.steps, cfg.budget_seconds)):
        return {"policy": None, "status": "interrupted"}  # its run stopped before the budget: resume later
    if code != 0 or not policy.is_file():
        return {"policy": policy if policy.is_file() else None, "status": f"failed (exit code {code})"}
    mark_budget(out, cfg.steps, cfg.budget_seconds)
    return {"policy": policy, "status": f"trained ({time.perf_counter() - start:.0f} s this call)"}


def _train_entry(policy: Path | None) -> dict:
    if policy is None or Path(policy).suffix != ".pt":
        return {}
    try:
        payload = load_plain(policy, what="policy")
    except GaitSpanError:
        return {}
    return dict(payload.get("train") or {}) if isinstance(payload, dict) else {}


def run_compare(cfg: Compare) -> int:
    """Train, evaluate and report every method; exit code 1 if any method failed (the others still report)."""
    from gaitspan.eval.compare import evaluate_method, write_compare_report, write_summary

    check_compare(cfg)
    methods = list(dict.fromkeys(cfg.methods))
    unknown = [m for m in methods if m not in GROW_FLAGS and m not in BASELINES]
    if unknown:
        raise CompareError(f"unknown methods {unknown}")
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "gaitspan " + shlex.join(sys.argv[1:])
    runs: dict[str, dict] = {}
    results: dict[str, dict] = {}
    for i, method in enumerate(methods):
        print(f"\n=== [{i + 1}/{len(methods)}] {method} ===")
        runs[method] = run = train_method(cfg, method)
        print(f"[compare] {method}: {run['status']}")
        if run["status"] == "interrupted":
            break  # Ctrl-C stopped its training: stop here, a later call resumes it
        if run["policy"] is None:
            continue
        cache_dir = out / "seed" if method == "seed" else run_dir(cfg, method)
        results[method], cached = evaluate_method(cfg, run["policy"], cache_dir)
        print(f"[compare] {method}: {'eval reused' if cached else 'evaluated'}")
        run["train"] = _train_entry(run["policy"])
        write_summary(out, results)  # partial results readable while later methods train
    page = write_compare_report(cfg, runs, results, command)
    records = {m: {**r, "policy": None if r["policy"] is None else str(r["policy"])} for m, r in runs.items()}
    record = {"command": command, "config": dataclasses.asdict(cfg), "methods": records}
    (out / "compare.json").write_text(json.dumps(record, indent=2, default=str))
    print(f"\nwrote {out / 'summary.csv'}, {out / 'figures'} and {page}")
    if any(r["status"] == "interrupted" for r in runs.values()):
        print("[compare] interrupted: run the same command again to continue")
        return INTERRUPTED
    failed = [m for m, r in runs.items() if r["policy"] is None or r["status"].startswith("failed")]
    if failed:
        print(f"[compare] failed: {', '.join(failed)}")
    return 1 if failed else 0
