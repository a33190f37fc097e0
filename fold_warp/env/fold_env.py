"""FoldEnv: `nworld` MuJoCo-Warp worlds tracking one clip, with rewards, VOC and the force field.

All state lives on the device (torch tensors over the simulator's Warp arrays); Python never loops
over worlds. One control step, ``step(actions)``, is this sequence of stages (a module each):

  actions       actions.py: [-1, 1] per hand -> actuator targets (residual wrist, absolute or
                residual fingers)
  assistance    assistance.py: the VOC's generalized forces on the dynamic object (modes residual,
                baseline)
  physics       the control step's physics steps (2 at 60 Hz, 6 at 20 Hz); mode imitator: the object
                prescribed to the reference before each; then the positions of the state reached
  contacts      kernels/rewards.contact_stats: per hand link and part, force-weighted contact points
                and normals, pair forces, penetration
  rewards       reward_terms.py: every term, weighted by the preset (sim/rewards.py)
  observations  observations.py: the state before any reset (what a time-out bootstraps from)
  terminations  terminations.py: clip end, tracking failure, NaN or overflow
  resets        resets.py: finished worlds back to a start frame, on the device, masked: every
                world's start state is computed and the finished ones take it (no host
                synchronisation, so the step can be captured); the positions are then recomputed
                for every world (what the next action and the field see is the current state)
  field         the force field and its latent for the states the next action sees (after the
                resets, so a reset world sees its own)
  observations  again (after the resets' kinematics, or with the latent)

On CUDA with `EnvConfig.cuda_graph` the whole step (torch and Warp work, one stream) is captured once as
a CUDA graph and replayed (``env/step_graph.py``); its first step runs eagerly (the warm-up). The CPU
runs the same sequence eagerly.

The clip's reference and the model's index tables are built once (tables.py); FoldEnv is an
EnvTables, so they read as ``env.r_qpos``, ``env.finger_act`` ...
"""

from __future__ import annotations

import time

from fold_warp.env import state as S
from fold_warp.env.actions import clamp_actions, reference_actions, write_targets
from fold_warp.env.assistance import draw_gains, prescribe_object, voc_force
from fold_warp.env.config import EnvConfig
from fold_warp.env.draws import WorldDraws
from fold_warp.env.observations import observations, reference_object_state
from fold_warp.env.resets import reset_state, start_frames
from fold_warp.env.reward_terms import reward_terms
from fold_warp.env.tables import EnvTables, build_tables
from fold_warp.env.terminations import Terminations
from fold_warp.errors import SimulationError
from fold_warp.kernels.rewards import contact_stats, reward_terms as fused_reward_terms
from fold_warp.sim import rewards as R


class _Sections:
    """Profiling of one step: close a section by name; its seconds (synchronised) accumulate in
    `env.profile` (no-op unless that is a dict), with NVTX ranges where `env.nvtx`. Where
    `env.section_hook` is set (``step_graph.SectionGraphs``: a capture per section), it is called with
    the name instead."""

    def __init__(self, env):
        self.env = env
        self.t0 = time.perf_counter() if env.profile is not None else 0.0

    def __call__(self, name: str) -> None:
        env = self.env
        if env.section_hook is not None:
            env.section_hook(name)
            return
        if env.profile is None:
            return
        import warp as wp

        wp.synchronize_device(env.device)
        t1 = time.perf_counter()
        env.profile[name] = env.profile.get(name, 0.0) + (t1 - self.t0)
        if env.nvtx and env.tdev.type == "cuda":
            import torch

            torch.cuda.nvtx.range_pop()
            torch.cuda.nvtx.range_push(name)
        self.t0 = t1


_STREAMS = {}


def env_stream(tdev):
    """The non-blocking CUDA stream every FoldEnv on torch device `tdev` runs on (one per device: two
    envs on separate streams, the training env and its probe, would race where one hands over to the
    other)."""
    import torch

    if tdev.index not in _STREAMS:
        _STREAMS[tdev.index] = torch.cuda.Stream(device=tdev)
    return _STREAMS[tdev.index]


class FoldEnv(EnvTables):
    section_hook = None  # called with each section's name as the step closes it (step_graph.SectionGraphs)
    # the state, and the kinematics the observations read (after a MuJoCo step these describe the
    # state before the last integration; restoring them instead of recomputing keeps resumes exact)
    _SIM_FIELDS = ("qpos", "qvel", "ctrl", "act", "qacc_warmstart", "xfrc_applied", "qfrc_applied", "time",
                   "xpos", "xquat", "xmat", "xipos", "site_xpos", "site_xmat", "geom_xpos", "geom_xmat", "qfrc_bias")
    _EPISODE_FIELDS = ("t", "ep_start", "kp_gain", "kv_gain", "force_range", "ep_return", "assisted")

    def __init__(self, scene, clip, reference, nworld: int, device: str | None = None,
                 config: EnvConfig | None = None, voc=None):
        import torch
        import warp as wp

        from fold_warp.field.force_field import FieldConfig, ForceField
        from fold_warp.sim.batch import BatchSim, resolve_device, warp_stream
        from fold_warp.sim.scene import control_substeps
        from fold_warp.sim.voc import VOCCurriculum

        config = EnvConfig() if config is None else config
        config.validate()
        self.scene, self.clip, self.ref, self.config = scene, clip, reference, config
        self.device = resolve_device(device)
        self.tdev = torch.device("cuda", int(self.device.split(":")[1])) if self.device.startswith("cuda") else torch.device("cpu")
        self.stream = None
        if self.device.startswith("cuda"):
            # torch and Warp work on one non-blocking stream per device, shared by every env on it
            # (created by torch, wrapped for Warp): the simulator's launches and the torch reads/writes
            # around them are ordered without syncs, and the step can be captured (torch refuses to
            # capture on Warp's blocking streams). Work queued before on other streams finishes first.
            self.stream = env_stream(self.tdev)
            if torch.cuda.current_stream(self.tdev) != self.stream:
                wp.synchronize_device(self.device)
                torch.cuda.synchronize(self.tdev)
            wp.set_stream(warp_stream(self.stream), device=self.device)
            torch.cuda.set_stream(self.stream)
        self.nworld = W = int(nworld)
        self.imitator = config.mode == "imitator"
        self.latent_in_obs = config.mode == "residual" if config.latent_in_obs is None else bool(config.latent_in_obs)
        # physics steps per control step: the clip's control rate (60 Hz: 2) (imitator: one simulator step each)
        self.substeps = control_substeps(clip.rate_hz, float(scene.model.opt.timestep))
        super().__init__(**build_tables(scene, clip, reference, self.tdev, self.substeps, config.hands_away))
        self.sim = BatchSim(scene.model, W, self.device, substeps=1 if self.imitator else self.substeps,
                            nconmax=config.nconmax,
                            home_qpos=reference.qpos[0], home_ctrl=reference.ctrl[0])
        self.voc = voc if voc is not None else VOCCurriculum(clip.demo.T, enabled=config.mode == "residual"
                                                             or config.mode == "baseline", episode_steps=clip.n_steps)
        self.voc_kp0 = max(self.voc.config.kp, 1e-9)
        self.weights = R.REWARD_WEIGHTS["imitator" if self.imitator else config.rewards]
        # start frames and VOC gains: counter-based draws for this process's worlds of the global batch
        self.draws = WorldDraws(config.seed, W, self.tdev, offset=config.world_offset)
        # the curriculum's gain bounds (kp lo/hi, kv lo/hi, force range) as a device tensor the step
        # reads (a captured step would otherwise replay the bounds it was captured with)
        self.gain_bounds = torch.zeros(5, device=self.tdev)
        self._gain_bounds_host = None
        with wp.ScopedDevice(self.device):
            self.contact_tables = {k: wp.array(getattr(self, k), dtype=int) for k in ("geom_slot", "geom_side", "geom_part")}
            S_ = max(self.n_slots, 1)
            self.cstats = {"acc_pos": wp.zeros((W, S_, 2), dtype=wp.vec3), "acc_w": wp.zeros((W, S_, 2), dtype=float),
                           "pair_force": wp.zeros((W, 2, 2), dtype=float), "depth": wp.zeros((W, 2), dtype=float),
                           "acc_nrm": wp.zeros((W, S_, 2), dtype=wp.vec3)}
        self.wrench_support = None
        if "cws" in self.weights:  # CHORD's contact wrench supports
            from fold_warp.env.wrench_support import WrenchSupport

            self.wrench_support = WrenchSupport(scene, self.r_contacts, self.slot_side, W, self.device)
        # hands_away: the pose the hands are parked at and the qpos addresses it holds (wrists, fingers)
        self.hands_home = None if self.park_qpos is None else (self.park_qpos,
                                                                torch.cat([self.wrist_qpos, self.finger_qpos]))
        # per-world state
        self.t = torch.zeros(W, dtype=torch.int32, device=self.tdev)
        self.ep_start = torch.zeros(W, dtype=torch.int32, device=self.tdev)
        self.kp_gain = torch.zeros(W, device=self.tdev)
        self.kv_gain = torch.zeros(W, device=self.tdev)
        self.force_range = torch.zeros(W, device=self.tdev)
        self.ep_return = torch.zeros(W, device=self.tdev)
        self.assisted = torch.zeros(W, dtype=torch.bool, device=self.tdev)  # the episode ran with VOC help
        self.ep_terms = {}
        self.prev = None  # every world's hand state one control step ago (the motion term's history)
        self.latent = torch.zeros(W, config.latent_dim, device=self.tdev)
        self.latent_fn = None  # the frozen field encoder, set by the trainer: latent_fn(env) -> (W, latent_dim)
        self.field = None
        if config.field and not self.imitator:
            self.field = ForceField(scene, self.sim, clip, FieldConfig(**config.field_config))
            self.field.step_index = wp.from_torch(self.t)
        self.views = {k: self.sim.torch_view(k) for k in ("qpos", "qvel", "ctrl", "qfrc_applied")}
        self._reset_views = {k: wp.to_torch(v) for k, v in self.sim.reset_state.items()}
        self.terminations = Terminations(config, self.imitator)
        self.steps = 0
        self.profile = None  # a dict: per-stage seconds are accumulated there (synchronising)
        self.nvtx = False
        self.graph = None
        if config.cuda_graph and self.tdev.type == "cuda":
            from fold_warp.env.step_graph import StepGraph

            self.graph = StepGraph(self)
        self.reset()

    # ------------------------------------------------------------------ state
    def object_state(self) -> S.ObjectState:
        """The object's pose and velocity in every world (views of the simulator's state)."""
        return S.object_state(self.views["qpos"], self.views["qvel"], self.obj_q, self.obj_v, self.hinge_q, self.hinge_v)

    def hand_state(self) -> S.HandState:
        """Keypoints, fingertips and palm poses of both hands in every world."""
        return S.hand_state(self.sim.torch_view("site_xpos"), self.sim.torch_view("xpos"), self.sim.torch_view("xquat"),
                            self.kp_site, self.tip_site, self.palm_body)

    def anchor_world(self):
        """(W, N, 3) world positions of the surface anchors at the parts' current poses."""
        return S.anchor_world(self.sim.torch_view("xpos"), self.sim.torch_view("xquat"), self.anchor_body,
                              self.anchor_local)

    @property
    def obs_dim(self) -> int:
        return self.observations().shape[1]

    def observations(self):
        """(W, D): the native observation, the latent (`latent_in_obs`), the imitator's view of the
        native part (`EnvConfig.imitator_view`; ``env.observations``)."""
        q, v, hands = self.views["qpos"], self.views["qvel"], self.hand_state()
        views = ()
        if self.config.imitator_view:  # the same hands (computed once), the object on its reference
            views = ((reference_object_state(self, self.t, self.ep_start),
                      self.r_anchors[self.t.long().clamp(max=self.T - 1)]),)
        return observations(self, self.t, q, v, self.object_state(), hands, self.anchor_world(),
                            self.latent if self.latent_in_obs else None, views)

    @property
    def step_mode(self) -> str:
        """How the control step runs: ``eager`` (CPU, or ``EnvConfig.cuda_graph`` off), else the
        CUDA graph's `StepGraph.status` (``captured (N replays)``, ``eager: <the capture's error>``)."""
        return "eager" if self.graph is None else self.graph.status()

    # ------------------------------------------------------------------ step
    def step(self, actions):
        """One control step: (obs, reward, done, info). Every launch runs on the environment's device."""
        import warp as wp

        with wp.ScopedDevice(self.device):
            a = clamp_actions(actions, self.nworld, self.action_dim, self.tdev)
            self._sync_gain_bounds()
            out = self._step(a) if self.graph is None or self.profile is not None else self.graph(a)
            self.steps += 1
            return out

    def _step(self, a):
        """The control step's stages on clipped actions `a` (W, action_dim): no host synchronisation
        (unless profiled), every piece of state updated in place (what a captured step requires)."""
        import torch

        mark = _Sections(self)
        t_next = torch.clamp(self.t.long() + 1, max=self.T - 1)
        self._actions(a, t_next)
        mark("actions")
        if not self.imitator:
            self.views["qfrc_applied"][:, self.voc_dofs] = voc_force(
                self, self.object_state(), t_next, self.kp_gain, self.kv_gain, self.force_range, self.voc_kp0,
                float(-self.scene.model.opt.gravity[2]), self.voc.config.controller, self.voc.config.kv)
            mark("assistance")
        self._physics(t_next)
        # positions of the state reached (after MuJoCo's step they describe the state before its last
        # integration): the rewards, the observations and the terminations read this step's outcome
        self.sim.kinematics()
        mark("physics")
        self.t += 1
        contact_stats(self.sim.m, self.sim.d, self.contact_tables, self.scene.obj_bodies["top"],
                      self.scene.obj_bodies["bottom"], self.cstats)
        mark("contacts")
        terms, info = self._reward_terms(a)
        reward = R.total_reward(terms, self.weights)
        mark("rewards")
        obs = self.observations()
        mark("observations")
        self._record_episode(reward, terms, info, obs)
        done, info = self.terminations(self.t, self.T, info, self._torch(self.sim.bad), self._torch(self.sim.overflow_count),
                                       info["episode_length"], self.ep_terms["task"])
        mark("terminations")
        if self.config.auto_reset:
            self._reset(done)
        mark("resets")
        if self.field is not None:
            self.field.compute(timed=self.profile is not None)
            mark("field")
            if self.latent_fn is not None:
                self.latent.copy_(self.latent_fn(self))
                mark("encoder")
        if self.config.auto_reset or self.latent_in_obs:
            obs = self.observations()
            mark("observations")
        return obs, reward, done, info

    @staticmethod
    def _torch(arr):
        import warp as wp

        return wp.to_torch(arr)

    def _actions(self, a, t_next) -> None:
        residual = self.config.finger_action == "residual"
        write_targets(self.views["ctrl"], a, self.r_wrist_q[t_next], self, self.config.wrist_scale,
                      self.config.hands_away, self.r_ctrl[t_next] if residual else None, self.config.finger_scale)

    def _physics(self, t_next) -> None:
        if not self.imitator:
            self.sim.step()
            return
        t_cur = self.t.long()
        q, v = self.views["qpos"], self.views["qvel"]
        for k in range(self.substeps):
            prescribe_object(q, v, self, t_cur, t_next, (k + 1) / self.substeps)
            self.sim.step()
        prescribe_object(q, v, self, t_cur, t_next, 1.0)

    def _reward_terms(self, a):
        import torch

        hands = self.hand_state()
        if self.config.joint_ref_on == "achieved":  # the paper: robot joint positions vs the retargeted reference
            fingers = self.views["qpos"][:, self.finger_act_qpos]
        else:
            ctrl = self.views["ctrl"]
            fingers = torch.cat([ctrl[:, fa] for fa in self.finger_act], 1)
        n = self.n_slots
        contacts = {"acc_pos": self._torch(self.cstats["acc_pos"])[:, :n], "acc_w": self._torch(self.cstats["acc_w"])[:, :n],
                    "pair_force": self._torch(self.cstats["pair_force"]), "depth": self._torch(self.cstats["depth"])}
        supports = None
        if self.wrench_support is not None:
            tt = self.t.long().clamp(max=self.T - 1)
            acc_nrm = self._torch(self.cstats["acc_nrm"])[:, :n]
            supports = (self.wrench_support.demo_at(tt),
                        self.wrench_support.robot_from(contacts["acc_pos"], contacts["acc_w"], acc_nrm))
        if self.config.fused_rewards and supports is None:
            terms, info = fused_reward_terms(self, self.t, self.object_state(), hands, fingers, contacts, a, self.prev,
                                             self.config.imitation_points)
        else:
            terms, info = reward_terms(self, self.t, self.object_state(), hands, fingers, contacts, a, self.prev,
                                       self.config.imitation_points, supports)
        for k, v in (("tips", hands.tips), ("wpos", hands.wpos), ("wquat", hands.wquat)):
            self.prev[k].copy_(v)
        return terms, info

    def _record_episode(self, reward, terms, info, obs) -> None:
        import torch

        self.ep_return += reward
        for k, v in terms.items():
            if k not in self.ep_terms:  # the first step creates them (a captured step is never the first)
                self.ep_terms[k] = torch.zeros_like(v)
            self.ep_terms[k] += v
        info["terms"] = terms
        info["episode_length"] = (self.t - self.ep_start).clone()
        info["episode_return"] = self.ep_return.clone()
        info["episode_terms"] = {k: v.clone() for k, v in self.ep_terms.items()}
        info["episode_assisted"] = self.assisted.clone()
        info["episode_end"] = self.t.clone()  # the clip step each episode reached (random starts: not its length)
        info["final_obs"] = obs  # before any reset: what a time-out bootstraps from (last step's latent)

    def refresh_latent(self):
        """Compute the field and the latent for the current state (no step) and return the
        observations: the first step of a rollout then sees the real latent, not zeros."""
        import warp as wp

        with wp.ScopedDevice(self.device):
            if self.field is not None:
                self.field.compute()
                if self.latent_fn is not None:
                    self.latent.copy_(self.latent_fn(self))
            return self.observations()

    # ------------------------------------------------------------------ resets and VOC gains
    def _sync_gain_bounds(self) -> None:
        """Copy the curriculum's current gain bounds into `gain_bounds` when they changed (host side,
        before the step: a decay, dial-back or zero reaches the next reset, captured or not)."""
        import torch

        g = self.voc.gains
        vals = (float(g["kp"][0]), float(g["kp"][1]), float(g["kv"][0]), float(g["kv"][1]), float(g["force_range"]))
        if vals != self._gain_bounds_host:
            self.gain_bounds.copy_(torch.tensor(vals, dtype=self.gain_bounds.dtype))
            self._gain_bounds_host = vals

    def _sample_gains(self, mask) -> None:
        """Redraw the VOC gains of the worlds in `mask` (W,) bool between the current bounds."""
        import torch

        b = self.gain_bounds
        kp, kv, fr = draw_gains({"kp": (b[0], b[1]), "kv": (b[2], b[3]), "force_range": b[4]},
                                self.draws.uniform(stream=1))
        self.kp_gain.copy_(torch.where(mask, kp, self.kp_gain))
        self.kv_gain.copy_(torch.where(mask, kv, self.kv_gain))
        self.force_range.copy_(torch.where(mask, fr, self.force_range))
        self.assisted |= mask & ((kp > 0) | (kv > 0))

    def apply_voc_gains(self) -> None:
        """Redraw every world's VOC gains within the curriculum's current bounds (after a decay,
        dial-back or zero): running episodes follow the schedule at once, and zero is zero for all."""
        import torch
        import warp as wp

        with wp.ScopedDevice(self.device):
            self._sync_gain_bounds()
            self._sample_gains(torch.ones(self.nworld, dtype=torch.bool, device=self.tdev))

    def reset(self, mask=None):
        """Reset the selected worlds (torch bool (W,), None = all) to their start frame, on device."""
        import warp as wp

        with wp.ScopedDevice(self.device):
            self._sync_gain_bounds()
            self._reset(mask)

    def _reset(self, mask):
        """Masked reset, no host synchronisation: the start state is computed for every world and the
        worlds in `mask` (W,) bool take it; positions are recomputed for every world after it."""
        import torch
        import warp as wp

        if mask is None:
            mask = torch.ones(self.nworld, dtype=torch.bool, device=self.tdev)
        mask = mask.to(torch.bool)
        t0 = torch.where(mask, start_frames(self.config, self.T, self.draws), self.t)
        self.t.copy_(t0)
        self.ep_start.copy_(torch.where(mask, t0, self.ep_start))
        home = (None, None) if self.hands_home is None else self.hands_home
        for k, v in zip(("qpos", "qvel", "ctrl"), reset_state(self, t0, self.scene.model.nv, *home)):
            rv = self._reset_views[k]
            rv.copy_(torch.where(mask[:, None], v, rv))
        self._reset_mask = mask  # alive while the restore's launch may still read it
        self.sim.restore(wp.from_torch(mask))
        self.sim.kinematics()
        if self.field is not None:  # a new episode's first solve starts cold, not from another episode's dual
            self.field.reset_worlds(mask)
        self.assisted &= ~mask
        self._sample_gains(mask)
        self.ep_return.masked_fill_(mask, 0.0)
        for v in self.ep_terms.values():
            v.masked_fill_(mask, 0.0)
        # the motion term's history: the reset worlds start from their new state, the others keep theirs
        h = self.hand_state()
        cur = {"tips": h.tips, "wpos": h.wpos, "wquat": h.wquat}
        if self.prev is None:
            self.prev = {k: v.clone() for k, v in cur.items()}
        else:
            for k, v in cur.items():
                m = mask.view((-1,) + (1,) * (v.ndim - 1))
                self.prev[k].copy_(torch.where(m, v, self.prev[k]))

    def reference_action(self):
        """Actions that command exactly the reference at t+1 (zero wrist offset, reference fingers)."""
        import torch

        tn = torch.clamp(self.t.long() + 1, max=self.T - 1)
        return reference_actions(self.r_ctrl[tn], self, self.config.finger_action == "residual")

    # ------------------------------------------------------------------ exact resume
    def state_dict(self) -> dict:
        """Everything a resumed run needs to continue bit-for-bit (CPU): simulator state, reset
        states, per-world episode state, VOC gains and curriculum, random generator."""
        out = {k: self._torch(getattr(self.sim.d, k)).clone().cpu() for k in self._SIM_FIELDS}
        out.update({f"reset_{k}": v.clone().cpu() for k, v in self._reset_views.items()})
        for k in self._EPISODE_FIELDS:
            out[k] = getattr(self, k).clone().cpu()
        out["ep_terms"] = {k: v.clone().cpu() for k, v in self.ep_terms.items()}
        out["prev"] = None if self.prev is None else {k: v.clone().cpu() for k, v in self.prev.items()}
        out["draws"] = self.draws.state_dict()
        out["latent"] = self.latent.clone().cpu()
        if self.field is not None:
            out["field_world_pos"] = self._torch(self.field.world_pos).clone().cpu()
            out["field_warm"] = self.field.warm_state()  # numpy copies
        out["voc"] = self.voc.state_dict()
        return out

    @staticmethod
    def portable_state(state: dict) -> dict:
        """`state_dict`'s output without the worlds: the curriculum (VOC gains, schedule, episode
        statistics) and the draw counter, a few kB where the worlds take ~15 kB each (60 MB at 4096).
        `load_state_dict` restarts every world from it at fresh start frames: the run continues with
        its schedule and its policy, statistically but not bit for bit (``fold-warp pack``)."""
        if state.get("portable"):
            return dict(state)
        return {"portable": True, "nworld": int(state["t"].shape[0]), "draws": state["draws"], "voc": state["voc"]}

    def load_state_dict(self, s: dict) -> None:
        if self.graph is not None:  # ep_terms and prev are replaced below: capture again
            self.graph.invalidate()
        if s.get("portable"):  # the curriculum only (portable_state): every world starts a new episode
            if s["nworld"] != self.nworld:
                raise SimulationError(f"env state: a portable state of {s['nworld']} worlds, this env has "
                                      f"{self.nworld}")
            self.draws.load_state_dict(s["draws"])
            self.voc.load_state_dict(s["voc"])
            self.reset()  # gains drawn within the loaded curriculum's bounds
            self.refresh_latent()
            return
        for k in self._SIM_FIELDS:
            self._torch(getattr(self.sim.d, k)).copy_(s[k].to(self.tdev))
        for k, v in self._reset_views.items():
            v.copy_(s[f"reset_{k}"].to(self.tdev))
        for k in self._EPISODE_FIELDS:
            getattr(self, k).copy_(s[k].to(self.tdev))
        self.ep_terms = {k: v.to(self.tdev) for k, v in s["ep_terms"].items()}
        self.prev = None if s["prev"] is None else {k: v.to(self.tdev) for k, v in s["prev"].items()}
        if "draws" not in s:
            raise SimulationError("env state: no 'draws' counter (written before the counter-based draws "
                                        "replaced the env's torch generator): this run cannot be resumed exactly")
        self.draws.load_state_dict(s["draws"])
        self.voc.load_state_dict(s["voc"])
        self.latent.copy_(s["latent"].to(self.tdev))
        if self.field is not None and "field_world_pos" in s:
            self._torch(self.field.world_pos).copy_(s["field_world_pos"].to(self.tdev))
        if self.field is not None and "field_warm" in s:  # the solver's warm start: resumes stay exact
            self.field.load_warm_state(s["field_warm"])

    # ------------------------------------------------------------------ curriculum
    def end_epoch(self, epoch: int, finished_mask=None, info=None):
        """Feed finished episodes to the VOC curriculum and advance it; returns the event."""
        if info is not None and finished_mask is not None and finished_mask.any():
            n = info["episode_length"][finished_mask].float().clamp_min(1.0)
            terms = info["episode_terms"]
            self.voc.add_episodes(task=(terms["task"][finished_mask] / n).cpu().numpy(),
                                  contact=(terms["contact"][finished_mask] / n).cpu().numpy(),
                                  imitation=(terms["imitation"][finished_mask] / n).cpu().numpy(),
                                  joint_ref=(terms["joint_ref"][finished_mask] / n).cpu().numpy(),
                                  length=n.cpu().numpy())
        return self.voc.update(epoch)
