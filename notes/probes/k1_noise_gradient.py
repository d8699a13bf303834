"""PPO's noise at a train-seed checkpoint: what pushes log(sigma) (surrogate vs entropy bonus), and how much KL one
Adam step at the lr floor makes.

    python notes/probes/k1_noise_gradient.py /tmp/k1_last.pt [--envs 256] [--rollouts 2]
Rebuilds the agent as `train-seed --resume` does, collects rollouts with the checkpoint's policy (explore /
process_env_step / compute_returns, as OnPolicyRunner), then on the whole batch (ratio = 1, nothing clipped):
  - d(surrogate)/d(noise_log_std) per joint vs the entropy bonus's -entropy_coef (the loss gradients);
  - the same gradient from the action-rate reward alone (advantages of the action-rate term's own GAE);
  - KL (mean part / sigma part) after one Adam step on one mini-batch at lr 1e-5, 3e-5 and 1e-4;
  - one real PPO update (a copy of the agent): its change of log(sigma), approx_kl and lr.
"""
import argparse
import copy

import torch

from gaitspan.algos.ppo import PPO, gaussian_kl, gaussian_log_prob, ppo_preset
from gaitspan.config.train_seed import TrainSeed
from gaitspan.envs.locomotion import LocomotionEnv
from gaitspan.train.seed_training import seed_env_config
from k1_spec_before_21 import k1_spec_before_21

p = argparse.ArgumentParser()
p.add_argument("checkpoint")
p.add_argument("--robot", default="k1_22dof")
p.add_argument("--spec", choices=["current", "old"], default="current",
               help="old: the K1 spec before #21 (for runs trained on it, e.g. runs/seed_k1_ppo_s0)")
p.add_argument("--envs", type=int, default=256)
p.add_argument("--rollouts", type=int, default=2)
args = p.parse_args()
torch.set_num_threads(1)
torch.manual_seed(0)

cfg = TrainSeed(robot=args.robot, algo="ppo", envs=args.envs, threads=1, seed=3)
env = LocomotionEnv(seed_env_config(cfg), spec=k1_spec_before_21() if args.spec == "old" else None)
state = torch.load(args.checkpoint, map_location="cpu", weights_only=False)
agent = PPO.from_env(env, ppo_preset("cpu"))
agent.load_state_dict(state["agent"])
pcfg = agent.cfg
obs, priv = env.reset()
# warm up past the synchronous resets so the batch holds a mix of episode ages
with torch.no_grad():
    for _ in range(150):
        obs, priv, _, _, _ = env.step(agent.act(obs, deterministic=False))

grads_sur, grads_rate, kls, updates = [], [], {1e-5: [], 3e-5: [], 1e-4: []}, []
for _ in range(args.rollouts):
    rate_rewards = []
    for _ in range(pcfg.num_steps_per_env):
        actions, _ = agent.explore(obs, priv)
        obs, priv, reward, done, info = env.step(actions)
        final = info.get("observations_next")
        final_priv = priv if final is None else torch.where(done[:, None], final[1], priv)
        agent.process_env_step(reward, done, info["time_outs"], final_priv)
        rate_rewards.append(info["reward_terms"]["action_rate"])
    agent.compute_returns(priv)
    st = agent.storage
    flat = st.flat()
    # the action-rate term's own advantage: its rewards discounted (no critic, lambda-return to the rollout end)
    rate = torch.stack(rate_rewards)
    ret = torch.zeros_like(rate[0])
    rate_adv = torch.zeros_like(rate)
    for t in reversed(range(rate.shape[0])):
        ret = rate[t] + pcfg.gamma * pcfg.lam * (1.0 - st.dones[t]) * ret
        rate_adv[t] = ret
    adv_std = (st.returns - st.values).std()
    mu, sigma = agent.distribution(flat["obs_norm"], flat["obs_raw"])
    logp = gaussian_log_prob(flat["actions"], mu, sigma)
    for advantages, out in ((flat["advantages"], grads_sur), (rate_adv.flatten() / (adv_std + 1e-8), grads_rate)):
        agent.optimizer.zero_grad()
        ratio = torch.exp(logp - flat["log_probs"])
        (-(advantages * ratio).mean()).backward(retain_graph=True)
        out.append(agent.noise_log_std.grad.clone())
    # KL of one Adam step on one mini-batch, from a copy of the agent (optimizer state included)
    idx = torch.randperm(len(flat["advantages"]))[: len(flat["advantages"]) // pcfg.num_mini_batches]
    for lr in kls:
        a = copy.deepcopy(agent)
        for g in a.optimizer.param_groups:
            g["lr"] = lr
        m, s = a.distribution(flat["obs_norm"][idx], flat["obs_raw"][idx])
        lp = gaussian_log_prob(flat["actions"][idx], m, s)
        ent = (s.log()).sum(-1).mean()
        loss = -(flat["advantages"][idx] * torch.exp(lp - flat["log_probs"][idx])).mean() - pcfg.entropy_coef * ent
        a.optimizer.zero_grad()
        loss.backward()
        a.optimizer.step()
        with torch.no_grad():
            m1, s1 = a.distribution(flat["obs_norm"], flat["obs_raw"])
            kl = gaussian_kl(flat["mu"], flat["sigma"], m1, s1).mean()
            kl_mean = gaussian_kl(flat["mu"], flat["sigma"], m1, flat["sigma"]).mean()
        kls[lr].append((float(kl), float(kl_mean)))
    a = copy.deepcopy(agent)  # the real update (5 epochs x 4 mini-batches, adaptive lr) on this rollout
    before = a.noise_log_std.detach().clone()
    metrics = a.update()
    updates.append((float((a.noise_log_std - before).mean()), float(metrics["approx_kl"]), a.learning_rate))
    st.clear()

g_sur, g_rate = torch.stack(grads_sur).mean(0), torch.stack(grads_rate).mean(0)
print(f"sigma (raw units) mean {float(sigma.detach().mean()):.3f}; entropy bonus gradient on each log-sigma: -{pcfg.entropy_coef}")
print(f"surrogate gradient on log-sigma: mean {float(g_sur.mean()):+.4f} (range {float(g_sur.min()):+.4f}..{float(g_sur.max()):+.4f})"
      "  [> 0: the surrogate wants less noise]")
print(f"  of which the action-rate term alone: mean {float(g_rate.mean()):+.4f}")
print("  per joint (surrogate):", " ".join(f"{n[:12]}={float(g):+.3f}" for n, g in zip(env.spec.joint_names, g_sur)))
for lr, vals in kls.items():
    kl = sum(v[0] for v in vals) / len(vals)
    klm = sum(v[1] for v in vals) / len(vals)
    print(f"one Adam step at lr {lr:g}: KL {kl:.4f} (mean shift alone {klm:.4f}); desired_kl {pcfg.desired_kl}")
for d, kl, lr in updates:
    print(f"full update from the checkpoint's lr {agent.learning_rate:.2e}: mean d(log sigma) {d:+.2e}, approx_kl {kl:.4f},"
          f" lr after {lr:.2e}")
