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


# the model fields set_params expands per env, and those that feed mj_setConst's derived constants
PARAM_FIELDS = ("body_mass", "body_ipos", "geom_friction", "pair_friction", "actuator_gainprm", "actuator_biasprm")
CONST_FIELDS = ("body_mass", "body_ipos")


class CpuBackend:
    """``num_envs`` simulations of ``model`` stepped on ``nthread`` threads.

    A plain batch (one MjData per thread, each env an integration-state row) stepped as mj_step steps:
    derived fields (body poses, sensors, actuator forces) come from the last substep's forward pass, one
    substep behind the state. Measured on the G1 at 256 envs, a persistent batch (one MjData per env)
    with the position and velocity stages recomputed at the new state cost 12-14 % more physics time
    (its 256 MjData do not stay in cache), and recomputing those stages in a plain batch 9 %.
    """

    def __init__(self, model: mujoco.MjModel, num_envs: int, nthread: int = 0):
        self.model = model
        self.num_envs = num_envs
        self.device = torch.device("cpu")
        self.batch = mujoco.batch.Batch(model, num_envs, nthread=nthread)
        self.batch.reset()
        b = self.batch
        self._state = b.state  # the integration-state rows (a live view): what a call loads and saves
        self._reset_row = b.state[0].copy()  # time 0, zero warm-start, controls and applied forces
        self.qpos = _live(b.bind("qpos"))
        self.qvel = _live(b.bind("qvel"))
        self._ctrl = _live(b.bind("ctrl"))
        self.xpos = _live(b.bind("xpos"))
        self.xquat = _live(b.bind("xquat"))
        self.sensordata = _live(b.bind("sensordata")) if model.nsensordata else torch.zeros(num_envs, 0)
        self.actuator_force = _live(b.bind("actuator_force"))
        self._default_mass = model.body_mass.copy()
        self._default_ipos = model.body_ipos.copy()
        self._default_geom_friction = model.geom_friction.copy()
        self._default_pair_friction = model.pair_friction.copy() if model.npair else None
        self.batch.forward()

    @property
    def nthread(self) -> int:
        """Physics threads of the batch."""
        return self.batch.nthread

    def set_ctrl(self, targets: torch.Tensor) -> None:
        """See `SimBackend.set_ctrl`."""
        self._ctrl.copy_(targets)

    def step(self, substeps: int) -> None:
        """See `SimBackend.step`: ``substeps`` mj_step steps of every env (mujoco.batch)."""
        self.batch.step(nstep=substeps)

    def set_state(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """See `SimBackend.set_state`: whole state rows reset, then a forward pass of those envs."""
        ids = env_ids.cpu().numpy()
        self._state[ids] = self._reset_row  # a whole row: time, warm-start, controls, applied forces
        self.qpos[env_ids] = qpos.to(self.qpos.dtype)
        self.qvel[env_ids] = qvel.to(self.qvel.dtype)
        # derived fields at the reset state; all stages, since a shared MjData holds another env's values
        # in any field a call does not compute
        self.batch.forward(ids)

    def set_params(self, env_ids: torch.Tensor, params: PhysicsParams) -> None:
        """See `SimBackend.set_params`: masses, CoMs, sliding friction and PD gains per env."""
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
        """See `SimBackend.add_base_velocity`."""
        self.qvel[env_ids, 0:2] += dv_xy.to(self.qvel.dtype)

    def get_data(self, env: int) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """One env's model and data with its derived fields at its current state, for rendering."""
        model, data = self.batch.get_model(env), self.batch.get_data(env)
        mujoco.mj_forward(model, data)
        return model, data
