"""One-off: write the command box a grown policy was trained on into a policy.pt that predates it (issue #25).

    python notes/probes/record_trained_command_ranges.py POLICY.pt [--config RUN/config.json] [--out NEW.pt]

Files written before issue #25 say only their seed's box (the walking seed's lin_vel_x [-1, 1]); some (the zoo's
g1_29dof_gaitspan_cpu/policy.pt) do not record their training commands at all. The box is read from the file's
payload["env"]["commands"] if present, else from the run's config.json ("env" -> "commands": what `gaitspan grow`
trained with), and written as:

    payload["command_ranges"]       the trained box (lin_vel_x, lin_vel_y, ang_vel_yaw)
    payload["seed_command_ranges"]  the embedded seed's own box
    payload["env"]["commands"]      the training command config (where the file lacked it)
    payload["lineage"]              the embedded walking seed as the one ancestor (policies.lineage)

Nothing else changes: the weights, the normaliser, the bounds and the embedded seed are the same objects written
back (checked here: every tensor of the new file equals the old one, and both files' policies act identically on
random observations). Writes in place unless --out is given.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from gaitspan.policies.lineage import plain_ranges, seed_lineage, trained_command_ranges
from gaitspan.policies.loading import load_gaitspan_policy
from gaitspan.safe_io import load_plain, save_plain


def training_commands(payload: dict, config: Path | None) -> dict:
    """The command config the run trained with: the payload's own, else config.json's env.commands."""
    recorded = (payload.get("env") or {}).get("commands")
    if recorded:
        return dict(recorded)
    if config is None or not config.is_file():
        sys.exit(f"the policy records no training commands and no config.json was given ({config})")
    commands = json.loads(config.read_text()).get("env", {}).get("commands")
    if not commands:
        sys.exit(f"{config} has no env.commands")
    return dict(commands)


def tensors(obj, prefix: str = ""):
    """(path, tensor) of every tensor in a nested payload."""
    if torch.is_tensor(obj):
        yield prefix, obj
    elif isinstance(obj, dict):
        for key, value in obj.items():
            yield from tensors(value, f"{prefix}.{key}")
    elif isinstance(obj, (list, tuple)):
        for i, value in enumerate(obj):
            yield from tensors(value, f"{prefix}[{i}]")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("policy", type=Path)
    parser.add_argument("--config", type=Path, default=None, help="the run's config.json (default: beside POLICY)")
    parser.add_argument("--out", type=Path, default=None, help="where to write (default: POLICY, in place)")
    args = parser.parse_args()
    config = args.config or args.policy.parent / "config.json"
    old = load_plain(args.policy, what="policy")
    if old.get("kind") != "gaitspan":
        sys.exit(f"{args.policy} is not a grown GaitSpan policy (kind {old.get('kind')!r})")
    new = dict(old)
    commands = training_commands(old, config)
    new["env"] = {**dict(old.get("env") or {}), "commands": commands}
    new["command_ranges"] = plain_ranges(commands)
    policy = load_gaitspan_policy(old)
    seed = policy.actor.seed
    new["seed_command_ranges"] = plain_ranges(seed.metadata.command_ranges)
    new.setdefault("lineage", seed_lineage(seed, old.get("robot")))
    assert trained_command_ranges(new)[0] == new["command_ranges"]

    old_tensors, new_tensors = dict(tensors(old)), dict(tensors(new))
    assert old_tensors.keys() == new_tensors.keys(), "the tensors of the payload changed"
    assert all(torch.equal(old_tensors[k], new_tensors[k]) for k in old_tensors), "a tensor changed"
    obs = torch.randn(64, policy.obs_dim, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        same = torch.equal(policy(obs), load_gaitspan_policy(new)(obs))
    assert same, "the rewritten policy acts differently"

    out = save_plain(args.out or args.policy, new)
    print(f"{out}: command_ranges {new['command_ranges']} (seed's {new['seed_command_ranges']}), lineage "
          f"{[e['source'] for e in new['lineage']]}; {len(old_tensors)} tensors unchanged, actions identical")
    return 0


if __name__ == "__main__":
    sys.exit(main())
