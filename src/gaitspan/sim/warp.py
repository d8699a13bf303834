"""GPU backend: ``num_envs`` worlds of one model in MuJoCo Warp (also runs on Warp's CPU device, slowly).

Same protocol as :class:`gaitspan.sim.cpu.CpuBackend`. State and derived fields are ``wp.to_torch``
views of MuJoCo Warp's own arrays (float32, on the backend's device), so the env reads them without
copies. Each substep is ``step2`` then ``step1``, as MuJoCo C's split step: after ``step`` the
position- and velocity-dependent fields (body poses, contact-count sensors) describe the new state,
while acceleration-stage outputs (``actuator_force``, force/accelerometer sensors) are those of the
last substep, exactly like the CPU backend's persistent ``mujoco.batch``.

Per world (model arrays given a leading ``nworld`` dimension through ``put_model(batch_sizes=...)``):
``body_mass``, ``body_ipos`` (with the constants ``set_const`` derives from them: ``body_subtreemass``,
``body_invweight0``, ``dof_invweight0``, ``actuator_acc0``), ``geom_friction``, ``pair_friction``,
``actuator_gainprm`` / ``actuator_biasprm`` (PD kp, kd). Shared by all worlds: everything else
(geometry, ``body_inertia``, joint armature/damping, solver options, timestep, gravity, terrain).
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager

import mujoco
import mujoco_warp as mjw
import numpy as np
import torch
import warp as wp

from gaitspan.sim.base import PhysicsParams

# Model fields that get one copy per world (see the module docstring).
PER_WORLD_FIELDS = (
    "body_mass", "body_ipos", "body_subtreemass", "body_invweight0", "dof_invweight0", "actuator_acc0",
    "geom_friction", "pair_friction", "actuator_gainprm", "actuator_biasprm",
)  # fmt: skip
# Overflows worth a printed warning. The solver's iteration cap is reached routinely (as in MuJoCo C,
# where it is silent), so those two flags are left out.
_WARN = mjw.OverflowType.ALL & ~(mjw.OverflowType.ITERATIONS | mjw.OverflowType.LS_ITERATIONS)


@wp.kernel
def _gather_columns(
    src: wp.array2d(dtype=wp.float32), cols: wp.array(dtype=wp.int32), out: wp.array2d(dtype=wp.float32)
):
    world, i = wp.tid()
    out[world, i] = src[world, cols[i]]


@wp.kernel
def _scatter_columns(
    saved: wp.array2d(dtype=wp.float32), cols: wp.array(dtype=wp.int32), dst: wp.array2d(dtype=wp.float32)
):
    world, i = wp.tid()
    dst[world, cols[i]] = saved[world, i]


def default_contact_capacity(model: mujoco.MjModel) -> tuple[int, int]:
    """(nconmax, njmax) per world: room for a robot lying on the ground, with self-contacts.

    Every collision geom may touch the floor with two points (capsules), the explicit pairs add theirs,
    and each pyramidal condim-3 contact takes 4 constraint rows, plus one row per limited joint.
    """
    colliding = int(np.count_nonzero((model.geom_contype != 0) | (model.geom_conaffinity != 0)))
    nconmax = 2 * (colliding + model.npair) + 16
    rows = 2 * (3 - 1) if model.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL else 3
    njmax = rows * nconmax + int(model.jnt_limited.sum())
    return nconmax, njmax


class WarpBackend:
    """``num_envs`` worlds of ``model`` in MuJoCo Warp on ``device`` ("cuda", "cuda:1", "cpu"; None: CUDA
    when Warp finds a GPU, else Warp's CPU device).

    ``use_graph`` (default: on CUDA) captures each Warp sequence (the substeps, per substep count; a reset;
    ``set_const``) into a graph on first use and replays it after. On Warp's CPU device it works too
    (Warp records and replays the launches), several times faster than plain launches.
    ``nconmax`` / ``njmax``: contacts / constraint rows per world (see ``default_contact_capacity``);
    ``overflowed()`` tells which worlds ran out.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        num_envs: int,
        device: str | None = None,
        *,
        nconmax: int | None = None,
        njmax: int | None = None,
        use_graph: bool | None = None,
    ):
        wp.init()
        self.model = model
        self.num_envs = n = num_envs
        self.wp_device = wp.get_device(device or ("cuda" if wp.is_cuda_available() else "cpu"))
        self.device = torch.device(wp.device_to_torch(self.wp_device))
        self.use_graph = self.wp_device.is_cuda if use_graph is None else use_graph
        default_con, default_jmax = default_contact_capacity(model)
        self.nconmax, self.njmax = nconmax or default_con, njmax or default_jmax
        self._graphs: dict[tuple, wp.Graph | None] = {}  # None: capture failed
        self._torch_streams: dict[int, wp.Stream] = {}
        with self._scope():
            self.m = mjw.put_model(model, batch_sizes={f: n for f in PER_WORLD_FIELDS if _has_rows(model, f)})
            self.m.opt.warn_overflow = int(_WARN)
            data = mujoco.MjData(model)  # qpos0, zero velocity: where CpuBackend starts
            self.d = mjw.put_data(model, data, nworld=n, nconmax=self.nconmax, njmax=self.njmax)
            acc = [
                adr + k
                for adr, dim, stage in zip(model.sensor_adr, model.sensor_dim, model.sensor_needstage)
                if stage == mujoco.mjtStage.mjSTAGE_ACC
                for k in range(dim)
            ]
            self._acc_cols = wp.array(np.array(acc, dtype=np.int32), dtype=wp.int32)
            self._acc_saved = wp.zeros((n, len(acc)), dtype=wp.float32)
            self._reset_mask = wp.zeros(n, dtype=wp.bool)
        d, m = self.d, self.m
        # zero-copy views; MuJoCo Warp updates these arrays in place (a test checks the pointers)
        self.qpos = wp.to_torch(d.qpos)
        self.qvel = wp.to_torch(d.qvel)
        self._ctrl = wp.to_torch(d.ctrl)
        self.xpos = wp.to_torch(d.xpos)
        self.xquat = wp.to_torch(d.xquat)  # wxyz, MuJoCo's order
        self.sensordata = wp.to_torch(d.sensordata)
        self.actuator_force = wp.to_torch(d.actuator_force)
        self._mask = wp.to_torch(self._reset_mask)
        self._mass = wp.to_torch(m.body_mass)
        self._ipos = wp.to_torch(m.body_ipos)
        self._geom_friction = wp.to_torch(m.geom_friction)
        self._pair_friction = wp.to_torch(m.pair_friction) if model.npair else None
        self._gain = wp.to_torch(m.actuator_gainprm)
        self._bias = wp.to_torch(m.actuator_biasprm)
        with self._scope():
            self._step1()

    # ------------------------------------------------------------------ streams and graphs
    @contextmanager
    def _scope(self):
        """Run Warp work on our device; on CUDA ordered after, and before, the torch work on torch's stream."""
        if not self.wp_device.is_cuda:
            with wp.ScopedDevice(self.wp_device):
                yield
            return
        current = torch.cuda.current_stream(self.device)
        torch_stream = self._torch_streams.get(current.cuda_stream)
        if torch_stream is None:  # wrap each torch stream once (a wrapper owns an event)
            torch_stream = self._torch_streams[current.cuda_stream] = wp.stream_from_torch(current)
        warp_stream = self.wp_device.stream  # Warp's own stream: graphs cannot be captured on the legacy one
        warp_stream.wait_stream(torch_stream)
        with wp.ScopedDevice(self.wp_device), wp.ScopedStream(warp_stream):
            yield
        torch_stream.wait_stream(warp_stream)

    def _step1(self) -> None:
        """mj_step1 at the current state. MuJoCo Warp's step1 clears all sensors; keep the acceleration-stage
        ones (force, accelerometer), which describe the last substep, as MuJoCo C does."""
        cols, saved, d = self._acc_cols, self._acc_saved, self.d
        if cols.shape[0]:
            wp.launch(_gather_columns, dim=saved.shape, inputs=[d.sensordata, cols], outputs=[saved])
        mjw.step1(self.m, d)
        if cols.shape[0]:
            wp.launch(_scatter_columns, dim=saved.shape, inputs=[saved, cols], outputs=[d.sensordata])

    def _substeps(self, substeps: int) -> None:
        for _ in range(substeps):
            mjw.step(self.m, self.d)  # as mj_step, and as CpuBackend: derived fields lag the state by a substep

    # ------------------------------------------------------------------ protocol
    def set_ctrl(self, targets: torch.Tensor) -> None:
        """See `SimBackend.set_ctrl`."""
        self._ctrl.copy_(targets)

    def step(self, substeps: int) -> None:
        """See `SimBackend.step`: ``substeps`` mjw.step calls (a captured graph when use_graph)."""
        self._launch(("step", substeps), lambda: self._substeps(substeps))

    def _launch(self, key: tuple, work) -> None:
        """Run ``work`` (Warp launches only), as a graph captured on first use when ``use_graph``."""
        with self._scope():
            if not self.use_graph:
                work()
                return
            if key not in self._graphs:
                try:  # nothing runs while capturing, so a failed capture leaves the state as it was
                    with wp.ScopedCapture(device=self.wp_device) as cap:  # CUDA: on the device's (Warp's) stream
                        work()
                    self._graphs[key] = cap.graph
                except Exception as exc:  # noqa: BLE001 - fall back to plain launches for this sequence
                    warnings.warn(f"WarpBackend: graph capture of {key} failed ({exc}); using plain launches")
                    self._graphs[key] = None
            graph = self._graphs[key]
            if graph is None:
                work()
            else:
                wp.capture_launch(graph)

    def set_state(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """See `SimBackend.set_state`."""
        ids = env_ids.to(self.device)
        self._mask.zero_()
        self._mask[ids] = True
        self._launch(("reset",), lambda: mjw.reset_data(self.m, self.d, self._reset_mask))  # as mj_resetData
        self.qpos[ids] = qpos.to(self.device, self.qpos.dtype)
        self.qvel[ids] = qvel.to(self.device, self.qvel.dtype)
        self.actuator_force[ids] = 0.0  # mj_resetData clears it; no step has acted yet
        # step1 runs on every world; the others keep their exposed derived fields as their last step left
        # them (a substep behind, as on the CPU backend). Physics does not read them: a step recomputes all.
        kept = [(t, t.clone()) for t in (self.xpos, self.xquat, self.sensordata)]
        self._launch(("step1",), self._step1)
        others = ~self._mask
        for live, before in kept:
            live.copy_(torch.where(others.view(-1, *(1,) * (live.dim() - 1)), before, live))

    def set_params(self, env_ids: torch.Tensor, params: PhysicsParams) -> None:
        """See `SimBackend.set_params`."""
        ids, dev, f = env_ids.to(self.device), self.device, torch.float32
        if params.body_mass is not None:
            self._mass[ids] = params.body_mass.to(dev, f)
        if params.body_ipos is not None:
            self._ipos[ids] = params.body_ipos.to(dev, f)
        if params.friction is not None:
            mu = params.friction.to(dev, f)[:, None]
            # sliding friction of every geom, and of explicit pairs (which override the geoms')
            self._geom_friction[ids, :, 0] = mu
            if self._pair_friction is not None:
                self._pair_friction[ids, :, 0] = mu
                self._pair_friction[ids, :, 1] = mu
        if params.kp is not None:
            kp = params.kp.to(dev, f)
            self._gain[ids, :, 0] = kp
            self._bias[ids, :, 1] = -kp
        if params.kd is not None:
            self._bias[ids, :, 2] = -params.kd.to(dev, f)
        if params.body_mass is not None or params.body_ipos is not None:
            # constants derived from masses and CoMs, for every world (the others get theirs again)
            self._launch(("set_const",), lambda: mjw.set_const(self.m, self.d))

    def add_base_velocity(self, env_ids: torch.Tensor, dv_xy: torch.Tensor) -> None:
        """See `SimBackend.add_base_velocity`."""
        self.qvel[env_ids.to(self.device), 0:2] += dv_xy.to(self.device, self.qvel.dtype)

    # ------------------------------------------------------------------ diagnostics
    def overflowed(self) -> torch.Tensor:
        """(num_envs,) bool: worlds whose contacts or constraints exceeded the capacity (some were dropped)."""
        return (wp.to_torch(self.d.overflow) & int(_WARN)) != 0


def _has_rows(model: mujoco.MjModel, field: str) -> bool:
    """Batching a field of an empty object class (no pairs, say) is pointless; MuJoCo Warp keeps it shared."""
    return getattr(model, field).shape[0] > 0
