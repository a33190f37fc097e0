"""The compensatory force field of a batch of simulated worlds, every control step, on the device.

Per call (``compute(step)``), all as device launches (graph-capturable, no host loop over worlds):

1. object state from the simulator (free-joint qpos/qvel; angular velocity turned to the world
   frame) and the target = the clip reference at step + 1;
2. corrective wrench (PD, object frame, clipped per component; `fold_warp.kernels.wrench`);
3. contact map: anchors to the world, distance to the nearest hand geom, mask, optional dilation
   (`fold_warp.kernels.contact_map`);
4. QP inputs in FP64; anchors in the object frame at the reference articulation (the paper's
   cached anchor geometry) or the current one;
5. allocation: the Warp solver (one block per world; warm-started from each world's previous
   certified dual point when ``warm_start``; `reset_worlds` makes reset worlds start cold), or
   ProxSuite on the host;
6. resultants: achieved wrench and 7-d generalized force.

The field's forces are a policy input only; nothing here is applied to the simulated object.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import warp as wp

from fold_warp.errors import SimulationError
from fold_warp.field.allocation import ProxSuiteAllocator, WarpAllocator
from fold_warp.field.anchors import hand_geometry, neighbours
from fold_warp.kernels import contact_map as cm
from fold_warp.kernels import qp_assembly
from fold_warp.kernels import wrench as wk
from fold_warp.kernels.types import vec6, vec7


@dataclass(frozen=True)
class FieldConfig:
    kp: float = 200.0
    kd: float = 20.0
    kr: float = 20.0
    kw: float = 2.0
    force_scale: float = 25.0  # N
    torque_scale: float = 3.0  # N m
    limit: float = 5.0  # per component, in command-scale units
    mu: float = 0.5
    fmax: float = 100.0  # N
    lam: float = 1e-4
    contact_threshold: float = 0.02  # m from a hand geom
    dilation_radius: float = 0.0  # m; 0 = no dilation
    anchor_articulation: str = "reference"  # or "current"
    solver: str = "warp"  # or "proxsuite"
    max_iter: int = 30  # interior-point iterations at most (warp)
    warm_start: bool = True  # start each world from its last certified dual point (warp), last solution (proxsuite)
    warm_steps: int = 8  # warp "tiled": Newton steps of a warm attempt before the cold path (0: always cold)
    solver_method: str = "tiled"  # warp: "tiled" (one block per world) or "ipm" (one thread per world, the old kernel)
    block_dim: int = 32  # warp "tiled": lanes per world on CUDA (the CPU backend runs 1)

    def to_dict(self) -> dict:
        return asdict(self)


class ForceField:
    """Field pipeline bound to one scene, one BatchSim and one clip's object reference."""

    STAGES = ("wrench", "contact_map", "qp_inputs", "solve", "resultants")

    def __init__(self, scene, sim, clip, config: FieldConfig = FieldConfig()):
        if config.anchor_articulation not in ("reference", "current"):
            raise SimulationError(f"anchor_articulation {config.anchor_articulation!r}: 'reference' or 'current'")
        if config.solver not in ("warp", "proxsuite"):
            raise SimulationError(f"field solver {config.solver!r}: expected 'warp' or 'proxsuite'")
        self.scene, self.sim, self.config = scene, sim, config
        dev = sim.device
        self.device = dev
        B, N = sim.nworld, len(scene.anchors)
        self.nworld, self.nanchor = B, N
        A = scene.anchors
        self.anchor_pos = wp.array(A.pos.astype(np.float32), dtype=wp.vec3, device=dev)
        self.anchor_nrm = wp.array(A.normal.astype(np.float32), dtype=wp.vec3, device=dev)
        self.anchor_part = wp.array(A.part.astype(np.int32), dtype=int, device=dev)
        hg = hand_geometry(scene)
        self.hand = {"geom": wp.array(hg["geom"], dtype=int, device=dev), "type": wp.array(hg["type"], dtype=int, device=dev),
                     "size": wp.array(hg["size"], dtype=wp.vec3, device=dev),
                     "nplane": wp.array(hg["nplane"], dtype=int, device=dev),
                     "planes": wp.array(hg["planes"], dtype=wp.vec4, device=dev)}
        self.neighbours = None
        if config.dilation_radius > 0:
            self.neighbours = wp.array(neighbours(A, config.dilation_radius), dtype=int, device=dev)
        self.ref = {"pos": wp.array(clip.object_pos.astype(np.float32), dtype=wp.vec3, device=dev),
                    "quat": wp.array(clip.object_quat.astype(np.float32), dtype=wp.vec4, device=dev),
                    "linvel": wp.array(clip.object_lin_vel.astype(np.float32), dtype=wp.vec3, device=dev),
                    "angvel": wp.array(clip.object_ang_vel.astype(np.float32), dtype=wp.vec3, device=dev),
                    "alpha": wp.array(clip.articulation.astype(np.float32), dtype=float, device=dev)}
        self.n_steps = clip.n_steps
        z = lambda dtype, shape=(B,): wp.zeros(shape, dtype=dtype, device=dev)  # noqa: E731
        self.state = {k: z(wp.vec3) for k in ("pos", "linvel", "angvel", "tpos", "tlinvel", "tangvel")}
        self.state.update(quat=z(wp.vec4), tquat=z(wp.vec4), talpha=z(float))
        self.step_index = z(int)
        self.wrench_raw, self.wrench_cmd = z(vec6), z(vec6)
        self.world_pos, self.obj_pos, self.obj_nrm = (z(wp.vec3, (B, N)) for _ in range(3))
        self.dist = z(float, (B, N))
        self.mask_raw, self.mask = z(wp.int32, (B, N)), z(wp.int32, (B, N))
        self.forces = z(wp.vec3, (B, N))
        self.achieved, self.generalized = z(vec6), z(vec7)
        self.qp_pos = z(wp.vec3, (B, N))
        self.warp_solver = WarpAllocator(B, N, dev, config.mu, config.fmax, config.lam, config.max_iter,
                                         method=config.solver_method, block_dim=config.block_dim,
                                         warm_steps=config.warm_steps)
        self.prox_solver = ProxSuiteAllocator(config.mu, config.fmax, config.lam) if config.solver == "proxsuite" else None
        self.timings = {k: 0.0 for k in self.STAGES}
        self.calls = 0

    def _set_step(self, step) -> None:
        s = np.broadcast_to(np.asarray(step, dtype=np.int32), (self.nworld,))
        if s.min() < 0 or s.max() >= self.n_steps:
            raise SimulationError(f"force field: step indices must lie in [0, {self.n_steps}) (the clip's length)")
        self.step_index.assign(wp.array(np.ascontiguousarray(s), dtype=int, device=self.device))

    def compute(self, step=None, timed: bool = False) -> None:
        """Update the field for every world; `step`: int or (nworld,) clip indices (None: keep).
        A fixed launch sequence on the field's device, no host synchronisation unless `timed` (or the
        proxsuite solver)."""
        with wp.ScopedDevice(self.device):
            self._compute(step, timed)

    def reset_worlds(self, mask=None) -> None:
        """Worlds in `mask` ((nworld,) bool: torch, NumPy or Warp; None = all) start their next solve
        cold (call it when worlds reset). Not required for correctness: a stale warm start only costs
        time (the solver falls back to its cold path when the warm start does not certify)."""
        with wp.ScopedDevice(self.device):
            self.warp_solver.reset_worlds(mask)
            if self.prox_solver is not None:
                if mask is None:
                    self.prox_solver._prev.clear()
                else:
                    m = mask.detach().cpu().numpy() if hasattr(mask, "detach") else \
                        (mask.numpy() if isinstance(mask, wp.array) else np.asarray(mask))
                    for b in np.flatnonzero(m.reshape(-1)):
                        self.prox_solver._prev.pop(int(b), None)

    def warm_state(self) -> dict:
        """Host copy of the warp solver's warm-start state (for exact resumes)."""
        w = self.warp_solver.work
        return {k: w[k].numpy().copy() for k in ("NU", "WOK") if k in w}

    def load_warm_state(self, s: dict) -> None:
        w = self.warp_solver.work
        with wp.ScopedDevice(self.device):
            for k, v in s.items():
                if k in w:
                    w[k].assign(wp.array(np.asarray(v), dtype=w[k].dtype, device=self.device))

    def _compute(self, step, timed: bool) -> None:
        if step is not None:
            self._set_step(step)
        c, d, sc = self.config, self.sim.d, self.scene
        ws = self.warp_solver

        def mark(stage, t0):
            if timed:
                wp.synchronize_device(self.device)
                t1 = time.perf_counter()
                self.timings[stage] += t1 - t0
                return t1
            return t0

        t = time.perf_counter()
        wk.object_state(d.qpos, d.qvel, sc.obj_root_qpos, sc.obj_root_dof, sc.obj_hinge_qpos, self.step_index,
                        self.ref, self.state)
        st = self.state
        wk.corrective_wrench(st["pos"], st["quat"], st["linvel"], st["angvel"], st["tpos"], st["tquat"],
                             st["tlinvel"], st["tangvel"], self.wrench_raw, self.wrench_cmd, kp=c.kp, kd=c.kd,
                             kr=c.kr, kw=c.kw, force_scale=c.force_scale, torque_scale=c.torque_scale, limit=c.limit)
        t = mark("wrench", t)
        cm.contact_map(self.anchor_pos, self.anchor_nrm, self.anchor_part, sc.obj_bodies["top"],
                       sc.obj_bodies["bottom"], d.xpos, d.xmat, self.hand, d.geom_xpos, d.geom_xmat,
                       c.contact_threshold, self.world_pos, self.obj_pos, self.obj_nrm, self.dist, self.mask_raw)
        if self.neighbours is not None:
            cm.dilate(self.mask_raw, self.neighbours, self.mask)
        else:
            wp.copy(self.mask, self.mask_raw)
        t = mark("contact_map", t)
        qp_assembly.qp_inputs(self.obj_pos, self.obj_nrm, self.mask, self.wrench_cmd, self.anchor_pos,
                              self.anchor_nrm, self.anchor_part, st["talpha"], c.anchor_articulation == "reference",
                              ws.pos, ws.nrm, ws.mask, ws.wrench)
        t = mark("qp_inputs", t)
        if c.solver == "warp":
            ws.solve_arrays(warm=c.warm_start)
        else:
            f, info = self.prox_solver(ws.pos.numpy(), ws.nrm.numpy(), ws.mask.numpy().astype(bool),
                                       ws.wrench.numpy(), warm=c.warm_start)
            ws.forces.assign(wp.array(f, dtype=wp.vec3d, device=self.device))
            ws.status.assign(wp.array(info.status.astype(np.int32), dtype=wp.int32, device=self.device))
        qp_assembly.to_float32(ws.forces, self.forces)
        t = mark("solve", t)
        qp_assembly.to_float32(ws.pos, self.qp_pos)
        wk.resultants(self.forces, self.qp_pos, self.anchor_part, self.achieved, self.generalized)
        mark("resultants", t)
        self.calls += 1

    def capture(self):
        """On CUDA: record one compute() (current step indices, warp solver) as a CUDA graph;
        ``wp.capture_launch(graph)`` then replays the whole pipeline. None on CPU."""
        if not str(self.device).startswith("cuda") or self.config.solver != "warp":
            return None
        with wp.ScopedDevice(self.device):
            self.compute()  # load every module before capturing
            with wp.ScopedCapture(device=self.device) as cap:
                self.compute()
        return cap.graph

    def outputs(self) -> dict:
        """Host copies: anchor positions/normals (object frame, as the QP saw them), part ids, forces,
        mask, commanded and achieved wrench, generalized force, solver status."""
        ws = self.warp_solver
        return {"anchor_pos": ws.pos.numpy(), "anchor_normal": ws.nrm.numpy(),
                "part": np.asarray(self.scene.anchors.part), "forces": self.forces.numpy(),
                "mask": self.mask.numpy().astype(bool), "distance": self.dist.numpy(),
                "wrench_cmd": self.wrench_cmd.numpy(), "wrench_raw": self.wrench_raw.numpy(),
                "wrench_achieved": self.achieved.numpy(), "generalized_force": self.generalized.numpy(),
                "status": ws.status.numpy().copy()}

    def solver_info(self):
        """The last warp solve's per-world AllocationInfo (status, iterations, Newton steps, gap)."""
        return self.warp_solver.read_info()

    def stage_ms(self) -> dict:
        n = max(self.calls, 1)
        out = {k: 1000.0 * v / n for k, v in self.timings.items()}
        out["total"] = sum(out.values())
        return out

    def reset_timings(self) -> None:
        self.timings = {k: 0.0 for k in self.STAGES}
        self.calls = 0
