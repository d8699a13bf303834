"""`gaitspan compare`: every method trains a few steps, the results have the promised shape, a second call
skips finished methods; the baselines' actors and policies behave as documented."""

from __future__ import annotations

import csv
import importlib.util
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from gaitspan.algos.fastsac import FastSAC, FastSACConfig
from gaitspan.algos.replay import TransitionBatch
from gaitspan.config.compare import GROUPS, METHOD_NAMES
from gaitspan.config.grow import PRESETS
from gaitspan.policies.baselines import (
    BaselinePolicy,
    FinetuneActor,
    ResidualBound,
    MultiExpertPolicy,
    ScratchResidualActor,
    ScratchResidualConfig,
    TrainableMLP,
    baseline_payload,
    build_actor,
    load_baseline_policy,
    multi_experts_payload,
)
from gaitspan.safe_io import load_plain
from gaitspan.envs.vec_env import REWARD_STATE_KEY
from gaitspan.train.baselines import EnergyPenaltyEnv, budget_reached, budget_spent, mark_budget

LOW, HIGH = torch.full((29,), -4.0), torch.full((29,), 4.0)


def test_finetune_actor_is_the_seed_at_init_and_trainable(g1_seed):
    torch.manual_seed(0)
    seed = g1_seed
    net = TrainableMLP.from_frozen(seed.actor)
    obs = torch.randn(64, 100)
    assert torch.allclose(net(obs), seed(obs), atol=1e-5)
    policy = BaselinePolicy(FinetuneActor(net), None, LOW, HIGH, ["j"] * 29)
    # FastSAC's deterministic action of the composed actor: the seed, clipped into the training box
    assert torch.allclose(policy(obs), seed(obs).clamp(-4.0, 4.0), atol=1e-5)
    assert list(seed.parameters()) == [] and all(p.requires_grad for p in net.parameters())


def _agent(actor, num_obs: int) -> FastSAC:
    cfg = FastSACConfig(critic_hidden_dims=(32,), batch_size=32, actor_warmup_updates=0, policy_frequency=1,
                        use_symmetry=False, num_atoms=11)
    return FastSAC(num_obs, num_obs + 2, 29, cfg, action_low=LOW, action_high=HIGH, actor=actor)


def _batch(num_obs: int, n: int = 32) -> TransitionBatch:
    return TransitionBatch(obs=torch.randn(n, num_obs), priv_obs=torch.randn(n, num_obs + 2),
                           actions=torch.rand(n, 29) * 8 - 4, rewards=torch.randn(n), terminals=torch.zeros(n),
                           next_obs=torch.randn(n, num_obs), next_priv_obs=torch.randn(n, num_obs + 2))


def test_trainable_bases_move_under_fastsac(g1_seed):
    torch.manual_seed(0)
    finetune = FinetuneActor(TrainableMLP.from_frozen(g1_seed.actor))
    residual = ScratchResidualActor(ScratchResidualConfig(obs_dim=100, action_dim=29, hidden_dims=(16,),
                                                          residual_range=0.5, residual_range_run=4.0), LOW, HIGH)
    for actor, base in ((finetune, finetune.net.layers[0].weight), (residual, residual.base[-1].weight)):
        before = base.detach().clone()
        agent = _agent(actor, 100)
        assert agent.composed
        agent.update(_batch(100))
        assert not torch.equal(before, base.detach())  # the base is trained, unlike GaitSpan's frozen seed


def test_scratch_residual_bound_follows_the_commanded_speed():
    actor = ScratchResidualActor(ScratchResidualConfig(obs_dim=6, action_dim=2, hidden_dims=(4,), residual_range=0.5,
                                                       residual_range_run=4.0, command_columns=(0, 1)),
                                 -torch.ones(2), torch.ones(2))
    obs = torch.zeros(2, 6)
    obs[1, 0] = 2.2  # far above the gate centre (1.1 m/s, width 0.1): g_dyn ~ 1
    bound = actor.residual_bound(obs)
    assert torch.allclose(bound[0], torch.full((2,), 0.5 + 3.5 * torch.sigmoid(torch.tensor(-11.0)).item()))
    assert torch.allclose(bound[1], torch.full((2,), 4.0), atol=1e-3)
    assert torch.equal(actor.forward_parts(obs, obs)["a_wave"], torch.zeros(2, 2))  # zero output layer: box centre


def test_finetune_noise_follows_gaitspans_residual_bound(g1_seed):
    bound = ResidualBound(walk=0.1, run=1.5, command_columns=(0, 1))
    actor = FinetuneActor(TrainableMLP.from_frozen(g1_seed.actor), noise_bound=bound)
    obs = torch.zeros(2, 100)
    obs[1, 0] = 2.0  # far above the gate centre (1.1 m/s, width 0.1)
    parts = actor.forward_parts(obs, obs)
    gate = torch.sigmoid(torch.tensor([-11.0, 9.0]))  # (|v| - 1.1) / 0.1 at 0 and 2 m/s
    assert torch.allclose(parts["residual_scale"], (0.1 + 1.4 * gate)[:, None].expand(2, 29))
    assert torch.equal(parts["mean"], torch.zeros(2, 29))  # the bound scales the noise only: the mean is the net's


def _constant_expert(value: float) -> dict:
    config = {"obs_dim": 4, "action_dim": 2, "hidden_dims": [3], "layer_norm": True, "log_std_min": -5.0,
              "log_std_max": 0.0}
    actor = build_actor("gaussian", config, (-2 * torch.ones(2), 2 * torch.ones(2)))
    with torch.no_grad():
        actor.mean_head.bias.fill_(value)  # zero weights: the mean is this value for every observation
    return baseline_payload(actor, "gaussian", config, None, (-2 * torch.ones(2), 2 * torch.ones(2)), ["a", "b"], "r")


def test_multi_experts_switch_by_commanded_forward_speed(tmp_path):
    bands = ((0.0, 0.8), (0.8, 1.5), (1.5, 2.2))
    payload = multi_experts_payload([_constant_expert(v) for v in (-1.0, 0.0, 1.0)], bands, command_column=1,
                                    command_scale=2.0, robot="r")
    torch.save(payload, tmp_path / "policy.pt")
    policy = load_baseline_policy(torch.load(tmp_path / "policy.pt", weights_only=True))
    assert isinstance(policy, MultiExpertPolicy)
    speeds = torch.tensor([0.3, 0.8, 1.0, 1.5, 2.0, 2.5, -0.2])
    obs = torch.zeros(len(speeds), 4)
    obs[:, 1] = 2.0 * speeds  # the command as the observation holds it (times its scale)
    expected_expert = torch.tensor([0, 1, 1, 2, 2, 2, 0])
    assert torch.equal(policy.expert_index(obs), expected_expert)
    expected = 2.0 * torch.tanh(torch.tensor([-1.0, 0.0, 1.0]))[expected_expert]  # centre 0 + half 2 * tanh(mean)
    assert torch.allclose(policy(obs), expected[:, None].expand(-1, 2))


def test_energy_penalty_is_mechanical_energy_of_the_step():
    torque = torch.tensor([[1.0, -2.0], [3.0, 4.0]])
    dof_vel = torch.tensor([[2.0, 1.0], [1.0, 1.0]])
    done = torch.tensor([False, True])
    terms = {"alive": torch.ones(2)}
    step = lambda actions, parts=None: (None, None, torch.ones(2), done,  # noqa: E731
                                        {"step_state": {"dof_vel": dof_vel}, "reward_terms": dict(terms)})
    env = SimpleNamespace(sim=SimpleNamespace(actuator_force=torque), dt=0.02, step=step)
    _, _, reward, _, info = EnergyPenaltyEnv(env, weight=0.5).step(torch.zeros(2, 2))
    # env 0: |1*2| + |-2*1| = 4 W over 0.02 s = 0.08 J, times 0.5; env 1 ended (its sim holds the reset state)
    assert torch.allclose(reward, torch.tensor([1.0 - 0.5 * 0.08, 1.0]))
    assert torch.isclose(info["metrics"]["energy_power_w"], torch.tensor(2.0))
    assert torch.equal(info["reward_terms"]["alive"] + info["reward_terms"]["energy"], reward)  # they sum to it


def test_budget_marks(tmp_path):
    assert not budget_spent(tmp_path, 10, None)  # nothing there
    (tmp_path / "policy.pt").write_bytes(b"")
    mark_budget(tmp_path, 10, None)
    assert budget_spent(tmp_path, 10, None) and budget_spent(tmp_path, 5, None)
    assert not budget_spent(tmp_path, 20, None) and not budget_spent(tmp_path, 10, 60.0)  # a larger budget trains on
    assert budget_reached({"global_step": 10, "wall_clock_s": 1.0}, 10, None)
    assert not budget_reached({"global_step": 7, "wall_clock_s": 1.0}, 10, 60.0)  # interrupted before both


def test_compare_parses_without_torch():
    code = ("import sys; from gaitspan.cli import parse; cmd = parse(['compare', '--methods', 'seed', 'amp', "
            "'--steps', '3']); assert cmd.methods == ('seed', 'amp') and cmd.steps == 3; "
            "assert 'torch' not in sys.modules and 'mujoco' not in sys.modules")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr


def test_compare_needs_a_budget(tmp_path, capsys):
    from gaitspan.cli import main

    assert main(["compare", "--methods", "seed", "--out", str(tmp_path)]) == 2
    assert "no budget" in capsys.readouterr().err


def test_every_method_trains_a_few_steps_and_a_second_call_skips_them(tmp_path, capsys, g1_seed):
    from gaitspan.cli import main

    out = tmp_path / "compare"
    speeds = ("0.5", "2.5")
    # --preset cpu: every method trains with PPO (24 steps = one rollout per env, then one update)
    args = ["compare", "--robot", "g1_29dof", "--methods", *METHOD_NAMES, "--steps", "24", "--envs", "2",
            "--threads", "1", "--torch-threads", "1", "--actor-warmup-updates", "0", "--speeds", *speeds,
            "--eval-envs", "1", "--eval-seconds", "0.2", "--eval-warmup", "0.1", "--amp-reference-seconds", "0.4",
            "--amp-reference-envs", "2", "--out", str(out)]
    assert main(args) == 0
    first = capsys.readouterr().out

    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert list(rows[0]) == ["method", "speed", "tracking_error", "mean_flight_time", "fall_rate", "mean_power"]
    assert sorted((r["method"], r["speed"]) for r in rows) == sorted((m, s) for m in METHOD_NAMES for s in speeds)
    for r in rows:
        assert 0.0 <= float(r["fall_rate"]) <= 1.0
        assert float(r["mean_power"]) >= 0.0 and float(r["mean_flight_time"]) >= 0.0

    for group in GROUPS:  # every group has a method besides gaitspan here: all six are drawn
        slug = group.lower().replace(" ", "_")
        for metric in ("tracking_error", "mean_flight_time"):
            assert (out / "figures" / f"{slug}_{metric}.png").is_file(), (group, metric)
    page = (out / "report.html").read_text()
    assert page.count("src='data:image/png;base64,") == 2 * len(GROUPS) and "src='http" not in page
    assert all(f">{m}<" in page for m in METHOD_NAMES)

    trained = [m for m in METHOD_NAMES if m not in ("seed", "slip3", "multi_experts")]  # slip3 shares gaitspan's run
    assert not (out / "slip3").exists()
    for method in trained:
        state = torch.load(out / method / "last.pt", weights_only=True)
        assert state["global_step"] == 24 and state["agent"]["num_gradient_steps"] > 0, method
    for k in range(3):  # one expert per band, each a third of the budget (8 steps: one 24-step rollout)
        assert torch.load(out / "multi_experts" / f"expert_{k}" / "last.pt", weights_only=True)["global_step"] == 24
    finetuned = torch.load(out / "finetune" / "policy.pt", weights_only=True)
    walk_bound = PRESETS["cpu"].actor.residual_range  # finetune's noise scales with GaitSpan's walking bound
    assert finetuned["train"]["algo"] == "ppo" and finetuned["arch_config"]["noise_bound"]["walk"] == walk_bound
    first_layer = finetuned["actor_state_dict"]["net.layers.0.weight"]
    assert not torch.allclose(first_layer, TrainableMLP.from_frozen(g1_seed.actor).layers[0].weight)  # trained
    reference = torch.load(out / "amp" / "amp_reference.pt", weights_only=True)["pairs"]
    assert reference.shape[1] == 2 * (29 + 29 + 3 + 3 + 3) and len(reference) > 0
    assert "disc" in torch.load(out / "amp" / "last.pt", weights_only=True)["env"][REWARD_STATE_KEY]
    assert "skipped" not in first

    policies = {m: (out / m / "policy.pt").stat().st_mtime_ns for m in trained + ["multi_experts"]}
    assert main(args) == 2  # an existing comparison continues only with --resume
    assert "--resume" in capsys.readouterr().err
    assert main([*args, "--resume"]) == 0
    second = capsys.readouterr().out
    assert second.count("skipped (budget spent)") == len(METHOD_NAMES) - 2  # all but the seed and slip3
    assert "slip3: gaitspan's run" in first and "slip3: gaitspan's run" in second
    assert second.count("eval reused") == len(METHOD_NAMES) and "runner]" not in second
    assert {m: (out / m / "policy.pt").stat().st_mtime_ns for m in policies} == policies


@pytest.mark.parametrize("kind", ["baseline", "multi_experts"])
def test_baseline_files_load_with_weights_only(tmp_path, kind):
    from gaitspan.policies.loading import _read_checkpoint

    expert = _constant_expert(0.5)
    payload = expert if kind == "baseline" else multi_experts_payload([expert], ((0.0, 2.2),), 0, 1.0, "r")
    torch.save(payload, tmp_path / "p.pt")
    assert _read_checkpoint(tmp_path / "p.pt")["kind"] == kind  # plain data: weights_only=True reads it


def test_every_compare_option_has_its_own_help(help_entries):
    done = subprocess.run([sys.executable, "-m", "gaitspan", "compare", "--help"], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    entries = help_entries(done.stdout)
    assert {"--methods", "--seconds", "--steps", "--eval-envs", "--speeds", "--out", "--seed-policy",
            "--terrain", "--backend", "--device", "--repeats"} <= set(entries)
    assert "released Holosoma seed" in entries["--seed-policy"] and "_rK" in entries["--repeats"]
    for flag, text in entries.items():
        assert not text.startswith(("(default", "(required")), (flag, text)


def test_every_ablation_trains_something_different(tmp_path):
    """No two GaitSpan ablations may train the same actor on the same objective (session 4's vanilla was
    hslip_only under another name); only slip3 is gaitspan's configuration, and shares its run."""
    import dataclasses
    import json

    from gaitspan.config.compare import GROW_FLAGS, SAME_RUN, Compare
    from gaitspan.train.comparison_runs import grow_config

    cfg = Compare(steps=24, out=tmp_path)
    effective = {}
    for method in GROW_FLAGS:
        grow = grow_config(cfg, method, tmp_path / method).resolved()
        actor = grow.actor_config()
        env = dataclasses.asdict(grow.env_config(actor.wave_scales))
        effective[method] = json.dumps([actor.to_dict(), env, dataclasses.asdict(grow.anchor)], sort_keys=True,
                                       default=str)
    same = {}
    for method, key in effective.items():
        same.setdefault(key, []).append(method)
    assert sorted(sorted(group) for group in same.values() if len(group) > 1) == sorted(
        sorted([a, b]) for a, b in SAME_RUN.items())
    vanilla = grow_config(cfg, "vanilla", tmp_path).resolved()
    assert vanilla.actor_config().variant == "vanilla" and vanilla.env_config().rewards.hslip is None


# What each SA ablation set before it named its terms: zero weights (the manager drops zero weights too).
SA_ABLATIONS_BY_WEIGHT = {
    "no_seed_anchor": {"seed_anchor": 0.0}, "no_residual_compactness": {"residual": 0.0},
    "no_self_similarity": {"self_similarity": 0.0}, "no_temporal": {"temporal": 0.0},
    "no_sa": {"lambda_sa": 0.0, "coefficient": 0.0},
}


def test_sa_ablations_switch_terms_off_by_name_and_train_as_their_zero_weights_did(tmp_path):
    """Each SA ablation names the terms it switches off; the SA table it trains with (names, weights, gates), its
    coefficient anchor and its prototype updates are those of the zero weights it set before."""
    import dataclasses

    from gaitspan.config.compare import Compare
    from gaitspan.rewards.objective import SelfAnchorTerms
    from gaitspan.train.comparison_runs import grow_config
    from gaitspan.train.objective import CoefficientAnchorLoss

    actor = SimpleNamespace(cfg=SimpleNamespace(composition="additive"), num_waves=4)  # what the anchor loss reads

    def trained(anchor):
        sa = SelfAnchorTerms(anchor, 0.02, 2, 3, torch.zeros(3))
        table = {name: (term.func, term.weight, term.gate, {k: type(v) if isinstance(v, torch.nn.Module) else v
                                                             for k, v in term.params.items()})
                 for name, term in sa.manager.terms.items()}  # prototype updates follow sa_self_similarity's entry
        return table, CoefficientAnchorLoss(actor, anchor).weight

    cfg, reference = Compare(steps=24, out=tmp_path), grow_config(Compare(steps=24, out=tmp_path), "gaitspan", tmp_path)
    for method, weights in SA_ABLATIONS_BY_WEIGHT.items():
        anchor = grow_config(cfg, method, tmp_path / method).anchor
        assert anchor.disabled and all(name.startswith("sa_") for name in anchor.disabled), method
        by_name, by_weight = trained(anchor), trained(dataclasses.replace(reference.anchor, **weights))
        assert by_name == by_weight, method
        assert set(by_name[0]) == set(trained(reference.anchor)[0]) - set(anchor.disabled), method
    assert trained(grow_config(cfg, "no_sa", tmp_path).anchor) == ({}, 0.0)


def test_a_method_another_process_trains_is_skipped_not_mixed(tmp_path):
    """Two compare processes over one folder train different methods: each method folder has one owner."""
    from gaitspan.config.compare import Compare
    from gaitspan.run_folder import LOCK_NAME
    from gaitspan.train.comparison_runs import train_method

    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (tmp_path / "vanilla").mkdir()
        (tmp_path / "vanilla" / LOCK_NAME).write_text(f"{sleeper.pid}\n")
        run = train_method(Compare(methods=("vanilla",), steps=24, envs=2, out=tmp_path), "vanilla")
    finally:
        sleeper.kill()
        sleeper.wait()
    assert run == {"policy": None, "status": "skipped (another process is training it)"}
    assert sorted(p.name for p in (tmp_path / "vanilla").iterdir()) == [LOCK_NAME]


# ----------------------------------------------------------------- --seed-policy, --terrain, --backend, --repeats
REPO = Path(__file__).resolve().parents[2]
G1_23_SEED = REPO / "zoo" / "g1_23dof_seed_cpu" / "seed.onnx"  # a project seed of a robot with no released one


def _fake_trainers(monkeypatch) -> dict:
    """Every trainer compare calls records the config it gets ({run folder name: (trainer, Grow)}) and writes
    a policy.pt as a run that reached its budget would (its train entry names the run's RNG seed)."""
    import gaitspan.train.amp as amp
    import gaitspan.train.comparison_runs as compare

    received: dict = {}

    def finish(grow, trainer: str) -> int:
        received[grow.out.name] = (trainer, grow)
        grow.out.mkdir(parents=True, exist_ok=True)
        torch.save({"train": {"global_step": grow.steps, "env_steps": 2 * grow.steps, "wall_clock_s": 0.0,
                              "algo": "ppo", "seed": grow.seed}}, grow.out / "policy.pt")
        return 0

    monkeypatch.setattr(compare, "grow_command", lambda grow, probe=None: finish(grow, "grow"))
    for name in ("train_scratch", "train_scratch_residual", "train_finetune"):
        monkeypatch.setattr(compare, name, lambda grow, name=name: finish(grow, name))
    monkeypatch.setattr(compare, "train_multi_experts", lambda grow, bands, weight: finish(grow, "train_multi_experts"))
    monkeypatch.setattr(amp, "train_amp", lambda grow, cfg: finish(grow, "train_amp"))
    return received


def test_compare_options_reach_every_run_of_every_repeat(tmp_path, monkeypatch):
    """--seed-policy, --terrain, --backend, --device reach the config of every method (the ablations' Grow, the
    baselines' resolved one); repeat k trains in DIR/<method>_r<k>/ with seed --seed + k, under its own lock and
    budget mark; the seed itself is evaluated once, from --seed-policy."""
    from gaitspan.config.compare import Compare
    from gaitspan.run_folder import LOCK_NAME
    from gaitspan.train.comparison_runs import run_name, schedule, train_method

    received = _fake_trainers(monkeypatch)
    seed = tmp_path / "my_seed.onnx"
    seed.write_bytes(b"")  # only a path here: no trainer is real
    out = tmp_path / "compare"
    cfg = Compare(methods=METHOD_NAMES, seed_policy=seed, steps=24, terrain="mixed", backend="warp", device="cuda:1",
                  seed=5, repeats=2, out=out)
    plan = schedule(cfg)
    assert plan[:len(METHOD_NAMES)] == [(m, 0) for m in METHOD_NAMES]  # every method's repeat 0 first
    assert plan[len(METHOD_NAMES):] == [(m, 1) for m in METHOD_NAMES if m != "seed"]

    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:  # another process trains vanilla's repeat 1
        (out / "vanilla_r1").mkdir(parents=True)
        (out / "vanilla_r1" / LOCK_NAME).write_text(f"{sleeper.pid}\n")
        first = {(m, k): train_method(cfg, m, k) for m, k in plan}
    finally:
        sleeper.kill()
        sleeper.wait()
    assert first[("seed", 0)] == {"policy": seed, "status": "frozen seed (evaluated only)"}
    assert first[("vanilla", 1)]["status"] == "skipped (another process is training it)"
    assert first[("vanilla", 0)]["status"].startswith("trained")
    assert first[("slip3", 1)] == {"policy": out / "gaitspan_r1" / "policy.pt",
                                   "status": "gaitspan_r1's run (the same flags)"}
    folders = {run_name(cfg, m, k) for m, k in plan if m != "seed"} - {"vanilla_r1"}
    assert set(received) == folders and "slip3" not in folders and "gaitspan_r1" in folders
    for name, (trainer, grow) in received.items():
        repeat = 1 if name.endswith("_r1") else 0
        assert grow.out == out / name, name
        assert (grow.seed_policy, grow.env.terrain, grow.env.backend, grow.env.device, grow.seed, grow.steps) == (
            seed, "mixed", "warp", "cuda:1", 5 + repeat, 24), name
    assert received["finetune"][0] == "train_finetune" and received["amp_r1"][0] == "train_amp"
    assert received["multi_experts_r1"][0] == "train_multi_experts" and received["scratch"][1].algo == "ppo"
    assert received["vanilla"][0] == "grow" and received["vanilla"][1].actor.variant == "vanilla"

    received.clear()  # a second call: each finished run is skipped on its own, the one that was busy trains now
    second = {(m, k): train_method(cfg, m, k)["status"] for m, k in plan}
    assert set(received) == {"vanilla_r1"} and second[("vanilla", 1)].startswith("trained")
    skipped = [mk for mk, status in second.items() if status == "skipped (budget spent)"]
    assert sorted(skipped) == sorted(mk for mk in plan if mk[0] not in ("seed", "slip3") and mk != ("vanilla", 1))


def _fake_eval(monkeypatch) -> None:
    """compare's eval without rollouts: tracking error 0.1 (seed + 1) x speed for a trained run's policy, 0.05 x
    speed for the seed (an .onnx)."""
    import gaitspan.eval.comparison as results

    def evaluate(cfg, policy, cache_dir, progress=True):
        policy = Path(policy)
        scale = 0.05 if policy.suffix == ".onnx" else 0.1 * (load_plain(policy)["train"]["seed"] + 1)
        return {float(s): {"tracking_error": scale * s, "mean_flight_time": 0.1, "fall_rate": 0.0, "mean_power": 10.0,
                           "dt": 0.02, "ood": s > 2.2} for s in cfg.speeds}, False

    monkeypatch.setattr(results, "evaluate_method", evaluate)


def test_repeats_summarise_mean_min_max_and_one_repeat_keeps_its_format(tmp_path, monkeypatch, capsys,
                                                                         g1_seed_path):
    import json

    from matplotlib.axes import Axes

    from gaitspan.cli import main

    _fake_trainers(monkeypatch)
    _fake_eval(monkeypatch)
    bands = []
    fill_between = Axes.fill_between

    def record_band(self, x, y1, y2, **kwargs):
        bands.append((list(x), list(y1), list(y2)))
        return fill_between(self, x, y1, y2, **kwargs)

    monkeypatch.setattr(Axes, "fill_between", record_band)
    args = ["compare", "--methods", "seed", "scratch", "gaitspan", "--seed-policy", str(g1_seed_path), "--steps",
            "24", "--speeds", "0.5", "2.5", "--no-progress"]

    one = tmp_path / "one"  # one repeat: summary.csv, folders, compare.json as before repeats existed
    assert main([*args, "--out", str(one)]) == 0
    with open(one / "summary.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["method", "speed", "tracking_error", "mean_flight_time", "fall_rate", "mean_power"]
    assert rows[1:] == [["seed", "0.5", "0.025", "0.1", "0", "10"], ["seed", "2.5", "0.125", "0.1", "0", "10"],
                        ["scratch", "0.5", "0.05", "0.1", "0", "10"], ["scratch", "2.5", "0.25", "0.1", "0", "10"],
                        ["gaitspan", "0.5", "0.05", "0.1", "0", "10"], ["gaitspan", "2.5", "0.25", "0.1", "0", "10"]]
    assert not (one / "summary_repeats.csv").exists() and not list(one.glob("*_r1"))
    record = json.loads((one / "compare.json").read_text())
    assert all(sorted(r) == ["policy", "status", "train"] for r in record["methods"].values())
    assert record["config"]["repeats"] == 1 and record["config"]["seed_policy"] == str(g1_seed_path)
    assert "N = 1" in (one / "report.html").read_text() and bands == []  # no band: nothing to spread
    capsys.readouterr()

    three = tmp_path / "three"
    assert main([*args, "--repeats", "3", "--out", str(three)]) == 0
    printed = capsys.readouterr().out
    assert "=== [7/7] gaitspan repeat 2 (seed 2) ===" in printed and printed.count("frozen seed") == 1
    for method in ("scratch", "gaitspan"):  # three runs, three seeds
        seeds = [load_plain(three / name / "policy.pt")["train"]["seed"]
                 for name in (method, f"{method}_r1", f"{method}_r2")]
        assert seeds == [0, 1, 2]
    with open(three / "summary.csv") as f:
        summary = list(csv.DictReader(f))
    stats = [f"{k}_{s}" for k in ("tracking_error", "mean_flight_time", "fall_rate", "mean_power")
             for s in ("mean", "min", "max")]
    assert list(summary[0]) == ["method", "speed", "repeats", *stats]
    scratch = {r["speed"]: r for r in summary if r["method"] == "scratch"}
    # seeds 0, 1, 2: 0.1, 0.2, 0.3 x speed
    assert scratch["2.5"]["repeats"] == "3"
    assert [float(scratch["2.5"][f"tracking_error_{s}"]) for s in ("mean", "min", "max")] == pytest.approx(
        [0.5, 0.25, 0.75])
    assert float(scratch["0.5"]["mean_power_min"]) == float(scratch["0.5"]["mean_power_max"]) == 10.0
    seed_row = next(r for r in summary if r["method"] == "seed" and r["speed"] == "0.5")
    assert seed_row["repeats"] == "1" and seed_row["tracking_error_min"] == seed_row["tracking_error_max"] == "0.025"
    with open(three / "summary_repeats.csv") as f:
        per_repeat = list(csv.DictReader(f))
    assert sorted((r["repeat"], r["seed"]) for r in per_repeat if r["method"] == "gaitspan" and r["speed"] == "0.5") \
        == [("0", "0"), ("1", "1"), ("2", "2")]
    assert [r["seed"] for r in per_repeat if r["method"] == "seed"] == ["", ""]
    page = (three / "report.html").read_text()
    assert "N = 3" in page and "mean of 3 repeats" in page
    record = json.loads((three / "compare.json").read_text())
    assert [r["seed"] for r in record["methods"]["scratch"]["repeats"]] == [0, 1, 2]
    # the figures shade scratch's min-max band of tracking error (flight time: one band per method too)
    assert ([0.5, 2.5], pytest.approx([0.05, 0.25]), pytest.approx([0.15, 0.75])) in bands

    # the one-repeat comparison grows into three with --resume: its runs are repeat 0, only the new ones train
    assert main([*args, "--repeats", "3", "--resume", "--out", str(one)]) == 0
    printed = capsys.readouterr().out
    assert printed.count("skipped (budget spent)") == 2 and printed.count(": trained") == 4
    assert (one / "gaitspan_r2" / "policy.pt").is_file()


@pytest.mark.skipif(importlib.util.find_spec("mujoco_warp") is not None, reason="MuJoCo Warp is installed here")
@pytest.mark.parametrize("command", ["compare", "grow"])
def test_backend_warp_without_mujoco_warp_is_one_line(tmp_path, capsys, command):
    from gaitspan.cli import main

    assert main([command, "--backend", "warp", "--steps", "1", "--out", str(tmp_path / "run")]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --backend warp needs MuJoCo Warp"), lines
    assert "mujoco-warp" in lines[0] and not (tmp_path / "run").exists()  # refused before the folder is claimed


def test_a_robot_without_released_seed_compares_from_seed_policy(tmp_path, capsys):
    """g1_23dof has no released seed: compare refuses in one line naming --seed-policy, and runs from a project
    seed, on mixed terrain, two repeats (the only test here that trains: 24 steps per run)."""
    import json

    from gaitspan.cli import main

    assert G1_23_SEED.is_file()
    out = tmp_path / "compare"
    base = ["compare", "--robot", "g1_23dof", "--methods", "seed", "gaitspan", "--steps", "24", "--envs", "2",
            "--threads", "1", "--torch-threads", "1", "--speeds", "0.5", "--eval-envs", "1", "--eval-seconds", "0.2",
            "--eval-warmup", "0.1", "--no-progress", "--out", str(out)]
    assert main(base) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "g1_23dof has no released walking seed" in err[0] and "--seed-policy" in err[0]
    assert not list(out.glob("*/policy.pt"))  # refused before anything trained

    assert main([*base, "--seed-policy", str(G1_23_SEED), "--terrain", "mixed", "--repeats", "2", "--seed", "3"]) == 0
    for name, seed in (("gaitspan", 3), ("gaitspan_r1", 4)):
        config = json.loads((out / name / "config.json").read_text())
        assert config["grow"]["seed"] == seed and config["env"]["seed"] == seed, name
        assert config["grow"]["seed_policy"] == str(G1_23_SEED) and config["env"]["terrain"] == "mixed"
        assert config["env"]["robot"] == "g1_23dof"
        assert torch.load(out / name / "last.pt", weights_only=True)["global_step"] == 24
    with open(out / "summary.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["method"], r["repeats"]) for r in rows] == [("seed", "1"), ("gaitspan", "2")]
    assert json.loads((out / "compare.json").read_text())["methods"]["seed"]["repeats"][0]["policy"] == str(G1_23_SEED)


def test_growth_runs_of_a_comparison_get_the_snapshot_probe():
    """As in `gaitspan grow`, each growth method's run prints the speed its snapshots reach at the running target
    (cmd 2.0 at the default max speed); the baselines and the seed train no GaitSpan actor and get none."""
    from gaitspan.config.compare import Compare
    from gaitspan.eval.comparison import growth_probe
    from gaitspan.eval.summary import SpeedProbe

    cfg = Compare(robot="t1_29dof", methods=("seed", "gaitspan", "no_temporal", "scratch"), steps=24)
    probe = growth_probe(cfg, "gaitspan", 1)
    assert isinstance(probe, SpeedProbe) and (probe.cfg.robot, probe.cfg.speeds) == ("t1_29dof", (2.0,))
    assert isinstance(growth_probe(cfg, "no_temporal"), SpeedProbe)
    assert growth_probe(cfg, "scratch") is None and growth_probe(cfg, "seed") is None
