"""The training runs of `gaitspan compare`: every method in turn at one budget, resumably (the whole command,
training then evaluation and results, is `gaitspan.eval.comparison.run_compare`).

Per method, DIR/<method>/ holds its run (checkpoints, TensorBoard logs, config.json, policy.pt) and
compare_budget.json, written when its training finished. A method whose policy.pt and budget mark cover the
asked budget is skipped; any other resumes from its last checkpoint (`--resume` of its run), so an interrupted
comparison continues where it stopped and a larger budget trains on. The seed is evaluated only.

With ``--repeats N`` every method trains N times, with RNG seeds --seed + k (k = 0..N-1): repeat 0 in
DIR/<method>/ (the folder of a one-repeat comparison, so an existing comparison is its repeat 0), repeat k >= 1
in DIR/<method>_r<k>/, each its own run with its own budget mark, lock and eval cache. The seed trains nothing
and meets the same eval in every repeat: it is evaluated once. The runs go repeat by repeat (every method's
repeat 0 first), so a comparison stopped part-way has its first repeats complete.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from gaitspan.config.compare import GROW_FLAGS, MULTI_EXPERT_BANDS, SAME_RUN, SEEDLESS, Compare
from gaitspan.config.grow import PRESETS, Grow, replaced
from gaitspan.errors import GaitSpanError
from gaitspan.run_folder import FolderLockedError, folder_lock
from gaitspan.safe_io import load_plain
from gaitspan.sim.backends import require_backend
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
from gaitspan.train.grow import SnapshotProbe, grow_command


class CompareError(GaitSpanError, ValueError):
    """Options no comparison can run with."""


def check_compare(cfg: Compare) -> None:
    """Raise CompareError (one line) for options no comparison can run with; BackendUnavailableError for a missing
    backend."""
    if cfg.seconds is None and cfg.steps is None:
        raise CompareError("no budget: give --seconds or --steps (or both)")
    if cfg.seconds is not None and not cfg.seconds > 0:
        raise CompareError(f"--seconds must be positive, got {cfg.seconds:g}")
    if not cfg.methods:
        raise CompareError("--methods needs at least one method")
    if cfg.repeats < 1:
        raise CompareError(f"--repeats must be 1 or more, got {cfg.repeats}")
    if cfg.eval_envs < 1:
        raise CompareError(f"--eval-envs must be positive, got {cfg.eval_envs}")
    if not cfg.eval_seconds > cfg.eval_warmup:
        raise CompareError(f"--eval-seconds {cfg.eval_seconds:g} leaves nothing to measure after the "
                           f"{cfg.eval_warmup:g} s --eval-warmup")
    if cfg.seed_policy is not None:
        path = Path(cfg.seed_policy)
        if not path.is_file():
            raise CompareError(f"--seed-policy: file not found: {path}")
        if path.suffix not in (".onnx", ".pt"):
            raise CompareError(f"--seed-policy {path}: a seed is an .onnx file or a project seed .pt")
    require_backend(cfg.backend)


def repeat_seed(cfg: Compare, repeat: int) -> int:
    """The RNG seed of a method's repeat ``repeat`` (0-based): --seed + repeat."""
    return cfg.seed + repeat


def run_name(cfg: Compare, method: str, repeat: int = 0) -> str:
    """The run folder's name: the method's (or that of the method it shares a run with, if that one runs too),
    with _r<k> for repeat k >= 1."""
    same = SAME_RUN.get(method)
    base = same if same in cfg.methods else method
    return base if repeat == 0 else f"{base}_r{repeat}"


def run_dir(cfg: Compare, method: str, repeat: int = 0) -> Path:
    """The folder a method's repeat trains into: DIR/<method>/ (repeat 0), DIR/<method>_r<k>/ (repeat k)."""
    return Path(cfg.out) / run_name(cfg, method, repeat)


def schedule(cfg: Compare) -> list[tuple[str, int]]:
    """(method, repeat) in the order they run: every method's repeat 0, then every method's repeat 1, ...;
    the seed only in repeat 0 (it trains nothing, and every repeat meets the same eval)."""
    methods = list(dict.fromkeys(cfg.methods))
    return [(m, k) for k in range(cfg.repeats) for m in methods if k == 0 or m != "seed"]


def grow_config(cfg: Compare, method: str, out: Path, repeat: int = 0) -> Grow:
    """The `gaitspan grow` config of an ablation (the baselines take gaitspan's): the preset with the comparison's
    robot, seed policy, budget, envs, terrain and physics, the repeat's RNG seed, then the method's changes
    (`GROW_FLAGS`)."""
    base = PRESETS[cfg.preset]
    env = dataclasses.replace(base.env, robot=cfg.robot, backend=cfg.backend, device=cfg.device, threads=cfg.threads,
                              terrain=cfg.terrain, envs=base.env.envs if cfg.envs is None else cfg.envs)
    fastsac = base.fastsac if cfg.actor_warmup_updates is None else dataclasses.replace(
        base.fastsac, actor_warmup_updates=cfg.actor_warmup_updates)
    # One learner for every method, the preset's (cpu: PPO, the fastest CPU path; paper: FastSAC), or --algo.
    grow = dataclasses.replace(base, seed_policy=cfg.seed_policy, seed=repeat_seed(cfg, repeat),
                               algo=cfg.algo or base.algo, seconds=cfg.seconds, steps=cfg.steps, env=env,
                               fastsac=fastsac, torch_threads=cfg.torch_threads, summary=False, resume=True, out=out,
                               progress=cfg.progress)
    return replaced(grow, GROW_FLAGS.get(method, {}))


def training_config(cfg: Compare, method: str, repeat: int = 0) -> Grow:
    """The config a (non-seed) method's repeat trains with: `grow_config` of the ablation, or gaitspan's for a
    baseline (whose trainer gets it resolved), in its run folder."""
    return grow_config(cfg, method if method in GROW_FLAGS else "gaitspan", run_dir(cfg, method, repeat), repeat)


def seed_policy_path(cfg: Compare) -> Path:
    """--seed-policy, else the robot's released seed (NoSeedError, one line, for a robot without one)."""
    from gaitspan.train.grow import released_seed

    return Path(cfg.seed_policy) if cfg.seed_policy is not None else released_seed(cfg.robot)


def check_seed(cfg: Compare) -> Path | None:
    """The comparison's seed file, checked to drive cfg.robot's joints, before anything trains; None when no
    method asked for uses a seed (SEEDLESS)."""
    if all(m in SEEDLESS for m in cfg.methods):
        return None
    path = seed_policy_path(cfg)
    from gaitspan.policies.seed import JointMismatchError, SeedPolicy
    from gaitspan.robots import get_robot

    seed = SeedPolicy.from_onnx(path) if path.suffix == ".onnx" else SeedPolicy.from_checkpoint(path)
    spec = get_robot(cfg.robot)
    try:
        seed.check_robot(spec.joint_names, spec.name)
    except JointMismatchError as err:
        raise CompareError(f"--seed-policy {path} does not fit --robot {cfg.robot}: {err}") from None
    return path


def train_method(cfg: Compare, method: str, repeat: int = 0, probe: SnapshotProbe | None = None) -> dict:
    """Train one method's repeat unless its budget is spent; {'policy', 'status'}. ``probe``: a growth run's
    snapshot probe (`train.grow.run_grow`; the baselines take none)."""
    if method == "seed":
        return {"policy": seed_policy_path(cfg), "status": "frozen seed (evaluated only)"}
    out = run_dir(cfg, method, repeat)
    policy = out / "policy.pt"
    if run_name(cfg, method) != method and budget_spent(out, cfg.steps, cfg.seconds):
        return {"policy": policy, "status": f"{out.name}'s run (the same flags)"}
    if budget_spent(out, cfg.steps, cfg.seconds):
        return {"policy": policy, "status": "skipped (budget spent)"}
    try:
        with folder_lock(out):  # a second compare process trains other methods (or repeats) meanwhile
            return _train_locked(cfg, method, repeat, policy, probe)
    except FolderLockedError:
        return {"policy": None, "status": "skipped (another process is training it)"}


def _train_locked(cfg: Compare, method: str, repeat: int, policy: Path, probe: SnapshotProbe | None) -> dict:
    grow = training_config(cfg, method, repeat)
    out = grow.out
    start = time.perf_counter()
    if method in GROW_FLAGS:
        code = grow_command(grow, probe)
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
                               and not budget_reached(train_entry(policy), cfg.steps, cfg.seconds)):
        return {"policy": None, "status": "interrupted"}  # its run stopped before the budget: resume later
    if code != 0 or not policy.is_file():
        return {"policy": policy if policy.is_file() else None, "status": f"failed (exit code {code})"}
    mark_budget(out, cfg.steps, cfg.seconds)
    return {"policy": policy, "status": f"trained ({time.perf_counter() - start:.0f} s this call)"}


def train_entry(policy: Path | None) -> dict:
    """The ``train`` entry of a policy file (global step, env steps, wall-clock, algo); {} for an ONNX file, a
    missing or unreadable one, or one without it."""
    if policy is None or Path(policy).suffix != ".pt":
        return {}
    try:
        payload = load_plain(policy, what="policy")
    except GaitSpanError:
        return {}
    return dict(payload.get("train") or {}) if isinstance(payload, dict) else {}
