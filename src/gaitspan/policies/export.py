"""ONNX export of every policy kind: released/project seeds and grown GaitSpan policies (seed, waves and
memory inside one graph), deterministic action, with the metadata a deployment needs."""

from __future__ import annotations

from pathlib import Path

import torch

from gaitspan.envs.observations import ObsLayout
from gaitspan.policies.loading import PolicyLoadError, _read_checkpoint
from gaitspan.policies.seed import SeedPolicy
from gaitspan.robots import get_robot


def load_for_export(path: Path, robot: str) -> torch.nn.Module:
    spec = get_robot(robot)
    if path.suffix == ".onnx":
        return SeedPolicy.from_onnx(path, layout=ObsLayout.for_seed(spec.num_dof, spec.ang_vel_obs_scale,
                                                                     spec.dof_vel_obs_scale))
    payload = _read_checkpoint(path)
    if payload.get("kind") == "gaitspan":
        from gaitspan.policies.gaitspan_actor import load_gaitspan_policy

        return load_gaitspan_policy(payload)
    if payload.get("kind") == "seed":
        return SeedPolicy.from_checkpoint(path)
    raise PolicyLoadError(f"{path}: not an exportable policy (kind {payload.get('kind')!r})")


def export_policy(path: str | Path, robot: str, out: str | Path) -> Path:
    """Write ``out`` (.onnx): input ``actor_obs`` [N, obs], output ``action`` [N, dof] (raw, before the scale)."""
    path, spec = Path(path), get_robot(robot)
    policy = load_for_export(path, robot)
    policy.check_robot(spec.joint_names, spec.name)
    policy.eval()
    extra = {
        "robot": spec.name, "default_pose": list(spec.default_pose), "action_scale": spec.action_scale,
        "phase_scales": list(policy.wave_scales), "gait_period_s": 1.0, "control_dt_s": 0.02,
        "source": path.name,
    }
    return policy.export_onnx(Path(out), extra_metadata=extra, dynamic_batch=True)
