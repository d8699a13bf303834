"""``gaitspan report``: sweep, ramp, terrains (and optionally sim-to-sim) of one or more policies, as
figures, ``metrics.json`` and ONE self-contained HTML page (PNGs inlined as base64, no external links),
readable offline.
"""

from __future__ import annotations

import base64
import dataclasses
import datetime
import html
import json
import logging
import math
from pathlib import Path
from typing import TYPE_CHECKING, Mapping, Protocol, runtime_checkable

import numpy as np
from matplotlib.figure import Figure

from gaitspan.config.eval import ReportConfig
from gaitspan.eval import figures
from gaitspan.eval.metrics import as_numpy
from gaitspan.eval.plan import report_plan
from gaitspan.eval.ramp import RampConfig, RampResult, ramp_band_metrics, run_ramp
from gaitspan.eval.sim2sim import VARIANTS, run_sim2sim
from gaitspan.eval.sweep import (
    IN_DISTRIBUTION_MAX,
    TABLE_COLUMNS,
    run_sweep,
    sweep_env,
    trained_top_speed,
    write_metrics,
)
from gaitspan.eval.terrain import parse_terrain, run_terrain_table

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    import torch

SPEED_FIGURES = ("tracking_error", "mean_flight_time", "mean_power", "mean_forward_velocity", "fall_rate")


# ----------------------------------------------------------------------------- running


def evaluate(policies: list[tuple[str, Path]], cfg: ReportConfig, progress: bool = True) -> dict:
    """Everything the page shows, per policy: sweep metrics and rollouts, ramp, terrain and sim2sim tables."""
    from gaitspan.policies.loading import load_policy

    sw = cfg.sweep
    env = sweep_env(sw)
    out: dict = {}
    for name, path in policies:
        policy = load_policy(path, env)
        log.info(f"[{name}] speed sweep {list(sw.speeds)} x {sw.envs_per_speed} envs, {sw.seconds:g} s")
        sweep = run_sweep(policy, sw, env=env, progress=progress)
        log.info(f"[{name}] ramp 0 -> {cfg.ramp_to:g} m/s over {cfg.ramp_seconds:g} s")
        ramp_cfg = RampConfig(robot=sw.robot, end_speed=cfg.ramp_to, seconds=cfg.ramp_seconds, nthread=sw.nthread,
                              seed=sw.seed, backend=sw.backend)
        ramp = run_ramp(policy, ramp_cfg, progress=progress)
        entry = {"policy": policy, "path": str(path), "sweep": sweep, "ramp": ramp, "ramp_bands": ramp_band_metrics(ramp)}
        sub = tuple(cfg.terrain_speeds)
        flat = {s: sweep["metrics"][s] for s in sub} if set(sub) <= set(sweep["metrics"]) else None
        sub_sweep = dataclasses.replace(sw, speeds=sub)
        if cfg.terrains:
            log.info(f"[{name}] terrains {list(cfg.terrains)} at {list(sub)} m/s")
            terrains = tuple(parse_terrain(t) for t in cfg.terrains)
            entry["terrain"] = run_terrain_table(policy, sub_sweep, terrains, baseline=flat, progress=progress)
        if cfg.sim2sim:
            log.info(f"[{name}] sim2sim {list(cfg.sim2sim)} at {list(sub)} m/s")
            entry["sim2sim"] = run_sim2sim(policy, sub_sweep, cfg.sim2sim, baseline=flat, progress=progress)
        out[name] = entry
    return out


def embedded_seed(path: Path) -> tuple[bytes, str] | None:
    """(file bytes, suffix) of the seed a grown GaitSpan checkpoint carries (a walking seed, or for a later growth
    stage the grown policy it was grown from), None for any other policy file."""
    if Path(path).suffix not in (".pt", ".pth"):
        return None
    import io

    import torch

    from gaitspan.errors import GaitSpanError
    from gaitspan.safe_io import load_plain

    try:
        payload = load_plain(path, what="policy")
    except GaitSpanError:  # not a readable checkpoint: loading the policy itself reports that
        return None
    if not isinstance(payload, dict) or payload.get("kind") != "gaitspan":
        return None
    if payload.get("seed_onnx") is not None:
        return bytes(payload["seed_onnx"]), ".onnx"
    nested = payload.get("seed_checkpoint")
    if nested is None:
        nested = payload.get("seed_gaitspan")  # a grown seed: its own policy file, reported like any grown policy
    if nested is not None:
        buffer = io.BytesIO()
        torch.save(nested, buffer)
        return buffer.getvalue(), ".pt"
    return None


def with_seeds(policies: list[tuple[str, Path]], out_dir: Path) -> tuple[list[tuple[str, Path]], dict[str, str]]:
    """``policies`` plus the seed of each grown policy among them (written to ``out_dir``), unless a given ONNX file
    is that seed already; and {seed name: the grown policy it came from}."""
    given = {Path(p).read_bytes() for _, p in policies if Path(p).suffix == ".onnx"}
    grown = [(name, seed) for name, path in policies if (seed := embedded_seed(path)) is not None]
    out, origin = list(policies), {}
    names = {n for n, _ in policies}
    for name, (data, suffix) in grown:
        if data in given:
            continue
        seed_name = "seed" if len(grown) == 1 and "seed" not in names else f"{name}-seed"
        path = Path(out_dir) / f"{seed_name}{suffix}"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        given.add(data)
        names.add(seed_name)
        out.append((seed_name, path))
        origin[seed_name] = name
    return out, origin


# ----------------------------------------------------------------------------- figures


def _steady_contact(rollout, warmup_s: float, window_s: float) -> np.ndarray:
    """(T, 2) contacts of the first env that never fell (env 0 if all did), ``window_s`` after warm-up."""
    ok = np.nonzero(~rollout.fallen.any(axis=0))[0]
    env = int(ok[0]) if ok.size else 0
    start = int(round(warmup_s / rollout.dt))
    start = min(start, max(rollout.contact.shape[0] - 1, 0))
    return rollout.contact[start : start + int(round(window_s / rollout.dt)), env]


def top_speed(results: dict) -> float:
    """Where the report's OOD region starts: the largest trained top speed among its policies
    (`sweep.trained_top_speed`; each table row is flagged against its own policy's)."""
    return max(trained_top_speed(r["policy"]) for r in results.values())


def plot_ramp_velocity(ramp: RampResult, out_path: Path, title: str | None = None,
                       ood_from: float = IN_DISTRIBUTION_MAX) -> Path:
    """Commanded forward speed and measured base vx (env 0) over the ramp."""
    fig = Figure(figsize=(6.0, 2.6))
    ax = fig.add_subplot()
    vx = np.where(ramp.rollout.fallen[:, 0], np.nan, ramp.rollout.base_lin_vel[:, 0, 0])
    ax.plot(ramp.time, vx, color="tab:blue", linewidth=0.8, label="base vx")
    ax.plot(ramp.time, ramp.speed, color="k", linestyle="--", linewidth=1.0, label="command")
    ax.axhline(ood_from, color="0.6", linewidth=0.6, linestyle=":")
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("Forward speed [m/s]")
    ax.legend(fontsize=8, frameon=False)
    ax.grid(alpha=0.3)
    if title:
        ax.set_title(title)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_path, dpi=130, bbox_inches="tight")
    return out_path


@runtime_checkable
class CoefficientPolicy(Protocol):
    """A policy with GaitWave coefficients to draw (GaitSpanPolicy)."""

    @property
    def coefficient_scales(self) -> tuple[float, ...]:
        """rho_k of the K waves, the labels of the coefficient field's columns."""
        ...

    def coefficient_field(self, speeds: torch.Tensor) -> torch.Tensor:
        """(S, K) weight of each wave at each commanded forward speed (S,)."""
        ...


def _coefficients(policy, speeds: np.ndarray):
    """(alpha (S, K), scales (K,)) of a `CoefficientPolicy`, else None."""
    if not isinstance(policy, CoefficientPolicy):
        return None
    import torch

    with torch.no_grad():
        alpha = as_numpy(policy.coefficient_field(torch.as_tensor(speeds, dtype=torch.float32))).astype(float)
    return alpha, np.asarray(policy.coefficient_scales, dtype=float).ravel()


def make_figures(results: dict, cfg: ReportConfig, fig_dir: Path) -> dict[str, list[tuple[str, Path]]]:
    """Section name -> [(caption, png)]."""
    metrics = {name: r["sweep"]["metrics"] for name, r in results.items()}
    sections: dict[str, list[tuple[str, Path]]] = {"Metrics vs commanded speed": [], "Contact timelines": [],
                                                   "Speed ramp": [], "GaitWave coefficients": []}
    dt = next(iter(next(iter(results.values()))["sweep"]["rollouts"].values())).dt
    ood_from = top_speed(results)
    for metric in SPEED_FIGURES:
        flight = metric == "mean_flight_time"
        png, _ = figures.plot_metric_vs_speed(metrics, metric, fig_dir / f"{metric}_vs_speed", ood_from=ood_from,
                                              resolution=dt if flight else None)
        caption = figures.METRIC_LABELS.get(metric, metric)
        if flight:
            caption += f" (resolution {dt:g} s, one control step: a single step without contact is drawn as no flight)"
        sections["Metrics vs commanded speed"].append((caption, png))
    for i, (name, r) in enumerate(results.items()):
        contacts = {s: _steady_contact(ro, cfg.sweep.warmup_s, cfg.contact_window_s)
                    for s, ro in r["sweep"]["rollouts"].items()}
        dt = next(iter(r["sweep"]["rollouts"].values())).dt
        png, _ = figures.plot_contact_timelines(contacts, dt, fig_dir / f"contacts_{i}", title=name)
        sections["Contact timelines"].append((f"{name}: left (red) / right (blue) foot contact, "
                                              f"{cfg.contact_window_s:g} s after warm-up", png))
        ramp: RampResult = r["ramp"]
        png, _ = figures.plot_foot_trajectories(ramp.rollout.foot_pos[:, 0], ramp.speed, fig_dir / f"ramp_feet_{i}",
                                                title=f"{name}: feet over the 0 -> {cfg.ramp_to:g} m/s ramp")
        sections["Speed ramp"].append((f"{name}: foot trajectories (side view)", png))
        png, _ = figures.plot_contact_timeline(ramp.rollout.contact[:, 0], ramp.dt, fig_dir / f"ramp_contacts_{i}",
                                               title=f"{name}: contacts over the ramp")
        sections["Speed ramp"].append((f"{name}: contacts over the ramp", png))
        png = plot_ramp_velocity(ramp, fig_dir / f"ramp_velocity_{i}.png", title=f"{name}: command vs base velocity",
                                 ood_from=trained_top_speed(r["policy"]))
        sections["Speed ramp"].append((f"{name}: tracking over the ramp", png))
        grid = np.linspace(0.0, max(cfg.sweep.speeds), 51)
        coeff = _coefficients(r["policy"], grid)
        if coeff is not None:
            png, _ = figures.plot_coefficient_heatmap(grid, coeff[0], coeff[1], fig_dir / f"coefficients_{i}", title=name)
            sections["GaitWave coefficients"].append((f"{name}: wave coefficients over speed", png))
    return {k: v for k, v in sections.items() if v}


# ----------------------------------------------------------------------------- HTML


def _num(x, digits: int = 3) -> str:
    return "&ndash;" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def _table(head: list[str], rows: list[tuple[list[str], str]]) -> str:
    th = "".join(f"<th>{h}</th>" for h in head)
    body = "".join(f"<tr class='{cls}'>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>" for cells, cls in rows)
    return f"<table><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def metrics_table(results: dict) -> str:
    cols = [*TABLE_COLUMNS, ("cost_of_transport", "CoT"), ("stride_frequency", "stride_Hz"),
            ("touchdown_asymmetry", "L/R asym"), ("duty_factor", "duty")]
    rows = []
    for name, r in results.items():
        for s, m in r["sweep"]["metrics"].items():
            tag = " <span class='ood'>OOD</span>" if m.get("ood") else ""
            rows.append(([html.escape(name), f"{s:g}{tag}", *(_num(m.get(k)) for k, _ in cols)], "oodrow" if m.get("ood") else ""))
    return _table(["policy", "cmd [m/s]", *(label for _, label in cols)], rows)


def per_speed_table(per_key: Mapping[str, Mapping[float, Mapping]], first: str, keys=(("fall_rate", "falls"),
                    ("tracking_error", "err"))) -> str:
    """Rows: terrain / variant; per speed a block of ``keys`` columns; rows with falls are flagged."""
    speeds = sorted({s for per in per_key.values() for s in per})
    head = [first] + [f"{label} @ {s:g}" for s in speeds for _, label in keys]
    rows = []
    for name, per in per_key.items():
        cells = [_num(per.get(s, {}).get(k), 2 if k == "fall_rate" else 3) for s in speeds for k, _ in keys]
        falls = any(per.get(s, {}).get("fall_rate", 0) > 0 for s in speeds)
        rows.append(([html.escape(name), *cells], "bad" if falls else ""))
    return _table(head, rows)


def ramp_band_table(bands: Mapping[float, Mapping[str, float]], band: float = 0.5,
                    ood_from: float = IN_DISTRIBUTION_MAX) -> str:
    cols = (("mean_forward_velocity", "v_fwd"), ("tracking_error", "track_err"), ("flight_fraction", "flight_frac"),
            ("mean_power", "power_W"), ("fall_rate", "falls"))
    rows = [([f"{c - band / 2:g} &ndash; {c + band / 2:g}", *(_num(m.get(k)) for k, _ in cols)],
             "oodrow" if c - band / 2 >= ood_from else "") for c, m in bands.items()]
    return _table(["command [m/s]", *(label for _, label in cols)], rows)


def _seed_note(result: dict) -> str:
    grown = result.get("seed_of")
    return f" (the seed carried in {html.escape(grown)}'s checkpoint)" if grown else ""


def _img(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


CSS = """body{font-family:system-ui,sans-serif;margin:24px auto;max-width:1150px;color:#222}
h1{font-size:22px}h2{font-size:18px;border-bottom:1px solid #ccc;padding-bottom:4px;margin-top:28px}
table{border-collapse:collapse;font-size:13px;margin:8px 0}th,td{border:1px solid #ddd;padding:3px 7px;text-align:right}
th{background:#f2f2f2}td:first-child{text-align:left}tr.oodrow{background:#eee}tr.bad td:first-child{color:#b00}
.ood{background:#777;color:#fff;border-radius:3px;padding:0 4px;font-size:11px}
pre{background:#f7f7f7;padding:8px;overflow-x:auto;font-size:12px}pre.cmd{white-space:pre-wrap;word-break:break-all}
.figs{display:flex;flex-wrap:wrap;gap:12px}.small figure{width:360px}
figure{margin:0;max-width:100%}figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:12px;color:#555}"""


def render_html(results: dict, cfg: ReportConfig, sections: dict, command: str, environment: dict) -> str:
    sw = cfg.sweep
    parts = [f"<h1>GaitSpan report: {html.escape(sw.robot)}</h1>",
             f"<p>Generated {datetime.datetime.now().isoformat(timespec='seconds')}. Speeds above "
             f"{top_speed(results):g} m/s are outside GaitSpan's training range (<span class='ood'>OOD</span>). "
             f"{sw.envs_per_speed} envs per speed, {sw.seconds:g} s each, metrics after {sw.warmup_s:g} s, "
             f"domain randomization {'on' if sw.randomization else 'off'}.</p>",
             "<h2>Command</h2>", f"<pre class='cmd'>{html.escape(command)}</pre>",
             "<h2>Policies</h2>",
             _table(["name", "file"], [([html.escape(n), html.escape(r["path"]) + _seed_note(r)], "")
                                       for n, r in results.items()]),
             "<h2>Metrics per commanded speed</h2>", metrics_table(results)]
    for title, figs in sections.items():
        small = " small" if title == "Metrics vs commanded speed" else ""
        parts.append(f"<h2>{html.escape(title)}</h2><div class='figs{small}'>")
        parts += [f"<figure><img alt='{html.escape(c)}' src='{_img(p)}'><figcaption>{html.escape(c)}</figcaption></figure>"
                  for c, p in figs]
        parts.append("</div>")
        if title == "Speed ramp":
            for name, r in results.items():
                parts += [f"<p>{html.escape(name)}: metrics per 0.5 m/s band of the ramp command</p>",
                          ramp_band_table(r["ramp_bands"], ood_from=trained_top_speed(r["policy"]))]
    if any("terrain" in r for r in results.values()):
        parts.append("<h2>Terrain robustness (not seen in training)</h2><p>Fall rate and tracking error [m/s] per "
                     "terrain and commanded speed; rows with falls in red.</p>")
        for name, r in results.items():
            parts += [f"<h3>{html.escape(name)}</h3>", per_speed_table(r["terrain"], "terrain")]
    if any("sim2sim" in r for r in results.values()):
        parts.append("<h2>Sim-to-sim</h2><ul>" + "".join(
            f"<li><b>{html.escape(v)}</b>: {html.escape(VARIANTS[v].describe())}</li>" for v in cfg.sim2sim) + "</ul>")
        keys = (("mean_forward_velocity", "v_fwd"), ("tracking_error", "err"), ("fall_rate", "falls"))
        for name, r in results.items():
            parts += [f"<h3>{html.escape(name)}</h3>", per_speed_table(r["sim2sim"], "simulation", keys)]
    parts += ["<h2>Configuration</h2>", f"<pre>{html.escape(json.dumps(dataclasses.asdict(cfg), indent=2))}</pre>",
              f"<pre>{html.escape(json.dumps(environment, indent=2))}</pre>"]
    return ("<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>GaitSpan report "
            f"{html.escape(sw.robot)}</title><style>{CSS}</style></head><body>{''.join(parts)}</body></html>")


def _environment() -> dict:
    import mujoco
    import torch

    import gaitspan

    return {"gaitspan": gaitspan.__version__, "mujoco": mujoco.__version__, "torch": torch.__version__}


def write_report(policies: list[tuple[str, Path]], cfg: ReportConfig, out_dir: Path, command: str,
                 keep_pdf: bool = False, progress: bool = True) -> Path:
    """Run everything and write ``out_dir/report.html`` (+ metrics.json/csv, report.json, figures/*.png)."""
    out_dir = Path(out_dir)
    origin: dict[str, str] = {}
    if cfg.include_seed:
        policies, origin = with_seeds(policies, out_dir)
    print("\n".join(report_plan(cfg, [name for name, _ in policies])), flush=True)  # before any rollout
    results = evaluate(policies, cfg, progress=progress)
    for seed_name, grown in origin.items():
        results[seed_name]["seed_of"] = grown
    sections = make_figures(results, cfg, out_dir / "figures")
    if not keep_pdf:
        for pdf in (out_dir / "figures").glob("*.pdf"):
            pdf.unlink()
    write_metrics(out_dir, {n: r["sweep"]["metrics"] for n, r in results.items()}, cfg.sweep, command)
    extra = {n: {k: {str(a): {f"{s:g}": m for s, m in b.items()} for a, b in r[k].items()}
                 for k in ("terrain", "sim2sim") if k in r} for n, r in results.items()}
    for n, r in results.items():
        extra[n]["ramp_bands"] = {f"{s:g}": m for s, m in r["ramp_bands"].items()}
    (out_dir / "report.json").write_text(json.dumps({"command": command, "config": dataclasses.asdict(cfg),
                                                     "policies": extra}, indent=2))
    page = out_dir / "report.html"
    page.write_text(render_html(results, cfg, sections, command, _environment()))
    return page
