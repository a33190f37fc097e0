"""Articulated objects built from a demonstration's own object model (real meshes).

Two sources, both in ARCTIC's frame convention (the hinge is the object-frame z axis through the
origin; the ``top`` part rotates by the axis-angle ``[0, 0, -1] * alpha``; MJCF hinge axis ``0 0 -1``
so its qpos is alpha):

- a DexMachina object folder ``<obj>/``: ``<obj>.urdf`` (links ``bottom``/``top``, a revolute joint
  whose axis and origin must be ARCTIC's, inertial masses, limits), part meshes
  ``{top,bottom}_watertight_tiny.obj`` (metres, object frame) and ``decomp/`` (convex pieces of
  each part, listed by ``decomp/<obj>_decomp.urdf`` or named ``<part mesh stem>_part<k>.obj``);
- an ARCTIC template folder ``meta/object_vtemplates/<obj>/``: ``mesh.obj`` (mm) + ``parts.json``
  (per-vertex labels, 0 = top), read by `fold_warp.assets.templates.load_vtemplate`.

Units are judged on the object as a whole (both part meshes together: a part may be a few
millimetres across, a hand-held object may not). Collision uses convex pieces only (MuJoCo-Warp:
primitive or convex geometry): the given decomposition (each piece within the object's bounds;
degenerate slivers under `MIN_PIECE_SIZE` across or `MIN_PIECE_VOLUME` dropped with a warning naming
the file and listed in ``describe()``), else one computed per part and cached (`coacd` when it is
installed, else the part's convex hull, with a warning when the hull is much larger than the part).
Each body's mass, centre of mass and inertia come from the part's surface mesh (watertight) or its
convex pieces, scaled to the URDF's mass when it gives one (else a density). The visual surface mesh
is added as a non-colliding geom (group 2). Anchors are sampled on the part surface meshes,
area-weighted, deterministic by seed. Hinge limits cover the model's own limits and the articulation
range of the demonstration the object is built for (`alpha_data`), with a margin above.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fold_warp.assets.objects import PART_BOTTOM, PART_NAMES, PART_TOP, Anchors, ArticulatedObject, add_hinged_pair
from fold_warp.assets.templates import load_vtemplate
from fold_warp.errors import AssetError, DataError

ALPHA_MARGIN = 0.05  # rad above the data's largest articulation (and below its smallest when negative)
DEFAULT_DENSITY = 500.0  # kg/m^3 when the model gives no mass (ARCTIC's objects are hollow household items)
HULL_WARN_RATIO = 1.5  # convex hull volume / part volume above which a computed hull is reported as coarse
# a given convex piece smaller than this across, or with a hull smaller than this volume, is a sliver of
# the decomposition (DexMachina's laptop has a 6-vertex one 0.5 mm across): dropped, with a warning
MIN_PIECE_SIZE = 0.002  # m
MIN_PIECE_VOLUME = 1e-9  # m^3 (1 mm^3)
SYNTHETIC_MARK = "fold_warp synthetic"  # object_params.json "source" of the templates `demo synth` writes


@dataclass(eq=False)
class MeshPart:
    """One part: its surface mesh (anchors, SDF, visuals) and its convex collision pieces."""

    vertices: np.ndarray  # (V, 3) m, object frame
    faces: np.ndarray  # (F, 3)
    pieces: list  # [(Vk, 3) vertices] convex collision pieces (MuJoCo takes each one's hull)
    mass: float
    com: np.ndarray  # (3,)
    inertia: np.ndarray  # (3, 3) about the COM, object frame

    def trimesh(self):
        import trimesh

        return trimesh.Trimesh(self.vertices, self.faces, process=False)


@dataclass(frozen=True, eq=False)
class DemoObject(ArticulatedObject):
    """A two-part hinged object from real meshes; same interface as the built-in objects."""

    parts: dict = field(default_factory=dict)  # PART_TOP/PART_BOTTOM -> MeshPart
    source: str = ""  # the model folder
    kind: str = ""  # 'dexmachina' (URDF + decomposition) or 'arctic' (template)
    hinge_damping: float = 0.02
    model_alpha_range: tuple = (0.0, 0.0)  # the model's own limits (before covering the data)
    dropped_pieces: tuple = ()  # degenerate convex pieces of the given decomposition left out (files)

    # ----- geometry -----
    def primitives(self, part: int) -> tuple:
        self._part(part)
        return ()  # no primitives: the collision geometry is the convex pieces

    def _part(self, part: int) -> MeshPart:
        if part not in (PART_TOP, PART_BOTTOM):
            raise AssetError(f"object {self.name}: part {part!r}; expected {PART_TOP} (top) or {PART_BOTTOM} (bottom)")
        return self.parts[part]

    def part_mesh(self, part: int):
        return self._part(part).trimesh()

    def part_sdf(self, points: np.ndarray, part: int) -> np.ndarray:
        """Signed distance (negative inside) of canonical-frame points to the part's surface mesh:
        exact distance to the triangles, sign from the generalised winding number."""
        p = self._part(part)
        pts = np.asarray(points, dtype=np.float64)
        flat = pts.reshape(-1, 3)
        tri = p.vertices[p.faces]
        d = np.empty(len(flat))
        w = np.empty(len(flat))
        for s in range(0, len(flat), 256):
            q = flat[s:s + 256]
            d[s:s + 256] = np.sqrt(_point_triangle_dist2(q, tri).min(axis=1))
            w[s:s + 256] = _winding_number(q, tri)
        return np.where(w > 0.5, -d, d).reshape(pts.shape[:-1])

    def sample_anchors(self, n: int = 256, seed: int = 0) -> Anchors:
        """`n` anchors on the parts' surface meshes, area-weighted over both parts, deterministic by
        seed, with inward unit normals (the faces' normals, meshes wound outward)."""
        if n < 1:
            raise AssetError(f"anchor count {n}: expected >= 1")
        rng = np.random.default_rng(seed)
        tris, lab = [], []
        for part in (PART_TOP, PART_BOTTOM):
            p = self._part(part)
            tris.append(p.vertices[p.faces])
            lab.append(np.full(len(p.faces), part, np.int32))
        tri, lab = np.concatenate(tris), np.concatenate(lab)
        cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        area = 0.5 * np.linalg.norm(cross, axis=1)
        ok = area > 1e-14
        nrm = np.zeros_like(cross)
        nrm[ok] = cross[ok] / (2 * area[ok, None])
        face = rng.choice(len(tri), size=n, p=area / area.sum())
        u, v = rng.uniform(size=(2, n))
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        t = tri[face]
        pos = t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])
        return Anchors(pos=pos, normal=-nrm[face], part=lab[face])

    # ----- MuJoCo -----
    def add_to_body(self, parent, prefix: str = "", spec=None) -> None:
        """Add the object's bodies (free root + hinged top) under an MjSpec body or frame; `spec` is
        the MjSpec that owns `parent` (the meshes are assets of it)."""
        import mujoco

        if spec is None:
            raise AssetError(f"object {self.name}: add_to_body needs the MjSpec (spec=...) for its meshes")

        def add_part(body, part, rgba):
            p = self._part(part)
            pname = PART_NAMES[part]
            body.explicitinertial = True
            body.mass = float(p.mass)
            body.ipos = p.com.tolist()
            I = p.inertia
            body.fullinertia = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
            for i, v in enumerate(p.pieces):
                mesh = spec.add_mesh()
                mesh.name = f"{prefix}{pname}_piece{i}"
                mesh.uservert = np.asarray(v, np.float64).reshape(-1).tolist()
                g = body.add_geom()
                g.name = f"{prefix}{pname}_{i}"
                g.type = mujoco.mjtGeom.mjGEOM_MESH
                g.meshname = mesh.name
                g.rgba = list(rgba)
                g.friction = [self.friction, 0.005, 0.0001]
                g.condim = 3
                g.contype = 1
                g.conaffinity = 3
                g.group = 3
            vis = spec.add_mesh()
            vis.name = f"{prefix}{pname}_visual"
            vis.uservert = p.vertices.reshape(-1).tolist()
            vis.userface = p.faces.reshape(-1).astype(int).tolist()
            g = body.add_geom()
            g.name = f"{prefix}{pname}_visual"
            g.type = mujoco.mjtGeom.mjGEOM_MESH
            g.meshname = vis.name
            g.rgba = list(rgba)
            g.contype = g.conaffinity = 0
            g.group = 2
            g.density = 0.0
            g.mass = 0.0

        add_hinged_pair(parent, prefix, self.alpha_range, self.hinge_damping,
                        lambda body: add_part(body, PART_BOTTOM, self.rgba_bottom),
                        lambda body: add_part(body, PART_TOP, self.rgba_top))

    def build_spec(self):
        import mujoco

        spec = mujoco.MjSpec()
        spec.compiler.degree = False
        spec.modelname = self.name
        self.add_to_body(spec.worldbody, spec=spec)
        return spec

    def describe(self) -> dict:
        return {"object": self.name, "source": self.source, "kind": self.kind,
                "alpha_range": [round(float(a), 4) for a in self.alpha_range],
                "model_alpha_range": [round(float(a), 4) for a in self.model_alpha_range],
                "mass_kg": {PART_NAMES[k]: round(float(p.mass), 5) for k, p in self.parts.items()},
                "collision_pieces": {PART_NAMES[k]: len(p.pieces) for k, p in self.parts.items()},
                **({"dropped_pieces": list(self.dropped_pieces)} if self.dropped_pieces else {})}


# ---------------------------------------------------------------- geometry helpers
def _point_triangle_dist2(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(P, F) squared distances from points (P, 3) to triangles (F, 3, 3) (Ericson's regions)."""
    a, b, c = tri[None, :, 0], tri[None, :, 1], tri[None, :, 2]
    q = p[:, None, :]
    ab, ac, ap = b - a, c - a, q - a
    d1, d2 = (ab * ap).sum(-1), (ac * ap).sum(-1)
    bp = q - b
    d3, d4 = (ab * bp).sum(-1), (ac * bp).sum(-1)
    cp = q - c
    d5, d6 = (ab * cp).sum(-1), (ac * cp).sum(-1)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    denom = va + vb + vc
    denom = np.where(np.abs(denom) < 1e-30, 1e-30, denom)
    v = vb / denom
    w = vc / denom
    closest = a + ab * v[..., None] + ac * w[..., None]  # interior
    # edge and vertex regions (later assignments take precedence, as in the sequential test)
    e_bc = (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0)
    t_bc = (d4 - d3) / np.where((d4 - d3) + (d5 - d6) == 0, 1e-30, (d4 - d3) + (d5 - d6))
    closest = np.where(e_bc[..., None], b + (c - b) * t_bc[..., None], closest)
    e_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    t_ac = d2 / np.where(d2 - d6 == 0, 1e-30, d2 - d6)
    closest = np.where(e_ac[..., None], a + ac * t_ac[..., None], closest)
    e_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    t_ab = d1 / np.where(d1 - d3 == 0, 1e-30, d1 - d3)
    closest = np.where(e_ab[..., None], a + ab * t_ab[..., None], closest)
    closest = np.where(((d6 >= 0) & (d5 <= d6))[..., None], c, closest)
    closest = np.where(((d3 >= 0) & (d4 <= d3))[..., None], b, closest)
    closest = np.where(((d1 <= 0) & (d2 <= 0))[..., None], a, closest)
    return ((q - closest) ** 2).sum(-1)


def _winding_number(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Generalised winding number of points (P, 3) w.r.t. a triangle soup (F, 3, 3): ~1 inside."""
    a = tri[None, :, 0] - p[:, None]
    b = tri[None, :, 1] - p[:, None]
    c = tri[None, :, 2] - p[:, None]
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    num = (a * np.cross(b, c)).sum(-1)
    den = la * lb * lc + (a * b).sum(-1) * lc + (a * c).sum(-1) * lb + (b * c).sum(-1) * la
    return (2 * np.arctan2(num, den)).sum(-1) / (4 * np.pi)


def _mass_properties(vertices, faces, pieces, mass, density):
    """(mass, com, inertia about the COM) of a part: its surface mesh when watertight, else the
    union of its convex pieces (hulls); scaled to `mass` when given."""
    import trimesh

    m = trimesh.Trimesh(vertices, faces, process=False)
    if m.is_watertight and m.volume > 0:
        bodies = [m]
    else:
        bodies = [trimesh.Trimesh(v, process=False).convex_hull for v in pieces]
    vol = sum(float(b.volume) for b in bodies)
    if not vol > 0:
        raise AssetError("object part has no volume (neither a watertight mesh nor convex pieces)")
    rho = (mass / vol) if mass else density
    total, first, second = 0.0, np.zeros(3), np.zeros((3, 3))
    for b in bodies:
        b.density = rho
        mp = b.mass_properties
        mk, ck, Ik = float(mp["mass"]), np.asarray(mp["center_mass"]), np.asarray(mp["inertia"])
        total += mk
        first += mk * ck
        second += Ik + mk * (np.dot(ck, ck) * np.eye(3) - np.outer(ck, ck))  # about the origin
    com = first / total
    inertia = second - total * (np.dot(com, com) * np.eye(3) - np.outer(com, com))
    inertia = 0.5 * (inertia + inertia.T)
    # a thin part can give a nearly singular tensor; MuJoCo needs it positive definite
    w, U = np.linalg.eigh(inertia)
    w = np.maximum(w, 1e-9 + 1e-3 * w.max())
    return total, com, (U * w) @ U.T


def cache_dir() -> Path:
    return Path(os.environ.get("FOLD_WARP_CACHE", Path.home() / ".cache" / "fold_warp"))


def convex_pieces(vertices: np.ndarray, faces: np.ndarray, what: str = "part") -> list:
    """Convex collision pieces of a mesh, computed once and cached under `cache_dir()`/convex:
    `coacd` when installed, else the convex hull (warned about when much larger than the mesh)."""
    import trimesh

    v = np.ascontiguousarray(vertices, np.float64)
    f = np.ascontiguousarray(faces, np.int64)
    try:
        import coacd  # noqa: F401

        method = "coacd"
    except ImportError:
        method = "hull"
    key = hashlib.sha1(v.tobytes() + f.tobytes() + method.encode()).hexdigest()[:20]
    path = cache_dir() / "convex" / f"{key}.npz"
    if path.exists():
        z = np.load(path)
        return [z[k] for k in sorted(z.files, key=lambda s: int(s[1:]))]
    if method == "coacd":
        import coacd

        parts = coacd.run_coacd(coacd.Mesh(v, f))
        pieces = [np.asarray(pv, np.float64) for pv, _ in parts]
    else:
        m = trimesh.Trimesh(v, f, process=False)
        hull = m.convex_hull
        pieces = [np.asarray(hull.vertices, np.float64)]
        if m.is_watertight and m.volume > 0 and hull.volume / m.volume > HULL_WARN_RATIO:
            warnings.warn(f"{what}: no convex decomposition given and `coacd` is not installed; colliding "
                          f"with the convex hull, {hull.volume / m.volume:.1f}x the part's volume "
                          "(pip install coacd, or give a decomp/ folder)", stacklevel=3)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".tmp.npz")
    np.savez(tmp, **{f"p{i}": p for i, p in enumerate(pieces)})
    tmp.replace(path)
    return pieces


def hinge_limits(model_range, alpha_data=None, margin: float = ALPHA_MARGIN) -> tuple:
    """The model's limits widened to cover the data's range: the upper one `margin` above the data's
    largest articulation, the lower one below the model's only where the data goes there."""
    lo, hi = float(model_range[0]), float(model_range[1])
    if alpha_data is not None and len(np.asarray(alpha_data).reshape(-1)):
        a = np.asarray(alpha_data, np.float64).reshape(-1)
        if a.min() < lo:
            lo = float(a.min()) - margin
        hi = max(hi, float(a.max()) + margin)
    if not hi > lo:
        hi = lo + margin
    return lo, hi


# ---------------------------------------------------------------- loaders
def _read_mesh(path: Path):
    import trimesh

    if not path.is_file():
        raise AssetError(f"object mesh not found: {path}")
    try:
        m = trimesh.load(path, process=False, force="mesh")
    except Exception as e:  # noqa: BLE001 - any unreadable mesh is reported the same way
        raise AssetError(f"cannot read mesh {path}: {e}") from e
    return np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64)


def _extent(v) -> float:
    return float(np.linalg.norm(v.max(0) - v.min(0))) if len(v) else 0.0


def _check_metres(what, v):
    """Units are judged on the object as a whole (both parts' meshes together): a part or a convex
    piece may well be a few millimetres across, a hand-held object may not."""
    ext = _extent(v)
    if not (0.005 < ext < 3.0):
        raise AssetError(f"{what}: the object is {ext:.4g} across; expected metres (a hand-held object is "
                         "0.005-3 m) - millimetres?")


def _parse_urdf(path: Path) -> dict:
    """Links (collision/visual mesh files, inertial mass) and the revolute joint of an object URDF."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as e:
        raise AssetError(f"{path}: not a readable URDF: {e}") from e
    links = {}
    for link in root.iter("link"):
        name = link.get("name")
        mass = link.find("inertial/mass")
        meshes = {k: [Path(g.get("filename")) for g in link.findall(f"{k}/geometry/mesh") if g.get("filename")]
                  for k in ("collision", "visual")}
        for k in ("collision", "visual"):
            for el in link.findall(k):
                o = el.find("origin")
                if o is not None and any(abs(float(x)) > 1e-9 for x in
                                         (o.get("xyz", "0 0 0") + " " + o.get("rpy", "0 0 0")).split()):
                    raise AssetError(f"{path}: link {name!r} has a {k} origin {o.attrib}; expected meshes in "
                                     "the object frame (zero origins)")
            for g in link.findall(f"{k}/geometry/mesh"):
                sc = [float(x) for x in g.get("scale", "1 1 1").split()]
                if any(abs(s - 1) > 1e-9 for s in sc):
                    raise AssetError(f"{path}: link {name!r} mesh scale {sc}; expected 1 1 1 (metres)")
        links[name] = {"mass": float(mass.get("value")) if mass is not None else None, **meshes}
    joints = [j for j in root.iter("joint") if j.get("type") in ("revolute", "continuous")]
    if len(joints) != 1:
        raise AssetError(f"{path}: expected exactly one revolute joint (the hinge), found {len(joints)}")
    j = joints[0]
    parent, child = j.find("parent").get("link"), j.find("child").get("link")
    o = j.find("origin")
    xyz = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
    rpy = np.array([float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
    ax = j.find("axis")
    axis = np.array([float(x) for x in (ax.get("xyz") if ax is not None else "1 0 0").split()])
    axis = axis / np.linalg.norm(axis)
    if np.abs(xyz).max() > 1e-6 or np.abs(rpy).max() > 1e-6 or np.abs(axis - [0, 0, -1]).max() > 1e-6:
        raise AssetError(f"{path}: hinge {j.get('name')!r} has origin xyz {xyz.tolist()} rpy {rpy.tolist()} and axis "
                         f"{axis.tolist()}; ARCTIC's convention (which the demonstrations use) is axis 0 0 -1 "
                         "through the object origin")
    lim = j.find("limit")
    rng = (0.0, 0.0)
    if lim is not None and j.get("type") == "revolute":
        rng = (float(lim.get("lower", 0.0)), float(lim.get("upper", 0.0)))
    dyn = j.find("dynamics")
    damping = float(dyn.get("damping", 0.0)) if dyn is not None else 0.0
    return {"links": links, "parent": parent, "child": child, "range": rng, "damping": damping,
            "name": root.get("name")}


def _color(path: Path):
    try:
        c = ET.parse(path).getroot().find("material/color")
        return tuple(float(x) for x in c.get("rgba").split()) if c is not None else None
    except (ET.ParseError, OSError, AttributeError, ValueError):
        return None


def find_part_mesh(folder: Path, link: dict, part_name: str) -> Path:
    """The part's surface mesh: ``<part>_watertight_tiny.obj``, else the URDF's collision/visual mesh."""
    cands = [folder / f"{part_name}_watertight_tiny.obj"]
    cands += [folder / p for p in link.get("collision", []) + link.get("visual", [])]
    for c in cands:
        if c.is_file() and c.suffix.lower() in (".obj", ".stl", ".ply", ".off"):
            return c
    raise AssetError(f"{folder}: no surface mesh for the {part_name} part (tried "
                     f"{', '.join(str(c.name) for c in cands)})")


def dexmachina_part_meshes(folder: Path) -> tuple:
    """(parsed URDF, {part: (mesh path, vertices, faces)}) of a DexMachina object folder, the units
    checked on both parts together; what the object and the demonstration loader both read."""
    urdf = folder / f"{folder.name}.urdf"
    if not urdf.is_file():
        raise AssetError(f"DexMachina object folder {folder}: {urdf.name} not found")
    u = _parse_urdf(urdf)
    meshes = {}
    for part, link_name in ((PART_TOP, u["child"]), (PART_BOTTOM, u["parent"])):
        if link_name not in u["links"]:
            raise AssetError(f"{urdf}: joint names link {link_name!r}, which is not defined")
        mpath = find_part_mesh(folder, u["links"][link_name], PART_NAMES[part])
        meshes[part] = (mpath, *_read_mesh(mpath))
    _check_metres(f"{folder} ({', '.join(m[0].name for m in meshes.values())})",
                  np.concatenate([m[1] for m in meshes.values()]))
    return u, meshes


def _piece_is_degenerate(v) -> str:
    """Why a convex piece is too small to collide with ('' when it is not)."""
    import trimesh

    ext = _extent(v)
    if ext < MIN_PIECE_SIZE:
        return f"{ext * 1000:.2g} mm across, under {MIN_PIECE_SIZE * 1000:g} mm"
    try:
        with warnings.catch_warnings():  # a flat hull's mass properties divide by its zero volume
            warnings.simplefilter("ignore", RuntimeWarning)
            vol = float(trimesh.Trimesh(v, process=False).convex_hull.volume)
    except Exception:  # noqa: BLE001 - qhull fails on flat/collinear points: no volume
        vol = 0.0
    if not vol >= MIN_PIECE_VOLUME:
        return f"hull volume {vol:.2g} m^3, under {MIN_PIECE_VOLUME:g} m^3"
    return ""


def _decomp_pieces(folder: Path, obj: str, link_name: str, mesh_path: Path, bounds, dropped: list) -> list | None:
    """The given convex pieces of one part: each in the object's units and frame (within its
    bounds), degenerate ones dropped (their files appended to `dropped`, with a warning)."""
    d = folder / "decomp"
    if not d.is_dir():
        return None
    files = []
    urdf = d / f"{obj}_decomp.urdf"
    if urdf.is_file():
        try:
            root = ET.parse(urdf).getroot()
        except ET.ParseError as e:
            raise AssetError(f"{urdf}: not a readable URDF: {e}") from e
        for link in root.iter("link"):
            if link.get("name") == link_name:
                files = [d / g.get("filename") for g in link.findall("collision/geometry/mesh")]
    if not files:
        files = sorted(d.glob(f"{mesh_path.stem}_part*.obj"), key=lambda p: int(p.stem.rsplit("part", 1)[1] or 0))
    if not files:
        return None
    lo, hi = bounds
    slack = max(0.01, 0.1 * _extent(np.stack([lo, hi])))
    pieces = []
    for f in files:
        v, _ = _read_mesh(f)
        if len(v) and ((v.min(0) < lo - slack).any() or (v.max(0) > hi + slack).any()):
            raise AssetError(f"{f}: the convex piece spans {np.round(v.min(0), 4).tolist()} to "
                             f"{np.round(v.max(0), 4).tolist()}, outside the object's bounds "
                             f"{np.round(lo, 4).tolist()} to {np.round(hi, 4).tolist()}; expected the part meshes' "
                             "units (metres) and frame")
        why = _piece_is_degenerate(v)
        if why:
            warnings.warn(f"{f}: degenerate convex piece ({len(v)} vertices, {why}); dropped from the collision "
                          "geometry", stacklevel=3)
            dropped.append(str(f))
            continue
        pieces.append(v)
    return pieces or None


def load_dexmachina_object(folder: str | Path, alpha_data=None, density: float = DEFAULT_DENSITY) -> DemoObject:
    """The object in a DexMachina object folder (``<obj>/<obj>.urdf`` + meshes + ``decomp/``)."""
    folder = Path(folder)
    name = folder.name
    u, meshes = dexmachina_part_meshes(folder)
    allv = np.concatenate([m[1] for m in meshes.values()])
    bounds = (allv.min(0), allv.max(0))
    parts, dropped = {}, []
    for part, link_name in ((PART_TOP, u["child"]), (PART_BOTTOM, u["parent"])):
        mpath, v, f = meshes[part]
        pieces = _decomp_pieces(folder, name, link_name, mpath, bounds, dropped)
        if pieces is None:
            pieces = convex_pieces(v, f, f"{folder} ({PART_NAMES[part]})")
        mass, com, inertia = _mass_properties(v, f, pieces, u["links"][link_name]["mass"], density)
        parts[part] = MeshPart(v, f, pieces, mass, com, inertia)
    urdf = folder / f"{name}.urdf"
    rgba = _color(urdf) or (0.7, 0.6, 0.5, 1.0)
    top_rgba = tuple(min(1.0, c * 0.75 + 0.25) for c in rgba[:3]) + (rgba[3],)
    return DemoObject(name=name, bottom=(), top=(), mass_bottom=parts[PART_BOTTOM].mass, mass_top=parts[PART_TOP].mass,
                      alpha_range=hinge_limits(u["range"], alpha_data), rgba_bottom=rgba, rgba_top=top_rgba,
                      parts=parts, source=str(folder), kind="dexmachina",
                      hinge_damping=max(u["damping"], 0.02), model_alpha_range=tuple(u["range"]),
                      dropped_pieces=tuple(dropped))


def load_template_object(folder: str | Path, alpha_data=None, density: float = DEFAULT_DENSITY) -> DemoObject:
    """The object of an ARCTIC template folder (``mesh.obj`` mm + ``parts.json``, or top/bottom.obj);
    ``object_params.json`` may give ``alpha_range_rad`` and ``mass_kg``."""
    folder = Path(folder)
    try:
        meshes = load_vtemplate(folder)
    except DataError as e:
        raise AssetError(str(e)) from e
    params = {}
    pj = folder / "object_params.json"
    if pj.is_file():
        try:
            params = json.loads(pj.read_text())
        except ValueError as e:
            raise AssetError(f"{pj}: not valid JSON: {e}") from e
    rng = tuple(params.get("alpha_range_rad", (0.0, 0.0)))
    vols = {}
    for part in (PART_TOP, PART_BOTTOM):
        import trimesh

        v, f = meshes[PART_NAMES[part]]
        vols[part] = abs(float(trimesh.Trimesh(v, f, process=False).volume)) or 1e-9
    total_mass = params.get("mass_kg")
    parts = {}
    for part in (PART_TOP, PART_BOTTOM):
        v, f = meshes[PART_NAMES[part]]
        pieces = convex_pieces(v, f, f"{folder} ({PART_NAMES[part]})")
        mass = total_mass * vols[part] / sum(vols.values()) if total_mass else None
        m, com, inertia = _mass_properties(v, f, pieces, mass, density)
        parts[part] = MeshPart(v, f, pieces, m, com, inertia)
    return DemoObject(name=folder.name, bottom=(), top=(), mass_bottom=parts[PART_BOTTOM].mass,
                      mass_top=parts[PART_TOP].mass, alpha_range=hinge_limits(rng, alpha_data), parts=parts,
                      source=str(folder), kind="arctic", model_alpha_range=rng)


def is_synthetic_template(folder: str | Path) -> bool:
    """A template written by `fold-warp demo synth` from a built-in object (use the built-in one)."""
    pj = Path(folder) / "object_params.json"
    if not pj.is_file():
        return False
    try:
        return SYNTHETIC_MARK in str(json.loads(pj.read_text()).get("source", ""))
    except ValueError:
        return False


def load_demo_object(kind: str, folder: str | Path, alpha_data=None) -> DemoObject:
    """`kind` 'dexmachina' (object folder with a URDF) or 'arctic' (template folder)."""
    if kind == "dexmachina":
        return load_dexmachina_object(folder, alpha_data)
    if kind == "arctic":
        return load_template_object(folder, alpha_data)
    raise AssetError(f"object model kind {kind!r}: expected 'dexmachina' or 'arctic'")
