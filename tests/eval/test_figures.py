"""Every figure function writes a real PNG and PDF from small data."""

from __future__ import annotations

import numpy as np

from gaitspan.eval.figures import (
    plot_coefficient_heatmap,
    plot_contact_timeline,
    plot_contact_timelines,
    plot_foot_trajectories,
    plot_learning_curve,
    plot_metric_vs_speed,
)

DT = 0.02


def assert_png_pdf(paths, expected_base):
    png, pdf = paths
    assert png == expected_base.with_name(expected_base.name + ".png")
    assert pdf == expected_base.with_name(expected_base.name + ".pdf")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert pdf.read_bytes()[:5] == b"%PDF-"
    assert png.stat().st_size > 1000 and pdf.stat().st_size > 1000


def small_contact(T=100, shift=0):
    t = np.arange(T) + shift
    return np.stack([(t % 40) < 15, ((t + 20) % 40) < 15], axis=-1)


def test_metric_vs_speed_with_ood_and_std(tmp_path):
    speeds = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0]
    results = {
        "GaitSpan": {s: {"tracking_error": 0.05 + 0.02 * s, "tracking_error_std": 0.01} for s in speeds},
        "Seed": {s: {"tracking_error": 0.05 + 0.2 * s} for s in speeds},
    }
    paths = plot_metric_vs_speed(results, "tracking_error", tmp_path / "sub" / "tracking.png")
    assert_png_pdf(paths, tmp_path / "sub" / "tracking")


def test_metric_vs_speed_without_ood_region(tmp_path):
    results = {"GaitSpan": {0.5: {"mean_flight_time": 0.0}, 1.5: {"mean_flight_time": 0.06}}}
    paths = plot_metric_vs_speed(results, "mean_flight_time", tmp_path / "flight", ylabel="Flight [s]")
    assert_png_pdf(paths, tmp_path / "flight")


def test_contact_timeline_keeps_dotted_names(tmp_path):
    paths = plot_contact_timeline(small_contact(), DT, tmp_path / "contact_v2.5", title="2.5 m/s")
    assert_png_pdf(paths, tmp_path / "contact_v2.5")


def test_contact_timelines(tmp_path):
    contacts = {s: small_contact(shift=i) for i, s in enumerate([0.5, 1.5, 2.5])}
    paths = plot_contact_timelines(contacts, DT, tmp_path / "contacts.pdf", title="T1")
    assert_png_pdf(paths, tmp_path / "contacts")


def test_foot_trajectories(tmp_path):
    T = 150
    t = np.arange(T) * DT
    speed = np.linspace(0.0, 2.5, T)
    x = np.cumsum(speed) * DT
    foot_pos = np.zeros((T, 2, 3))
    foot_pos[:, 0, 0] = x
    foot_pos[:, 1, 0] = x + 0.05
    foot_pos[:, 0, 2] = np.maximum(0.0, 0.08 * np.sin(2 * np.pi * 1.5 * t))
    foot_pos[:, 1, 2] = np.maximum(0.0, -0.08 * np.sin(2 * np.pi * 1.5 * t))
    paths = plot_foot_trajectories(foot_pos, speed, tmp_path / "feet")
    assert_png_pdf(paths, tmp_path / "feet")


def test_coefficient_heatmap(tmp_path):
    speeds = np.linspace(0.0, 2.2, 12)
    scales = np.array([1.0, 1.25, 1.5, 2.0])
    logits = np.outer(speeds, [-1.0, 0.0, 0.5, 1.0])
    alpha = np.exp(logits) / np.exp(logits).sum(axis=1, keepdims=True)
    paths = plot_coefficient_heatmap(speeds, alpha, scales, tmp_path / "alpha")
    assert_png_pdf(paths, tmp_path / "alpha")


def test_learning_curve_single_and_multi(tmp_path):
    x = np.arange(50)
    assert_png_pdf(plot_learning_curve(x, np.sqrt(x), "iteration", "return", tmp_path / "lc"), tmp_path / "lc")
    multi = {"actor": np.exp(-x / 10), "critic": np.exp(-x / 20)}
    assert_png_pdf(plot_learning_curve(x, multi, "iteration", "loss", tmp_path / "loss"), tmp_path / "loss")
