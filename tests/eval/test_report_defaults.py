"""Report defaults: a grown policy's seed is reported beside it, constant plots get an honest axis, and flight
times of one control step are drawn as no flight."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from gaitspan.eval import figures
from gaitspan.eval.report import embedded_seed, with_seeds

SEED = Path(__file__).resolve().parents[2] / "zoo" / "g1_23dof_seed_cpu" / "seed.onnx"


def _grown_payload(tmp_path: Path, seed_bytes: bytes) -> Path:
    """A file shaped like a grown policy's checkpoint as far as its seed goes (kind + embedded ONNX bytes)."""
    path = tmp_path / "run" / "policy.pt"
    path.parent.mkdir()
    torch.save({"kind": "gaitspan", "seed_onnx": seed_bytes, "seed_source": "fastsac_g1_29dof.onnx"}, path)
    return path


def test_grown_policy_brings_its_seed(tmp_path):
    seed_bytes = SEED.read_bytes()
    grown = _grown_payload(tmp_path, seed_bytes)
    assert embedded_seed(grown) == (seed_bytes, ".onnx")
    assert embedded_seed(SEED) is None  # a seed carries no seed
    policies, origin = with_seeds([("grown", grown)], tmp_path / "report")
    assert policies[0] == ("grown", grown)
    (name, path), = policies[1:]
    assert name == "seed" and origin == {"seed": "grown"}
    assert path.parent == tmp_path / "report" and path.read_bytes() == seed_bytes
    # given beside it already (under any name): not added twice
    policies, origin = with_seeds([("grown", grown), ("walker", SEED)], tmp_path / "report2")
    assert [n for n, _ in policies] == ["grown", "walker"] and origin == {}


def test_two_grown_policies_name_their_seeds_apart(tmp_path):
    a = _grown_payload(tmp_path, b"seed a")
    (tmp_path / "b").mkdir()
    b = tmp_path / "b" / "policy.pt"
    torch.save({"kind": "gaitspan", "seed_onnx": b"seed b"}, b)
    policies, origin = with_seeds([("a", a), ("b", b)], tmp_path / "report")
    assert [n for n, _ in policies] == ["a", "b", "a-seed", "b-seed"]
    assert origin == {"a-seed": "a", "b-seed": "b"}


@pytest.fixture
def captured_axes(monkeypatch):
    """The Axes of the last figure a plot function built (instead of writing it)."""
    seen = {}

    def save(fig, out_path):
        seen["ax"] = fig.axes[0]
        return Path(out_path), Path(out_path)

    monkeypatch.setattr(figures, "_save", save)
    return seen


def test_constant_series_gets_an_axis_from_zero(captured_axes, tmp_path):
    zeros = {"seed": {0.5: {"fall_rate": 0.0}, 1.0: {"fall_rate": 0.0}}}
    figures.plot_metric_vs_speed(zeros, "fall_rate", tmp_path / "f")
    lo, hi = captured_axes["ax"].get_ylim()
    assert lo < 0.0 < 1.0 < hi and hi - lo < 1.2  # a fraction: its whole [0, 1] range, not -0.04 .. 0.04
    speed = {"seed": {0.5: {"mean_forward_velocity": 0.7}, 1.0: {"mean_forward_velocity": 0.7}}}
    figures.plot_metric_vs_speed(speed, "mean_forward_velocity", tmp_path / "v")
    lo, hi = captured_axes["ax"].get_ylim()
    assert lo <= 0.0 and 0.7 < hi < 0.8
    varying = {"seed": {0.5: {"tracking_error": 0.1}, 1.0: {"tracking_error": 0.3}}}
    figures.plot_metric_vs_speed(varying, "tracking_error", tmp_path / "t")
    lo, hi = captured_axes["ax"].get_ylim()
    assert 0.0 < lo < 0.1 and 0.3 < hi < 0.4  # a varying series keeps matplotlib's own fit


def test_one_step_flights_are_drawn_as_no_flight(captured_axes, tmp_path):
    dt = 0.02
    flights = {"seed": {0.5: {"mean_flight_time": 0.0}, 1.0: {"mean_flight_time": 0.02}, 2.0: {"mean_flight_time": 0.08}}}
    figures.plot_metric_vs_speed(flights, "mean_flight_time", tmp_path / "flight", resolution=dt)
    ax = captured_axes["ax"]
    line = ax.lines[0]
    assert list(line.get_ydata()) == [0.0, 0.0, 0.08]  # the single 20 ms step is no flight
    texts = " ".join(t.get_text() for t in ax.texts)
    assert "0.02 s" in texts and "no flight" in texts
    none = {"seed": {0.5: {"mean_flight_time": 0.02}, 1.0: {"mean_flight_time": 0.0}}}
    figures.plot_metric_vs_speed(none, "mean_flight_time", tmp_path / "none", resolution=dt)
    lo, hi = captured_axes["ax"].get_ylim()
    assert lo < 0.0 and 0.1 <= hi < 0.12  # no flight anywhere: 0 .. 5 control steps, not 0 .. 1 s
    figures.plot_metric_vs_speed(flights, "mean_flight_time", tmp_path / "raw")
    assert list(captured_axes["ax"].lines[0].get_ydata()) == [0.0, 0.02, 0.08]  # without a resolution: as measured
