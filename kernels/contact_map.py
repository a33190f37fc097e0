"""Contact map: anchors -> world frame, distance to the nearest robot-hand collision geom, mask.

Anchors are given in their part's canonical frame (part 0 = top, 1 = bottom) and follow the current
articulation through the part bodies' poses. For every (world, anchor) the kernel returns the
world position, the object-frame position and inward normal (the frame the allocation QP uses),
the signed distance to the nearest hand geom (sphere, capsule, ellipsoid, cylinder, box: exact or
standard bounds; convex mesh: max over its hull's face planes, exact inside and on the faces, a
lower bound near edges), and mask = distance < threshold. ``dilate`` then adds the neighbours of
every masked anchor (a fixed neighbour table).
"""

from __future__ import annotations

import warp as wp

from fold_warp.kernels.types import GEOM_BOX, GEOM_CAPSULE, GEOM_CYLINDER, GEOM_ELLIPSOID, GEOM_MESH, GEOM_SPHERE


@wp.func
def geom_sdf(kind: int, size: wp.vec3, p: wp.vec3, planes: wp.array2d(dtype=wp.vec4), slot: int,
             nplane: int) -> float:
    if kind == GEOM_SPHERE:
        return wp.length(p) - size[0]
    if kind == GEOM_CAPSULE:
        q = p - wp.vec3(0.0, 0.0, wp.clamp(p[2], -size[1], size[1]))
        return wp.length(q) - size[0]
    if kind == GEOM_ELLIPSOID:
        k0 = wp.length(wp.cw_div(p, size))
        k1 = wp.length(wp.cw_div(p, wp.cw_mul(size, size)))
        if k1 < 1e-12:
            return -wp.min(size[0], wp.min(size[1], size[2]))
        return k0 * (k0 - 1.0) / k1
    if kind == GEOM_CYLINDER:
        dx = wp.sqrt(p[0] * p[0] + p[1] * p[1]) - size[0]
        dz = wp.abs(p[2]) - size[1]
        ox = wp.max(dx, 0.0)
        oz = wp.max(dz, 0.0)
        return wp.sqrt(ox * ox + oz * oz) + wp.min(wp.max(dx, dz), 0.0)
    if kind == GEOM_BOX:
        q = wp.vec3(wp.abs(p[0]) - size[0], wp.abs(p[1]) - size[1], wp.abs(p[2]) - size[2])
        o = wp.vec3(wp.max(q[0], 0.0), wp.max(q[1], 0.0), wp.max(q[2], 0.0))
        return wp.length(o) + wp.min(wp.max(q[0], wp.max(q[1], q[2])), 0.0)
    if kind == GEOM_MESH:
        d = float(-1e10)
        for i in range(nplane):
            pl = planes[slot, i]
            d = wp.max(d, pl[0] * p[0] + pl[1] * p[1] + pl[2] * p[2] - pl[3])
        return d
    return 1e10  # unsupported geom types never mask anchors


@wp.kernel
def _contact_map(
    anchor_pos: wp.array(dtype=wp.vec3), anchor_nrm: wp.array(dtype=wp.vec3), anchor_part: wp.array(dtype=int),
    body_top: int, body_bottom: int, xpos: wp.array2d(dtype=wp.vec3), xmat: wp.array2d(dtype=wp.mat33),
    hand_geom: wp.array(dtype=int), hand_type: wp.array(dtype=int), hand_size: wp.array(dtype=wp.vec3),
    hand_nplane: wp.array(dtype=int), planes: wp.array2d(dtype=wp.vec4),
    geom_xpos: wp.array2d(dtype=wp.vec3), geom_xmat: wp.array2d(dtype=wp.mat33), threshold: float,
    world_pos: wp.array2d(dtype=wp.vec3), obj_pos: wp.array2d(dtype=wp.vec3), obj_nrm: wp.array2d(dtype=wp.vec3),
    dist: wp.array2d(dtype=float), mask: wp.array2d(dtype=wp.int32),
):
    w, a = wp.tid()
    body = body_bottom
    if anchor_part[a] == 0:
        body = body_top
    Rb = xmat[w, body_bottom]
    pb = xpos[w, body_bottom]
    R = xmat[w, body]
    p = R * anchor_pos[a] + xpos[w, body]
    world_pos[w, a] = p
    obj_pos[w, a] = wp.transpose(Rb) * (p - pb)
    obj_nrm[w, a] = wp.transpose(Rb) * (R * anchor_nrm[a])
    best = float(1e10)
    for i in range(hand_geom.shape[0]):
        g = hand_geom[i]
        local = wp.transpose(geom_xmat[w, g]) * (p - geom_xpos[w, g])
        best = wp.min(best, geom_sdf(hand_type[i], hand_size[i], local, planes, i, hand_nplane[i]))
    dist[w, a] = best
    if best < threshold:
        mask[w, a] = 1
    else:
        mask[w, a] = 0


def contact_map(anchor_pos, anchor_nrm, anchor_part, body_top, body_bottom, xpos, xmat, hand, geom_xpos,
                geom_xmat, threshold, world_pos, obj_pos, obj_nrm, dist, mask) -> None:
    """`hand`: dict of device arrays geom/type/size/nplane/planes (see fold_warp.field.anchors)."""
    wp.launch(_contact_map, dim=(xpos.shape[0], anchor_pos.shape[0]),
              inputs=[anchor_pos, anchor_nrm, anchor_part, int(body_top), int(body_bottom), xpos, xmat,
                      hand["geom"], hand["type"], hand["size"], hand["nplane"], hand["planes"], geom_xpos,
                      geom_xmat, float(threshold)],
              outputs=[world_pos, obj_pos, obj_nrm, dist, mask], device=xpos.device)


@wp.kernel
def _dilate(mask: wp.array2d(dtype=wp.int32), neighbours: wp.array2d(dtype=int), out: wp.array2d(dtype=wp.int32)):
    w, a = wp.tid()
    m = mask[w, a]
    for k in range(neighbours.shape[1]):
        j = neighbours[a, k]
        if j >= 0 and mask[w, j] != 0:
            m = 1
    out[w, a] = m


def dilate(mask, neighbours, out) -> None:
    """out = mask OR (any neighbour masked); neighbours (N, K) int, -1 padded."""
    wp.launch(_dilate, dim=mask.shape, inputs=[mask, neighbours], outputs=[out], device=mask.device)
