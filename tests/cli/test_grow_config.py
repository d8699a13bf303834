"""`gaitspan grow`'s nested config: the older flat learner flags parse to what their nested spellings do, a config
no run can use is one line and exit code 2 at parse time, presets are whole (frozen) instances, and the env, the
actor and the baselines share one g_dyn gate (the resolved configs themselves: tests/train/test_resolved_configs.py)."""

from __future__ import annotations

import dataclasses

import pytest
import torch

import gaitspan.commands.grow as command
from gaitspan import cli
from gaitspan.config.grow import PRESETS, Grow, current_flags, replaced
from gaitspan.config.rewards import GateConfig
from gaitspan.log import show_messages


def grow(*args: str) -> Grow:
    """What `gaitspan grow ARGS` parses to."""
    return cli.parse(["grow", *args])


@pytest.mark.parametrize("old, new", [
    (["--actor-lr", "5e-05", "--critic-lr", "1e-4"], ["--fastsac.actor-lr", "5e-05", "--fastsac.critic-lr", "1e-4"]),
    (["--alpha-lr=2e-4", "--batch-size", "512"], ["--fastsac.alpha-lr", "2e-4", "--fastsac.batch-size", "512"]),
    (["--updates-per-step", "4", "--actor-warmup-updates", "7"],
     ["--fastsac.num-updates-per-step", "4", "--fastsac.actor-warmup-updates", "7"]),
    (["--ppo-noise", "absolute", "--ppo-noise-log-std", "-1", "--ppo-desired-kl", "0.02"],
     ["--ppo.noise-reference", "absolute", "--ppo.init-noise-log-std", "-1", "--ppo.desired-kl", "0.02"]),
    (["--ppo-symmetry", "augment"], ["--ppo.symmetry-augmentation"]),
    (["--ppo-symmetry", "loss"], ["--ppo.symmetry-loss-coef", "1.0"]),
    (["--ppo-symmetry", "both"], ["--ppo.symmetry-augmentation", "--ppo.symmetry-loss-coef", "1.0"]),
    (["--preset", "paper", "--ppo-symmetry", "off", "--batch-size", "None", "--algo", "None"], ["--preset", "paper"]),
])
def test_old_flags_parse_as_their_nested_spelling(old, new):
    assert grow(*old) == grow(*new)
    if "None" not in old:
        assert grow(*old) != grow()  # the old flag still does something


def test_other_arguments_pass_through_untouched():
    args = ["--robot", "t1_29dof", "--envs", "8", "--out", "runs/x", "--anchor.seed-anchor", "0", "--no-summary"]
    assert current_flags(args) == args
    # an old flag without its value is left for tyro to refuse, as any flag without one
    assert current_flags(["--seed-policy", "x.onnx", "--ppo-noise"]) == ["--seed-policy", "x.onnx", "--ppo-noise"]


@pytest.mark.parametrize("args, message", [
    (["--residual-range", "-1"], "error: --residual-range must be positive (or None: the whole box), got -1.0"),
    (["--preset", "paper", "--residual-range-run", "2"], "error: --residual-range-run needs a walking bound"),
    (["--hslip-levels"], "error: --hslip-levels needs at least one of global, upper, lower"),
    (["--ppo-symmetry", "sideways"], "error: --ppo-symmetry 'sideways': choose one of off, augment, loss, both"),
    (["--ppo.schedule", "cosine"], "error: invalid choice 'cosine' for argument '--ppo.schedule'"),
    (["--task-disabled", "feet_orient"], "error: --task-disabled: no task term named feet_orient; the task terms are "
     "tracking_lin_vel, tracking_ang_vel, feet_phase, ang_vel_pitch, orientation, base_height, original_pose, "
     "action_rate, close_feet, feet_orientation, ankle_roll_action, alive, flight_time (see gaitspan grow --help)"),
    (["--hslip-disabled", "alive"], "error: --hslip-disabled: no H-SLIP term named alive (alive is in the task "
     "table); the H-SLIP terms are global_slip_comp, global_slip_reb, slip_up_comp,"),
    (["--anchor.disabled", "temporal"], "error: --anchor.disabled: no SA term named temporal; the SA terms are "
     "sa_seed_anchor, sa_residual, sa_self_similarity, sa_temporal (see gaitspan grow --help)"),
    (["--ablation", "gaitwave_only", "--hslip-disabled", "touchdown"],
     "error: --hslip-disabled: --ablation gaitwave_only has no H-SLIP terms to switch off"),
])
def test_a_config_no_run_can_use_is_one_line_at_parse_time(args, message, tmp_path, run_gaitspan):
    done = run_gaitspan("grow", *args, "--out", str(tmp_path / "g"), cwd=tmp_path)
    err = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(err) == 1 and err[0].startswith(message), done.stderr
    assert "__tyro" not in err[0] and "Error parsing" not in err[0] and not (tmp_path / "g").exists()


def test_terms_switched_off_by_name_reach_each_tables_config():
    cfg = grow("--task-disabled", "feet_orientation", "alive", "--hslip-disabled", "touchdown",
               "--anchor.disabled", "sa_temporal", "sa_residual")
    rewards = cfg.env_config().rewards
    assert rewards.disabled == ("feet_orientation", "alive") and rewards.hslip.disabled == ("touchdown",)
    assert cfg.anchor.disabled == ("sa_temporal", "sa_residual")
    assert grow().env_config().rewards.disabled == () and grow().anchor.disabled == ()


def test_hslip_comp_share_weights_compression_only():
    """--hslip-comp-share scales each level's compression weight; rebound keeps the table's W_x."""
    from gaitspan.rewards.hslip import hslip_reward_terms

    half = hslip_reward_terms(grow("--hslip-comp-share", "0.5").env_config().rewards.hslip)
    full = hslip_reward_terms(grow().env_config().rewards.hslip)
    assert half["global_slip_comp"].weight == pytest.approx(0.5 * full["global_slip_comp"].weight)
    assert full["global_slip_comp"].weight == pytest.approx(4.8)
    assert half["slip_up_reb"].weight == full["slip_up_reb"].weight == pytest.approx(3.6)


def test_hslip_stance_after_flight_is_the_cpu_presets_and_reaches_every_leg_term():
    from gaitspan.rewards.hslip import hslip_reward_terms

    on = hslip_reward_terms(grow().env_config().rewards.hslip)  # the cpu preset's default
    off = hslip_reward_terms(grow("--no-hslip-stance-after-flight").env_config().rewards.hslip)
    paper = hslip_reward_terms(grow("--preset", "paper", "--backend", "cpu").env_config().rewards.hslip)  # as written
    legs = [n for n in on if n.endswith(("_comp", "_reb"))]
    assert len(legs) == 6 and all(on[n].params["after_flight"] and not off[n].params["after_flight"] for n in legs)
    assert not any(paper[n].params["after_flight"] for n in legs)


def test_presets_are_whole_frozen_instances():
    assert PRESETS["cpu"] == Grow() and PRESETS["paper"].preset == "paper"
    with pytest.raises(dataclasses.FrozenInstanceError):
        PRESETS["cpu"].env.envs = 8  # a run's change cannot leak into the preset
    t1 = replaced(PRESETS["paper"], {"env": {"robot": "t1_29dof"}, "seed": 3})
    assert (t1.env.robot, t1.env.envs, t1.seed, PRESETS["paper"].env.robot) == ("t1_29dof", 4096, 3, "g1_29dof")
    assert t1 == grow("--preset", "paper", "--robot", "t1_29dof", "--seed", "3")


def test_one_gate_for_the_reward_the_actor_and_the_baselines():
    from gaitspan.policies.baselines import ResidualBound
    from gaitspan.policies.gaitspan_actor import speed_gated_bound
    from gaitspan.rewards.manager import dynamic_gate

    cfg = Grow()
    actor, rewards = cfg.actor_config(), cfg.env_config().rewards
    assert actor.gate == rewards.gate == GateConfig()
    command = torch.tensor([[0.5, 0.0, 0.0], [1.1, 0.0, 0.0], [1.5, 0.4, 0.0]])
    g = dynamic_gate(command, actor.gate)
    assert torch.allclose(g[1], torch.tensor(0.5)) and g[0] < 0.01 and g[2] > 0.98
    bound = ResidualBound(actor.residual_range, actor.residual_range_run, command_columns=(0, 1), command_scale=2.0)
    expected = speed_gated_bound(0.5, 1.5, g, 3)
    torch.testing.assert_close(bound(2.0 * command[:, :2], 3), expected)  # the command read from scaled columns
    torch.testing.assert_close(expected[:, 0], 0.5 + 1.0 * g)
    assert speed_gated_bound(None, 1.5, g, 3) is None and torch.all(speed_gated_bound(0.5, None, g, 3) == 0.5)


@pytest.mark.parametrize("code", [0, 1, 130])
def test_grow_trains_with_the_snapshot_probe_then_prints_the_closing_summary(code, tmp_path, monkeypatch, capsys):
    """`gaitspan grow` (`commands.grow.grow`) hands training the speed probe at the running target (cmd 2.8 at
    --max-speed 3) and, after a finished run only, prints grown vs seed at the summary speeds; --no-summary /
    --no-snapshot-probe drop each. Training itself is stubbed: what is checked is what the command puts together."""
    import gaitspan.eval.summary as summary
    import gaitspan.train.grow as train_grow
    from gaitspan.sim import backends

    seen = {}

    def fake_grow_command(cfg, probe=None):
        seen.update(cfg=cfg, probe=probe)
        return code

    def fake_summary(robot, grown, seed, speeds, threads):
        return f"summary {robot} {grown} {seed} {speeds} {threads}"

    monkeypatch.setattr(train_grow, "grow_command", fake_grow_command)
    monkeypatch.setattr(summary, "grow_summary", fake_summary)
    seed = tmp_path / "seed.onnx"
    args = ("--max-speed", "3", "--threads", "2", "--seed-policy", str(seed), "--out", str(tmp_path / "run"))
    assert command.grow(grow(*args)) == code
    assert isinstance(seen["probe"], summary.SpeedProbe) and seen["probe"].cfg.speeds == (2.8,)
    printed = capsys.readouterr().out
    expected = f"summary g1_29dof {tmp_path / 'run' / 'policy.pt'} {seed} (0.5, 1.0, 1.5, 2.0, 2.5, 2.8) 2"
    assert (expected in printed) == (code == 0)
    assert command.grow(grow(*args, "--no-summary", "--no-snapshot-probe")) == code
    assert seen["probe"] is None and "summary" not in capsys.readouterr().out
    # --backend auto reaches training settled, after its note
    monkeypatch.setattr(backends, "auto_backend", lambda: ("cpu", "torch sees no CUDA GPU"))
    show_messages()
    command.grow(grow("--preset", "paper", *args, "--no-summary"))
    assert seen["cfg"].env.backend == "cpu"
    assert "note: --preset paper: torch sees no CUDA GPU" in capsys.readouterr().out
