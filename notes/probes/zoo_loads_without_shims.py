"""Does every zoo file, and every resumable checkpoint under runs/, load without the legacy shims?

    python notes/probes/zoo_loads_without_shims.py [--runs]

Loads every *.pt / *.onnx under zoo/ with the project's loaders (`policies.loading.load_policy` on a
`eval.sweep.sweep_env` of the file's robot; seeds also with `SeedPolicy.from_onnx` / `from_checkpoint`) and
reports, for each file, what the removed shims would have supplied:

* a grown policy's actor config lacking a field `GaitSpanActorConfig.from_dict` used to default for old files
  (``composition``, ``residual_range_run``; memory ``resolution_weights``, ``retrieval``), the variant alias
  ``single_scale``, or the retrieval alias ``soft``;
* a .pt holding pickled objects (what the removed ``gaitspan convert`` rewrote): load_plain raises OldFormatError;
* a .pt without ``kind`` (files from before it: read as seeds).

An exported grown policy (.onnx of the whole graph, `gaitspan export`) is not a project loader's file: it is run
once in onnxruntime (as examples/run_onnx_mujoco.py does) and its embedded actor config checked as above.

With --runs also reads each runs/*/last.pt (read only: `train.checkpoint.load_checkpoint`, nothing is written)
and reports whether its python RNG state is the dict `rng_state` writes (a converted older checkpoint kept the
plain tuple) and its ``algo`` key. Prints one line per file and a final count; exit code 1 if anything needs a
shim.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OLD_ACTOR_FIELDS = ("composition", "residual_range_run")
OLD_MEMORY_FIELDS = ("resolution_weights", "retrieval")


def shim_needs(payload: dict) -> list[str]:
    """What of the removed shims a policy payload would need (empty: none)."""
    needs = []
    if "kind" not in payload:
        needs.append("no 'kind' (read as a seed)")
    cfg = (payload.get("actor_config") or {}).get("cfg") if payload.get("kind") == "gaitspan" else None
    if cfg is not None:
        needs += [f"actor_config.cfg lacks {k}" for k in OLD_ACTOR_FIELDS if k not in cfg]
        memory = cfg.get("memory") or {}
        needs += [f"actor_config.cfg.memory lacks {k}" for k in OLD_MEMORY_FIELDS if k not in memory]
        if cfg.get("variant") == "single_scale":
            needs.append("variant 'single_scale'")
        if memory.get("retrieval") == "soft":
            needs.append("retrieval 'soft'")
    return needs


def robot_of(path: Path, payload: dict | None) -> str:
    if payload and payload.get("robot"):
        return payload["robot"]
    meta = (payload or {}).get("metadata") or {}
    if meta.get("robot"):
        return meta["robot"]
    return next(r for r in ("g1_23dof", "g1_29dof", "t1_23dof", "t1_29dof", "k1_22dof") if r in str(path))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", action="store_true", help="also read runs/*/last.pt (read only)")
    args = parser.parse_args(argv)

    import torch

    from gaitspan.config.eval import SweepConfig
    from gaitspan.eval.sweep import sweep_env
    from gaitspan.policies.loading import load_policy
    from gaitspan.policies.onnx_mlp import UnsupportedOnnxOpError
    from gaitspan.policies.seed import SeedPolicy
    from gaitspan.safe_io import load_plain

    torch.set_num_threads(1)
    files = sorted(p for p in (REPO / "zoo").rglob("*") if p.suffix in (".pt", ".onnx"))
    bad = 0
    envs: dict[str, object] = {}
    for path in files:
        payload = load_plain(path, what="policy") if path.suffix == ".pt" else None  # OldFormatError: needs convert
        needs = shim_needs(payload) if payload is not None else []
        robot = robot_of(path, payload)
        env = envs.get(robot) or envs.setdefault(robot, sweep_env(SweepConfig(robot=robot, speeds=(1.0,),
                                                                                envs_per_speed=1, nthread=1)))
        try:
            policy = load_policy(path, env)  # sets the env's wave scales to the policy's
        except UnsupportedOnnxOpError:  # an exported grown policy: a whole graph, run by onnxruntime (deployment)
            import json

            import numpy as np
            import onnx
            import onnxruntime as ort

            meta = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
            needs = shim_needs({"kind": "gaitspan", "actor_config": {"cfg": json.loads(meta["gaitspan_actor_config"])}})
            session = ort.InferenceSession(str(path))
            feed = {i.name: np.zeros((1, i.shape[-1]), dtype=np.float32) for i in session.get_inputs()}
            action = session.run(None, feed)[0]
            bad += bool(needs)
            print(f"{path.relative_to(REPO)}: an export (not a project loader's file), runs in onnxruntime for {robot} "
                  f"(action {tuple(action.shape)}); its actor config needs a shim: {', '.join(needs) or 'none'}")
            continue
        obs, _ = env.reset()
        with torch.no_grad():
            action = policy(obs)
        extra = ""
        if payload is None or payload.get("kind") == "seed":
            seed = SeedPolicy.from_onnx(path) if path.suffix == ".onnx" else SeedPolicy.from_checkpoint(path)
            extra = f", SeedPolicy obs {seed.obs_dim} act {seed.action_dim}"
        bad += bool(needs)
        print(f"{path.relative_to(REPO)}: loads for {robot} (action {tuple(action.shape)}{extra}); "
              f"needs a shim: {', '.join(needs) if needs else 'none'}")
    print(f"zoo: {len(files)} files, {bad} need a removed shim")

    if args.runs:
        from gaitspan.train.checkpoint import load_checkpoint

        for path in sorted((REPO / "runs").glob("*/last.pt")):
            state = load_checkpoint(path)
            py = state["rng"]["python"]
            tuple_rng = not isinstance(py, dict)
            bad += tuple_rng
            print(f"{path.relative_to(REPO)}: format {state.get('format')}, algo {state.get('algo', '(none: fastsac)')}, "
                  f"global step {state['global_step']}, python RNG state a {'tuple (needs the shim)' if tuple_rng else 'dict'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
