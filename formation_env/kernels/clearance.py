"""Clearances and collisions of oriented robot boxes (:func:`formation_env.geometry.clearances`).

Every distance is exact in float64 (up to rounding):

* box - circle: signed distance of the centre to the box, minus the radius;
* box - segment / convex polygon / box: separating-axis test (the faces of both shapes) for
  overlap; otherwise the distance between two disjoint convex polygons, which is attained at a
  vertex of one of them: the smallest vertex-to-box and corner-to-edge distance;
* box - ellipse: overlap by the box seen in the ellipse's unit-circle frame (a parallelogram that
  comes within 1 of the origin); otherwise the smaller of the face distances (support point of
  the ellipse against each face normal, where it falls on the face) and the corner distances
  (:func:`point_ellipse_distance`, Newton's method run to convergence). Box corners that
  cannot be the nearest feature (lower bounds) are not solved for.

Touching counts as overlap (distance 0). Per box, cheap upper bounds (from the box's inscribed
disc to a disc or point inside each shape) give a limit; shapes whose lower bound (from the box's
circumscribed disc to a disc around the shape, or to the segment, minus :data:`SKIP_MARGIN`)
exceeds the limit cannot be the nearest and are not solved for, and the search stops at the first
overlap. Neither changes the result: the nearest
shape is always solved exactly. The results of a world do not depend on the other worlds of the
batch or on the thread count. SI units: m, rad.

Obstacle layout (:func:`pack_obstacles`): one C-contiguous float64 row per world holding, in this
order, circles ``(cx, cy, r)``, ellipses ``(cx, cy, a, b, cos, sin, 1/a, 1/b)``, polygons ``(mx, my, R,
x0, y0, ..., x_{V-1}, y_{V-1})`` (vertex mean, bounding radius about it, CCW vertices) and
segments ``(x0, y0, x1, y1)``; ``dims`` = ``[Kc, Ke, Kp, V, Ks]`` (int64).
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit, parallel_jit, prange

__all__ = [
    "SKIP_MARGIN",
    "ELLIPSE_MAX_ITERATIONS",
    "pack_obstacles",
    "point_ellipse_distance",
    "box_point_distance",
    "box_circle_distance",
    "box_segment_distance",
    "box_polygon_distance",
    "box_ellipse_distance",
    "box_box_distance",
    "clearances_kernel",
]

SKIP_MARGIN = 1e-9
"""[m] slack on the bounding-circle lower bounds (far above their rounding)."""

ELLIPSE_MAX_ITERATIONS = 64
"""Cap on the Newton iterations of :func:`point_ellipse_distance` (it converges in a few)."""

_CIRCLE, _ELLIPSE, _SEGMENT = 3, 8, 4  # floats per circle, ellipse, segment (a polygon: 3 + 2 V)


def pack_obstacles(circles: np.ndarray, ellipses: np.ndarray, polygons: np.ndarray,
                   segments: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pack a scene's arrays (B, Kc, 3), (B, Ke, 5), (B, Kp, V, 2), (B, Ks, 4) [m, rad] for the kernel.

    Returns (obs (B, L) float64, C-contiguous; dims (5,) int64), laid out as the module docstring says.
    """
    b = circles.shape[0]
    kc, ke, kp, v, ks = circles.shape[1], ellipses.shape[1], polygons.shape[1], polygons.shape[2], segments.shape[1]
    if kp == 0:
        v = 0
    parts = [circles.reshape(b, kc * _CIRCLE)]
    el = np.empty((b, ke, _ELLIPSE))
    el[..., :4] = ellipses[..., :4]
    el[..., 4] = np.cos(ellipses[..., 4])
    el[..., 5] = np.sin(ellipses[..., 4])
    el[..., 6:] = 1.0 / ellipses[..., 2:4]
    parts.append(el.reshape(b, ke * _ELLIPSE))
    poly = np.empty((b, kp, 3 + 2 * v))
    if kp:
        mid = polygons.mean(axis=2)
        poly[..., :2] = mid
        poly[..., 2] = np.sqrt(((polygons - mid[:, :, None]) ** 2).sum(-1)).max(-1)
        poly[..., 3:] = polygons.reshape(b, kp, 2 * v)
    parts.append(poly.reshape(b, kp * (3 + 2 * v)))
    parts.append(segments.reshape(b, ks * _SEGMENT))
    obs = np.ascontiguousarray(np.concatenate(parts, axis=1), dtype=np.float64)
    return obs, np.array([kc, ke, kp, v, ks], dtype=np.int64)


# -- scalar building blocks ----------------------------------------------------------------------


@jit
def point_ellipse_distance(px: float, py: float, a: float, b: float) -> float:
    """Distance [m] from a point outside the ellipse x^2/a^2 + y^2/b^2 = 1 (its own frame) to it.

    The closest point is (a^2 x / (s + a^2), b^2 y / (s + b^2)) with s >= 0 the root of
    N(s)^2 = (a x / (s + a^2))^2 + (b y / (s + b^2))^2 = 1. Newton's method on 1/N(s) - 1, which is
    nearly linear in s, from the lower bound |(a x, b y)| - max(a, b)^2 of the root, until a step is
    below 1e-9 of s + min(a, b)^2 (the error after it is then at rounding level: ~1e-14 max(a, b)
    for aspect ratios up to 100; 2 to 4 iterations, at most :data:`ELLIPSE_MAX_ITERATIONS`).
    Meaningless for points inside the ellipse.
    """
    ax2, by2 = a * a, b * b
    aa, bb = (a * px) ** 2, (b * py) ** 2
    scale = min(ax2, by2)
    s = max(math.sqrt(aa + bb) - max(ax2, by2), 0.0)
    for _ in range(ELLIPSE_MAX_ITERATIONS):
        sa, sb = s + ax2, s + by2
        inv = 1.0 / (sa * sb)
        u, v = sb * inv, sa * inv  # 1 / (s + a^2), 1 / (s + b^2)
        p, q = aa * u * u, bb * v * v
        n2 = p + q
        # Newton step on 1/N - 1: (1/N - 1) / (d(1/N)/ds) with d(1/N)/ds = (p u + q v) / N^3
        s_new = max(s + (math.sqrt(n2) - 1.0) * n2 / (p * u + q * v), 0.0)
        step = abs(s_new - s)
        s = s_new
        if not step > 1e-9 * (s + scale):  # also stops on NaN (a point at the centre)
            break
    dx, dy = px * s / (s + ax2), py * s / (s + by2)  # the point minus its closest point on the ellipse
    return math.sqrt(dx * dx + dy * dy)


@jit
def box_point_distance(qx: float, qy: float, hl: float, hw: float) -> float:
    """Signed distance [m] from a point (box frame) to the box [-hl, hl] x [-hw, hw] (< 0 inside)."""
    dx, dy = abs(qx) - hl, abs(qy) - hw
    ox, oy = max(dx, 0.0), max(dy, 0.0)
    return math.sqrt(ox * ox + oy * oy) + min(max(dx, dy), 0.0)


@jit
def _outside2(qx: float, qy: float, hl: float, hw: float) -> float:
    """Squared distance from a point (box frame) to the box, 0 inside."""
    dx, dy = max(abs(qx) - hl, 0.0), max(abs(qy) - hw, 0.0)
    return dx * dx + dy * dy


@jit
def _corners_to_segment2(x0: float, y0: float, ex: float, ey: float, hl: float, hw: float) -> float:
    """Smallest squared distance from the 4 box corners (±hl, ±hw) to the segment (x0, y0) + t (ex, ey)."""
    ee = max(ex * ex + ey * ey, 1e-300)
    best = math.inf
    for k in range(4):
        px = hl if k == 1 or k == 2 else -hl
        py = hw if k >= 2 else -hw
        wx, wy = px - x0, py - y0
        t = min(max((wx * ex + wy * ey) / ee, 0.0), 1.0)
        wx -= t * ex
        wy -= t * ey
        best = min(best, wx * wx + wy * wy)
    return best


@jit
def _point_segment_distance(px: float, py: float, x0: float, y0: float, x1: float, y1: float) -> float:
    """Distance [m] from a point to the segment (x0, y0)-(x1, y1)."""
    ex, ey = x1 - x0, y1 - y0
    wx, wy = px - x0, py - y0
    t = min(max((wx * ex + wy * ey) / max(ex * ex + ey * ey, 1e-300), 0.0), 1.0)
    wx -= t * ex
    wy -= t * ey
    return math.sqrt(wx * wx + wy * wy)


@jit
def box_circle_distance(cx: float, cy: float, co: float, si: float, hl: float, hw: float,
                        x: float, y: float, r: float) -> float:
    """Distance [m] between a box (centre, cos/sin of heading, half-extents) and a disc; 0 if overlapping."""
    rx, ry = x - cx, y - cy
    return max(box_point_distance(co * rx + si * ry, co * ry - si * rx, hl, hw) - r, 0.0)


@jit
def box_segment_distance(cx: float, cy: float, co: float, si: float, hl: float, hw: float,
                         x0: float, y0: float, x1: float, y1: float) -> float:
    """Distance [m] between a box and the segment (x0, y0)-(x1, y1); 0 if they touch or cross."""
    rx, ry = x0 - cx, y0 - cy
    qx0, qy0 = co * rx + si * ry, co * ry - si * rx
    rx, ry = x1 - cx, y1 - cy
    qx1, qy1 = co * rx + si * ry, co * ry - si * rx
    ex, ey = qx1 - qx0, qy1 - qy0
    separated = (min(qx0, qx1) > hl or max(qx0, qx1) < -hl or min(qy0, qy1) > hw or max(qy0, qy1) < -hw
                 or abs(ey * qx0 - ex * qy0) > hl * abs(ey) + hw * abs(ex))
    if not separated:
        return 0.0
    d2 = min(_outside2(qx0, qy0, hl, hw), _outside2(qx1, qy1, hl, hw), _corners_to_segment2(qx0, qy0, ex, ey, hl, hw))
    return math.sqrt(d2)


@jit
def box_polygon_distance(cx: float, cy: float, co: float, si: float, hl: float, hw: float, obs: np.ndarray,
                         w: int, start: int, v: int) -> float:
    """Distance [m] between a box and the convex CCW polygon with vertices ``obs[w, start:start + 2 v]``
    (x0, y0, x1, y1, ...).

    Padded vertices (repeats) are allowed: their zero-length edges separate nothing.
    """
    minx = miny = math.inf
    maxx = maxy = -math.inf
    for k in range(v):
        rx, ry = obs[w, start + 2 * k] - cx, obs[w, start + 2 * k + 1] - cy
        qx, qy = co * rx + si * ry, co * ry - si * rx
        minx, maxx, miny, maxy = min(minx, qx), max(maxx, qx), min(miny, qy), max(maxy, qy)
    separated = minx > hl or maxx < -hl or miny > hw or maxy < -hw
    if not separated:  # polygon edges: the whole box strictly outside one of them
        rx, ry = obs[w, start + 2 * v - 2] - cx, obs[w, start + 2 * v - 1] - cy
        px, py = co * rx + si * ry, co * ry - si * rx
        for k in range(v):
            rx, ry = obs[w, start + 2 * k] - cx, obs[w, start + 2 * k + 1] - cy
            qx, qy = co * rx + si * ry, co * ry - si * rx
            ex, ey = qx - px, qy - py
            if (ex != 0.0 or ey != 0.0) and ey * px - ex * py + hl * abs(ey) + hw * abs(ex) < 0.0:
                separated = True
                break
            px, py = qx, qy
    if not separated:
        return 0.0
    d2 = math.inf
    rx, ry = obs[w, start + 2 * v - 2] - cx, obs[w, start + 2 * v - 1] - cy
    px, py = co * rx + si * ry, co * ry - si * rx
    for k in range(v):
        rx, ry = obs[w, start + 2 * k] - cx, obs[w, start + 2 * k + 1] - cy
        qx, qy = co * rx + si * ry, co * ry - si * rx
        d2 = min(d2, _outside2(qx, qy, hl, hw), _corners_to_segment2(px, py, qx - px, qy - py, hl, hw))
        px, py = qx, qy
    return math.sqrt(d2)


@jit
def _corner_bounds(qx: float, qy: float, ia: float, ib: float, small: float, big: float) -> tuple[float, float]:
    """Lower and upper bound [m] of the distance from a point outside an ellipse (its frame) to it.

    Lower: the larger of (centre distance - big) and small * (distance of the unit-circle-frame
    image to the unit circle; that map shrinks lengths by at most 1 / small). Upper: the distance to
    the ellipse point on the ray from the centre, r (1 - 1 / |unit-frame image|).
    """
    r = math.sqrt(qx * qx + qy * qy)
    ux, uy = qx * ia, qy * ib
    ru = math.sqrt(ux * ux + uy * uy)
    return max(r - big, small * (ru - 1.0)), r * (1.0 - 1.0 / ru)


@jit
def box_ellipse_distance(cx: float, cy: float, co: float, si: float, hl: float, hw: float, x: float, y: float,
                         a: float, b: float, ec: float, es: float, ia: float, ib: float, bound: float) -> float:
    """Distance [m] between a box and an ellipse; 0 if they overlap.

    Box: centre, cos/sin of its heading, half-extents; ellipse: centre, semi-axes a, b, cos/sin of
    its angle and 1/a, 1/b. The result is exact whenever it is <= ``bound`` (pass inf to always get
    the exact distance): faces and corners whose lower bound exceeds the best upper bound found so
    far or ``bound`` (plus :data:`SKIP_MARGIN`) are not solved for.
    """
    rx, ry = cx - x, cy - y
    lcx, lcy = ec * rx + es * ry, ec * ry - es * rx  # box centre in the ellipse frame
    ux, uy = ec * co + es * si, ec * si - es * co  # box heading in the ellipse frame
    hx, hy, wx, wy = hl * ux, hl * uy, -hw * uy, hw * ux  # half-length and half-width vectors
    qx = (lcx - hx - wx, lcx + hx - wx, lcx + hx + wx, lcx - hx + wx)  # corners, CCW
    qy = (lcy - hy - wy, lcy + hy - wy, lcy + hy + wy, lcy - hy + wy)
    # overlap: in the ellipse's unit-circle frame the box is a parallelogram; overlap iff it
    # contains the origin or comes within 1 of it
    inside = True
    near2 = math.inf
    inv_h = 1.0 / max(4.0 * ((hx * ia) ** 2 + (hy * ib) ** 2), 1e-300)  # 1 / squared edge lengths
    inv_w = 1.0 / max(4.0 * ((wx * ia) ** 2 + (wy * ib) ** 2), 1e-300)
    for k in range(4):
        j = (k + 1) % 4
        px, py = qx[k] * ia, qy[k] * ib
        ex, ey = qx[j] * ia - px, qy[j] * ib - py
        if ey * px - ex * py < 0.0:  # cross(edge, origin - corner) < 0: origin right of the edge
            inside = False
        t = min(max(-(ex * px + ey * py) * (inv_h if k % 2 == 0 else inv_w), 0.0), 1.0)
        px += t * ex
        py += t * ey
        near2 = min(near2, px * px + py * py)
    if inside or near2 <= 1.0:
        return 0.0
    # every corner is outside the ellipse
    small, big = min(a, b), max(a, b)
    b0 = _corner_bounds(qx[0], qy[0], ia, ib, small, big)
    b1 = _corner_bounds(qx[1], qy[1], ia, ib, small, big)
    b2 = _corner_bounds(qx[2], qy[2], ia, ib, small, big)
    b3 = _corner_bounds(qx[3], qy[3], ia, ib, small, big)
    lower = (b0[0], b1[0], b2[0], b3[0])
    limit = min(bound, b0[1], b1[1], b2[1], b3[1])
    best = math.inf
    # faces: the point of the ellipse farthest against the outward normal n, if it lies on the face;
    # its gap is n.(centre offset) - hn - h(n), h the ellipse's support function (small <= h <= big)
    for k in range(4):
        if k == 0:
            nx, ny, hn, ht = co, si, hl, hw  # front
        elif k == 1:
            nx, ny, hn, ht = -si, co, hw, hl  # left
        elif k == 2:
            nx, ny, hn, ht = -co, -si, hl, hw  # rear
        else:
            nx, ny, hn, ht = si, -co, hw, hl  # right
        proj = -(nx * rx + ny * ry) - hn
        if proj < small or proj - big > min(best, limit) + SKIP_MARGIN:
            continue
        mx, my = ec * nx + es * ny, ec * ny - es * nx  # n in the ellipse frame
        sup = math.sqrt((a * mx) ** 2 + (b * my) ** 2)
        gap = proj - sup
        if gap >= 0.0 and gap < best:
            sx, sy = -(a * a) * mx / sup, -(b * b) * my / sup  # support point, ellipse frame
            if abs(nx * (ec * sy + es * sx - ry) - ny * (ec * sx - es * sy - rx)) <= ht:
                best = gap
    # corners: exact distances (Newton) where their lower bounds do not rule them out
    for k in range(4):
        if lower[k] <= min(best, limit) + SKIP_MARGIN:
            best = min(best, point_ellipse_distance(qx[k], qy[k], a, b))
    return max(best, 0.0)


@jit
def box_box_distance(cxi: float, cyi: float, coi: float, sii: float, hli: float, hwi: float, cxj: float,
                     cyj: float, coj: float, sij: float, hlj: float, hwj: float) -> tuple[float, bool]:
    """Distance [m] and overlap flag of two boxes (separating-axis test on the 4 face normals; else the
    smallest corner-to-box distance of either box's corners)."""
    rc, rs = coi * coj + sii * sij, coi * sij - sii * coj  # heading of j in the frame of i
    dx, dy = cxj - cxi, cyj - cyi
    dix, diy = coi * dx + sii * dy, coi * dy - sii * dx  # centre of j in the frame of i
    djx, djy = -(coj * dx + sij * dy), -(coj * dy - sij * dx)  # centre of i in the frame of j
    ar, ai = abs(rc), abs(rs)
    if not (abs(dix) - hli - hlj * ar - hwj * ai > 0.0 or abs(diy) - hwi - hlj * ai - hwj * ar > 0.0
            or abs(djx) - hlj - hli * ar - hwi * ai > 0.0 or abs(djy) - hwj - hli * ai - hwi * ar > 0.0):
        return 0.0, True
    d2 = math.inf
    for k in range(4):
        sx = 1.0 if k == 1 or k == 2 else -1.0
        sy = 1.0 if k >= 2 else -1.0
        ox, oy = sx * hlj, sy * hwj  # corner of j in its frame -> frame of i
        d2 = min(d2, _outside2(dix + rc * ox - rs * oy, diy + rs * ox + rc * oy, hli, hwi))
        ox, oy = sx * hli, sy * hwi  # corner of i in its frame -> frame of j (rotation by -rel)
        d2 = min(d2, _outside2(djx + rc * ox + rs * oy, djy - rs * ox + rc * oy, hlj, hwj))
    return math.sqrt(d2), False


# -- batched kernel ------------------------------------------------------------------------------


@parallel_jit
def clearances_kernel(boxes: np.ndarray, obs: np.ndarray, dims: np.ndarray, obstacle: np.ndarray,
                      collision: np.ndarray, robots: np.ndarray, overlap: np.ndarray) -> None:
    """B worlds: boxes (B, N, 5) ``cx, cy, theta, half_length, half_width``, packed obstacles ``obs``
    (B, L) and ``dims`` (5,) (:func:`pack_obstacles`) -> obstacle (B, N) [m] distance to the nearest
    obstacle, collision (B, N) (obstacle <= 0), robots (B, N, N) [m] pairwise distances (+inf on the
    diagonal), overlap (B, N, N) (False on the diagonal).

    The world loop is written out here, not as a per-world function: passing the batch arrays to a
    function per world costs about as much as the work of a world of 3 robots.
    """
    kc, ke, kp, v, ks = dims[0], dims[1], dims[2], dims[3], dims[4]
    oe = _CIRCLE * kc  # offsets of the ellipses, polygons and segments in a row of obs
    op = oe + _ELLIPSE * ke
    pstride = 3 + 2 * v
    os_ = op + pstride * kp
    n = boxes.shape[1]
    trig = np.empty((boxes.shape[0], n, 2))  # cos, sin of each box's heading
    centre = np.empty((boxes.shape[0], ks + kp + ke))  # distances of a box's centre to the shapes
    for w in prange(boxes.shape[0]):
        for i in range(n):
            cx, cy, th = boxes[w, i, 0], boxes[w, i, 1], boxes[w, i, 2]
            hl, hw = boxes[w, i, 3], boxes[w, i, 4]
            co, si = math.cos(th), math.sin(th)
            trig[w, i, 0], trig[w, i, 1] = co, si
            best = math.inf
            for k in range(kc):  # exact right away (cheap)
                o = _CIRCLE * k
                best = min(best, box_circle_distance(cx, cy, co, si, hl, hw, obs[w, o], obs[w, o + 1], obs[w, o + 2]))
            if best <= 0.0 or ks + kp + ke == 0:
                obstacle[w, i] = best
                collision[w, i] = best <= 0.0
                continue
            # bounding circles of the box: circumscribed (lower bounds, with the slack) and inscribed
            # (upper bounds: the shape's distance to the inscribed disc, or to a point of the shape)
            reach = math.sqrt(hl * hl + hw * hw) + SKIP_MARGIN
            r_in = min(hl, hw)
            limit = best
            for k in range(ks):
                o = os_ + _SEGMENT * k
                dc = _point_segment_distance(cx, cy, obs[w, o], obs[w, o + 1], obs[w, o + 2], obs[w, o + 3])
                centre[w, k] = dc
                limit = min(limit, max(dc - r_in, 0.0))
            for k in range(kp):  # the vertex mean is a point of the polygon
                o = op + pstride * k
                dc = math.sqrt((cx - obs[w, o]) ** 2 + (cy - obs[w, o + 1]) ** 2)
                centre[w, ks + k] = dc
                limit = min(limit, max(dc - r_in, 0.0))
            for k in range(ke):  # the ellipse contains the disc of radius min(a, b)
                o = oe + _ELLIPSE * k
                dc = math.sqrt((cx - obs[w, o]) ** 2 + (cy - obs[w, o + 1]) ** 2)
                centre[w, ks + kp + k] = dc
                limit = min(limit, max(dc - min(obs[w, o + 2], obs[w, o + 3]) - r_in, 0.0))
            # exact distances of the shapes whose lower bound is within the limit
            for k in range(ks):
                if best <= 0.0:
                    break
                if centre[w, k] - reach <= limit:
                    o = os_ + _SEGMENT * k
                    d = box_segment_distance(cx, cy, co, si, hl, hw, obs[w, o], obs[w, o + 1], obs[w, o + 2],
                                             obs[w, o + 3])
                    best = min(best, d)
                    limit = min(limit, best)
            for k in range(kp):
                if best <= 0.0:
                    break
                o = op + pstride * k
                if centre[w, ks + k] - obs[w, o + 2] - reach <= limit:
                    best = min(best, box_polygon_distance(cx, cy, co, si, hl, hw, obs, w, o + 3, v))
                    limit = min(limit, best)
            for k in range(ke):
                if best <= 0.0:
                    break
                o = oe + _ELLIPSE * k
                a, b = obs[w, o + 2], obs[w, o + 3]
                if centre[w, ks + kp + k] - max(a, b) - reach <= limit:
                    d = box_ellipse_distance(cx, cy, co, si, hl, hw, obs[w, o], obs[w, o + 1], a, b, obs[w, o + 4],
                                             obs[w, o + 5], obs[w, o + 6], obs[w, o + 7], limit)
                    best = min(best, d)
                    limit = min(limit, best)
            obstacle[w, i] = best
            collision[w, i] = best <= 0.0
        for i in range(n):
            robots[w, i, i] = math.inf
            overlap[w, i, i] = False
            for j in range(i + 1, n):
                d, o_ = box_box_distance(boxes[w, i, 0], boxes[w, i, 1], trig[w, i, 0], trig[w, i, 1], boxes[w, i, 3],
                                         boxes[w, i, 4], boxes[w, j, 0], boxes[w, j, 1], trig[w, j, 0], trig[w, j, 1],
                                         boxes[w, j, 3], boxes[w, j, 4])
                robots[w, i, j] = robots[w, j, i] = d
                overlap[w, i, j] = overlap[w, j, i] = o_
