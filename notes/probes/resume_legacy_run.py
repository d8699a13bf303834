"""Does a growth run checkpointed by the code before issue #23 (its SA state under last.pt's "hook" entry) resume on
this code as the same run?

Copies RUN's last.pt and config.json into OUT (RUN is only read; its lock and events stay), checks the copy has the
old layout, and resumes it in this process for two more PPO iterations with the run's own command (config.json;
``--steps`` two rollouts on instead of its budget, no end-of-run summary). It records the state the growth env
loads and checks it is the old checkpoint's "hook" entry bit for bit, then that the new last.pt is two rollouts on,
keeps the SA state under env.reward_state and has no "hook" entry. With OLD_SRC (the source folder of the code
that wrote the run), the same resume also runs on that code, in a subprocess on a second copy (OUT_old), and the
two checkpoints are compared: agent, SA state, env state and RNG states.

    python notes/probes/resume_legacy_run.py RUN OUT [OLD_SRC]
    python notes/probes/resume_legacy_run.py /work/main/runs/g1_r05_s1 /tmp/resume_g1_r05_s1 /work/main/src
"""
import copy
import json
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import torch

from gaitspan.cli import main
from gaitspan.envs.growth_env import GrowthEnv

run, out = Path(sys.argv[1]), Path(sys.argv[2])
old_src = Path(sys.argv[3]) if len(sys.argv) > 3 else None


def copy_run(to: Path) -> None:
    shutil.rmtree(to, ignore_errors=True)
    to.mkdir(parents=True)
    for name in ("last.pt", "config.json"):
        shutil.copy2(run / name, to / name)


copy_run(out)
old = torch.load(out / "last.pt", weights_only=True)
assert set(old["hook"]) == {"prototypes", "last_actions", "last_seed"} and "reward_state" not in old["env"], \
    "not a checkpoint of the layout before issue #23"
step, iteration, rollout = old["global_step"], old["iteration"], old["agent_cfg"]["num_steps_per_env"]

args, kept = shlex.split(json.loads((out / "config.json").read_text())["command"])[1:], []
while args:  # the run's command without its --out and budget
    arg = args.pop(0)
    if arg in ("--out", "--seconds", "--steps"):
        args.pop(0)
    elif arg != "--resume":
        kept.append(arg)
argv = [*kept, "--resume", "--out", str(out), "--steps", str(step + 2 * rollout), "--no-summary"]

loaded = []
load_state_dict = GrowthEnv.load_state_dict


def recording_load(self, state):
    load_state_dict(self, state)
    loaded.append(copy.deepcopy(self.sa_terms.state_dict()))  # a copy: training updates the buffers in place


GrowthEnv.load_state_dict = recording_load
print(f"old checkpoint: global step {step}, iteration {iteration}, {old['wall_seconds']:.1f} s trained; "
      f"keys {sorted(old)}")
print("$ gaitspan", shlex.join(argv), flush=True)
sys.argv = ["gaitspan", *argv]  # config.json of the copy records this command
code = main(argv)
assert code == 0, f"exit code {code}"

assert len(loaded) == 1, "the growth env loaded no state"
torch.testing.assert_close(loaded[0], old["hook"], rtol=0, atol=0)
print("the growth env resumed the old checkpoint's SA state bit for bit (prototypes, last_actions, last_seed)")
new = torch.load(out / "last.pt", weights_only=True)
print(f"new checkpoint: global step {new['global_step']}, iteration {new['iteration']}, "
      f"{new['wall_seconds']:.1f} s trained; keys {sorted(new)}; env keys {sorted(new['env'])}")
assert new["global_step"] == step + 2 * rollout and new["iteration"] == iteration + 2 and "hook" not in new
sa = new["env"]["reward_state"]
shift = (sa["prototypes"]["prototypes"] - old["hook"]["prototypes"]["prototypes"]).abs().max().item()
actor = max((new["agent"]["actor"][k].float() - v.float()).abs().max().item()
            for k, v in old["agent"]["actor"].items() if not k.startswith("seed."))
print(f"after two iterations: SA prototypes moved by at most {shift:.3g}, actor parameters by at most {actor:.3g}, "
      f"learning rate {old['agent']['learning_rate']:.3g} -> {new['agent']['learning_rate']:.3g}, "
      f"curriculum progress {old['env']['progress']:.4f} -> {new['env']['progress']:.4f}")

if old_src is not None:
    out_old = out.with_name(out.name + "_old")
    copy_run(out_old)
    argv_old = [*argv[:argv.index("--out")], "--out", str(out_old), *argv[argv.index("--out") + 2:]]
    env = {**os.environ, "PYTHONPATH": str(old_src)}
    subprocess.run([sys.executable, "-m", "gaitspan", *argv_old], env=env, check=True)
    ref = torch.load(out_old / "last.pt", weights_only=True)

    def leaves(tree, prefix=""):
        if isinstance(tree, dict):
            return {k: v for key, sub in tree.items() for k, v in leaves(sub, f"{prefix}{key}.").items()}
        if isinstance(tree, (list, tuple)):
            return {k: v for i, sub in enumerate(tree) for k, v in leaves(sub, f"{prefix}{i}.").items()}
        return {prefix[:-1]: tree}

    def max_gap(a: dict, b: dict) -> float:
        a, b = leaves(a), leaves(b)
        assert a.keys() == b.keys(), sorted(set(a) ^ set(b))[:4]
        return max((x.double() - b[k].double()).abs().max().item() if torch.is_tensor(x) else float(x != b[k])
                   for k, x in a.items())

    env_new = {k: v for k, v in new["env"].items() if k != "reward_state"}
    gaps = {"agent": max_gap(ref["agent"], new["agent"]), "SA state": max_gap(ref["hook"], sa),
            "env": max_gap(ref["env"], env_new), "rng": max_gap(ref["rng"], new["rng"])}
    print(f"{old_src} resumed the same checkpoint to step {ref['global_step']}; max |old code - this code|: "
          + ", ".join(f"{name} {gap:.3g}" for name, gap in gaps.items()))
