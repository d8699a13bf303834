"""Every command line a run was started with resolves to the configs it resolved to when it was recorded: the env,
reward, anchor, actor, learner and run configs of `gaitspan grow` command lines (those of the run folders and the
zoo, the presets, each flag a user or a comparison passes) and of every `gaitspan compare` method, as plain dicts
in tests/data/resolved_configs.json.gz (gzipped JSON: 16 kB instead of 0.9 MB), recorded before the nested-config
redesign (issue #23 item 4).

Re-record only for an intended change of what a command trains: `python -m tests.train.test_resolved_configs`
(then say why in the commit message).
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import shlex
from pathlib import Path

import pytest

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "resolved_configs.json.gz"

# The run folders' and the zoo's commands (config.json "command"), replayed by --resume, then one line per flag.
RUN_COMMANDS = [
    "--robot g1_29dof --preset cpu --seconds 14400 --threads 1 --torch-threads 1 --snapshot-minutes 10 --seed 2 "
    "--no-progress --out runs/g1_r05_s2",
    "--robot g1_29dof --preset cpu --seconds 14400 --threads 1 --torch-threads 1 --snapshot-minutes 10 --seed 1 "
    "--no-progress --resume --out runs/g1_r05_s1",
    "--robot g1_29dof --preset cpu --seconds 14400 --threads 1 --torch-threads 1 --snapshot-minutes 10 --seed 0 "
    "--out runs/g1_base_s0 --no-summary",
    "--robot g1_29dof --preset cpu --seconds 3600 --threads 1 --torch-threads 1 --snapshot-minutes 10 --seed 0 "
    "--envs 128 --out runs/g1_b3600_e128_s0 --no-summary",
    "--robot g1_29dof --preset cpu --seconds 3600 --threads 1 --torch-threads 1 --snapshot-minutes 10 --seed 0 "
    "--ppo-symmetry augment --out runs/g1_b3600_sym_s0 --no-summary",
    "--robot g1_29dof --preset cpu --seconds 14400 --threads 1 --torch-threads 1 --snapshot-minutes 10 "
    "--out runs/g1_ppo_relsig_fpwalk",
]
FLAG_COMMANDS = [
    "",
    "--preset paper",
    "--preset paper --robot t1_29dof",
    "--preset paper --robot k1_22dof --seed-policy zoo/k1/seed.onnx",
    "--preset paper --algo ppo --backend cpu --terrain flat --seconds 60 --envs 8",
    "--preset paper --backend warp --device cuda:1",
    "--algo fastsac",
    "--algo fastsac --actor-lr 5e-05 --critic-lr 0.0001 --alpha-lr 0.0002 --batch-size 512 --updates-per-step 4 "
    "--actor-warmup-updates 10",
    "--preset paper --batch-size 4096 --updates-per-step 2 --actor-warmup-updates 100",
    "--ablation gaitwave_only",
    "--ablation hslip_only",
    "--ablation hslip_only --variant global",
    "--variant vanilla",
    "--variant hardcoded_phase_scaling --max-speed 3.0",
    "--variant single_scale_16",
    "--variant global",
    "--variant hard_partition",
    "--composition normalised",
    "--retrieval softmax --resolution-weights constant",
    "--hslip-levels global",
    "--hslip-levels upper lower",
    "--anchor.seed-anchor 0",
    "--anchor.lambda-sa 0 --anchor.coefficient 0",
    "--anchor.disabled sa_temporal",
    "--task-disabled feet_orientation alive --hslip-disabled touchdown",
    "--max-speed 3.0",
    "--max-speed 0.3",
    "--ppo-symmetry both",
    "--ppo-symmetry loss",
    "--ppo-noise absolute --ppo-noise-log-std -1.0 --ppo-desired-kl 0.02",
    "--residual-range 0.3 --residual-range-run 2.0 --residual-log-std-init -3.0",
    "--preset paper --residual-range 0.5",
    "--tracking-sigma-speed-ref 0 --feet-phase always",
    "--hslip-comp-share 0.5",
    "--no-hslip-stance-after-flight",
    "--preset paper --tracking-sigma-speed-ref 1.0 --feet-phase walking",
    "--terrain mixed --no-randomization --envs 64 --threads 2 --seed 7",
    "--steps 100",
    "--steps 100 --seconds 50",
    "--seed-policy runs/g1/policy.pt --max-speed 3.0 --overwrite",
    "--no-summary --no-snapshot-probe --checkpoint-minutes 2 --snapshot-minutes 0 --torch-threads 3",
]
GROW_COMMANDS = RUN_COMMANDS + FLAG_COMMANDS
# `gaitspan compare` options whose methods are recorded (every method but the seed, which trains nothing).
COMPARE_COMMANDS = [
    "--steps 240",
    "--steps 240 --seed 3 --envs 64 --threads 1 --torch-threads 1 --actor-warmup-updates 5",
    "--preset paper --seconds 600 --terrain mixed",
    "--preset paper --algo ppo --steps 24 --seed-policy zoo/seed.onnx --device cpu",
]


def plain(value):
    """A config (dataclasses, tuples, paths) as JSON data, as the golden file holds it."""
    return json.loads(json.dumps(value, default=str))


def parse_grow(line: str):
    """The Grow config `gaitspan grow LINE` parses to."""
    from gaitspan import cli

    return cli.parse(["grow", *shlex.split(line)])


def grow_configs(cfg) -> dict:
    """What a run of ``cfg`` (as parsed) trains with: its run, env, reward, anchor, actor and learner configs, and
    the notes it prints first."""
    from gaitspan.commands.grow import settled_backend
    from gaitspan.train.grow import rank_env_config, runner_class

    cfg, backend_note = settled_backend(cfg)  # as `gaitspan grow` runs it (gaitspan.commands.grow.grow)
    notes = ([backend_note] if backend_note is not None else []) + cfg.preset_notes()
    cfg = cfg.resolved()
    agent_cfg, runner_cls = cfg.learner, runner_class(cfg.algo)
    actor_cfg = cfg.actor_config()
    env_cfg = rank_env_config(cfg, actor_cfg.wave_scales)
    run = dict(steps=cfg.steps, seconds=cfg.seconds, seed=cfg.seed, resume=cfg.resume,
               checkpoint_minutes=cfg.checkpoint_minutes, progress=cfg.progress, overwrite=cfg.overwrite,
               snapshot_minutes=cfg.snapshot_minutes, snapshot_probe=cfg.snapshot_probe, summary=cfg.summary,
               out=cfg.out, torch_threads=cfg.torch_threads, seed_policy=cfg.seed_policy, robot=cfg.env.robot,
               max_speed=cfg.env.max_speed, threads=cfg.env.threads, preset=cfg.preset)
    return plain({"run": run, "notes": notes, "env": dataclasses.asdict(env_cfg),
                  "rewards": dataclasses.asdict(env_cfg.rewards), "anchor": dataclasses.asdict(cfg.anchor),
                  "actor": actor_cfg.to_dict(), "learner": {"runner": runner_cls.__name__,
                                                            **dataclasses.asdict(agent_cfg)}})


_LAYOUTS: dict[str, object] = {}


def seed_layout_env(cfg):
    """A one-env growth env of cfg's robot without the wave_phase block (baselines read its layout and sizes)."""
    from gaitspan.config.grow import replaced
    from gaitspan.train.baselines import growth_env

    robot = cfg.env.robot
    if robot not in _LAYOUTS:
        _LAYOUTS[robot] = growth_env(replaced(cfg, {"env": {"envs": 1, "threads": 1}}))
    return _LAYOUTS[robot]


def baseline_configs(method: str, cfg) -> dict:
    """What a compare baseline trains with, given its resolved Grow config: env configs, learner and the
    architecture settings it takes from GaitSpan's."""
    from gaitspan.config.compare import MULTI_EXPERT_BANDS
    from gaitspan.config.env import CommandConfig
    from gaitspan.config.rewards import TaskRewardConfig
    from gaitspan.train import baselines
    from gaitspan.train.amp import AMPConfig
    from gaitspan.train.grow import rank_env_config, runner_class

    agent_cfg, runner_cls = cfg.learner, runner_class(cfg.algo)
    out = {"learner": {"runner": runner_cls.__name__, **dataclasses.asdict(agent_cfg)},
           "run": dict(steps=cfg.steps, seconds=cfg.seconds, seed=cfg.seed, resume=cfg.resume, out=cfg.out,
                       torch_threads=cfg.torch_threads, seed_policy=cfg.seed_policy)}
    if method in ("scratch", "scratch_residual", "finetune"):
        out["env"] = dataclasses.asdict(rank_env_config(cfg))
    if method == "scratch_residual":
        env = seed_layout_env(cfg)
        out["arch"] = dataclasses.asdict(baselines.scratch_residual_config(cfg, env, agent_cfg.actor_hidden_dims))
    if method == "finetune":
        env = seed_layout_env(cfg)
        bound = baselines.noise_bound(cfg, env)
        out["noise_bound"] = None if bound is None else dataclasses.asdict(bound)
        out["log_std"] = (baselines.DEFAULT_LOG_STD_INIT if cfg.actor.residual_log_std_init is None
                          else cfg.actor.residual_log_std_init)
    if method == "multi_experts":
        share = len(MULTI_EXPERT_BANDS)
        steps = None if cfg.steps is None else max(cfg.steps // share, 1)
        seconds = None if cfg.seconds is None else cfg.seconds / share
        out["experts"] = []
        for k, band in enumerate(MULTI_EXPERT_BANDS):
            expert = dataclasses.replace(cfg, out=cfg.out / f"expert_{k}", steps=steps, seconds=seconds)
            out["experts"].append({"out": expert.out, "steps": steps, "seconds": seconds,
                                   "env": dataclasses.asdict(baselines.band_env_config(expert, band))})
    if method == "amp":  # as train.amp.reference_pairs and train_amp build their envs
        amp = AMPConfig()
        reference = dataclasses.replace(rank_env_config(cfg), num_envs=amp.reference_envs, seed=cfg.seed + 1,
                                        commands=CommandConfig.growth(amp.reference_max_speed),
                                        rewards=TaskRewardConfig.walking())
        task = rank_env_config(cfg)
        task = dataclasses.replace(task, rewards=dataclasses.replace(task.rewards, hslip=None))
        out["reference_env"], out["env"] = dataclasses.asdict(reference), dataclasses.asdict(task)
    return plain(out)


def compare_configs(line: str) -> dict:
    """'method/rK' -> what repeat K of the method trains with, for `gaitspan compare LINE --methods <every method but
    the seed>` (repeat 1 too for the first line)."""
    from gaitspan import cli
    from gaitspan.config.compare import GROW_FLAGS, METHOD_NAMES
    from gaitspan.train.comparison_runs import training_config

    methods = [m for m in METHOD_NAMES if m != "seed"]
    cfg = cli.parse(["compare", *shlex.split(line), "--methods", *methods, "--out", "runs/cmp"])
    out = {}
    for method in methods:
        for repeat in (0, 1) if line == COMPARE_COMMANDS[0] else (0,):
            grow = training_config(cfg, method, repeat)
            key = f"{method}/r{repeat}"
            out[key] = grow_configs(grow) if method in GROW_FLAGS else baseline_configs(method, grow.resolved())
    return out


@pytest.fixture(autouse=True)
def no_gpu_here(monkeypatch):
    """--preset paper's backend auto resolves as on a machine without CUDA, wherever the test runs."""
    from gaitspan.sim import backends

    monkeypatch.setattr(backends, "auto_backend", lambda: ("cpu", "torch sees no CUDA GPU"))


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(gzip.decompress(GOLDEN.read_bytes()))


def test_golden_file_covers_every_command(golden):
    assert sorted(golden["grow"]) == sorted(GROW_COMMANDS)
    assert sorted(golden["compare"]) == sorted(COMPARE_COMMANDS)


@pytest.mark.parametrize("line", GROW_COMMANDS)
def test_grow_command_resolves_as_recorded(line, golden):
    assert grow_configs(parse_grow(line)) == golden["grow"][line]


@pytest.mark.usefixtures("assets")
@pytest.mark.parametrize("line", COMPARE_COMMANDS)
def test_compare_methods_resolve_as_recorded(line, golden):
    configs = compare_configs(line)
    assert sorted(configs) == sorted(golden["compare"][line])
    for method, recorded in golden["compare"][line].items():
        assert configs[method] == recorded, method


def test_recording_tells_the_commands_apart(golden):
    # Each flag line resolves to something of its own (a flag that did nothing would record nothing to compare).
    groups: dict[str, list[str]] = {}
    for line, configs in golden["grow"].items():
        groups.setdefault(json.dumps({k: v for k, v in configs.items() if k != "notes"}, sort_keys=True), []).append(line)
    # The one group alike: hslip_only is the vanilla architecture with H-SLIP, whatever --variant says, and
    # --variant vanilla keeps H-SLIP (compare's vanilla adds --ablation gaitwave_only: config.compare.GROW_FLAGS).
    assert [sorted(g) for g in groups.values() if len(g) > 1] == [
        ["--ablation hslip_only", "--ablation hslip_only --variant global", "--variant vanilla"]]
    assert golden["grow"]["--preset paper"]["learner"]["runner"] == "OffPolicyRunner"
    assert golden["grow"][""]["env"]["num_envs"] == 256 and golden["grow"]["--preset paper"]["env"]["num_envs"] == 4096


def record() -> None:
    """Write GOLDEN from this code (backend auto resolved as without CUDA)."""
    from gaitspan.sim import backends

    backends.auto_backend = lambda: ("cpu", "torch sees no CUDA GPU")
    data = {"grow": {line: grow_configs(parse_grow(line)) for line in GROW_COMMANDS},
            "compare": {line: compare_configs(line) for line in COMPARE_COMMANDS}}
    GOLDEN.write_bytes(gzip.compress((json.dumps(data, indent=1, sort_keys=True) + "\n").encode(), mtime=0))
    print(f"{GOLDEN}: {len(data['grow'])} grow lines, {len(data['compare'])} compare lines")


if __name__ == "__main__":
    import os

    os.environ.setdefault("GAITSPAN_ASSETS", str(Path(__file__).resolve().parents[3] / "shared"))
    record()
