"""`gaitspan compare`: `run_compare` trains every method in turn (`gaitspan.train.comparison_runs`), evaluates
each on one speed sweep (cached), and writes summary.csv, the group figures and the HTML page.

Every method is evaluated in a fresh sweep env from the same eval seed, so all meet the same randomised robots
and pushes. A method's sweep is cached in its run folder (compare_eval.json) with the sweep config and the
policy file's size and mtime: a second invocation re-evaluates only what changed.

With --repeats N > 1 each repeat is evaluated in its own folder on the same sweep (same eval seed: the repeats
differ in training only). summary.csv then holds, per method and speed, the number of repeats evaluated and
each metric's mean, min and max over them (`aggregate_repeats`; a metric undefined in a repeat, NaN, is left
out of that speed's mean and range); summary_repeats.csv holds each repeat's own values; the figures draw the
mean with the min-max range shaded. With one repeat everything is as it was before repeats existed.
"""

from __future__ import annotations

import dataclasses
import datetime
import html
import json
import logging
import math
import re
import shlex
import sys
from pathlib import Path

from gaitspan.config.compare import BASELINES, GROUPS, GROW_FLAGS, METHOD_INFO, REFERENCE_METHOD, Compare
from gaitspan.config.eval import IN_DISTRIBUTION_MAX, SweepConfig
from gaitspan.config.grow import PRESETS
from gaitspan.eval import figures
from gaitspan.eval.report import CSS, _environment, _img, _num, _table
from gaitspan.eval.summary import SpeedProbe, snapshot_probe
from gaitspan.eval.sweep import _finite_or_null
from gaitspan.train.baselines import INTERRUPTED
from gaitspan.train.comparison_runs import (
    CompareError,
    check_compare,
    check_seed,
    repeat_seed,
    run_dir,
    schedule,
    train_entry,
    train_method,
    training_config,
)

log = logging.getLogger(__name__)

SUMMARY_COLUMNS = ("tracking_error", "mean_flight_time", "fall_rate", "mean_power")
STATISTICS = ("mean", "min", "max")  # summary.csv's columns per metric with several repeats
FIGURE_METRICS = ("tracking_error", "mean_flight_time")
EVAL_CACHE = "compare_eval.json"


def growth_probe(cfg: Compare, method: str, repeat: int = 0) -> SpeedProbe | None:
    """The snapshot probe of a method's run: a growth run prints the speed each snapshot reaches, as `gaitspan
    grow` does (`eval.summary.snapshot_probe`); the baselines and the seed take none."""
    return snapshot_probe(training_config(cfg, method, repeat)) if method in GROW_FLAGS else None


def sweep_config(cfg: Compare) -> SweepConfig:
    """The eval sweep every method of the comparison meets (randomisation on, the eval seed)."""
    return SweepConfig(robot=cfg.robot, speeds=tuple(cfg.speeds), envs_per_speed=cfg.eval_envs,
                       seconds=cfg.eval_seconds, warmup_s=cfg.eval_warmup, randomization=True,
                       nthread=cfg.threads, seed=cfg.eval_seed)


def _cache_key(sweep: SweepConfig, policy: Path) -> dict:
    stat = Path(policy).stat()
    return {"sweep": json.loads(json.dumps(dataclasses.asdict(sweep))), "policy": str(policy),
            "size": stat.st_size, "mtime_ns": stat.st_mtime_ns}


def _floats(metrics: dict) -> dict[float, dict]:
    """JSON's per-speed metrics back as {speed: {name: value}}, null (undefined) as NaN."""
    return {float(s): {k: (math.nan if v is None else v) for k, v in m.items()} for s, m in metrics.items()}


def evaluate_method(cfg: Compare, policy: Path, cache_dir: Path, progress: bool = True) -> tuple[dict, bool]:
    """({speed: metrics}, whether it came from the cache) of one policy on the comparison's sweep."""
    sweep = sweep_config(cfg)
    key, cache = _cache_key(sweep, policy), Path(cache_dir) / EVAL_CACHE
    if cache.is_file():
        saved = json.loads(cache.read_text())
        if saved.get("key") == key:
            return _floats(saved["metrics"]), True
    from gaitspan.eval.sweep import run_sweep, sweep_env
    from gaitspan.policies.loading import load_policy

    env = sweep_env(sweep)
    metrics = run_sweep(load_policy(policy, env), sweep, env=env, progress=progress)["metrics"]
    for m in metrics.values():
        m["dt"] = env.dt
    cache.parent.mkdir(parents=True, exist_ok=True)
    payload = {"key": key, "metrics": {f"{s:g}": m for s, m in metrics.items()}}
    cache.write_text(json.dumps(_finite_or_null(payload), indent=1, allow_nan=False))
    return metrics, False


# ----------------------------------------------------------------------------------------------- repeats
def aggregate_repeats(repeats: list[dict[float, dict]]) -> dict[float, dict]:
    """{speed: metrics} over several repeats' {speed: metrics}: each numeric metric k is the mean over the
    repeats where it is defined (finite), with k_min and k_max beside it (NaN where no repeat defines it);
    'repeats' counts the repeats evaluated at that speed; other entries (ood, dt) are the first repeat's."""
    out: dict[float, dict] = {}
    for speed in sorted({s for r in repeats for s in r}):
        rows = [r[speed] for r in repeats if speed in r]
        merged: dict = {}
        for key, first in rows[0].items():
            if key == "dt" or isinstance(first, bool) or not isinstance(first, (int, float)):
                merged[key] = first
                continue
            values = [float(row[key]) for row in rows if key in row and row[key] is not None]
            finite = [v for v in values if math.isfinite(v)]
            merged[key] = sum(finite) / len(finite) if finite else math.nan
            merged[f"{key}_min"] = min(finite) if finite else math.nan
            merged[f"{key}_max"] = max(finite) if finite else math.nan
        merged["repeats"] = len(rows)
        out[speed] = merged
    return out


def method_results(results: dict[str, list[dict]], repeats: int) -> dict[str, dict[float, dict]]:
    """{method: {speed: metrics}} the figures and tables show: the one repeat's metrics as evaluated
    (``repeats`` 1), else `aggregate_repeats` of the evaluated repeats."""
    if repeats == 1:
        return {m: rs[0]["metrics"] for m, rs in results.items() if rs}
    return {m: aggregate_repeats([r["metrics"] for r in rs]) for m, rs in results.items() if rs}


# ----------------------------------------------------------------------------------------------- outputs
def write_summary(out: Path, results: dict[str, list[dict]], repeats: int = 1) -> Path:
    """``out/summary.csv``. One repeat: method,speed,tracking_error,mean_flight_time,fall_rate,mean_power
    (nan: undefined). Several: method,speed,repeats and <metric>_mean,<metric>_min,<metric>_max per metric,
    and each repeat's own rows in ``out/summary_repeats.csv`` (method,repeat,seed,speed,<metric>...; the seed's
    seed column is empty). ``results``: per method, one {'repeat', 'seed', 'metrics'} per evaluated repeat."""
    path = Path(out) / "summary.csv"
    if repeats == 1:
        lines = [",".join(("method", "speed", *SUMMARY_COLUMNS))]
        for method, per_speed in method_results(results, 1).items():
            for speed, m in sorted(per_speed.items()):
                lines.append(",".join([method, f"{speed:g}", *(_cell(m[k]) for k in SUMMARY_COLUMNS)]))
        path.write_text("\n".join(lines) + "\n")
        return path
    columns = [f"{k}_{stat}" for k in SUMMARY_COLUMNS for stat in STATISTICS]
    lines = [",".join(("method", "speed", "repeats", *columns))]
    for method, per_speed in method_results(results, repeats).items():
        for speed, m in sorted(per_speed.items()):
            cells = [_cell(m[k if stat == "mean" else f"{k}_{stat}"]) for k in SUMMARY_COLUMNS for stat in STATISTICS]
            lines.append(",".join([method, f"{speed:g}", str(m["repeats"]), *cells]))
    path.write_text("\n".join(lines) + "\n")
    lines = [",".join(("method", "repeat", "seed", "speed", *SUMMARY_COLUMNS))]
    for method, runs in results.items():
        for run in runs:
            seed = "" if run["seed"] is None else str(run["seed"])
            for speed, m in sorted(run["metrics"].items()):
                lines.append(",".join([method, str(run["repeat"]), seed, f"{speed:g}",
                                       *(_cell(m[k]) for k in SUMMARY_COLUMNS)]))
    (Path(out) / "summary_repeats.csv").write_text("\n".join(lines) + "\n")
    return path


def _cell(value) -> str:
    return f"{float(value):.6g}"


def drawn_groups(methods) -> dict[str, tuple[str, ...]]:
    """The groups with at least one result besides the reference (gaitspan), and the methods of each that ran."""
    have = set(methods)
    out = {}
    for name, members in GROUPS.items():
        ran = tuple(m for m in members if m in have)
        if any(m != REFERENCE_METHOD for m in ran):
            out[name] = ran
    return out


def slug(name: str) -> str:
    """``name`` as a file-name part: lower case, runs of other characters as one underscore."""
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def draw_group_figures(out: Path, results: dict[str, dict[float, dict]], keep_pdf: bool = False,
                       repeats: int = 1) -> dict[str, list[tuple[str, Path]]]:
    """Per drawn group, tracking error and flight time against commanded speed: {group: [(caption, png)]}.
    ``results``: `method_results`; with several repeats a line is their mean, its band their min-max range."""
    fig_dir = Path(out) / "figures"
    drawn: dict[str, list[tuple[str, Path]]] = {}
    over = f" (mean of {repeats} repeats, shaded: min-max)" if repeats > 1 else ""
    for group, members in drawn_groups(results).items():
        subset = {m: results[m] for m in members}
        dt = next(iter(next(iter(subset.values())).values())).get("dt", 0.02)
        drawn[group] = []
        for metric in FIGURE_METRICS:
            flight = metric == "mean_flight_time"
            png, pdf = figures.plot_metric_vs_speed(subset, metric, fig_dir / f"{slug(group)}_{metric}",
                                                    ood_from=IN_DISTRIBUTION_MAX, title=group,
                                                    resolution=dt if flight else None)
            if not keep_pdf:
                pdf.unlink(missing_ok=True)
            drawn[group].append((f"{group}: {figures.METRIC_LABELS[metric]}{over}", png))
    return drawn


def _seeds_text(cfg: Compare) -> str:
    if cfg.repeats == 1:
        return f"seed {cfg.seed}"
    return f"{cfg.repeats} repeats, seeds {cfg.seed}-{cfg.seed + cfg.repeats - 1}"


def _budget_text(cfg: Compare) -> str:
    parts = []
    if cfg.seconds is not None:
        parts.append(f"{cfg.seconds:g} s of training wall-clock")
    if cfg.steps is not None:
        parts.append(f"{cfg.steps} vectorised env steps")
    algo = cfg.algo or PRESETS[cfg.preset].algo
    return (" and at most ".join(parts) + f" per method{' and repeat' if cfg.repeats > 1 else ''} "
            f"({cfg.preset} preset, {algo} learner, {_seeds_text(cfg)})")


def _training_text(cfg: Compare) -> str:
    seed = html.escape(str(cfg.seed_policy)) if cfg.seed_policy is not None else "the robot's released seed"
    device = f", device {html.escape(cfg.device)}" if cfg.device else ""
    text = (f"Training: {html.escape(cfg.terrain)} terrain, {html.escape(cfg.backend)} physics backend{device}, "
            f"seed policy {seed}. ")
    if cfg.repeats == 1:
        return text + f"Repeats: N = 1 (one training run per method, seed {cfg.seed})."
    return text + (f"Repeats: N = {cfg.repeats} training runs per method (seeds {cfg.seed} to "
                   f"{cfg.seed + cfg.repeats - 1}, the same eval for each; the seed is evaluated once): the "
                   "figures draw the mean over the repeats with the min-max range shaded, the tables give the "
                   "mean (and the summary the range); summary.csv holds mean, min and max, summary_repeats.csv "
                   "each repeat.")


def _train_cells(run: dict) -> list[str]:
    train = run.get("train") or {}
    if not train:
        return ["&ndash;"] * 3
    return [str(train.get("global_step", "")), str(train.get("env_steps", "")), _num(train.get("wall_clock_s"), 1)]


def group_table(members: tuple[str, ...], results: dict[str, dict[float, dict]]) -> str:
    """HTML table of one figure group: tracking error, flight time and falls per method and speed."""
    speeds = sorted({s for m in members for s in results[m]})
    head = ["method"] + [f"{label} @ {s:g}" for s in speeds for label in ("err", "flight", "falls")]
    rows = []
    for m in members:
        cells = [_num(results[m].get(s, {}).get(k), 2 if k == "fall_rate" else 3)
                 for s in speeds for k in ("tracking_error", "mean_flight_time", "fall_rate")]
        rows.append(([html.escape(m), *cells], ""))
    return _table(head, rows)


def _summary_cell(v: dict, key: str, repeats: int) -> str:
    if repeats == 1:
        return _num(v.get(key))
    return f"{_num(v.get(key))} ({_num(v.get(f'{key}_min'))}&ndash;{_num(v.get(f'{key}_max'))})"


def render_compare_html(cfg: Compare, runs: dict[str, list[dict]], results: dict[str, dict[float, dict]],
                        drawn: dict[str, list[tuple[str, Path]]], command: str) -> str:
    """The page. ``runs``: per method, one run dict per repeat; ``results``: `method_results`."""
    sw = sweep_config(cfg)
    groups = drawn_groups(results)
    several = cfg.repeats > 1
    parts = [f"<h1>GaitSpan comparison: {html.escape(cfg.robot)}</h1>",
             f"<p>Generated {datetime.datetime.now().isoformat(timespec='seconds')}. Budget: {_budget_text(cfg)}. "
             f"Eval: speeds {', '.join(f'{s:g}' for s in sw.speeds)} m/s, {sw.envs_per_speed} envs each, "
             f"{sw.seconds:g} s, metrics after {sw.warmup_s:g} s, domain randomisation on, eval seed {sw.seed} "
             f"(every method meets the same robots and pushes). Speeds above {IN_DISTRIBUTION_MAX:g} m/s are "
             "outside the training range (<span class='ood'>OOD</span>).</p>",
             f"<p>{_training_text(cfg)}</p>",
             "<h2>Command</h2>", f"<pre class='cmd'>{html.escape(command)}</pre>", "<h2>Methods</h2>"]
    member_of = {m: [g for g, ms in groups.items() if m in ms] for m in runs}
    rows = []
    for m, repeat_runs in runs.items():
        for r in repeat_runs:
            repeat = ([] if not several else
                      [f"{r.get('repeat', 0)} (seed {r['seed']})" if r.get("seed") is not None else "&ndash;"])
            rows.append(([html.escape(m), *repeat, html.escape(METHOD_INFO.get(m, "")),
                          html.escape(", ".join(member_of[m])), *_train_cells(r), html.escape(r["status"]),
                          html.escape(str(r.get("policy", "")))], "bad" if r.get("policy") is None else ""))
    head = ["method", *(["repeat"] if several else []), "what", "groups", "steps", "env steps", "train s",
            "status", "policy"]
    parts.append(_table(head, rows))
    for group, figs in drawn.items():
        parts.append(f"<h2>{html.escape(group)}</h2><div class='figs small'>")
        parts += [f"<figure><img alt='{html.escape(c)}' src='{_img(p)}'><figcaption>{html.escape(c)}</figcaption>"
                  "</figure>" for c, p in figs]
        parts += ["</div>", group_table(groups[group], results)]
    rows = []
    for m, per_speed in results.items():
        for s, v in sorted(per_speed.items()):
            ood = s > IN_DISTRIBUTION_MAX
            tag = " <span class='ood'>OOD</span>" if ood else ""
            count = [str(v.get("repeats", ""))] if several else []
            rows.append(([html.escape(m), f"{s:g}{tag}", *count,
                          *(_summary_cell(v, k, cfg.repeats) for k in SUMMARY_COLUMNS)], "oodrow" if ood else ""))
    columns = [f"{k} mean (min&ndash;max)" for k in SUMMARY_COLUMNS] if several else list(SUMMARY_COLUMNS)
    parts += ["<h2>Summary (summary.csv)</h2>",
              _table(["method", "cmd [m/s]", *(["repeats"] if several else []), *columns], rows),
              "<h2>Configuration</h2>",
              f"<pre>{html.escape(json.dumps(dataclasses.asdict(cfg), indent=2, default=str))}</pre>",
              f"<pre>{html.escape(json.dumps(_environment(), indent=2))}</pre>"]
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>GaitSpan comparison "
            f"{html.escape(cfg.robot)}</title><style>{CSS}</style></head><body>{''.join(parts)}</body></html>")


def write_compare_report(cfg: Compare, runs: dict[str, list[dict]], results: dict[str, list[dict]],
                         command: str) -> Path:
    """summary.csv (and summary_repeats.csv), figures/<group>_<metric>.png and report.html (one self-contained
    page) in cfg.out. ``results``: per method, one {'repeat', 'seed', 'metrics'} per evaluated repeat."""
    out = Path(cfg.out)
    write_summary(out, results, cfg.repeats)
    shown = method_results(results, cfg.repeats)
    drawn = draw_group_figures(out, shown, cfg.keep_pdf, cfg.repeats)
    page = out / "report.html"
    page.write_text(render_compare_html(cfg, runs, shown, drawn, command))
    return page


# ------------------------------------------------------------------------------------------ the command
def run_compare(cfg: Compare) -> int:
    """Train, evaluate and report every method (and repeat); exit code 1 if any run failed (the others still
    report)."""
    check_compare(cfg)
    methods = list(dict.fromkeys(cfg.methods))
    unknown = [m for m in methods if m not in GROW_FLAGS and m not in BASELINES]
    if unknown:
        raise CompareError(f"unknown methods {unknown}")
    check_seed(cfg)  # no seed for the robot, or one for another robot: one line before anything trains
    out = Path(cfg.out)
    out.mkdir(parents=True, exist_ok=True)
    command = "gaitspan " + shlex.join(sys.argv[1:])
    runs: dict[str, list[dict]] = {}  # per method, one {'policy', 'status', 'repeat', 'seed', 'train'} per repeat
    results: dict[str, list[dict]] = {}  # per method, one {'repeat', 'seed', 'metrics'} per evaluated repeat
    plan = schedule(cfg)
    for i, (method, repeat) in enumerate(plan):
        seed = None if method == "seed" else repeat_seed(cfg, repeat)
        label = method if cfg.repeats == 1 or seed is None else f"{method} repeat {repeat} (seed {seed})"
        log.info(f"\n=== [{i + 1}/{len(plan)}] {label} ===")
        run = train_method(cfg, method, repeat, growth_probe(cfg, method, repeat))
        runs.setdefault(method, []).append(run)
        log.info(f"[compare] {label}: {run['status']}")
        run.update(repeat=repeat, seed=seed)
        if run["status"] == "interrupted":
            break  # Ctrl-C stopped its training: stop here, a later call resumes it
        if run["policy"] is None:
            continue
        cache_dir = out / "seed" if method == "seed" else run_dir(cfg, method, repeat)
        metrics, cached = evaluate_method(cfg, run["policy"], cache_dir)
        results.setdefault(method, []).append({"repeat": repeat, "seed": seed, "metrics": metrics})
        log.info(f"[compare] {label}: {'eval reused' if cached else 'evaluated'}")
        run["train"] = train_entry(run["policy"])
        write_summary(out, results, cfg.repeats)  # partial results readable while later runs train
    page = write_compare_report(cfg, runs, results, command)
    record = {"command": command, "config": dataclasses.asdict(cfg), "methods": _run_records(cfg, runs)}
    (out / "compare.json").write_text(json.dumps(record, indent=2, default=str))
    print(f"\nwrote {out / 'summary.csv'}, {out / 'figures'} and {page}")
    everything = [r for rs in runs.values() for r in rs]
    if any(r["status"] == "interrupted" for r in everything):
        log.warning("[compare] interrupted: run the same command again to continue")
        return INTERRUPTED
    failed = [_run_label(cfg, m, r) for m, rs in runs.items() for r in rs
              if r["policy"] is None or r["status"].startswith("failed")]
    if failed:
        log.warning(f"[compare] failed: {', '.join(failed)}")
    return 1 if failed else 0


def _run_label(cfg: Compare, method: str, run: dict) -> str:
    return method if cfg.repeats == 1 or run.get("seed") is None else f"{method} repeat {run['repeat']}"


def _run_records(cfg: Compare, runs: dict[str, list[dict]]) -> dict[str, dict]:
    """compare.json's methods: {method: {policy, status, train}} for one repeat (as before repeats existed),
    {method: {'repeats': [{repeat, seed, policy, status, train}, ...]}} for several."""

    def record(run: dict, keys: tuple[str, ...]) -> dict:
        entry = {k: run[k] for k in keys if k in run}
        entry["policy"] = None if run["policy"] is None else str(run["policy"])
        return entry

    if cfg.repeats == 1:
        return {m: record(rs[0], ("policy", "status", "train")) for m, rs in runs.items()}
    return {m: {"repeats": [record(r, ("repeat", "seed", "policy", "status", "train")) for r in rs]}
            for m, rs in runs.items()}
