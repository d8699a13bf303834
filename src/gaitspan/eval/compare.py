"""`gaitspan compare`'s results: one sweep per method (cached), summary.csv, the group figures, the HTML page.

Every method is evaluated in a fresh sweep env from the same eval seed, so all meet the same randomised robots
and pushes. A method's sweep is cached in its run folder (compare_eval.json) with the sweep config and the
policy file's size and mtime: a second invocation re-evaluates only what changed.
"""

from __future__ import annotations

import dataclasses
import datetime
import html
import json
import math
import re
from pathlib import Path

from gaitspan.config.compare import GROUPS, METHOD_INFO, REFERENCE_METHOD, Compare
from gaitspan.config.eval import IN_DISTRIBUTION_MAX, SweepConfig
from gaitspan.config.grow import PRESETS
from gaitspan.eval import figures
from gaitspan.eval.report import CSS, _environment, _img, _num, _table
from gaitspan.eval.sweep import _finite_or_null

SUMMARY_COLUMNS = ("tracking_error", "mean_flight_time", "fall_rate", "mean_power")
FIGURE_METRICS = ("tracking_error", "mean_flight_time")
EVAL_CACHE = "compare_eval.json"


def sweep_config(cfg: Compare) -> SweepConfig:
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


# ----------------------------------------------------------------------------------------------- outputs
def write_summary(out: Path, results: dict[str, dict[float, dict]]) -> Path:
    """``out/summary.csv``: method,speed,tracking_error,mean_flight_time,fall_rate,mean_power (nan: undefined)."""
    lines = [",".join(("method", "speed", *SUMMARY_COLUMNS))]
    for method, per_speed in results.items():
        for speed, m in sorted(per_speed.items()):
            lines.append(",".join([method, f"{speed:g}", *(f"{float(m[k]):.6g}" for k in SUMMARY_COLUMNS)]))
    path = Path(out) / "summary.csv"
    path.write_text("\n".join(lines) + "\n")
    return path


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
    return re.sub(r"[^a-z0-9]+", "_", name.lower()).strip("_")


def draw_group_figures(out: Path, results: dict[str, dict[float, dict]], keep_pdf: bool = False
                       ) -> dict[str, list[tuple[str, Path]]]:
    """Per drawn group, tracking error and flight time against commanded speed: {group: [(caption, png)]}."""
    fig_dir = Path(out) / "figures"
    drawn: dict[str, list[tuple[str, Path]]] = {}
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
            drawn[group].append((f"{group}: {figures.METRIC_LABELS[metric]}", png))
    return drawn


def _budget_text(cfg: Compare) -> str:
    parts = []
    if cfg.budget_seconds is not None:
        parts.append(f"{cfg.budget_seconds:g} s of training wall-clock")
    if cfg.steps is not None:
        parts.append(f"{cfg.steps} vectorised env steps")
    algo = cfg.algo or PRESETS[cfg.preset]["algo"]
    return " and at most ".join(parts) + f" per method ({cfg.preset} preset, {algo} learner, seed {cfg.seed})"


def _train_cells(run: dict) -> list[str]:
    train = run.get("train") or {}
    if not train:
        return ["&ndash;"] * 3
    return [str(train.get("global_step", "")), str(train.get("env_steps", "")), _num(train.get("wall_clock_s"), 1)]


def group_table(members: tuple[str, ...], results: dict[str, dict[float, dict]]) -> str:
    speeds = sorted({s for m in members for s in results[m]})
    head = ["method"] + [f"{label} @ {s:g}" for s in speeds for label in ("err", "flight", "falls")]
    rows = []
    for m in members:
        cells = [_num(results[m].get(s, {}).get(k), 2 if k == "fall_rate" else 3)
                 for s in speeds for k in ("tracking_error", "mean_flight_time", "fall_rate")]
        rows.append(([html.escape(m), *cells], ""))
    return _table(head, rows)


def render_compare_html(cfg: Compare, runs: dict[str, dict], results: dict[str, dict[float, dict]],
                        drawn: dict[str, list[tuple[str, Path]]], command: str) -> str:
    sw = sweep_config(cfg)
    groups = drawn_groups(results)
    parts = [f"<h1>GaitSpan comparison: {html.escape(cfg.robot)}</h1>",
             f"<p>Generated {datetime.datetime.now().isoformat(timespec='seconds')}. Budget: {_budget_text(cfg)}. "
             f"Eval: speeds {', '.join(f'{s:g}' for s in sw.speeds)} m/s, {sw.envs_per_speed} envs each, "
             f"{sw.seconds:g} s, metrics after {sw.warmup_s:g} s, domain randomisation on, eval seed {sw.seed} "
             f"(every method meets the same robots and pushes). Speeds above {IN_DISTRIBUTION_MAX:g} m/s are "
             "outside the training range (<span class='ood'>OOD</span>).</p>",
             "<h2>Command</h2>", f"<pre class='cmd'>{html.escape(command)}</pre>", "<h2>Methods</h2>"]
    member_of = {m: [g for g, ms in groups.items() if m in ms] for m in runs}
    rows = [([html.escape(m), html.escape(METHOD_INFO.get(m, "")), html.escape(", ".join(member_of[m])),
              *_train_cells(r), html.escape(r["status"]), html.escape(str(r.get("policy", "")))],
             "" if m in results else "bad") for m, r in runs.items()]
    parts.append(_table(["method", "what", "groups", "steps", "env steps", "train s", "status", "policy"], rows))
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
            rows.append(([html.escape(m), f"{s:g}{tag}", *(_num(v.get(k)) for k in SUMMARY_COLUMNS)],
                         "oodrow" if ood else ""))
    parts += ["<h2>Summary (summary.csv)</h2>", _table(["method", "cmd [m/s]", *SUMMARY_COLUMNS], rows),
              "<h2>Configuration</h2>",
              f"<pre>{html.escape(json.dumps(dataclasses.asdict(cfg), indent=2, default=str))}</pre>",
              f"<pre>{html.escape(json.dumps(_environment(), indent=2))}</pre>"]
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>GaitSpan comparison "
            f"{html.escape(cfg.robot)}</title><style>{CSS}</style></head><body>{''.join(parts)}</body></html>")


def write_compare_report(cfg: Compare, runs: dict[str, dict], results: dict[str, dict[float, dict]],
                         command: str) -> Path:
    """summary.csv, figures/<group>_<metric>.png and report.html (one self-contained page) in cfg.out."""
    out = Path(cfg.out)
    write_summary(out, results)
    drawn = draw_group_figures(out, results, cfg.keep_pdf)
    page = out / "report.html"
    page.write_text(render_compare_html(cfg, runs, results, drawn, command))
    return page
