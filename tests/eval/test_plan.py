"""`gaitspan report` says what it will run and roughly how long before it starts, and --quick is a look in about a
minute (tested on the planning function and the config: no report runs here)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from gaitspan import cli
from gaitspan.commands.checks import check_options
from gaitspan.config.eval import QUICK_REPORT, REPORT_SPEEDS, ReportConfig, SweepConfig
from gaitspan.eval.plan import REPORT_SIM_RATE, VARIANT_TIMESTEPS, report_env_seconds, report_parts, report_plan


def test_the_full_report_of_a_grown_policy_and_its_seed_is_planned_at_about_12_minutes():
    lines = report_plan(ReportConfig(), ["grown", "seed"])
    assert len(lines) == 2
    plan, quick = lines
    assert plan.startswith("plan: 2 policies (grown, seed) x [sweep 6 speeds x 4 envs x 20 s + ramp 1 env x 20 s + "
                           "terrains 7 x 2 speeds x 4 envs x 20 s]")  # flat is the sweep's own rows
    # 2 x (6*4*20 + 20 + 7*2*4*20) env-s
    assert "= 3,240 env-s of simulation, about 12 min on a 2-core CPU (rough)" in plan
    assert quick.strip().startswith("for a quick look first: --quick (sweep 5 speeds x 2 envs x 8 s")
    assert re.search(r"about \d+ s\)$", quick)


def test_each_part_counts_envs_times_seconds():
    cfg = ReportConfig(sweep=SweepConfig(speeds=(0.5, 1.0), envs_per_speed=3, seconds=10.0), ramp_seconds=5.0,
                       terrains=("flat", "slope:5"), terrain_speeds=(0.5, 1.5), sim2sim=("rl-ready", "official"))
    parts = {p.label.split()[0]: p.env_seconds for p in report_parts(cfg)}
    assert parts["sweep"] == 2 * 3 * 10 and parts["ramp"] == 5
    assert parts["terrains"] == 2 * 2 * 3 * 10  # 1.5 m/s is not a sweep speed: flat runs again
    assert parts["sim2sim"] == 2 * 3 * 10 * (1 + 5)  # rl-ready runs too; official steps its physics at 1 ms
    assert report_env_seconds(cfg, 3) == 3 * sum(parts.values())
    assert report_plan(cfg, ["a"])[0].startswith("plan: 1 policy (a) x [")


def test_quick_profile_fills_the_options_left_at_their_default():
    quick = ReportConfig(quick=True).profiled()
    sw = quick.sweep
    assert (sw.speeds, sw.envs_per_speed, sw.seconds, sw.warmup_s) == (
        QUICK_REPORT["speeds"], QUICK_REPORT["envs_per_speed"], QUICK_REPORT["seconds"], QUICK_REPORT["warmup_s"])
    assert (quick.ramp_seconds, quick.terrains, quick.terrain_speeds) == (
        QUICK_REPORT["ramp_seconds"], QUICK_REPORT["terrains"], QUICK_REPORT["terrain_speeds"])
    assert any(s > 2.2 for s in sw.speeds) and set(quick.terrain_speeds) <= set(sw.speeds)  # OOD kept; flat reused
    assert sw.seconds > sw.warmup_s
    full = ReportConfig()
    assert full.profiled() is full  # without --quick nothing changes
    assert report_env_seconds(quick, 2) < report_env_seconds(full, 2) / 10
    assert report_env_seconds(quick, 2) / REPORT_SIM_RATE <= 90  # about a minute for a grown policy and its seed
    # a given option wins over the profile
    given = ReportConfig(quick=True, sweep=SweepConfig(speeds=REPORT_SPEEDS, envs_per_speed=8), terrains=())
    mixed = given.profiled()
    assert mixed.sweep.envs_per_speed == 8 and mixed.terrains == () and mixed.sweep.speeds == QUICK_REPORT["speeds"]
    assert report_plan(quick, ["grown", "seed"])[0].startswith("plan: 2 policies") and len(report_plan(quick, ["g"])) == 1


def test_report_quick_on_the_command_line(tmp_path):
    policy = tmp_path / "p.onnx"
    policy.write_bytes(b"")
    cmd = cli.parse(["report", "--policy", str(policy), "--quick", "--envs", "8"])
    resolved = cmd.resolved().report
    assert resolved.quick and resolved.sweep.envs_per_speed == 8 and resolved.sweep.seconds == QUICK_REPORT["seconds"]
    check_options(cmd)  # quick's 8 s rollouts against its own 3 s warm-up, not the full report's 5 s
    cmd = cli.parse(["report", "--policy", str(policy), "--quick", "--seconds", "4"])
    check_options(cmd)


def test_the_plan_is_printed_before_any_rollout(tmp_path, monkeypatch, capsys):
    import gaitspan.eval.report as report

    def stop(*args, **kwargs):
        raise RuntimeError("no rollout in this test")

    monkeypatch.setattr(report, "evaluate", stop)
    cfg = dataclasses.replace(ReportConfig(quick=True).profiled(), include_seed=False)
    with pytest.raises(RuntimeError, match="no rollout"):
        report.write_report([("seed", Path("seed.onnx"))], cfg, tmp_path, "gaitspan report ...")
    assert capsys.readouterr().out.startswith("plan: 1 policy (seed) x [sweep 5 speeds x 2 envs x 8 s")


def test_the_grow_summary_suggests_the_quick_report_first():
    from gaitspan.eval.summary import format_summary

    cfg = SweepConfig(speeds=(0.5, 2.0), envs_per_speed=4, seconds=10.0, warmup_s=5.0)
    row = {"mean_forward_velocity": 0.5, "fall_rate": 0.0}
    text = format_summary("g1_29dof", Path("runs/grow/policy.pt"), Path("seed.onnx"), cfg,
                          {"grown": {0.5: row, 2.0: row}, "seed": {0.5: row, 2.0: row}})
    after = text.split("next:\n", 1)[1].splitlines()
    assert after[0].startswith("  gaitspan report --robot g1_29dof --policy grown=runs/grow/policy.pt --quick --out "
                               "runs/grow/report-quick") and after[0].endswith("s")
    assert "--quick" not in after[1] and "the full report, about 12 min" in after[1]


def test_variant_timesteps_match_the_simulations():
    from gaitspan.eval import sim2sim

    assert set(VARIANT_TIMESTEPS) == set(sim2sim.VARIANTS)
    for name, variant in sim2sim.VARIANTS.items():
        assert VARIANT_TIMESTEPS[name] == (variant.timestep or 0.005), name
