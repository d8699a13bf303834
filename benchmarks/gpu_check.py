"""GPU check: MuJoCo Warp throughput for an embodiment at several world counts, next to the CPU backend's
figure on the same machine, and a short Warp-vs-CPU parity rollout on the GPU itself.

    python benchmarks/gpu_check.py --device cuda --worlds 1024 4096 --out "$OUT"
    python benchmarks/gpu_check.py --device cpu --worlds 4 --cpu-envs 8 --steps 5   # smoke test, no GPU

"env steps/s" = worlds x control steps per second (each control step = ``--substeps`` physics steps).
Measured: raw backend physics (PD targets held at the default pose from the home keyframe), the full
LocomotionEnv on each backend (observations, rewards, resets included; an error is recorded, not
raised, if the env cannot run there), and the CPU backend on all cores with ``--cpu-envs`` envs.
The JSON is rewritten after every section, so a run cut short still leaves what it measured.
"""

from __future__ import annotations

import argparse
import gc
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

import torch

from gaitspan.robots import build_model, get_robot
from gaitspan.sim.cpu import CpuBackend


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in ("torch", "mujoco", "warp-lang", "mujoco-warp", "numpy"):
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _stand(sim, model, spec) -> None:
    n = sim.num_envs
    sim.set_state(torch.arange(n), torch.tensor(model.key("home").qpos).repeat(n, 1), torch.zeros(n, model.nv))
    sim.set_ctrl(torch.tensor(spec.default_pose, dtype=torch.float64).repeat(n, 1).to(sim.device))


def physics_rate(sim, model, spec, steps: int, substeps: int) -> dict:
    """Raw backend: control steps of ``substeps`` physics steps each, PD targets at the default pose."""
    _stand(sim, model, spec)
    _sync(sim.device)
    t = time.perf_counter()
    sim.step(substeps)  # on Warp with graphs: capture (and on first use, kernel compilation)
    _sync(sim.device)
    first = time.perf_counter() - t
    _stand(sim, model, spec)
    _sync(sim.device)
    t = time.perf_counter()
    for _ in range(steps):
        sim.step(substeps)
    _sync(sim.device)
    wall = time.perf_counter() - t
    rate = sim.num_envs * steps / wall
    result = {
        "worlds": sim.num_envs, "control_steps": steps, "substeps": substeps, "wall_s": round(wall, 4),
        "first_step_s": round(first, 3), "env_steps_per_s": round(rate, 1),
        "physics_steps_per_s": round(rate * substeps, 1),
        "mean_base_height_end": round(float(sim.qpos[:, 2].double().mean()), 4),
    }  # fmt: skip
    if hasattr(sim, "overflowed"):
        result["overflowed_worlds"] = int(sim.overflowed().sum())
        result["nconmax"], result["njmax"] = sim.nconmax, sim.njmax
    return result


def env_rate(backend: str, num_envs: int, steps: int, robot: str, nthread: int = 0) -> dict:
    """The full LocomotionEnv (zero actions = default pose under PD, randomisation and resets on)."""
    from gaitspan.envs.locomotion import EnvConfig, LocomotionEnv

    try:
        env = LocomotionEnv(EnvConfig(robot=robot, num_envs=num_envs, backend=backend, nthread=nthread))
        actions = torch.zeros(num_envs, env.num_actions, device=env.device)
        env.step(actions)
        _sync(env.device)
        t = time.perf_counter()
        for _ in range(steps):
            env.step(actions)
        _sync(env.device)
        wall = time.perf_counter() - t
        return {"backend": backend, "envs": num_envs, "device": str(env.device), "control_steps": steps,
                "wall_s": round(wall, 4), "env_steps_per_s": round(num_envs * steps / wall, 1)}  # fmt: skip
    except Exception as exc:  # noqa: BLE001 - recorded for the report, the other figures still count
        return {"backend": backend, "envs": num_envs, "error": f"{type(exc).__name__}: {exc}",
                "traceback": traceback.format_exc(limit=6)}  # fmt: skip


def parity(device: str, model, spec, steps: int = 50, substeps: int = 4) -> dict:
    """Max |difference| of base height and joint positions, Warp on ``device`` vs the CPU backend,
    2 worlds, PD targets = default pose + 0.1 rad sinusoid (as tests/sim/test_warp_backend.py)."""
    from gaitspan.sim.warp import WarpBackend

    n = 2
    sims = [CpuBackend(model, n, nthread=1), WarpBackend(model, n, device=device)]
    default = torch.tensor(spec.default_pose, dtype=torch.float64)
    phase = torch.tensor([[0.0], [1.0]], dtype=torch.float64)
    for sim in sims:
        _stand(sim, model, spec)
    dz = dq = 0.0
    for k in range(steps):
        target = default + 0.1 * torch.sin(2 * math.pi * k * 0.02 + phase)
        for sim in sims:
            sim.set_ctrl(target.to(sim.device))
            sim.step(substeps)
        cpu, gpu = sims[0].qpos, sims[1].qpos.double().cpu()
        dz = max(dz, float((cpu[:, 2] - gpu[:, 2]).abs().max()))
        dq = max(dq, float((cpu[:, 7:] - gpu[:, 7:]).abs().max()))
    return {"device": device, "control_steps": steps, "max_abs_base_height_m": dz, "max_abs_joint_rad": dq,
            "tolerances_in_test": {"base_height_m": 1e-3, "joint_rad": 5e-3}}  # fmt: skip


def short_training(a, out_dir: Path) -> dict:
    """A short `paper`-preset seed training on the Warp backend; its learning curve as CSV (via `gaitspan curve`)."""
    run = out_dir / "train_paper"
    cmd = [sys.executable, "-m", "gaitspan", "train-seed", "--robot", a.robot, "--preset", "paper",
           "--backend", "warp", "--device", a.device, "--envs", str(a.train_envs), "--seconds", str(a.train_seconds),
           "--checkpoint-minutes", "1", "--out", str(run)]
    t = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    result = {"command": " ".join(cmd), "returncode": done.returncode, "wall_s": round(time.perf_counter() - t, 1),
              "log_tail": (done.stdout + done.stderr)[-3000:]}
    if done.returncode == 0:
        subprocess.run([sys.executable, "-m", "gaitspan", "curve", "--log-dir", str(run)], capture_output=True)
        result["curves_csv"] = str(run / "curves" / "curves.csv")
    return result


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default="cuda", help="Warp device: cuda, cuda:0, cpu")
    p.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096])
    p.add_argument("--robot", default="g1_29dof")
    p.add_argument("--steps", type=int, default=100, help="timed control steps per measurement")
    p.add_argument("--substeps", type=int, default=4)
    p.add_argument("--cpu-envs", type=int, default=256)
    p.add_argument("--cpu-threads", type=int, default=0, help="CPU backend threads; 0 = all cores")
    p.add_argument("--skip-env", action="store_true", help="raw physics only")
    p.add_argument("--skip-parity", action="store_true")
    p.add_argument("--train-seconds", type=float, default=120.0, help="short paper-preset training; 0 skips it")
    p.add_argument("--train-envs", type=int, default=4096)
    p.add_argument("--out", default=os.environ.get("OUT", "out/gpu_check"), help="folder for gpu_check.json")
    a = p.parse_args()
    out_dir = Path(a.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "gpu_check.json"
    torch.set_num_threads(1)  # torch work is small here; the CPU backend's physics owns the cores
    spec = get_robot(a.robot)
    model = build_model(spec, timestep=0.02 / a.substeps)
    report: dict = {"robot": a.robot, "versions": versions(), "cpu_count": os.cpu_count(), "warp": [], "env": []}
    if torch.cuda.is_available():
        report["gpu"] = torch.cuda.get_device_name(0)

    def save(section: str) -> None:
        path.write_text(json.dumps(report, indent=2))
        print(f"[gpu_check] {section} done -> {path}", flush=True)

    cpu_sim = CpuBackend(model, a.cpu_envs, nthread=a.cpu_threads)
    report["cpu"] = dict(physics_rate(cpu_sim, model, spec, a.steps, a.substeps), threads=cpu_sim.nthread)
    del cpu_sim
    save("cpu backend")

    from gaitspan.sim.warp import WarpBackend

    for n in a.worlds:
        t = time.perf_counter()
        sim = WarpBackend(model, n, device=a.device)
        build_s = time.perf_counter() - t
        report["warp"].append(dict(physics_rate(sim, model, spec, a.steps, a.substeps), build_s=round(build_s, 2),
                                   device=str(sim.device), graph=sim.use_graph))  # fmt: skip
        del sim
        gc.collect()  # frees the worlds' Warp arrays (and graphs) before the next, larger batch
        save(f"warp {n} worlds")
    best_warp = max(r["env_steps_per_s"] for r in report["warp"])
    report["warp_over_cpu_best"] = round(best_warp / report["cpu"]["env_steps_per_s"], 2)
    save("summary")

    if not a.skip_parity:
        report["parity"] = parity(a.device, model, spec)
        save("parity")
    if not a.skip_env:
        report["env"].append(env_rate("cpu", a.cpu_envs, a.steps, a.robot, a.cpu_threads))
        save("env cpu")
        for n in a.worlds:
            report["env"].append(env_rate("warp", n, a.steps, a.robot))
            save(f"env warp {n}")
    if a.train_seconds > 0:
        report["training"] = short_training(a, out_dir)
        save("training")
    for key in ("cpu", "warp_over_cpu_best", "parity", "training"):
        if key in report:
            print(f"{key}: {report[key]}")
    for r in report["warp"]:
        rate, first = r["env_steps_per_s"], r["first_step_s"]
        print(f"warp {r['worlds']:>6} worlds: {rate:>12,.0f} env steps/s (first step {first} s)")
    for r in report["env"]:
        print(f"env {r['backend']:>4} {r['envs']:>6}: {r.get('env_steps_per_s', r.get('error'))}")


if __name__ == "__main__":
    main()
