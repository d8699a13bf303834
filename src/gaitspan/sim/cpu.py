"""CPU backend: many MuJoCo simulations of one model on a thread pool (``mujoco.batch``)."""

from __future__ import annotations

import warnings

import mujoco
import mujoco.batch
import numpy as np
import torch

from gaitspan.sim.base import PhysicsParams


def _live(array: np.ndarray) -> torch.Tensor:
    """A torch view of a MuJoCo-owned array (no copy). MuJoCo marks outputs read-only; we never write them."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        return torch.from_numpy(array)


class CpuBackend:
    """``num_envs`` simulations of ``model`` stepped on ``nthread`` threads.

    The batch is persistent (one MjData per env) and every step ends with the position and velocity
    stages computed at the new state, so derived fields (body poses, sensors) describe the current
    state at no extra cost.
    """

    def __init__(self, model: mujoco.MjModel, num_envs: int, nthread: int = 0):
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device("cpu")
        self.batch = mujoco.batch.Batch(model, num_envs, nthread=nthread, persistent=True)
        self.batch.reset()
        b = self.batch
        self.qpos = _live(b.bind("qpos"))
        self.qvel = _live(b.bind("qvel"))
        self._ctrl = _live(b.bind("ctrl"))
        self.xpos = _live(b.bind("xpos"))
        self.xquat = _live(b.bind("xquat"))
        self.sensordata = _live(b.bind("sensordata")) if model.nsensordata else torch.zeros(num_envs, 0)
        self.actuator_force = _live(b.bind("actuator_force"))
        self._stage_vel = mujoco.mjtStage.mjSTAGE_VEL.value
        self._default_mass = model.body_mass.copy()
        self._default_ipos = model.body_ipos.copy()
        self._default_geom_friction = model.geom_friction.copy()
        self._default_pair_friction = model.pair_friction.copy() if model.npair else None
        self.batch.forward()

    @property
    def nthread(self) -> int:
        return self.batch.nthread

    def set_ctrl(self, targets: torch.Tensor) -> None:
        self._ctrl.copy_(targets)

    def step(self, substeps: int) -> None:
        self.batch.step(nstep=substeps, stage=self._stage_vel)

    def set_state(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        ids = env_ids.cpu().numpy()
        self.batch.reset(ids, stage=mujoco.mjtStage.mjSTAGE_NONE.value)
        self.qpos[env_ids] = qpos.to(self.qpos.dtype)
        self.qvel[env_ids] = qvel.to(self.qvel.dtype)
        self.batch.forward(ids, stage=self._stage_vel)

    def set_params(self, env_ids: torch.Tensor, params: PhysicsParams) -> None:
        ids = env_ids.cpu().numpy()
        b = self.batch
        if params.body_mass is not None:
            b.expand("body_mass")[ids] = params.body_mass.cpu().numpy()
        if params.body_ipos is not None:
            b.expand("body_ipos")[ids] = params.body_ipos.cpu().numpy()
        if params.friction is not None:
            mu = params.friction.cpu().numpy()[:, None]
            # sliding friction of every geom, and of explicit pairs (which override the geoms')
            b.expand("geom_friction")[ids, :, 0] = mu
            if self._default_pair_friction is not None:
                pf = b.expand("pair_friction")
                pf[ids, :, 0] = mu
                pf[ids, :, 1] = mu
        if params.kp is not None or params.kd is not None:
            gain, bias = b.expand("actuator_gainprm"), b.expand("actuator_biasprm")
            kp = params.kp.cpu().numpy() if params.kp is not None else gain[ids, :, 0]
            gain[ids, :, 0] = kp
            bias[ids, :, 1] = -kp
            if params.kd is not None:
                bias[ids, :, 2] = -params.kd.cpu().numpy()
        if params.body_mass is not None or params.body_ipos is not None:
            b.set_const(ids)  # masses and CoMs feed constants mj_setConst derives

    def add_base_velocity(self, env_ids: torch.Tensor, dv_xy: torch.Tensor) -> None:
        self.qvel[env_ids, 0:2] += dv_xy.to(self.qvel.dtype)

    def get_data(self, env: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """One env's model and data, for rendering."""
        return self.batch.get_model(env), self.batch.get_data(env)
