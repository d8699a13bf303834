"""The gait of every snapshot of a run, as one markdown table, from the yardstick's cache (nothing is evaluated).

    python benchmarks/gait_table.py runs/t1_af_s0 runs/t1_r05_s0 [--speed 2.0] [--walking 0.5]

Reads ``RUN_DIR/learning_speed.json`` (written by benchmarks/learning_speed.py) and prints, per snapshot:
wall-clock hours, env steps, then at ``--speed`` tracking error, mean flight time, flight fraction, stride
frequency, touchdown asymmetry, duty factor, mean power and fall rate, and at ``--walking`` tracking error and mean flight time.
learning_speed.py writes the same table for every run it overlays (``gait_table.md`` in its ``--out``).
A learning curve says *when* a run reaches the target; this table says *how* its gait got there (a run can
track 2.0 m/s with a shuffle: flight fraction and duty factor tell it from a run).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Sequence

CACHE_NAME = "learning_speed.json"
COLUMNS = (  # (header, metric name, decimals) at the fast speed
    ("tracking", "tracking_error", 3), ("flight s", "mean_flight_time", 3), ("flight frac", "flight_fraction", 3),
    ("strides/s", "stride_frequency", 2), ("asymmetry", "touchdown_asymmetry", 2), ("duty", "duty_factor", 2),
    ("power W", "mean_power", 0),
    ("falls", "fall_rate", 2),
)
WALKING_COLUMNS = (("tracking", "tracking_error", 3), ("flight s", "mean_flight_time", 3))


OLD_STRIDES = "\u2020"  # marks a stride frequency cached before session 12, when every contact onset counted


def _cell(metrics: dict | None, name: str, decimals: int) -> str:
    value = None if metrics is None else metrics.get(name)
    if value is None:
        return "-"
    old = name == "stride_frequency" and "touchdown_asymmetry" not in metrics
    return f"{value:.{decimals}f}" + (OLD_STRIDES if old else "")


def gait_rows(series: Sequence[dict], speed: float = 2.0, walking: float = 0.5) -> list[list[str]]:
    """One row of cells per snapshot, in the cache's order (by global step)."""
    rows = []
    for entry in series:
        fast, slow = entry["metrics"].get(f"{speed:g}"), entry["metrics"].get(f"{walking:g}")
        rows.append([f"{entry['wall_clock_s'] / 3600:.2f}", f"{entry['env_steps'] / 1e6:.1f}",
                     *(_cell(fast, name, d) for _, name, d in COLUMNS),
                     *(_cell(slow, name, d) for _, name, d in WALKING_COLUMNS)])
    return rows


def gait_table(label: str, series: Sequence[dict], speed: float = 2.0, walking: float = 0.5) -> str:
    """Markdown: a heading with the run's label, then the table of `gait_rows`."""
    header = ["hours", "M env steps", *(f"{h} @{speed:g}" for h, _, _ in COLUMNS),
              *(f"{h} @{walking:g}" for h, _, _ in WALKING_COLUMNS)]
    lines = [f"### {label}", "", "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    rows = gait_rows(series, speed, walking)
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    if any(OLD_STRIDES in cell for row in rows for cell in row):
        lines += ["", f"{OLD_STRIDES} evaluated before session 12: every contact onset counted as a touchdown, "
                  "chatter inside a stance included (today lifts under 0.05 s do not count)."]
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("runs", nargs="+", type=Path, help="run folders holding learning_speed.json")
    parser.add_argument("--speed", type=float, default=2.0, help="the fast commanded speed [m/s]")
    parser.add_argument("--walking", type=float, default=0.5, help="the walking commanded speed [m/s]")
    args = parser.parse_args(argv)
    for run_dir in args.runs:
        cache = run_dir / CACHE_NAME
        if not cache.is_file():
            print(f"gait_table: {cache} not found (run benchmarks/learning_speed.py on {run_dir} first)",
                  file=sys.stderr)
            return 2
        print(gait_table(run_dir.name, json.loads(cache.read_text())["series"], args.speed, args.walking))
    return 0


if __name__ == "__main__":
    sys.exit(main())
