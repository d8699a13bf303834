"""Physics work no gait needs (issue #20): the cost of mj_step with (a) the model as built, (b) robot
self-collision off, (c) (b) and only the legs' geoms touching the floor; closed loop, the zoo G1-29 policy's ONNX
run by examples/run_onnx_mujoco.py (plain mj_step, no project code in the loop).

    python notes/probes/collision_levers.py [--policy zoo/g1_29dof_gaitspan_cpu/policy.onnx] [--speeds 1 2]

Prints per variant and speed: the seconds spent in mj_step (ratio to (a) in the same run), mean contacts, and
the mean forward velocity (what parity needs: within 0.005 m/s of (a)). One thread.
"""
import argparse
import importlib.util
import time
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
LEG_WORDS = ("foot", "shin", "thigh", "ankle", "knee")


def load_example():
    spec = importlib.util.spec_from_file_location("run_onnx_mujoco", ROOT / "examples" / "run_onnx_mujoco.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def edit(model: mujoco.MjModel, variant: str) -> mujoco.MjModel:
    if variant == "as built":
        return model
    floor = [i for i in range(model.ngeom) if model.geom_bodyid[i] == 0 and model.geom_contype[i] + model.geom_conaffinity[i]]
    robot = [i for i in range(model.ngeom) if model.geom_bodyid[i] != 0 and model.geom_contype[i] + model.geom_conaffinity[i]]
    for i in floor:  # floor 1/1, robot 1/0: robot-floor pairs pass (1 & 1), robot-robot pairs never do (1 & 0)
        model.geom_contype[i], model.geom_conaffinity[i] = 1, 1
    for i in robot:
        model.geom_contype[i], model.geom_conaffinity[i] = 1, 0
    if variant == "legs only":
        for i in robot:
            if not any(w in (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) or "") for w in LEG_WORDS):
                model.geom_contype[i] = 0
    return model


def record_states(ex, policy: str, xml: str, speed: float, seconds: float):
    """(qpos, qvel, ctrl) before every control step of one closed-loop rollout on the model as built."""
    states = []
    real_step = mujoco.mj_step

    def recording_step(m, d):
        if not states or states[-1][3] != d.time:
            states.append((d.qpos.copy(), d.qvel.copy(), d.ctrl.copy(), d.time))
        real_step(m, d)

    ex.mujoco.mj_step = recording_step
    try:
        out = ex.run(policy, xml, speed, seconds=seconds, warmup_s=2.0)
    finally:
        ex.mujoco.mj_step = real_step
    return states[::4], out  # one state per control step (4 substeps)


def step_cost(model: mujoco.MjModel, states) -> tuple[float, float]:
    """Seconds per mj_step from each recorded state, and mean contacts."""
    d = mujoco.MjData(model)
    total, ncon = 0.0, 0
    for qpos, qvel, ctrl, _ in states:
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos, qvel, ctrl
        mujoco.mj_forward(model, d)
        t0 = time.perf_counter()
        mujoco.mj_step(model, d)
        total += time.perf_counter() - t0
        ncon += d.ncon
    return total / len(states), ncon / len(states)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--policy", default=str(ROOT / "zoo/g1_29dof_gaitspan_cpu/policy.onnx"))
    p.add_argument("--speeds", type=float, nargs="+", default=[1.0, 2.0])
    p.add_argument("--seconds", type=float, default=10.0)
    p.add_argument("--rounds", type=int, default=7)
    args = p.parse_args()
    ex = load_example()
    _, meta = ex.read_policy(args.policy)
    from gaitspan.assets import find_asset

    xml = str(find_asset(meta["mujoco_scene"]["model_file"]))
    variants = ("as built", "no self-collision", "legs only")
    models = {v: edit(ex.build_model(xml, meta), v) for v in variants}
    for speed in args.speeds:
        states, out = record_states(ex, args.policy, xml, speed, args.seconds)
        costs = {v: [] for v in variants}
        for _ in range(args.rounds):  # interleaved, so a change of machine load hits every variant alike
            for v in variants:
                costs[v].append(step_cost(models[v], states))
        base = np.median([c for c, _ in costs["as built"]])
        for v in variants:
            t = np.median([c for c, _ in costs[v]])
            print(f"cmd {speed:.1f} ({len(states)} states, v {out['mean_forward_velocity']:.3f}): {v:18s} "
                  f"{1e6 * t:7.1f} us/mj_step  x{t / base:.3f}  ncon {costs[v][0][1]:.2f}", flush=True)
    # Closed-loop velocity per variant (parity): same rollout, each model.
    real_build = ex.build_model
    for v in variants:
        ex.build_model = lambda path, meta, v=v: edit(real_build(path, meta), v)
        vel = [ex.run(args.policy, xml, s, seconds=args.seconds, warmup_s=2.0)["mean_forward_velocity"] for s in args.speeds]
        print(f"closed loop {v:18s} v at {args.speeds}: {[round(x, 4) for x in vel]}", flush=True)


if __name__ == "__main__":
    main()
