"""`gaitspan train-seed` with either learner: a short run exports a seed whose deterministic action is the
learner's, through both the .pt and the ONNX file."""

from __future__ import annotations

import onnxruntime as ort
import pytest
import torch

from gaitspan.cli import main
from gaitspan.policies.seed import SeedPolicy

pytestmark = pytest.mark.usefixtures("single_thread", "assets")


@pytest.mark.parametrize("algo", ["ppo", "fastsac"])
def test_a_short_seed_run_exports_the_learners_actor(algo, tmp_path):
    out = tmp_path / algo
    args = ["train-seed", "--robot", "k1_22dof", "--algo", algo, "--envs", "4", "--steps", "48", "--seconds", "None",
            "--threads", "1", "--torch-threads", "1", "--no-randomization", "--out", str(out)]
    assert main(args) == 0
    config = (out / "config.json").read_text()
    assert f'"algo": "{algo}"' in config
    seed = SeedPolicy.from_checkpoint(out / "seed.pt")
    obs = torch.randn(5, seed.obs_dim)
    with torch.no_grad():
        actions = seed(obs)
    session = ort.InferenceSession(str(out / "seed.onnx"))
    (name,) = [i.name for i in session.get_inputs()]
    for row in range(len(obs)):  # batch 1, as the released seeds' graphs
        onnx_action = session.run(None, {name: obs[row : row + 1].numpy()})[0]
        torch.testing.assert_close(torch.from_numpy(onnx_action)[0], actions[row], atol=1e-5, rtol=1e-5)
    assert torch.isfinite(actions).all() and actions.shape == (5, 22)


@pytest.mark.parametrize("algo", ["ppo", "fastsac"])
def test_the_exported_seed_acts_as_the_learners_deterministic_policy(algo, tmp_path):
    from gaitspan.algos.fastsac import FastSAC, fastsac_preset
    from gaitspan.algos.ppo import PPO, ppo_preset
    from gaitspan.envs.locomotion import LocomotionEnv
    from gaitspan.train.seed_training import export_seed, seed_env_config
    from gaitspan.config.train_seed import TrainSeed

    env = LocomotionEnv(seed_env_config(TrainSeed(robot="k1_22dof", envs=4, threads=1)))
    torch.manual_seed(0)
    agent = (PPO.from_env(env, ppo_preset("cpu")) if algo == "ppo" else FastSAC.from_env(env, fastsac_preset("cpu")))
    obs, priv = env.reset()
    agent.observe(obs, priv)
    with torch.no_grad():
        for p in agent.actor.parameters():  # away from the zero/near-zero init, so the check has teeth
            p.add_(0.1 * torch.randn_like(p))
    pt, _ = export_seed(agent, env, tmp_path / "seed")
    seed = SeedPolicy.from_checkpoint(pt)
    with torch.no_grad():
        torch.testing.assert_close(seed(obs), agent.act(obs, deterministic=True), atol=1e-5, rtol=1e-5)
