"""The vectorised humanoid locomotion env (rsl_rl-style), 50 Hz control over 200 Hz physics."""

from __future__ import annotations

import mujoco
import torch

from gaitspan.config.env import EnvConfig
from gaitspan.envs.commands import sample_commands
from gaitspan.envs.gait import (
    GaitClock,
    mirror_wave_phase_features,
    scaled_phases,
    wave_phase_features,
)
from gaitspan.envs.math import projected_gravity, quat_rotate, quat_rotate_inverse
from gaitspan.envs.observations import ObsBlocks, ObsLayout, ObsTerm
from gaitspan.envs.randomization import (
    EnvRandomization,
    sample_physics,
    sample_push,
    sample_reset_joints,
)
from gaitspan.envs.vec_env import ActorParts
from gaitspan.rewards.state import RewardState, leg_lengths
from gaitspan.rewards.hslip import next_stance_after_flight
from gaitspan.rewards.manager import RewardManager
from gaitspan.rewards.task import disabled_terms, reward_terms, step_gates
from gaitspan.robots import RobotSpec, build_model, get_robot

# The critic-only columns of the privileged observation, after the actor observation (ObsBlocks.privileged).
PRIVILEGED_TERMS = ObsLayout((
    ObsTerm("base_lin_vel", 3), ObsTerm("base_height", 1), ObsTerm("foot_contact", 2), ObsTerm("friction", 1),
    ObsTerm("torso_mass_add", 1),
))


class LocomotionEnv:
    """``step(actions) -> obs, privileged_obs, reward, done, info``, all batched torch tensors.

    Actions are raw policy outputs in the seed convention: ``q_target = q_default + scale * clip(a, -100, 100)``.
    Implements `envs.vec_env.VecEnv` and `MirroredEnv`; ``obs_blocks`` names the observations' column blocks.
    """

    def __init__(self, cfg: EnvConfig, spec: RobotSpec | None = None, model: mujoco.MjModel | None = None):
        self.cfg = cfg
        self.spec = spec or get_robot(cfg.robot)
        self.model = model or build_model(self.spec, terrain=cfg.terrain, timestep=cfg.control_dt / cfg.substeps)
        self.sim = _make_backend(cfg, self.model)
        self.device = self.sim.device
        self.num_envs = n = cfg.num_envs
        self.num_actions = d = self.spec.num_dof
        self.dt = cfg.control_dt
        self.max_episode_steps = int(round(cfg.episode_s / cfg.control_dt))
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.progress = 0.0  # training progress in [0, 1], drives the command bias ramp
        self.fixed_command: torch.Tensor | None = None  # (N, 3): hold these commands instead of sampling (eval)
        self._index_model()
        dev, f = self.device, torch.float32
        self.layout = ObsLayout.for_seed(d, self.spec.ang_vel_obs_scale, self.spec.dof_vel_obs_scale)
        self.obs_blocks = ObsBlocks.stacked(self.layout.dim, len(cfg.wave_scales), PRIVILEGED_TERMS.dim)
        # Host copies drive resets (sampled on the CPU generator); device copies are used every step.
        self.default_pose_host = torch.tensor(self.spec.default_pose, dtype=torch.float64)
        self.default_pose = self.default_pose_host.to(dev, self.sim.qpos.dtype)
        self.default_pose_f32 = self.default_pose.float()
        self.pose_weights = torch.tensor(self.spec.pose_weights, dtype=f, device=dev)
        self.mirror_perm = torch.tensor(self.spec.mirror_perm, dtype=torch.long, device=dev)
        self.mirror_sign = torch.tensor(self.spec.mirror_sign, dtype=f, device=dev)
        self.rand = EnvRandomization.nominal(n, d).to(dev)
        self.gait = GaitClock(n, self.dt, dev, cfg.gait_period)
        self.command = torch.zeros(n, 3, device=dev)
        self.actions = torch.zeros(n, d, device=dev)  # last raw action (after the +-100 clip)
        self.applied = torch.zeros(n, d, device=dev)  # action acting on the PD targets (after the delay)
        self.last_actions = torch.zeros(n, d, device=dev)
        self.episode_step = torch.zeros(n, dtype=torch.long, device=dev)
        self.command_timer = torch.zeros(n, device=dev)
        self.push_timer = torch.zeros(n, device=dev)
        self.flight_time = torch.zeros(n, device=dev)
        self.foot_contact = torch.zeros(n, 2, dtype=torch.bool, device=dev)
        self.last_foot_contact = torch.zeros_like(self.foot_contact)
        self.stance_after_flight = torch.zeros_like(self.foot_contact)  # per foot: this stance began from flight
        # The task table and H-SLIP as one manager of named terms (rewards.manager): total, terms, episode sums.
        self.rewards = RewardManager(reward_terms(cfg.rewards), self.dt, n, dev, disabled_terms(cfg.rewards))
        self.tracking_error_sum = torch.zeros(n, device=dev)  # episode integral of |v_cmd_xy - v_xy|, for the logs
        self.reset_all()

    # ---------------------------------------------------------------- setup
    def _index_model(self) -> None:
        m, s = self.model, self.spec
        joints = [m.joint(name) for name in s.joint_names]
        self.qpos_idx = torch.tensor([int(m.jnt_qposadr[j.id]) for j in joints])
        self.qvel_idx = torch.tensor([int(m.jnt_dofadr[j.id]) for j in joints])
        self.root_body = m.body(s.root_body).id
        self.torso_body = m.body("torso_link").id if "torso_link" in _names(m, mujoco.mjtObj.mjOBJ_BODY) else self.root_body
        self.foot_ids = torch.tensor([m.body(b).id for b in s.foot_bodies])
        self.knee_ids = torch.tensor([m.body(b).id for b in s.knee_bodies])
        self.hip_ids = torch.tensor([m.body(b).id for b in s.hip_bodies])
        self.contact_adr = torch.tensor([int(m.sensor(f"{side}_foot_contact").adr[0]) for side in ("left", "right")])
        dev = self.sim.device
        self.qpos_idx_dev, self.qvel_idx_dev = self.qpos_idx.to(dev), self.qvel_idx.to(dev)
        self.foot_ids, self.knee_ids = self.foot_ids.to(dev), self.knee_ids.to(dev)
        self.hip_ids, self.contact_adr = self.hip_ids.to(dev), self.contact_adr.to(dev)
        self._leg_body_ids = torch.cat([self.foot_ids, self.knee_ids, self.hip_ids])
        names = s.joint_names
        self._ankle_roll_idx = torch.tensor(
            [names.index(j) for j in s.ankle_roll_joints if j in names], dtype=torch.long, device=dev
        )
        self.kp = torch.tensor(s.kp, dtype=torch.float64)
        self.kd = torch.tensor(s.kd, dtype=torch.float64)
        self.default_mass = torch.tensor(m.body_mass)
        self.default_ipos = torch.tensor(m.body_ipos)
        self.nominal_friction = float(m.pair_friction[0, 0]) if m.npair else float(m.geom_friction[m.geom("floor").id, 0])
        self.total_mass = float(m.body_mass.sum())
        rng = torch.tensor(m.jnt_range[[j.id for j in joints]])
        limited = torch.tensor(m.jnt_limited[[j.id for j in joints]]).bool()
        dflt = torch.tensor(s.default_pose, dtype=torch.float64)
        reach = torch.maximum((rng[:, 1] - dflt).abs(), (rng[:, 0] - dflt).abs()) / s.action_scale
        reach = torch.where(limited, reach, torch.full_like(reach, 100.0)).clamp(max=self.cfg.action_bound_cap).float()
        self.action_bounds = (-reach, reach)
        self.foot_rest_height = self._foot_rest_height()
        self.sole_offset = sole_offsets(m, self.foot_ids.cpu().tolist()).to(dev)  # (2, 3) in each foot's frame

    def _foot_rest_height(self, seconds: float = 1.0) -> float:
        """Height of the foot body origins when the robot stands flat: the zero of the swing-height template."""
        m, d = self.model, mujoco.MjData(self.model)
        d.qpos[2], d.qpos[3] = self.spec.spawn_height, 1.0
        d.qpos[self.qpos_idx.numpy()] = self.spec.default_pose
        d.ctrl[:] = self.spec.default_pose
        for _ in range(int(seconds / m.opt.timestep)):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)
        return float(d.xpos[self.foot_ids.cpu().numpy(), 2].mean())

    # ---------------------------------------------------------------- state views
    @property
    def num_obs(self) -> int:
        """Width of the actor observation (seed layout, wave_phase block if any); `obs_blocks` names its slices."""
        return self.obs_blocks.num_obs

    @property
    def num_privileged_obs(self) -> int:
        """Width of the critic's observation: the actor observation followed by `PRIVILEGED_TERMS`."""
        return self.obs_blocks.num_privileged_obs

    @property
    def root_quat(self) -> torch.Tensor:
        """(N, 4) live root orientation, wxyz (a view of the backend's qpos)."""
        return self.sim.qpos[:, 3:7]

    def _kinematics(self) -> dict[str, torch.Tensor]:
        # one float32 conversion per source array, then views: this runs every step
        q, v = self.sim.qpos.float(), self.sim.qvel.float()
        quat = q[:, 3:7]
        legs = self.sim.xpos[:, self._leg_body_ids].float()  # (N, 6, 3): feet, knees, hips
        frames = torch.cat([quat[:, None], self.sim.xquat[:, self.foot_ids].float()], dim=1)  # root, feet
        gravity = projected_gravity(frames)  # (N, 3, 3)
        sole = legs[:, 0:2] + quat_rotate(frames[:, 1:3], self.sole_offset.expand_as(legs[:, 0:2]))
        return dict(
            base_lin_vel=quat_rotate_inverse(quat, v[:, 0:3]),
            base_ang_vel=v[:, 3:6],  # the free joint's angular velocity is in the root frame
            projected_gravity=gravity[:, 0],
            dof_pos=q[:, self.qpos_idx_dev],
            dof_vel=v[:, self.qvel_idx_dev],
            root_pos=q[:, 0:3],
            root_quat=quat,
            foot_pos=legs[:, 0:2],
            knee_pos=legs[:, 2:4],
            hip_pos=legs[:, 4:6],
            sole_pos=sole,
            foot_projected_gravity=gravity[:, 1:3],
        )

    def _observations(self, k: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        obs = self.layout.build(
            actions=self.actions, base_ang_vel=k["base_ang_vel"], command=self.command, phase=self.gait.phase,
            dof_pos_rel=k["dof_pos"] - self.default_pose_f32, dof_vel=k["dof_vel"],
            projected_gravity=k["projected_gravity"],
        )
        if self.cfg.wave_scales:
            phases = scaled_phases(self.gait.cycles, self.gait.standing, self.cfg.wave_scales)
            obs = torch.cat([obs, wave_phase_features(phases)], dim=1)
        privileged = {
            "base_lin_vel": k["base_lin_vel"], "base_height": k["root_pos"][:, 2:3],
            "foot_contact": self.foot_contact.float(), "friction": self.rand.friction[:, None].float(),
            "torso_mass_add": self.rand.torso_mass_add[:, None].float(),
        }
        priv = torch.cat([obs, *(privileged[t.name] for t in PRIVILEGED_TERMS.terms)], dim=1)
        return obs, priv

    # ---------------------------------------------------------------- reset
    def reset_all(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Reset every env (randomised physics, joints, commands, gait clocks; reward sums cleared).

        Returns ``(obs, priv)``: the actor observation (N, num_obs) and the privileged one (N, num_privileged_obs),
        float32 on the env's device. `reset` is the same method (the `VecEnv` name)."""
        self._reset(torch.arange(self.num_envs))
        self.rewards.reset()
        self.tracking_error_sum.zero_()
        self._kin = self._kinematics()
        self._prev_leg = leg_lengths(self._kin["root_pos"], self._kin["knee_pos"], self._kin["sole_pos"])
        self._prev_foot_pos = self._kin["foot_pos"]
        self.obs, self.priv = self._observations(self._kin)
        return self.obs, self.priv

    reset = reset_all

    def _reset(self, ids: torch.Tensor) -> None:
        ids = ids.cpu()
        n, rc = len(ids), self.cfg.randomization
        params = sample_physics(
            rc, ids, self.rand, default_mass=self.default_mass, default_ipos=self.default_ipos, kp=self.kp, kd=self.kd,
            root_body=self.root_body, torso_body=self.torso_body, nominal_friction=self.nominal_friction, gen=self.gen,
        )
        self.sim.set_params(ids, params)
        qj, dqj = sample_reset_joints(rc, self.default_pose_host, n, self.gen)
        qpos = torch.zeros(n, self.model.nq, dtype=torch.float64)
        qvel = torch.zeros(n, self.model.nv, dtype=torch.float64)
        qpos[:, 2] = self.spec.spawn_height
        qpos[:, 3] = 1.0
        qpos[:, self.qpos_idx] = qj
        qvel[:, self.qvel_idx] = dqj
        self.sim.set_state(ids, qpos, qvel)
        self._resample_commands(ids)
        self.gait.reset(ids, self.command)
        for buf in (self.actions, self.applied, self.last_actions):
            buf[ids] = 0.0
        self.episode_step[ids] = 0
        self.command_timer[ids] = 0.0
        self.push_timer[ids] = self._push_interval(n)
        self.flight_time[ids] = 0.0
        self.foot_contact[ids] = False
        self.last_foot_contact[ids] = False
        self.stance_after_flight[ids] = False

    def _resample_commands(self, ids: torch.Tensor) -> None:
        if self.fixed_command is not None:
            self.command[ids] = self.fixed_command[ids].to(self.device)
        else:
            self.command[ids] = sample_commands(self.cfg.commands, len(ids), self.progress, self.gen).to(self.device)
        self._sample_gait_period(ids)

    def set_fixed_command(self, command: torch.Tensor | None) -> None:
        """Hold ``command`` (N, 3) in every env from the next reset on; ``None`` returns to sampling."""
        self.fixed_command = command

    def _sample_gait_period(self, ids: torch.Tensor) -> None:
        if self.cfg.gait_period_range is not None:
            lo, hi = self.cfg.gait_period_range
            freq = 1.0 / hi + (1.0 / lo - 1.0 / hi) * torch.rand(len(ids), generator=self.gen)
            self.gait.period[ids.to(self.device)] = (1.0 / freq).to(self.device, torch.float32)

    def _push_interval(self, n: int) -> torch.Tensor:
        lo, hi = self.cfg.randomization.push_interval_s
        return (lo + (hi - lo) * torch.rand(n, generator=self.gen)).to(self.device)

    # ---------------------------------------------------------------- step
    def step(self, actions: torch.Tensor, parts: ActorParts | None = None):
        """Apply ``actions`` (N, A) raw policy outputs for one control step (cfg.control_dt, 20 ms) and return
        ``(obs, priv, reward, done, info)``. ``parts`` (the actor's outputs the actions came from) is not read
        here: the reward of this env depends on the physics only (the growth env, `envs.growth_env`, reads them).

        The actions are clipped to +-100, delayed one step where the randomisation says so, and become PD targets
        default_pose + dof_bias + action_scale * a; the physics runs ``cfg.substeps`` steps. The reward (N,) is the
        env's `rewards.manager.RewardManager` total (task table + H-SLIP, weight x dt x gate per term). ``done`` (N,)
        bool: fell (base below ``min_base_height_frac`` of its target height, or tilted past ``max_tilt_cos``) or timed
        out. Envs that are done are reset before returning, so ``obs``/``priv`` are post-reset. ``info`` holds
        "time_outs" and "fell" (N,) bool, "reward_terms" {name: (N,)} (unless rewards are clipped at zero),
        "step_state" (the pre-reset dof_pos, dof_vel, projected_gravity, gait_phase the objective reads) and, when an
        env ended, "observations_next" (the pre-reset obs, priv of all N rows) and "episode" {name: float}."""
        a = actions.detach().to(self.device, torch.float32).clamp(-100.0, 100.0)
        self.last_actions = self.actions
        delayed = self.rand.action_delay.bool()[:, None]
        self.applied = torch.where(delayed, self.actions, a)  # one-step delay: last step's action still acts
        self.actions = a
        target = self.default_pose + self.rand.dof_bias + self.spec.action_scale * self.applied.to(self.default_pose.dtype)
        self.sim.set_ctrl(target)
        self.sim.step(self.cfg.substeps)

        k = self._kin = self._kinematics()
        self.last_foot_contact = self.foot_contact
        self.foot_contact = self.sim.sensordata[:, self.contact_adr] > 0
        airborne = ~self.foot_contact.any(dim=1)
        self.stance_after_flight = next_stance_after_flight(self.stance_after_flight, self.foot_contact,
                                                            self.last_foot_contact, self.flight_time)
        self.flight_time = torch.where(airborne, self.flight_time + self.dt, torch.zeros_like(self.flight_time))
        foot_vel = (k["foot_pos"] - self._prev_foot_pos) / self.dt
        state = RewardState(
            base_lin_vel=k["base_lin_vel"], base_ang_vel=k["base_ang_vel"], projected_gravity=k["projected_gravity"],
            base_height=k["root_pos"][:, 2], command=self.command, dof_pos=k["dof_pos"],
            default_pose=self.default_pose_f32, pose_weights=self.pose_weights, actions=self.actions,
            last_actions=self.last_actions, ankle_roll_idx=self._ankle_roll_idx, root_pos=k["root_pos"],
            root_quat=k["root_quat"], foot_pos=k["foot_pos"], foot_vel=foot_vel,
            foot_projected_gravity=k["foot_projected_gravity"], knee_pos=k["knee_pos"], hip_pos=k["hip_pos"],
            sole_pos=k["sole_pos"], foot_contact=self.foot_contact, last_foot_contact=self.last_foot_contact, gait_phase=self.gait.phase,
            flight_time=self.flight_time, prev_leg_len=self._prev_leg, dt=self.dt,
            stance_after_flight=self.stance_after_flight,
            foot_height=k["foot_pos"][..., 2] - self.foot_rest_height,
            base_height_target=self.spec.base_height_target, close_feet_threshold=self.spec.close_feet_threshold,
        )
        reward, terms = self.rewards.compute(state, step_gates(state, self.cfg.rewards))
        if self.cfg.only_positive_rewards:
            reward = reward.clamp(min=0.0)
        self.tracking_error_sum += torch.linalg.norm(self.command[:, :2] - k["base_lin_vel"][:, :2], dim=1) * self.dt
        self._prev_leg, self._prev_foot_pos = state.leg_lengths(), k["foot_pos"]

        self.episode_step += 1
        fell = (k["root_pos"][:, 2] < self.cfg.min_base_height_frac * self.spec.base_height_target) | (
            k["projected_gravity"][:, 2] > -self.cfg.max_tilt_cos
        )
        time_out = self.episode_step >= self.max_episode_steps
        done = fell | time_out
        info: dict = {"time_outs": time_out & ~fell, "fell": fell}
        if not self.cfg.only_positive_rewards:  # the named terms sum to the reward only when it is not clipped
            info["reward_terms"] = terms

        self._advance_clocks()
        # The step's state before any auto-reset overwrites it: what the objective's policy-dependent terms read.
        info["step_state"] = {"dof_pos": k["dof_pos"], "dof_vel": k["dof_vel"],
                              "projected_gravity": k["projected_gravity"], "gait_phase": self.gait.phase.clone()}
        obs, priv = self._observations(k)
        ended = done.nonzero().flatten()
        if len(ended):
            info["observations_next"] = (obs.clone(), priv.clone())
            info["episode"] = self._episode_log(ended)
            self._reset(ended)
            self._kin = k = self._kinematics()
            self._prev_leg = leg_lengths(k["root_pos"], k["knee_pos"], k["sole_pos"])
            self._prev_foot_pos = k["foot_pos"]
            obs, priv = self._observations(k)
        self.obs, self.priv = obs, priv
        return obs, priv, reward, done, info

    def _advance_clocks(self) -> None:
        self.command_timer += self.dt
        resample = (self.command_timer >= self.cfg.commands.resample_s).nonzero().flatten()
        if len(resample):
            self._resample_commands(resample)
            self.command_timer[resample] = 0.0
        self.gait.advance(self.command)
        if self.cfg.randomization.enabled:
            self.push_timer -= self.dt
            pushed = (self.push_timer <= 0).nonzero().flatten()
            if len(pushed):
                self.sim.add_base_velocity(pushed, sample_push(self.cfg.randomization, len(pushed), self.gen).to(self.device))
                self.push_timer[pushed] = self._push_interval(len(pushed))

    def _episode_log(self, ended: torch.Tensor) -> dict[str, float]:
        seconds = self.episode_step[ended].float() * self.dt
        log = self.rewards.pop_episode(ended)
        log["tracking_error_xy"] = float((self.tracking_error_sum[ended] / seconds).mean())
        self.tracking_error_sum[ended] = 0.0
        log["episode_length_s"] = float(seconds.mean())
        return log

    # ---------------------------------------------------------------- symmetry
    def mirror_obs(self, obs: torch.Tensor) -> torch.Tensor:
        """Left/right mirror image of actor observations (N, num_obs): seed layout and wave_phase block."""
        blocks = self.obs_blocks
        seed_part = self.layout.mirror(obs[:, blocks.seed], self.mirror_perm, self.mirror_sign)
        if not self.cfg.wave_scales:
            return seed_part
        return torch.cat([seed_part, mirror_wave_phase_features(obs[:, blocks.wave_phase])], dim=1)

    def mirror_priv_obs(self, priv: torch.Tensor) -> torch.Tensor:
        """Mirror image of privileged observations: the actor part, lateral velocity negated, foot contacts swapped."""
        blocks = self.obs_blocks
        out = priv.clone()
        out[:, blocks.actor] = self.mirror_obs(priv[:, blocks.actor])
        extra = out[:, blocks.privileged]  # a view: writes land in out
        lateral_vel = PRIVILEGED_TERMS.slice("base_lin_vel").start + 1
        feet = PRIVILEGED_TERMS.slice("foot_contact")
        extra[:, lateral_vel] = -extra[:, lateral_vel]
        extra[:, feet] = extra[:, feet].flip(-1)  # (left, right) contacts swap
        return out

    def mirror_actions(self, actions: torch.Tensor) -> torch.Tensor:
        """Mirror image of actions (N, A): joints permuted left <-> right (mirror_perm), signs flipped (mirror_sign)."""
        return actions[:, self.mirror_perm] * self.mirror_sign

    def set_wave_scales(self, scales: tuple[float, ...]) -> None:
        """Observe the GaitWave phase block for these scales (or none): a policy's observation decides it."""
        self.cfg.wave_scales = tuple(scales)
        self.obs_blocks = ObsBlocks.stacked(self.layout.dim, len(self.cfg.wave_scales), PRIVILEGED_TERMS.dim)
        self.obs, self.priv = self._observations(self._kin)

    def set_training_progress(self, progress: float) -> None:
        """Training progress in [0, 1] (the runner calls this every step): drives the command bias ramp."""
        self.progress = progress

    def state_dict(self) -> dict:
        """Curriculum progress and the env's own generator (resets, commands, randomisation; a uint8 tensor),
        so a resumed run draws the commands an uninterrupted one would. The physics state is not saved."""
        return {"progress": self.progress, "generator": self.gen.get_state()}

    def load_state_dict(self, state: dict) -> None:
        """Restore what `state_dict` saved (curriculum progress, the env's generator)."""
        self.progress = float(state.get("progress", 0.0))
        if "generator" in state:  # checkpoints written before the generator was saved keep their seed's stream
            self.gen.set_state(state["generator"].cpu().to(torch.uint8))


def _names(model: mujoco.MjModel, objtype) -> set[str]:
    count = {mujoco.mjtObj.mjOBJ_BODY: model.nbody}[objtype]
    return {mujoco.mj_id2name(model, objtype, i) for i in range(count)}


def sole_offsets(model: mujoco.MjModel, foot_ids: list[int]) -> torch.Tensor:
    """(2, 3) sole centre of each foot in its body frame: the mean of the foot's collision geoms in x, y and
    their lowest point in z. The end point of the virtual legs; it moves with the ankle joints."""
    out = []
    for body in foot_ids:
        geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body
                 and (model.geom_contype[g] or model.geom_conaffinity[g] or _in_pair(model, g))]
        if not geoms:
            raise ValueError(f"foot body {model.body(body).name!r} has no collision geoms to place its sole")
        pos = model.geom_pos[geoms]
        size = model.geom_size[geoms]
        kind = model.geom_type[geoms]
        half_height = torch.where(torch.tensor(kind == mujoco.mjtGeom.mjGEOM_BOX), torch.tensor(size[:, 2]),
                                  torch.tensor(size[:, 0]))  # box: z half-size; sphere/capsule/cylinder: radius
        bottom = float((torch.tensor(pos[:, 2]) - half_height).min())
        out.append([float(pos[:, 0].mean()), float(pos[:, 1].mean()), bottom])
    return torch.tensor(out, dtype=torch.float32)


def _in_pair(model: mujoco.MjModel, geom: int) -> bool:
    return bool(model.npair) and bool(((model.pair_geom1 == geom) | (model.pair_geom2 == geom)).any())


def _make_backend(cfg: EnvConfig, model: mujoco.MjModel):
    if cfg.backend == "cpu":
        from gaitspan.sim.cpu import CpuBackend

        return CpuBackend(model, cfg.num_envs, cfg.nthread)
    if cfg.backend == "warp":
        from gaitspan.sim.warp import WarpBackend

        return WarpBackend(model, cfg.num_envs, device=cfg.device)
    raise ValueError(f"unknown backend {cfg.backend!r}: choose cpu or warp")

