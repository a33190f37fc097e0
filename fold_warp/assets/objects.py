"""Built-in articulated objects, built from primitives in ARCTIC's convention.

Object frame (= the root body frame, also the canonical frame of both parts):
- the hinge axis is the object-frame z axis through the origin;
- the `bottom` part is the root, the `top` part is articulated and rotates by the axis-angle
  ``[0, 0, -1] * alpha`` (ARCTIC), i.e. ``R_z(-alpha)``; in MJCF the hinge axis is ``0 0 -1`` so
  the hinge's qpos *is* ARCTIC's articulation alpha;
- closed, the top part extends along +x from the hinge; opening (alpha > 0) swings it towards -y,
  so -y is the object's "up" (a resting object is placed with -y along world +z).

Each part is a union of boxes and cylinders. They are the collision geometry (MuJoCo primitives,
never a non-convex mesh), the source of the visual meshes (trimesh) and of the surface anchors,
which are sampled exactly on the primitives' faces (not on a tessellation), area-weighted, with a
seed, keeping only points on the outer surface of their part's union.

Part labels follow ARCTIC's ``parts.json``: 0 = top (articulated), 1 = bottom.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fold_warp.errors import AssetError
from fold_warp.geometry import quat_to_mat

PART_TOP = 0
PART_BOTTOM = 1
PART_NAMES = {PART_TOP: "top", PART_BOTTOM: "bottom"}

# quaternion turning a primitive's local z axis onto the object-frame y axis (cylinders standing "up")
_Z_TO_Y = (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0)


@dataclass(frozen=True)
class Primitive:
    """A box (size = half extents) or cylinder (size = radius, half height; axis = local z)."""

    kind: str
    size: tuple
    pos: tuple = (0.0, 0.0, 0.0)
    quat: tuple = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self):
        if self.kind not in ("box", "cylinder"):
            raise AssetError(f"primitive kind {self.kind!r}: expected 'box' or 'cylinder'")
        if len(self.size) != (3 if self.kind == "box" else 2) or min(self.size) <= 0:
            raise AssetError(f"{self.kind} size {self.size}: expected positive half-sizes")

    @property
    def rot(self) -> np.ndarray:
        return quat_to_mat(np.asarray(self.quat))

    @property
    def volume(self) -> float:
        if self.kind == "box":
            return 8.0 * float(np.prod(self.size))
        r, h = self.size
        return float(np.pi * r * r * 2 * h)

    def _faces(self):
        """Local faces as (area, sampler(n, rng) -> (points, outward normals))."""
        if self.kind == "box":
            hx = np.asarray(self.size, dtype=np.float64)
            faces = []
            for axis in range(3):
                u, v = [a for a in range(3) if a != axis]
                area = 4.0 * hx[u] * hx[v]
                for sign in (-1.0, 1.0):
                    def sample(n, rng, axis=axis, u=u, v=v, sign=sign):
                        p = np.zeros((n, 3))
                        p[:, axis] = sign * hx[axis]
                        p[:, u] = rng.uniform(-hx[u], hx[u], n)
                        p[:, v] = rng.uniform(-hx[v], hx[v], n)
                        nrm = np.zeros((n, 3))
                        nrm[:, axis] = sign
                        return p, nrm
                    faces.append((area, sample))
            return faces
        r, h = self.size

        def side(n, rng):
            th = rng.uniform(0, 2 * np.pi, n)
            nrm = np.stack([np.cos(th), np.sin(th), np.zeros(n)], axis=1)
            p = nrm * r
            p[:, 2] = rng.uniform(-h, h, n)
            return p, nrm

        faces = [(2 * np.pi * r * 2 * h, side)]
        for sign in (-1.0, 1.0):
            def cap(n, rng, sign=sign):
                rr = r * np.sqrt(rng.uniform(0, 1, n))
                th = rng.uniform(0, 2 * np.pi, n)
                p = np.stack([rr * np.cos(th), rr * np.sin(th), np.full(n, sign * h)], axis=1)
                nrm = np.zeros((n, 3))
                nrm[:, 2] = sign
                return p, nrm
            faces.append((np.pi * r * r, cap))
        return faces

    @property
    def area(self) -> float:
        return float(sum(a for a, _ in self._faces()))

    def sample_surface(self, n: int, rng: np.random.Generator):
        """n points on the surface, area-weighted, with outward unit normals (object frame)."""
        faces = self._faces()
        areas = np.array([a for a, _ in faces])
        counts = rng.multinomial(n, areas / areas.sum())
        pts, nrms = [], []
        for (_, sampler), k in zip(faces, counts):
            if k:
                p, q = sampler(int(k), rng)
                pts.append(p)
                nrms.append(q)
        p = np.concatenate(pts) if pts else np.zeros((0, 3))
        q = np.concatenate(nrms) if nrms else np.zeros((0, 3))
        return p @ self.rot.T + np.asarray(self.pos), q @ self.rot.T

    def sdf(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (negative inside) of object-frame points (..., 3)."""
        local = (np.asarray(points, dtype=np.float64) - np.asarray(self.pos)) @ self.rot
        if self.kind == "box":
            d = np.abs(local) - np.asarray(self.size)
            outside = np.linalg.norm(np.maximum(d, 0.0), axis=-1)
            return outside + np.minimum(d.max(axis=-1), 0.0)
        r, h = self.size
        d = np.stack([np.linalg.norm(local[..., :2], axis=-1) - r, np.abs(local[..., 2]) - h], -1)
        return np.linalg.norm(np.maximum(d, 0.0), axis=-1) + np.minimum(d.max(axis=-1), 0.0)

    def to_trimesh(self, sections: int = 48):
        import trimesh

        if self.kind == "box":
            mesh = trimesh.creation.box(extents=2 * np.asarray(self.size))
        else:
            r, h = self.size
            mesh = trimesh.creation.cylinder(radius=r, height=2 * h, sections=sections)
        tf = np.eye(4)
        tf[:3, :3] = self.rot
        tf[:3, 3] = self.pos
        mesh.apply_transform(tf)
        return mesh


@dataclass(frozen=True)
class Anchors:
    """Surface anchors of an object, in their part's frame (= the canonical object frame)."""

    pos: np.ndarray  # (N, 3) m
    normal: np.ndarray  # (N, 3) inward unit normals
    part: np.ndarray  # (N,) int32, PART_TOP or PART_BOTTOM

    def __len__(self) -> int:
        return len(self.pos)


def add_hinged_pair(parent, prefix: str, alpha_range, damping: float, fill_bottom, fill_top,
                    armature: float = 1e-4):
    """The bodies of a two-part articulated object under an MjSpec body or frame: `<prefix>bottom` on a
    free joint `<prefix>root`, and `<prefix>top` on the hinge `<prefix>hinge` (the object-frame axis
    [0, 0, -1] through the origin, qpos = alpha, ARCTIC's convention, limited to `alpha_range`);
    `fill_bottom(body)` / `fill_top(body)` add each part's geoms and inertia."""
    import mujoco

    root = parent.add_body()
    root.name = f"{prefix}bottom"
    root.add_freejoint().name = f"{prefix}root"
    fill_bottom(root)
    top = root.add_body()
    top.name = f"{prefix}top"
    hinge = top.add_joint()
    hinge.name = f"{prefix}hinge"
    hinge.type = mujoco.mjtJoint.mjJNT_HINGE
    hinge.axis = [0.0, 0.0, -1.0]
    hinge.range = list(alpha_range)
    hinge.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    hinge.damping = [float(damping), 0.0, 0.0]
    hinge.armature = float(armature)
    fill_top(top)


@dataclass(frozen=True)
class ArticulatedObject:
    """A two-part hinged object: `bottom` (root) and `top` (rotates by R_z(-alpha))."""

    name: str
    bottom: tuple
    top: tuple
    mass_bottom: float
    mass_top: float
    alpha_range: tuple  # rad
    friction: float = 0.8
    rgba_bottom: tuple = (0.55, 0.45, 0.35, 1.0)
    rgba_top: tuple = (0.75, 0.62, 0.45, 1.0)
    extra: dict = field(default_factory=dict)

    def primitives(self, part: int) -> tuple:
        if part == PART_TOP:
            return self.top
        if part == PART_BOTTOM:
            return self.bottom
        raise AssetError(f"object {self.name}: part {part!r}; expected {PART_TOP} (top) or {PART_BOTTOM} (bottom)")

    def part_sdf(self, points: np.ndarray, part: int) -> np.ndarray:
        """Signed distance of canonical-frame points to the union of a part's primitives."""
        return np.min(np.stack([p.sdf(points) for p in self.primitives(part)]), axis=0)

    def part_mesh(self, part: int):
        """Visual mesh of one part (canonical frame, metres): the primitives concatenated."""
        import trimesh

        return trimesh.util.concatenate([p.to_trimesh() for p in self.primitives(part)])

    def rest_height(self) -> float:
        """World z of the object origin when it rests closed on a surface at z = 0 (-y up)."""
        ymax = -np.inf
        for part in (PART_TOP, PART_BOTTOM):
            v = self.part_mesh(part).vertices
            ymax = max(ymax, float(v[:, 1].max()))
        return ymax

    def bounds(self) -> np.ndarray:
        """(2, 3) canonical-frame bounding box of the closed object."""
        v = np.concatenate([self.part_mesh(p).vertices for p in (PART_TOP, PART_BOTTOM)])
        return np.stack([v.min(axis=0), v.max(axis=0)])

    def sample_anchors(self, n: int = 256, seed: int = 0) -> Anchors:
        """`n` anchors on the outer surface of both parts, area-weighted, deterministic by seed."""
        if n < 1:
            raise AssetError(f"anchor count {n}: expected >= 1")
        rng = np.random.default_rng(seed)
        prims = [(part, i, p) for part in (PART_TOP, PART_BOTTOM) for i, p in enumerate(self.primitives(part))]
        areas = np.array([p.area for _, _, p in prims])
        pos, nrm, lab = [], [], []
        got = 0
        while got < n:  # rejection of points buried inside another primitive of the same part
            counts = rng.multinomial(2 * (n - got) + 16, areas / areas.sum())
            for (part, i, prim), k in zip(prims, counts):
                if not k:
                    continue
                p, q = prim.sample_surface(int(k), rng)
                others = [o for j, o in enumerate(self.primitives(part)) if j != i]
                if others:
                    keep = np.min(np.stack([o.sdf(p) for o in others]), axis=0) > 1e-6
                    p, q = p[keep], q[keep]
                pos.append(p)
                nrm.append(q)
                lab.append(np.full(len(p), part, dtype=np.int32))
                got += len(p)
        pos, nrm, lab = np.concatenate(pos), np.concatenate(nrm), np.concatenate(lab)
        order = rng.permutation(len(pos))[:n]
        return Anchors(pos=pos[order], normal=-nrm[order], part=lab[order])

    def add_to_body(self, parent, prefix: str = "", spec=None) -> None:
        """Add the object's bodies (free root + hinged top) under an MjSpec body or frame (`spec`, the
        MjSpec owning `parent`, is needed by objects with mesh assets only)."""
        import mujoco

        def add_geoms(body, prims, mass, rgba, part_name):
            density = mass / sum(p.volume for p in prims)
            for i, p in enumerate(prims):
                g = body.add_geom()
                g.name = f"{prefix}{part_name}_{i}"
                g.type = mujoco.mjtGeom.mjGEOM_BOX if p.kind == "box" else mujoco.mjtGeom.mjGEOM_CYLINDER
                g.size = list(p.size) + [0.0] * (3 - len(p.size))
                g.pos = list(p.pos)
                g.quat = list(p.quat)
                g.density = density
                g.rgba = list(rgba)
                g.friction = [self.friction, 0.005, 0.0001]
                g.condim = 3
                g.contype = 1
                g.conaffinity = 3

        add_hinged_pair(parent, prefix, self.alpha_range, 0.02,
                        lambda body: add_geoms(body, self.bottom, self.mass_bottom, self.rgba_bottom, "bottom"),
                        lambda body: add_geoms(body, self.top, self.mass_top, self.rgba_top, "top"))

    def build_spec(self):
        """A standalone MjSpec holding just this object (root body `bottom`)."""
        import mujoco

        spec = mujoco.MjSpec()
        spec.compiler.degree = False  # every angle here is in radians
        spec.modelname = self.name
        self.add_to_body(spec.worldbody)
        return spec


def _box(lo, hi) -> Primitive:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return Primitive("box", tuple((hi - lo) / 2), tuple((hi + lo) / 2))


def _ycyl(center, radius, half_height) -> Primitive:
    """Cylinder whose axis is the object-frame y axis (vertical when the object rests)."""
    return Primitive("cylinder", (radius, half_height), tuple(center), _Z_TO_Y)


def _zcyl(center, radius, half_height) -> Primitive:
    """Cylinder along the hinge axis (z)."""
    return Primitive("cylinder", (radius, half_height), tuple(center))


def box() -> ArticulatedObject:
    # ARCTIC's box: about 34 x 25 x 10 cm, lid hinged along a long edge.
    return ArticulatedObject(
        "box",
        bottom=(_box((0.0, 0.0, -0.17), (0.25, 0.09, 0.17)),),
        top=(_box((0.0, -0.01, -0.17), (0.25, 0.0, 0.17)), _box((0.235, -0.02, -0.04), (0.255, -0.01, 0.04))),
        mass_bottom=0.35, mass_top=0.12, alpha_range=(0.0, 1.9),
    )


def ketchup() -> ArticulatedObject:
    # squeeze bottle 6 cm wide, 19 cm tall, flip cap hinged at its rim
    return ArticulatedObject(
        "ketchup",
        bottom=(_ycyl((0.02, 0.09, 0.0), 0.03, 0.085), _ycyl((0.02, 0.0035, 0.0), 0.02, 0.0035)),
        top=(_ycyl((0.02, -0.009, 0.0), 0.02, 0.009),),
        mass_bottom=0.30, mass_top=0.02, alpha_range=(0.0, 2.4),
        rgba_bottom=(0.75, 0.1, 0.08, 1.0), rgba_top=(0.95, 0.95, 0.9, 1.0),
    )


def mixer() -> ArticulatedObject:
    # small tilt-head stand mixer: base plate + column (bottom), motor head (top)
    return ArticulatedObject(
        "mixer",
        bottom=(_box((-0.06, 0.16, -0.06), (0.17, 0.19, 0.06)), _box((-0.05, 0.0, -0.035), (0.0, 0.16, 0.035)),
                _ycyl((0.1, 0.125, 0.0), 0.05, 0.035)),
        top=(_box((-0.05, -0.07, -0.045), (0.16, 0.0, 0.045)), _ycyl((0.1, 0.02, 0.0), 0.008, 0.02)),
        mass_bottom=0.9, mass_top=0.5, alpha_range=(0.0, 1.0),
        rgba_bottom=(0.85, 0.85, 0.88, 1.0), rgba_top=(0.2, 0.45, 0.8, 1.0),
    )


def notebook() -> ArticulatedObject:
    # A4-sized spiral notebook: two covers of pages about the spine
    return ArticulatedObject(
        "notebook",
        bottom=(_box((0.0, 0.0, -0.15), (0.21, 0.007, 0.15)), _zcyl((0.0, 0.0, 0.0), 0.0075, 0.15)),
        top=(_box((0.0, -0.007, -0.15), (0.21, 0.0, 0.15)),),
        mass_bottom=0.16, mass_top=0.14, alpha_range=(0.0, 3.0),
        rgba_bottom=(0.15, 0.3, 0.6, 1.0), rgba_top=(0.2, 0.4, 0.75, 1.0),
    )


def waffleiron() -> ArticulatedObject:
    # round waffle iron: base with a handle, lid with a handle, hinged at the back rim
    return ArticulatedObject(
        "waffleiron",
        bottom=(_ycyl((0.115, 0.04, 0.0), 0.11, 0.04), _box((0.215, 0.03, -0.025), (0.28, 0.05, 0.025))),
        top=(_ycyl((0.115, -0.02, 0.0), 0.11, 0.02), _box((0.215, -0.03, -0.025), (0.28, -0.01, 0.025))),
        mass_bottom=0.7, mass_top=0.35, alpha_range=(0.0, 1.6),
        rgba_bottom=(0.15, 0.15, 0.15, 1.0), rgba_top=(0.3, 0.3, 0.32, 1.0),
    )


def laptop() -> ArticulatedObject:
    # toy laptop, 32 x 20 cm: base and screen hinged along the back edge
    return ArticulatedObject(
        "laptop",
        bottom=(_box((0.0, 0.0, -0.16), (0.20, 0.015, 0.16)),),
        top=(_box((0.0, -0.008, -0.16), (0.20, 0.0, 0.16)),),
        mass_bottom=0.40, mass_top=0.20, alpha_range=(0.0, 2.2),
        rgba_bottom=(0.6, 0.6, 0.62, 1.0), rgba_top=(0.25, 0.25, 0.28, 1.0),
    )


OBJECTS = {f.__name__: f for f in (box, ketchup, mixer, notebook, waffleiron, laptop)}


def get_object(name: str) -> ArticulatedObject:
    """The built-in object called `name` (see OBJECTS)."""
    try:
        return OBJECTS[name]()
    except KeyError:
        raise AssetError(f"unknown object {name!r}; built-in objects: {', '.join(sorted(OBJECTS))}") from None
