"""Training snapshots and the learning-speed yardstick (benchmarks/learning_speed.py)."""

import dataclasses
import importlib.util
import json
import sys
from pathlib import Path

import pytest
import torch

from gaitspan.train.snapshots import list_snapshots, read_snapshot, read_snapshot_train, write_snapshot

REPO = Path(__file__).resolve().parents[2]


def _bench():
    if "learning_speed" not in sys.modules:  # registered first: its dataclasses look their module up
        spec = importlib.util.spec_from_file_location("learning_speed", REPO / "benchmarks" / "learning_speed.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module
        spec.loader.exec_module(module)
    return sys.modules["learning_speed"]


# ------------------------------------------------------------------------------------------ snapshots
def test_snapshots_round_trip_sorted_by_step_and_atomic(tmp_path):
    payload = {"kind": "gaitspan", "robot": "toy", "w": torch.arange(3.0), "seed_onnx": b"\x00\x01"}
    for step, env_steps in ((1200, 76800), (30, 1920), (400, 25600)):  # written out of order
        write_snapshot(tmp_path, payload, global_step=step, env_steps=env_steps, wall_clock_s=step * 0.5,
                       algo="fastsac")
    (tmp_path / "snapshots" / ".step_000002000.pt.123.tmp").write_bytes(b"half")  # a write in progress
    (tmp_path / "snapshots" / "step_notes.pt").write_bytes(b"")  # not a snapshot name
    paths = list_snapshots(tmp_path)
    assert [p.name for p in paths] == ["step_000000030.pt", "step_000000400.pt", "step_000001200.pt"]
    assert read_snapshot_train(paths[2]) == {"global_step": 1200, "env_steps": 76800, "wall_clock_s": 600.0,
                                             "algo": "fastsac"}
    full = read_snapshot(paths[0])  # the payload comes back whole, next to its "train" entry
    assert torch.equal(full["w"], torch.arange(3.0)) and full["seed_onnx"] == b"\x00\x01"
    assert "train" not in payload  # the caller's dict is left alone
    assert list_snapshots(tmp_path / "missing") == []


def test_read_snapshot_rejects_a_plain_policy_file(tmp_path):
    torch.save({"kind": "gaitspan"}, tmp_path / "policy.pt")
    with pytest.raises(ValueError, match="not a training snapshot"):
        read_snapshot_train(tmp_path / "policy.pt")


def test_a_snapshot_that_cannot_be_evaluated_is_reported_and_left_for_the_next_pass(tmp_path):
    bench = _bench()
    write_snapshot(tmp_path, {"kind": "gaitspan", "robot": "no_such_robot"}, global_step=5, env_steps=320,
                   wall_clock_s=1.0, algo="fastsac")
    logs = []
    cache = bench.update_run(tmp_path, bench.EvalSet(), seed_baseline=False, log=logs.append)
    assert cache["series"] == [] and len(logs) == 1 and "skipping" in logs[0] and "step_000000005.pt" in logs[0]
    assert not (tmp_path / "learning_speed.json").exists()


# ------------------------------------------------------------------------------------------ time to target
def _entry(hours, steps, track2, flight2, falls2, track05=0.2, flight05=0.0):
    return {"wall_clock_s": hours * 3600, "env_steps": steps, "global_step": steps // 64,
            "metrics": {"2": {"tracking_error": track2, "mean_flight_time": flight2, "fall_rate": falls2},
                        "0.5": {"tracking_error": track05, "mean_flight_time": flight05, "fall_rate": 0.0}}}


def test_time_to_target_is_the_first_snapshot_meeting_all_three_conditions():
    bench = _bench()
    series = [
        _entry(0.1, 6400, 1.2, 0.02, 0.0),
        _entry(0.5, 32000, 0.25, 0.03, 0.0),  # tracks, but no flight yet
        _entry(1.0, 64000, 0.28, 0.06, 0.125),  # flies, but falls 12.5 %
        _entry(1.5, 96000, None, None, 1.0),  # every env fell: metrics null -> not met
        _entry(2.0, 128000, 0.30, 0.05, 0.0),  # exactly on every bound: met
        _entry(2.5, 160000, 0.2, 0.08, 0.0),
    ]
    assert bench.time_to_target(list(reversed(series))) == {"wall_clock_s": 7200.0, "env_steps": 128000,
                                                            "global_step": 2000}
    assert bench.time_to_target(series[:4]) is None


def test_walking_check_uses_the_seed_tracking_and_flight_at_half_speed():
    bench = _bench()
    seed = {"0.5": {"tracking_error": 0.15, "mean_flight_time": 0.0, "fall_rate": 0.0}}
    series = [
        _entry(1.0, 64000, 0.2, 0.08, 0.0, track05=0.25),  # walks 0.10 worse than the seed
        _entry(2.0, 128000, 0.2, 0.08, 0.0, track05=0.18, flight05=0.04),  # hops while walking
        _entry(3.0, 192000, 0.2, 0.08, 0.0, track05=0.19, flight05=0.02),
    ]
    assert bench.time_to_target(series)["wall_clock_s"] == 3600.0
    assert bench.time_to_target(series, seed_metrics=seed)["wall_clock_s"] == 3 * 3600.0


def test_time_to_run_record_lists_every_seed_and_the_median(tmp_path):
    bench = _bench()
    seed = {"0.5": {"tracking_error": 0.15, "mean_flight_time": 0.0, "fall_rate": 0.0}}
    runs = []
    for rng_seed, series in ((0, [_entry(1.0, 64000, 0.2, 0.08, 0.0, track05=0.16)]),
                             (1, [_entry(1.0, 64000, 0.9, 0.0, 0.0), _entry(2.0, 128000, 0.2, 0.06, 0.0)]),
                             (2, [_entry(1.0, 64000, 0.9, 0.0, 0.0)])):
        run_dir = tmp_path / f"s{rng_seed}"
        run_dir.mkdir()
        command = f"gaitspan grow --preset cpu --seconds 14400 --seed {rng_seed} --out {run_dir}"
        (run_dir / "config.json").write_text(json.dumps({"command": command,
                                                         "grow": {"preset": "cpu", "seed": rng_seed}}))
        runs.append({"run_dir": str(run_dir), "series": series,
                     "time_to_target_with_walking": bench.time_to_target(series, seed_metrics=seed)})
    record = bench.time_to_run_record({"eval": {}, "targets": {}, "runs": runs}, machine="2 cores", load=1)
    assert record["preset"] == "cpu" and record["load"] == 1 and len(record["command"]) == 3
    assert [(r["seed"], r["reached"], r["time_to_target_s"], r["env_steps_to_target"]) for r in record["runs"]] == [
        (0, True, 3600.0, 64000), (1, True, 7200.0, 128000), (2, False, None, None)]
    assert record["median_time_to_target_s"] == 7200.0  # the run that never reached counts as the slowest
    runs[1]["time_to_target_with_walking"] = None
    assert bench.time_to_run_record({"eval": {}, "targets": {}, "runs": runs}, "2 cores", 1)[
        "median_time_to_target_s"] is None  # two of three never reached


def test_confirmation_hands_on_to_the_next_passing_snapshot_and_caches(tmp_path, monkeypatch):
    """A yardstick pass that falls on the larger eval set is not the time to target; the next passing snapshot
    that also passes there is. Each snapshot is confirmed once (cached)."""
    bench = _bench()
    seed = {"0.5": {"tracking_error": 0.15, "mean_flight_time": 0.0, "fall_rate": 0.0}}
    series = [_entry(1.0, 64000, 0.9, 0.0, 0.0), _entry(2.0, 128000, 0.28, 0.07, 0.0),
              _entry(3.0, 192000, 0.27, 0.07, 0.0), _entry(4.0, 256000, 0.26, 0.07, 0.0)]
    for i, e in enumerate(series):
        e["snapshot"] = f"step_{i}.pt"
    confirm = {"step_1.pt": _entry(0, 0, 0.28, 0.07, 0.19)["metrics"],  # 19 % falls on 32 envs x 20 s
               "step_2.pt": _entry(0, 0, 0.29, 0.06, 0.03)["metrics"]}
    calls = []
    monkeypatch.setattr(bench, "read_snapshot", lambda path: {"robot": "g1_29dof"})
    monkeypatch.setattr(bench, "evaluate_seed", lambda payload, eval_set: {"source": "s", "metrics": seed})
    monkeypatch.setattr(bench, "evaluate_policy_file",
                        lambda path, robot, eval_set: calls.append(path.name) or confirm[path.name])
    run = {"run_dir": str(tmp_path), "robot": "g1_29dof", "series": series,
           "seed_baseline": {"source": "s", "metrics": seed}}
    got = bench.confirm_time_to_target(run, log=lambda msg: None)
    assert (got["snapshot"], got["wall_clock_s"], got["env_steps"]) == ("step_2.pt", 3 * 3600.0, 192000)
    assert calls == ["step_1.pt", "step_2.pt"]
    assert bench.confirm_time_to_target(run, log=lambda msg: None)["snapshot"] == "step_2.pt"
    assert calls == ["step_1.pt", "step_2.pt"]  # cached: nothing evaluated twice
    confirm["step_2.pt"] = confirm["step_1.pt"]
    (tmp_path / bench.CONFIRM_NAME).unlink()
    calls.clear()
    confirm["step_3.pt"] = confirm["step_1.pt"]
    assert bench.confirm_time_to_target(run, log=lambda msg: None) is None  # none passes on the larger set
    assert calls == ["step_1.pt", "step_2.pt", "step_3.pt"]


# ------------------------------------------------------------------------------------------ figure
def test_plot_writes_a_png_from_synthetic_runs(tmp_path):
    bench = _bench()
    seed = {"source": "seed.onnx", "metrics": {f"{s:g}": {"tracking_error": 0.3 * s, "mean_flight_time": 0.0,
                                                          "fall_rate": 0.0} for s in (0.5, 1.0, 1.5, 2.0)}}

    def run(label, rate):
        series = []
        for i in range(6):
            m = {f"{s:g}": {"tracking_error": s * 0.6 / (1 + rate * i), "mean_flight_time": 0.015 * rate * i,
                            "fall_rate": 0.0} for s in (0.5, 1.0, 1.5, 2.0)}
            series.append({"wall_clock_s": 600.0 * i, "env_steps": 40000 * i, "global_step": 625 * i, "metrics": m})
        return {"label": label, "robot": "g1_29dof", "seed_baseline": seed, "series": series,
                "time_to_target": bench.time_to_target(series)}

    runs = [run("slow", 0.5), run("fast", 1.5), {"label": "empty", "robot": None, "seed_baseline": None,
                                                 "series": [], "time_to_target": None}]
    assert runs[1]["time_to_target"] is not None and runs[0]["time_to_target"] is None
    for axis in ("hours", "steps"):
        png = bench.plot_learning_speed(runs, tmp_path / f"ls_{axis}.png", axis)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_gait_table_has_one_row_per_snapshot_with_the_fast_and_walking_metrics(tmp_path, monkeypatch):
    bench = _bench()
    fast = {"tracking_error": 0.2514, "mean_flight_time": 0.056, "flight_fraction": 0.217, "stride_frequency": 3.16,
            "touchdown_asymmetry": 0.29, "duty_factor": 0.41, "mean_power": 529.4, "fall_rate": 0.0}
    old = {name: value for name, value in fast.items() if name != "touchdown_asymmetry"}  # cached before session 12
    series = [{"wall_clock_s": 5400.0, "env_steps": 6_600_000, "global_step": 1,
               "metrics": {"2": fast, "0.5": {"tracking_error": 0.177, "mean_flight_time": 0.02}}},
              {"wall_clock_s": 7200.0, "env_steps": 8_000_000, "global_step": 2,
               "metrics": {"2": {"tracking_error": None}, "0.5": {}}}]  # all fell at 2.0: no gait metrics
    table = bench.gait_table("t1", series).splitlines()
    assert table[0] == "### t1" and len(table) == 6  # heading, blank, header, rule, two rows
    assert table[4] == "| 1.50 | 6.6 | 0.251 | 0.056 | 0.217 | 3.16 | 0.29 | 0.41 | 529 | 0.00 | 0.177 | 0.020 |"
    assert table[5] == "| 2.00 | 8.0 | " + " | ".join(["-"] * 10) + " |"
    marked = bench.gait_table("t1", [dict(series[0], metrics={"2": old, "0.5": {}})]).splitlines()
    assert "| 3.16\u2020 | - |" in marked[4] and marked[-1].startswith("\u2020 evaluated before session 12")
    summary = {"eval": bench.EvalSet().key(), "targets": dataclasses.asdict(bench.Targets()),
               "runs": [{"label": "t1", "series": series}]}
    monkeypatch.setattr(bench, "plot_learning_speed", lambda runs, path, *a, **k: path)  # the table is under test
    bench.write_outputs(summary, tmp_path)
    assert (tmp_path / "gait_table.md").read_text().splitlines()[4] == table[4]
    cache = tmp_path / "run"
    cache.mkdir()
    (cache / "learning_speed.json").write_text(json.dumps({"series": series}))
    gait_script = sys.modules["gait_table"]
    assert gait_script.main([str(cache)]) == 0 and gait_script.main([str(tmp_path / "none")]) == 2


# ------------------------------------------------------------------------------------------ real evaluation
def _fresh_g1_payload(seed_file: Path) -> dict:
    """What a G1-29 growth run snapshots at step 0: the composed actor around the released seed, as save_policy
    writes it (robot and env entries included)."""
    from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv
    from gaitspan.policies.gaitspan_actor import GaitSpanActor, GaitSpanActorConfig, gaitspan_payload
    from gaitspan.policies.seed import SeedPolicy

    cfg = GaitSpanActorConfig(residual_hidden_dims=(32, 16))
    env = LocomotionEnv(EnvConfig(robot="g1_29dof", num_envs=1, nthread=1, wave_scales=cfg.wave_scales))
    actor = GaitSpanActor(SeedPolicy.from_onnx(seed_file, layout=env.layout), env.layout, env.num_obs,
                          env.num_actions, cfg)
    payload = gaitspan_payload(actor, None, env.action_bounds, seed_file=seed_file)
    payload["robot"], payload["env"] = "g1_29dof", {"wave_scales": list(cfg.wave_scales)}
    return payload


def test_real_snapshots_evaluate_once_on_the_same_fixed_eval_set(tmp_path):
    """Two snapshots of the same policy (different train entries) get identical metrics: the eval set is fixed;
    a second pass evaluates nothing, a new snapshot only itself."""
    from gaitspan.assets import MissingAssetError, find_asset

    try:
        seed_file = find_asset("seeds/holosoma/fastsac_g1_29dof.onnx")
        find_asset("robots/unitree_g1/g1_29dof.xml")
    except MissingAssetError as err:
        pytest.skip(str(err))
    torch.set_num_threads(1)
    bench = _bench()
    payload = _fresh_g1_payload(seed_file)
    run = tmp_path / "run"
    write_snapshot(run, payload, global_step=100, env_steps=6400, wall_clock_s=300.0, algo="fastsac")
    write_snapshot(run, payload, global_step=200, env_steps=12800, wall_clock_s=600.0, algo="fastsac")
    eval_set = bench.EvalSet(speeds=(0.5, 2.0), envs=2, seconds=0.6, warmup_s=0.2, seed=3, threads=1)
    logs = []
    cache = bench.update_run(run, eval_set, seed_baseline=True, log=logs.append)
    assert [e["global_step"] for e in cache["series"]] == [100, 200]
    assert cache["robot"] == "g1_29dof" and cache["seed_baseline"]["source"] == "fastsac_g1_29dof.onnx"
    first, second = cache["series"]
    assert first["metrics"] == second["metrics"]  # same policy, same fixed eval set
    assert second["wall_clock_s"] == 600.0 and second["env_steps"] == 12800 and second["algo"] == "fastsac"
    assert set(first["metrics"]) == {"0.5", "2"}
    m = first["metrics"]["2"]
    assert m["fall_rate"] in (0.0, 0.5, 1.0) and m["mean_forward_velocity"] is not None
    assert len(logs) == 3  # the seed and two snapshots

    logs.clear()
    again = bench.update_run(run, eval_set, log=logs.append)
    assert logs == [] and again["series"] == cache["series"]  # read from RUN_DIR/learning_speed.json
    write_snapshot(run, payload, global_step=300, env_steps=19200, wall_clock_s=900.0, algo="ppo")
    third = bench.update_run(run, eval_set, log=logs.append)
    assert len(logs) == 1 and [e["algo"] for e in third["series"]] == ["fastsac", "fastsac", "ppo"]
    on_disk = json.loads((run / "learning_speed.json").read_text())
    assert on_disk["eval"]["envs"] == 2 and len(on_disk["series"]) == 3
    summary = bench.collect([run], ["grown"], eval_set)  # from the cache: nothing is evaluated again
    written = bench.write_outputs(summary, tmp_path / "out")
    assert [p.name for p in written] == ["learning_speed.json", "gait_table.md", "learning_speed.png",
                                          "learning_speed_steps.png"]
    out = json.loads(written[0].read_text())
    assert out["runs"][0]["label"] == "grown" and len(out["runs"][0]["series"]) == 3
    assert out["runs"][0]["seed_baseline"]["metrics"] == cache["seed_baseline"]["metrics"]
    with pytest.raises(SystemExit, match="another eval set"):
        bench.update_run(run, bench.EvalSet(speeds=(0.5, 2.0), envs=4, seconds=0.6, warmup_s=0.2, seed=3))
