"""Learning speed: time-to-target of training runs, from the policy snapshots they write (issue 11).

    python benchmarks/learning_speed.py runs/grow_a runs/grow_b --label fastsac ppo --out out/learning_speed
    python benchmarks/learning_speed.py runs/grow_a --out out/learning_speed --watch   # beside a training run

Every snapshot (``RUN_DIR/snapshots/step_*.pt``, see gaitspan.train.snapshots) is run through the project's
speed sweep (gaitspan.eval.sweep) on one fixed eval set: randomisation on, a fixed eval seed, commanded forward
speeds 0.5 / 1.0 / 1.5 / 2.0 m/s, the same for every snapshot of every run. Results are cached per run in
``RUN_DIR/learning_speed.json``, so a rerun evaluates only new snapshots. ``--out DIR`` gets
``learning_speed.png`` (against wall-clock hours), ``learning_speed_steps.png`` (against env steps) and
``learning_speed.json`` (all series + time-to-target per run).

Target (issue 11, at 2.0 m/s): tracking error <= 0.3 m/s, mean flight time >= 0.05 s, falls <= 5 %.
``time_to_target_with_walking`` adds the walking check at 0.5 m/s: tracking within 0.05 of the seed's, flight
<= 0.02 s. The run's frozen seed (embedded in every snapshot) is evaluated once, drawn as a dotted baseline.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import torch

from gaitspan.train.snapshots import list_snapshots, read_snapshot

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling script, also when loaded by path
from gait_table import gait_table  # noqa: E402

CACHE_NAME = "learning_speed.json"
CACHE_FORMAT = "gaitspan-learning-speed-v1"


@dataclass
class EvalSet:
    """The fixed eval set; every field except ``threads`` changes the results (and so the cache key)."""

    speeds: tuple[float, ...] = (0.5, 1.0, 1.5, 2.0)
    envs: int = 8  # envs per speed
    seconds: float = 10.0
    warmup_s: float = 5.0  # metrics skip the first warmup_s (falls count from t = 0)
    seed: int = 0  # env seed: the same randomised robots, pushes and initial states for every snapshot
    threads: int = 1  # physics threads

    def key(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(self).items()
                if k != "threads"}


@dataclass
class Targets:
    speed: float = 2.0
    max_tracking: float = 0.3  # m/s at `speed`
    min_flight: float = 0.05  # s at `speed`
    max_falls: float = 0.05  # at `speed`
    walk_speed: float = 0.5
    walk_max_flight: float = 0.02  # s at `walk_speed`
    walk_tracking_margin: float = 0.05  # m/s above the seed's tracking error at `walk_speed`


# ------------------------------------------------------------------------------------------ evaluation
def _json_safe(value):
    """JSON has no NaN (a metric undefined when every env fell is null); numpy scalars become floats."""
    if isinstance(value, dict):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def evaluate_policy_file(path: Path, robot: str, eval_set: EvalSet) -> dict[str, dict]:
    """{speed ('2' for 2.0): sweep metrics} of one policy file. A fresh env per call: the eval seed then gives
    the same randomised robots and pushes to every policy."""
    from gaitspan.eval.sweep import SweepConfig, run_sweep, sweep_env
    from gaitspan.policies.loading import load_policy

    cfg = SweepConfig(robot=robot, speeds=tuple(eval_set.speeds), envs_per_speed=eval_set.envs,
                      seconds=eval_set.seconds, warmup_s=eval_set.warmup_s, randomization=True,
                      nthread=eval_set.threads, seed=eval_set.seed)
    env = sweep_env(cfg)
    policy = load_policy(path, env)
    metrics = run_sweep(policy, cfg, env=env, progress=False)["metrics"]
    return _json_safe({f"{s:g}": m for s, m in metrics.items()})


def evaluate_seed(payload: dict, eval_set: EvalSet) -> dict[str, Any]:
    """The frozen seed embedded in a grown-policy payload ('seed_onnx' bytes or a 'seed_checkpoint' dict)."""
    with tempfile.TemporaryDirectory() as tmp:
        if payload.get("seed_onnx") is not None:
            source = str(payload.get("seed_source", "seed.onnx"))
            path = Path(tmp) / "seed.onnx"
            path.write_bytes(payload["seed_onnx"])
        elif payload.get("seed_checkpoint") is not None:
            source = str(payload["seed_checkpoint"].get("metadata", {}).get("source", "seed checkpoint"))
            path = Path(tmp) / "seed.pt"
            torch.save(payload["seed_checkpoint"], path)
        else:
            raise ValueError("the snapshot embeds no seed ('seed_onnx' or 'seed_checkpoint')")
        return {"source": source, "metrics": evaluate_policy_file(path, payload["robot"], eval_set)}


def _load_cache(run_dir: Path, eval_set: EvalSet, reevaluate: bool) -> dict[str, Any]:
    fresh = {"format": CACHE_FORMAT, "eval": eval_set.key(), "robot": None, "seed_baseline": None, "series": []}
    path = run_dir / CACHE_NAME
    if reevaluate or not path.is_file():
        return fresh
    cache = json.loads(path.read_text())
    if cache.get("eval") != eval_set.key():
        raise SystemExit(f"{path} was evaluated on another eval set ({cache.get('eval')}); use the same "
                         f"--envs/--seconds/--warmup/--eval-seed, or --reevaluate to discard it")
    return cache


def _write_json(path: Path, data: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")  # atomic: a --watch reader never sees half a file
    tmp.write_text(json.dumps(_json_safe(data), indent=1, allow_nan=False))
    tmp.replace(path)


def update_run(run_dir: Path, eval_set: EvalSet, seed_baseline: bool = True, reevaluate: bool = False,
               log: Callable[[str], None] = print) -> dict[str, Any]:
    """Evaluate the run's snapshots that its cache lacks (and its seed once); returns the updated cache."""
    cache = _load_cache(run_dir, eval_set, reevaluate)
    done = {entry["snapshot"] for entry in cache["series"]}
    for path in list_snapshots(run_dir):
        need_seed = seed_baseline and cache["seed_baseline"] is None
        if path.name in done and not need_seed:
            continue
        try:  # a snapshot that cannot be read or run is reported and retried on the next pass
            payload = read_snapshot(path)
            cache["robot"] = payload["robot"]
            if need_seed:
                start = time.perf_counter()
                cache["seed_baseline"] = evaluate_seed(payload, eval_set)
                _write_json(run_dir / CACHE_NAME, cache)
                log(f"  {run_dir.name} seed {cache['seed_baseline']['source']}: "
                    f"{_summary(cache['seed_baseline']['metrics'])} ({time.perf_counter() - start:.1f} s)")
            if path.name in done:
                continue
            start = time.perf_counter()
            metrics = evaluate_policy_file(path, payload["robot"], eval_set)
        except Exception as err:
            log(f"  skipping {path}: {type(err).__name__}: {err}")
            continue
        entry = {"snapshot": path.name, **payload["train"], "eval_s": round(time.perf_counter() - start, 2),
                 "metrics": metrics}
        cache["series"].append(entry)
        cache["series"].sort(key=lambda e: e["global_step"])
        _write_json(run_dir / CACHE_NAME, cache)  # after every snapshot: an interrupted pass loses nothing
        log(f"  {run_dir.name} step {entry['global_step']} ({entry['wall_clock_s'] / 3600:.2f} h, "
            f"{entry['env_steps']:,} env steps): {_summary(metrics)} ({entry['eval_s']:.1f} s)")
    return cache


def _summary(metrics: dict[str, dict]) -> str:
    parts = [f"track@{s}={_fmt(m['tracking_error'])}" for s, m in metrics.items()]
    top = metrics[max(metrics, key=float)]
    return " ".join(parts) + f" flight@2={_fmt(top['mean_flight_time'])} falls@2={_fmt(top['fall_rate'])}"


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3f}"


# ------------------------------------------------------------------------------------------ time to target
def _metric(entry_metrics: dict, speed: float, name: str) -> float:
    value = entry_metrics.get(f"{speed:g}", {}).get(name)
    return math.nan if value is None else float(value)


def meets_target(metrics: dict, targets: Targets, seed_metrics: dict | None = None) -> bool:
    """The 2.0 m/s target; with ``seed_metrics`` also the walking check at 0.5 m/s. NaN (all fell) fails."""
    s = targets.speed
    ok = (_metric(metrics, s, "tracking_error") <= targets.max_tracking
          and _metric(metrics, s, "mean_flight_time") >= targets.min_flight
          and _metric(metrics, s, "fall_rate") <= targets.max_falls)
    if ok and seed_metrics is not None:
        w = targets.walk_speed
        seed_tracking = _metric(seed_metrics, w, "tracking_error")
        ok = (_metric(metrics, w, "tracking_error") <= seed_tracking + targets.walk_tracking_margin
              and _metric(metrics, w, "mean_flight_time") <= targets.walk_max_flight + 1e-9)
    return ok


def time_to_target(series: Sequence[dict], targets: Targets = Targets(),
                   seed_metrics: dict | None = None) -> dict[str, Any] | None:
    """The first snapshot (in wall-clock order) that meets the target: its wall_clock_s, env_steps, global_step."""
    for entry in sorted(series, key=lambda e: e["wall_clock_s"]):
        if meets_target(entry["metrics"], targets, seed_metrics):
            return {k: entry[k] for k in ("wall_clock_s", "env_steps", "global_step")}
    return None


CONFIRM_NAME = "learning_speed_confirm.json"
CONFIRM_SET = EvalSet(speeds=(0.5, 2.0), envs=32, seconds=20.0)  # one env is 3 % of a fall rate, not 12.5 %


def confirm_time_to_target(run: dict, confirm_set: EvalSet = CONFIRM_SET, targets: Targets = Targets(),
                           log: Callable[[str], None] = print) -> dict[str, Any] | None:
    """The first snapshot that meets the target with the walking check on the yardstick *and* on the larger
    ``confirm_set`` (its own seed baseline), or None. Candidates are the yardstick's passing snapshots in
    wall-clock order; each confirmation eval is cached in RUN_DIR/learning_speed_confirm.json."""
    if not run.get("seed_baseline"):
        return None
    run_dir, seed_yardstick = Path(run["run_dir"]), run["seed_baseline"]["metrics"]
    path = run_dir / CONFIRM_NAME
    cache = json.loads(path.read_text()) if path.is_file() else {}
    if cache.get("eval") != confirm_set.key():
        cache = {"eval": confirm_set.key(), "seed_metrics": None, "snapshots": {}}
    for entry in sorted(run["series"], key=lambda e: e["wall_clock_s"]):
        if not meets_target(entry["metrics"], targets, seed_yardstick):
            continue
        snapshot = run_dir / "snapshots" / entry["snapshot"]
        if cache["seed_metrics"] is None:
            cache["seed_metrics"] = evaluate_seed(read_snapshot(snapshot), confirm_set)["metrics"]
            _write_json(path, cache)
        if entry["snapshot"] not in cache["snapshots"]:
            cache["snapshots"][entry["snapshot"]] = evaluate_policy_file(snapshot, run["robot"], confirm_set)
            _write_json(path, cache)
            log(f"  {run_dir.name} confirm {entry['snapshot']} ({confirm_set.envs} envs x {confirm_set.seconds:g} s): "
                f"{_summary(cache['snapshots'][entry['snapshot']])}")
        metrics = cache["snapshots"][entry["snapshot"]]
        if meets_target(metrics, targets, cache["seed_metrics"]):
            return {**{k: entry[k] for k in ("wall_clock_s", "env_steps", "global_step")},
                    "snapshot": entry["snapshot"], "metrics": metrics, "seed_metrics": cache["seed_metrics"]}
    return None


# ------------------------------------------------------------------------------------------ figure
PANELS = (  # (speed, metric, title)
    (0.5, "tracking_error", "tracking error @ 0.5 m/s [m/s]"),
    (1.0, "tracking_error", "tracking error @ 1.0 m/s [m/s]"),
    (1.5, "tracking_error", "tracking error @ 1.5 m/s [m/s]"),
    (2.0, "tracking_error", "tracking error @ 2.0 m/s [m/s]"),
    (2.0, "mean_flight_time", "mean flight time @ 2.0 m/s [s]"),
    (0.5, "mean_flight_time", "mean flight time @ 0.5 m/s [s]"),
    (2.0, "fall_rate", "fall rate @ 2.0 m/s"),
)


def _target_lines(targets: Targets, seed_metrics: dict | None) -> dict[tuple[float, str], tuple[float, str]]:
    """{(speed, metric): (bound, "<=" or ">=")} of the drawn targets."""
    lines = {(targets.speed, "tracking_error"): (targets.max_tracking, "<="),
             (targets.speed, "mean_flight_time"): (targets.min_flight, ">="),
             (targets.speed, "fall_rate"): (targets.max_falls, "<="),
             (targets.walk_speed, "mean_flight_time"): (targets.walk_max_flight, "<=")}
    if seed_metrics is not None:  # the walking check: within a margin of the seed
        bound = _metric(seed_metrics, targets.walk_speed, "tracking_error") + targets.walk_tracking_margin
        lines[(targets.walk_speed, "tracking_error")] = (bound, "<=")
    return lines


def plot_learning_speed(runs: Sequence[dict], out_path: Path, x_axis: str = "hours",
                        targets: Targets = Targets(), eval_note: str = "randomisation on") -> Path:
    """One panel per PANELS entry, one line per run (``runs``: dicts with label, series, seed_baseline,
    time_to_target); x is wall-clock hours or env steps (millions). Targets dashed, seeds dotted."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(17, 7.8), layout="constrained")
    axes = fig.subplots(2, 4).ravel()
    colors = [f"C{i}" for i in range(10)]
    first_seed = next((r["seed_baseline"]["metrics"] for r in runs if r.get("seed_baseline")), None)
    seeds = {}  # one dotted line per distinct seed
    for r in runs:
        if r.get("seed_baseline"):
            seeds.setdefault((r.get("robot"), r["seed_baseline"]["source"]), r["seed_baseline"]["metrics"])
    seed_styles = [dict(color="0.35", ls=":"), dict(color="0.6", ls=(0, (1, 3)))]
    for ax, (speed, metric, title) in zip(axes, PANELS):
        for i, r in enumerate(runs):
            series = sorted(r["series"], key=lambda e: e["wall_clock_s"])
            if not series:
                continue
            x = np.array([e["wall_clock_s"] / 3600 if x_axis == "hours" else e["env_steps"] / 1e6 for e in series])
            y = np.array([_metric(e["metrics"], speed, metric) for e in series])
            ax.plot(x, y, "o-", color=colors[i % 10], ms=3.5, lw=1.6, label=r["label"])
        for j, ((robot, source), m) in enumerate(seeds.items()):
            ax.axhline(_metric(m, speed, metric), lw=1.4, **seed_styles[j % 2], label=f"seed {source}")
        bound, sign = _target_lines(targets, first_seed).get((speed, metric), (math.nan, ""))
        if math.isfinite(bound):
            ax.axhline(bound, color="k", ls="--", lw=1.1, label="target")
            title += f"   target {sign} {bound:.2f}"
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("wall-clock [h]" if x_axis == "hours" else "env steps [M]")
        top = max(ax.get_ylim()[1], 1e-3)
        ax.set_ylim(-0.03 * top, top)  # from 0, with a margin so lines at 0 (no falls, no flight) show
        ax.grid(alpha=0.3)
    legend_ax = axes[len(PANELS)]
    legend_ax.axis("off")
    handles, labels = axes[3].get_legend_handles_labels()
    legend_ax.legend(handles, labels, loc="upper left", fontsize=9, frameon=False)
    def when(t):
        return "not reached" if t is None else f"{t['wall_clock_s'] / 3600:.2f} h, {t['env_steps'] / 1e6:.2f} M steps"

    lines = ["time to target @ 2.0 m/s  [+ walking check @ 0.5]:"]
    for r in runs:
        lines.append(f"  {r['label']}: {when(r.get('time_to_target'))}  [{when(r.get('time_to_target_with_walking'))}]")
    legend_ax.text(0.0, 0.0, "\n".join(lines), transform=legend_ax.transAxes, fontsize=9, va="bottom",
                   family="monospace")
    robots = sorted({str(r.get("robot")) for r in runs})
    fig.suptitle(f"learning speed, {', '.join(robots)}: fixed eval set ({eval_note})", fontsize=12)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=110)
    return out_path


# ------------------------------------------------------------------------------------------ command line
def collect(run_dirs: Sequence[Path], labels: Sequence[str], eval_set: EvalSet, seed_baseline: bool = True,
            reevaluate: bool = False, targets: Targets = Targets()) -> dict[str, Any]:
    """Update every run's cache; returns all runs' series, seed baselines and times to target."""
    runs = []
    for run_dir, label in zip(run_dirs, labels):
        if not run_dir.is_dir():
            print(f"  {run_dir}: no such folder yet")
            cache = {"robot": None, "seed_baseline": None, "series": []}
        else:
            cache = update_run(run_dir, eval_set, seed_baseline, reevaluate)
        seed_metrics = cache["seed_baseline"]["metrics"] if cache.get("seed_baseline") else None
        runs.append({"label": label, "run_dir": str(run_dir), "robot": cache["robot"],
                     "seed_baseline": cache["seed_baseline"], "series": cache["series"],
                     "time_to_target": time_to_target(cache["series"], targets),
                     "time_to_target_with_walking": (time_to_target(cache["series"], targets, seed_metrics)
                                                     if seed_metrics else None)})
    return {"eval": eval_set.key(), "targets": dataclasses.asdict(targets), "runs": runs}


def write_outputs(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """``out_dir``/learning_speed.json, learning_speed.png (wall-clock), learning_speed_steps.png (env steps) and
    gait_table.md (every run's gait per snapshot at 2.0 and 0.5 m/s, benchmarks/gait_table.py)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    _write_json(out_dir / "learning_speed.json", summary)
    fast, walking = max(summary["eval"]["speeds"]), min(summary["eval"]["speeds"])
    tables = [gait_table(r["label"], r["series"], fast, walking) for r in summary["runs"]]
    (out_dir / "gait_table.md").write_text("\n".join(tables))
    e, targets = summary["eval"], Targets(**summary["targets"])
    note = (f"randomisation on, eval seed {e['seed']}, {e['envs']} envs per speed, {e['seconds']:g} s, "
            f"metrics after {e['warmup_s']:g} s")
    return [out_dir / "learning_speed.json", out_dir / "gait_table.md",
            plot_learning_speed(summary["runs"], out_dir / "learning_speed.png", "hours", targets, note),
            plot_learning_speed(summary["runs"], out_dir / "learning_speed_steps.png", "steps", targets, note)]


def time_to_run_record(summary: dict[str, Any], machine: str, load: int, confirm: bool = False) -> dict[str, Any]:
    """``zoo/learning_speed/time_to_run.json``: per run (RNG seed) whether and when it met the running target with
    the walking check, from the runs' config.json (command, preset, seed) and the yardstick's series.

    ``load``: how many other training runs shared the machine's cores while these ran. ``confirm``: each run also
    gets ``confirmed``, the first passing snapshot that passes again on 32 envs x 20 s (`confirm_time_to_target`).
    """
    runs, commands, presets = [], [], set()
    for r in summary["runs"]:
        config = json.loads((Path(r["run_dir"]) / "config.json").read_text())
        grow = config.get("grow", {})
        presets.add(grow.get("preset"))
        commands.append(config.get("command"))
        t = r["time_to_target_with_walking"]
        runs.append({"seed": grow.get("seed"), "run_dir": r["run_dir"], "reached": t is not None,
                     "time_to_target_s": None if t is None else float(t["wall_clock_s"]),
                     "env_steps_to_target": None if t is None else int(t["env_steps"]),
                     "snapshots": len(r["series"]),
                     "last_snapshot_s": max((e["wall_clock_s"] for e in r["series"]), default=None)})
        if confirm:
            c = confirm_time_to_target(r)
            runs[-1]["confirmed"] = {"eval": CONFIRM_SET.key(), "reached": c is not None,
                                     "time_to_target_s": None if c is None else float(c["wall_clock_s"]),
                                     "env_steps_to_target": None if c is None else int(c["env_steps"]),
                                     "snapshot": None if c is None else c["snapshot"],
                                     "metrics": None if c is None else c["metrics"]}
    # The median over all runs; a run that never reached counts as slower than every run that did.
    times = [run["time_to_target_s"] if run["reached"] else math.inf for run in runs]
    median = float(np.median(times)) if times else math.inf
    record = {"format": "gaitspan-time-to-run-v1", "preset": presets.pop() if len(presets) == 1 else sorted(presets),
            "command": commands[0] if len(set(commands)) <= 1 else commands, "machine": machine, "load": load,
            "eval": summary["eval"], "targets": summary["targets"], "runs": runs,
            "median_time_to_target_s": median if math.isfinite(median) else None}
    if confirm:
        times = [r["confirmed"]["time_to_target_s"] if r["confirmed"]["reached"] else math.inf for r in runs]
        median = float(np.median(times)) if times else math.inf
        record["median_confirmed_time_to_target_s"] = median if math.isfinite(median) else None
    return record


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders holding snapshots/step_*.pt")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--label", nargs="+", default=None, help="one name per run (default: the folder name)")
    parser.add_argument("--envs", type=int, default=EvalSet.envs, help="envs per speed")
    parser.add_argument("--seconds", type=float, default=EvalSet.seconds)
    parser.add_argument("--warmup", type=float, default=EvalSet.warmup_s)
    parser.add_argument("--eval-seed", type=int, default=EvalSet.seed)
    parser.add_argument("--threads", type=int, default=1, help="physics threads")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--no-seed-baseline", dest="seed_baseline", action="store_false")
    parser.add_argument("--reevaluate", action="store_true", help="discard the runs' caches")
    parser.add_argument("--watch", action="store_true", help="re-check for new snapshots every --interval s")
    parser.add_argument("--interval", type=float, default=60.0)
    parser.add_argument("--time-to-run", type=Path, default=None,
                        help="also write this time_to_run.json (one entry per run: seed, reached, time and env steps "
                             "to the target with the walking check)")
    parser.add_argument("--confirm", action="store_true",
                        help="for --time-to-run: confirm each run's first passing snapshot on 32 envs x 20 s (0.5 and "
                             "2.0 m/s, its own seed baseline); a failing one hands on to the next passing snapshot")
    parser.add_argument("--machine", default="x86_64, 2 CPU cores, no GPU", help="for --time-to-run")
    parser.add_argument("--load", type=int, default=1,
                        help="for --time-to-run: how many other training runs shared the cores")
    args = parser.parse_args(argv)
    labels = args.label or [p.resolve().name for p in args.runs]
    if len(labels) != len(args.runs):
        parser.error(f"{len(args.runs)} runs but {len(labels)} labels")
    if args.seconds <= args.warmup:
        parser.error("--seconds must exceed --warmup (metrics are taken after the warm-up)")
    torch.set_num_threads(args.torch_threads)
    eval_set = EvalSet(envs=args.envs, seconds=args.seconds, warmup_s=args.warmup, seed=args.eval_seed,
                       threads=args.threads)
    reevaluate, last = args.reevaluate, None
    while True:
        summary = collect(args.runs, labels, eval_set, args.seed_baseline, reevaluate)
        reevaluate = False  # only the first pass discards
        if summary != last:  # --watch: redraw only when a snapshot (or a seed) was added
            paths = write_outputs(summary, args.out)
            for r in summary["runs"]:
                t = r["time_to_target"]
                print(f"{r['label']}: {len(r['series'])} snapshots, time to target " + (
                    "not reached" if t is None else f"{t['wall_clock_s'] / 3600:.2f} h ({t['env_steps']:,} env steps)"))
            if args.time_to_run is not None:
                record = time_to_run_record(summary, args.machine, args.load, args.confirm)
                _write_json(args.time_to_run, record)
                paths.append(args.time_to_run)
            print("wrote " + ", ".join(map(str, paths)))
            last = summary
        if not args.watch:
            return 0
        sys.stdout.flush()
        time.sleep(args.interval)


if __name__ == "__main__":
    sys.exit(main())
