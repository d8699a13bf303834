"""The MuJoCo Warp backend (on Warp's CPU device) against the CPU backend: same open-loop rollout, same state.

Two worlds: world 0 nominal, world 1 with randomised mass, CoM, friction and PD gains (the same on both
backends), so the comparison also checks that parameters are per world.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

wp = pytest.importorskip("warp", reason="warp-lang is not installed (install the gpu extra)")
pytest.importorskip("mujoco_warp", reason="mujoco-warp is not installed (install the gpu extra)")
try:
    wp.init()
except Exception as exc:  # noqa: BLE001 - any failure to start Warp means: nothing to test here
    pytest.skip(f"Warp cannot initialise: {exc}", allow_module_level=True)

from gaitspan.robots import build_model, get_robot  # noqa: E402
from gaitspan.sim.base import PhysicsParams  # noqa: E402
from gaitspan.sim.cpu import CpuBackend  # noqa: E402
from gaitspan.sim.warp import WarpBackend  # noqa: E402

N, STEPS, SUBSTEPS = 2, 50, 4  # 1 s at 200 Hz physics
# MuJoCo Warp runs in float32 (MuJoCo C in float64) and its solver differs in detail. Measured over this
# rollout: base height within 2e-5 m, joints within 1e-3 rad (6e-6 rad in the nominal world). Gains
# 10 % off move the joints by ~0.17 rad and the base by ~1 cm, the randomised parameters put in the
# wrong world by ~0.1 rad.
HEIGHT_TOL, JOINT_TOL = 1e-3, 5e-3


@pytest.fixture(scope="module")
def robot():
    spec = get_robot("g1_29dof")
    return spec, build_model(spec)


def _params(model: mujoco.MjModel, spec, *, randomised_world: int | None = 1, kp_scale: float = 1.0) -> PhysicsParams:
    mass = torch.tensor(model.body_mass).repeat(N, 1)
    ipos = torch.tensor(model.body_ipos).repeat(N, 1, 1)
    kp = torch.tensor(spec.kp, dtype=torch.float64).repeat(N, 1) * kp_scale
    kd = torch.tensor(spec.kd, dtype=torch.float64).repeat(N, 1)
    friction = torch.full((N,), 0.8, dtype=torch.float64)
    if randomised_world is not None:
        w = randomised_world
        mass[w, model.body("torso_link").id] += 3.0
        ipos[w, model.body(spec.root_body).id, 0] += 0.02
        friction[w], kp[w], kd[w] = 0.5, kp[w] * 1.1, kd[w] * 0.9
    return PhysicsParams(body_mass=mass, body_ipos=ipos, friction=friction, kp=kp, kd=kd)


def _rollout(sim, model, spec, params: PhysicsParams) -> dict[str, torch.Tensor]:
    """Stand at the home pose, PD targets = default pose + 0.1 rad sinusoid (a different phase per world)."""
    ids = torch.arange(N)
    sim.set_params(ids, params)
    sim.set_state(ids, torch.tensor(model.key("home").qpos).repeat(N, 1), torch.zeros(N, model.nv))
    default = torch.tensor(spec.default_pose, dtype=torch.float64)
    phase = torch.tensor([[0.0], [1.0]], dtype=torch.float64)
    contact_adr = [int(model.sensor(f"{s}_foot_contact").adr[0]) for s in ("left", "right")]
    height, joints, contact = [], [], []
    for k in range(STEPS):
        sim.set_ctrl(default + 0.1 * torch.sin(2 * math.pi * 1.0 * k * 0.02 + phase))
        sim.step(SUBSTEPS)
        height.append(sim.qpos[:, 2].double().clone())
        joints.append(sim.qpos[:, 7:].double().clone())
        contact.append(sim.sensordata[:, contact_adr].clone() > 0)
    return dict(
        height=torch.stack(height), joints=torch.stack(joints), contact=torch.stack(contact),
        xpos=sim.xpos.double().clone(), xquat=sim.xquat.double().clone(), tau=sim.actuator_force.double().clone(),
    )  # fmt: skip


@pytest.fixture(scope="module")
def reference(robot):
    spec, model = robot
    return _rollout(CpuBackend(model, N, nthread=1), model, spec, _params(model, spec))


def _errors(a: dict, b: dict) -> tuple[float, float]:
    return float((a["height"] - b["height"]).abs().max()), float((a["joints"] - b["joints"]).abs().max())


@pytest.fixture(scope="module")
def warp_graph(robot):
    spec, model = robot
    return _rollout(WarpBackend(model, N, device="cpu", use_graph=True), model, spec, _params(model, spec))


@pytest.mark.parametrize("use_graph", [False, True], ids=["launches", "graph"])
def test_rollout_matches_cpu_backend(robot, reference, warp_graph, use_graph):
    spec, model = robot
    if use_graph:
        out = warp_graph
    else:
        out = _rollout(WarpBackend(model, N, device="cpu", use_graph=False), model, spec, _params(model, spec))
    dz, dq = _errors(out, reference)
    assert dz < HEIGHT_TOL and dq < JOINT_TOL, (dz, dq)
    # the robot did move (the comparison is not between two frozen states)
    assert float((reference["joints"][-1] - reference["joints"][0]).abs().max()) > 0.05
    # derived fields describe the state after the step: body poses (xquat in wxyz), foot contacts, torques
    assert torch.allclose(out["xpos"], reference["xpos"], atol=5 * JOINT_TOL)
    assert torch.allclose(out["xquat"], reference["xquat"], atol=5 * JOINT_TOL)
    assert (out["contact"] == reference["contact"]).float().mean() > 0.95
    assert reference["contact"].any() and not reference["contact"].all()
    tau_scale = float(reference["tau"].abs().max())
    assert float((out["tau"] - reference["tau"]).abs().max()) < 0.05 * tau_scale
    if not use_graph:  # the captured graph replays exactly the launches
        assert torch.allclose(out["joints"], warp_graph["joints"], atol=1e-5)


def test_tolerance_rejects_wrong_gains_and_wrong_world(robot, reference):
    spec, model = robot
    sim = WarpBackend(model, N, device="cpu", use_graph=True)
    wrong_gains = _rollout(sim, model, spec, _params(model, spec, kp_scale=0.9))
    dz, dq = _errors(wrong_gains, reference)
    assert dz > 3 * HEIGHT_TOL and dq > 10 * JOINT_TOL, (dz, dq)
    wrong_world = _rollout(
        WarpBackend(model, N, device="cpu", use_graph=True), model, spec, _params(model, spec, randomised_world=0)
    )
    assert _errors(wrong_world, reference)[1] > 10 * JOINT_TOL


def test_state_views_are_zero_copy_and_live(robot):
    _, model = robot
    sim = WarpBackend(model, N, device="cpu")
    pairs = [(sim.qpos, sim.d.qpos), (sim.qvel, sim.d.qvel), (sim.xpos, sim.d.xpos), (sim.xquat, sim.d.xquat),
             (sim.sensordata, sim.d.sensordata), (sim.actuator_force, sim.d.actuator_force)]  # fmt: skip
    before = sim.qpos.clone()
    sim.set_ctrl(torch.zeros(N, model.nu))
    sim.step(2)
    assert all(t.data_ptr() == a.ptr for t, a in pairs)
    assert sim.qpos[:, 2].lt(before[:, 2]).all()  # spawned above the floor at qpos0: it falls
    assert sim.qpos.shape == (N, model.nq) and sim.xpos.shape == (N, model.nbody, 3)


def test_set_state_resets_selected_worlds_only(robot):
    _, model = robot
    sim = WarpBackend(model, N, device="cpu")
    home = torch.tensor(model.key("home").qpos)
    sim.set_state(torch.arange(N), home.repeat(N, 1), torch.zeros(N, model.nv))
    sim.set_ctrl(torch.tensor(model.key("home").ctrl).repeat(N, 1))
    sim.step(4)
    kept = {name: getattr(sim, name)[0].clone() for name in ("qpos", "qvel", "xpos", "sensordata")}
    qvel = torch.zeros(1, model.nv)
    qvel[0, 0] = 0.3
    sim.set_state(torch.tensor([1]), home[None], qvel)
    for name, value in kept.items():
        assert torch.allclose(getattr(sim, name)[0], value, atol=1e-6), name
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = home.numpy(), qvel[0].numpy()
    mujoco.mj_forward(model, data)
    assert torch.allclose(sim.qpos[1].double(), home.float().double())
    assert torch.allclose(sim.xpos[1].double(), torch.tensor(data.xpos), atol=1e-5)
    contact = [int(model.sensor(f"{s}_foot_contact").adr[0]) for s in ("left", "right")]
    assert torch.equal(sim.sensordata[1, contact].double(), torch.tensor(data.sensordata[contact]))
    assert not sim.actuator_force[1].any()
    sim.add_base_velocity(torch.tensor([0]), torch.tensor([[0.5, -0.25]]))
    assert torch.allclose(sim.qvel[0, :2], kept["qvel"][:2] + torch.tensor([0.5, -0.25]))
    assert torch.allclose(sim.qvel[1, :2], torch.tensor([0.3, 0.0]))


def test_params_are_per_world_with_derived_constants(robot):
    spec, model = robot
    sim = WarpBackend(model, N, device="cpu")
    params = _params(model, spec)
    sim.set_params(torch.tensor([1]), PhysicsParams(body_mass=params.body_mass[1:], kp=params.kp[1:]))
    root = model.body(spec.root_body).id
    subtree = wp.to_torch(sim.m.body_subtreemass)[:, root].double()
    total = float(model.body_subtreemass[root])
    assert subtree[0].item() == pytest.approx(total, rel=1e-6)
    assert subtree[1].item() == pytest.approx(total + 3.0, rel=1e-6)  # set_const ran, per world
    gain, bias = wp.to_torch(sim.m.actuator_gainprm), wp.to_torch(sim.m.actuator_biasprm)
    kp = torch.tensor(np.asarray(spec.kp), dtype=torch.float32)
    assert torch.allclose(gain[0, :, 0], kp) and torch.allclose(gain[1, :, 0], 1.1 * kp)
    assert torch.allclose(bias[1, :, 1], -1.1 * kp)


def test_failed_graph_capture_falls_back_to_launches(robot, monkeypatch):
    _, model = robot
    plain, fallback = WarpBackend(model, N, device="cpu"), WarpBackend(model, N, device="cpu", use_graph=True)

    class BrokenCapture:
        def __init__(self, *args, **kwargs):
            pass

        def __enter__(self):
            raise RuntimeError("no capture here")

        def __exit__(self, *exc):
            return False

    monkeypatch.setattr(wp, "ScopedCapture", BrokenCapture)
    for sim in (plain, fallback):
        sim.set_ctrl(torch.zeros(N, model.nu))
    start = plain.qpos.clone()
    plain.step(2)
    with pytest.warns(UserWarning, match="graph capture"):
        fallback.step(2)
    assert fallback._graphs == {("step", 2): None}
    assert torch.equal(fallback.qpos, plain.qpos) and not torch.equal(plain.qpos, start)
