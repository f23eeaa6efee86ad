"""Ray casting and the sonar update (:func:`formation_env.geometry.cast_rays`, :func:`formation_env.sonar.sense`).

For every world b, robot n and origin g, :func:`trace_world` casts the ``Rr`` rays that share the
origin (the rays of a sonar cone: direction ``ray_rot[r] * bore`` as complex numbers) against the
world's circles, ellipses, convex polygons, segments and the other robots' oriented boxes (never
the ray's own robot), and keeps the nearest hit over all of them: its distance, the |cos| of the
incidence angle of the winning ray at the hit and the index of the robot hit (-1 for anything else).

Conventions (the same as the plain-Python :func:`formation_env.geometry.cast_ray_reference`):

* exact intersections: circles and ellipses (in the ellipse's unit-circle frame) by the quadratic,
  convex polygons by half-plane clipping with unit inward edge normals, boxes by slabs, segments
  by two cross products;
* a ray that starts inside (or on) a solid shape (circle, ellipse, polygon, other robot's box)
  hits it at distance 0 with cos 1;
* a ray grazing a box face or a segment exactly along its line misses it (zero measure); misses
  are ``inf``; the inert shapes that pad worlds (placed at ``geometry.FAR``) are never in range;
* ties between equal distances go to the lowest ray index, then to the first shape type (circle,
  ellipse, polygon, segment, box), then to the first shape of that type.

Speed: per origin, pass 1 computes each ray's nearest distance with few branches; pass 2 casts
only the winning ray again to find what it hit (the same arithmetic, so the same value). A shape
is skipped when its bounding disc (a segment: the segment itself) lies beyond the range limit or
beyond every ray's nearest hit so far, behind the origin, or outside the wedge spanned by the
first and last rays (when the rays form a cone: offsets increasing and within +-90 degrees of the
boresight). The tests keep a relative margin of 1e-9, so skipping never changes a result.

Layout of the packed arrays (built by :func:`pack_scene`, cached on the Scene):
circles ``(B, Kc, 4)`` = ``cx, cy, r^2, r``; ellipses ``(B, Ke, 7)`` = ``cx, cy, cos, sin, 1/a,
1/b, max(a, b)``; polygons ``(B, Kp, V, 4)`` = vertex ``x, y`` and the unit inward normal ``nx,
ny`` of the edge that starts there (0 for zero-length edges) with their bounding discs ``(B, Kp,
3)`` = ``cx, cy, R``; segments ``(B, Ks, 4)`` = ``x0, y0, x1, y1``. Robot boxes are ``(B, N, 5)``
= ``cx, cy, theta, half_length, half_width``. SI units (m, rad).

Precision: the kernels are generic in the float type. Given float32 geometry (origins,
directions, scene, boxes) numba compiles a float32 specialization whose intersection arithmetic is
float32 (the bookkeeping of the nearest hit stays float64). On one core at B = 4096 it was not
faster than float64 (see :func:`formation_env.geometry.cast_rays`), so the callers use float64
unless float32 is asked for.
"""

from __future__ import annotations

import math

import numpy as np

from formation_env.kernels import jit, parallel_jit, prange

__all__ = [
    "NOISE_NONE",
    "NOISE_PROPORTIONAL",
    "NOISE_CUBIC",
    "pack_scene",
    "trace_world",
    "cast_kernel",
    "sense_kernel",
]

NOISE_NONE, NOISE_PROPORTIONAL, NOISE_CUBIC = 0, 1, 2
"""Codes of the sonar noise models in ``consts[0]`` of :func:`sense_kernel`."""

# float32 constants: exact in float64 as well, and they keep float32 arithmetic in float32
_ZERO = np.float32(0.0)
_ONE = np.float32(1.0)
_INF = np.float32(np.inf)
_MARGIN = 1e-9  # relative slack of the skip tests


def pack_scene(circles: np.ndarray, ellipses: np.ndarray, polygons: np.ndarray, segments: np.ndarray,
               dtype: type = np.float64) -> tuple[np.ndarray, ...]:
    """Scene arrays (B, Kc, 3), (B, Ke, 5), (B, Kp, V, 2), (B, Ks, 4) -> (circ, ell, poly, pbound, seg).

    The layout is described in the module doc; the arrays are C-contiguous, of ``dtype``; callers
    must not modify them (they are cached on the Scene).
    """
    circ = np.empty(circles.shape[:-1] + (4,), dtype=np.float64)
    circ[..., :2] = circles[..., :2]
    circ[..., 2] = circles[..., 2] * circles[..., 2]
    circ[..., 3] = circles[..., 2]
    ell = np.empty(ellipses.shape[:-1] + (7,), dtype=np.float64)
    ell[..., :2] = ellipses[..., :2]
    ell[..., 2] = np.cos(ellipses[..., 4])
    ell[..., 3] = np.sin(ellipses[..., 4])
    ell[..., 4] = 1.0 / ellipses[..., 2]
    ell[..., 5] = 1.0 / ellipses[..., 3]
    ell[..., 6] = np.maximum(ellipses[..., 2], ellipses[..., 3])
    nxt = np.roll(polygons, -1, axis=2)
    ex, ey = nxt[..., 0] - polygons[..., 0], nxt[..., 1] - polygons[..., 1]
    length = np.hypot(ex, ey)
    degenerate = length <= 1e-12 * (1.0 + np.abs(polygons).max(axis=-1, initial=0.0))
    safe = np.where(degenerate, 1.0, length)
    poly = np.empty(polygons.shape[:-1] + (4,), dtype=np.float64)
    poly[..., :2] = polygons
    poly[..., 2] = np.where(degenerate, 0.0, -ey / safe)  # CCW polygon: the inward normal is the left one
    poly[..., 3] = np.where(degenerate, 0.0, ex / safe)
    pbound = np.zeros(polygons.shape[:2] + (3,), dtype=np.float64)
    if polygons.shape[2]:
        centre = polygons.mean(axis=2)
        pbound[..., :2] = centre
        pbound[..., 2] = np.hypot(*(polygons - centre[:, :, None]).transpose(3, 0, 1, 2)).max(axis=-1)
    seg = np.asarray(segments, dtype=np.float64)
    # writable on purpose: numba's dispatcher types read-only arrays on a slower path
    return tuple(np.array(a, dtype=dtype, order="C") for a in (circ, ell, poly, pbound, seg))


# ---------------------------------------------------------------------------------------------
# One ray against one shape (distance or inf), and the skip tests of a whole shape
# ---------------------------------------------------------------------------------------------


@jit
def _circle_t(wx, wy, cc, dx, dy):  # noqa: ANN001, ANN202
    """Ray (unit d) from outside a circle: entry distance or inf. w = centre - origin, cc = |w|^2 - r^2 > 0."""
    bp = wx * dx + wy * dy
    t = bp - np.sqrt(bp * bp - cc)  # NaN when the line misses the circle
    return t if t >= _ZERO else _INF


@jit
def _ellipse_t(px, py, cq, ca, sa, ia, ib, dx, dy):  # noqa: ANN001, ANN202
    """Ray from outside an ellipse, in its unit-circle frame (p = centre - origin there, cq = |p|^2 - 1 > 0)."""
    qx = (ca * dx + sa * dy) * ia
    qy = (ca * dy - sa * dx) * ib
    aq = qx * qx + qy * qy
    bq = qx * px + qy * py
    t = (bq - np.sqrt(bq * bq - aq * cq)) / aq
    return t if t >= _ZERO else _INF


@jit
def _circle_local(circ, b, k, ox, oy):  # noqa: ANN001, ANN202
    """Circle (b, k) seen from origin o: (wx, wy, cc), w = centre - o, cc = |w|^2 - r^2 (<= 0: o inside;
    ``circ[..., 2]`` holds r^2)."""
    wx = circ[b, k, 0] - ox
    wy = circ[b, k, 1] - oy
    return wx, wy, wx * wx + wy * wy - circ[b, k, 2]


@jit
def _ellipse_local(ell, b, k, ox, oy):  # noqa: ANN001, ANN202
    """Ellipse (b, k) seen from origin o in its unit-circle frame: (px, py, cq, ca, sa, ia, ib), p = centre - o
    there, cq = |p|^2 - 1 (<= 0: o inside), (ca, sa) its axis direction, (ia, ib) the inverse semi-axes."""
    rx = ell[b, k, 0] - ox
    ry = ell[b, k, 1] - oy
    ca = ell[b, k, 2]
    sa = ell[b, k, 3]
    ia = ell[b, k, 4]
    ib = ell[b, k, 5]
    px = (ca * rx + sa * ry) * ia
    py = (ca * ry - sa * rx) * ib
    return px, py, px * px + py * py - _ONE, ca, sa, ia, ib


@jit
def _segment_local(seg, b, k, ox, oy):  # noqa: ANN001, ANN202
    """End points of segment (b, k) relative to origin o: (w0x, w0y, w1x, w1y)."""
    return seg[b, k, 0] - ox, seg[b, k, 1] - oy, seg[b, k, 2] - ox, seg[b, k, 3] - oy


@jit
def _polygon_t(poly, b, k, ox, oy, dx, dy):  # noqa: ANN001, ANN202
    """Ray vs convex polygon (b, k) by half-plane clipping: (distance or inf, entering edge or -1)."""
    enter = -_INF
    leave = _INF
    edge = -1
    for e in range(poly.shape[2]):
        nx = poly[b, k, e, 2]
        ny = poly[b, k, e, 3]
        if nx == _ZERO and ny == _ZERO:  # zero-length edge
            continue
        num = nx * (poly[b, k, e, 0] - ox) + ny * (poly[b, k, e, 1] - oy)
        den = nx * dx + ny * dy
        if den > _ZERO:
            rt = num / den
            if rt > enter:
                enter = rt
                edge = e
        elif den < _ZERO:
            leave = min(leave, num / den)
        elif num > _ZERO:  # parallel to the edge, outside its half-plane
            return _INF, -1
    t = max(enter, _ZERO)
    if t <= leave:
        return t, edge
    return _INF, -1


@jit
def _segment_t(w0x, w0y, w1x, w1y, tnum, dx, dy):  # noqa: ANN001, ANN202
    """Ray vs segment (w0, w1: end points - origin, tnum = w0 x w1): distance or inf."""
    c0 = w0x * dy - w0y * dx
    c1 = w1x * dy - w1y * dx
    t = tnum / (c0 - c1)  # inf / NaN when the ray is parallel to the segment
    return t if (c0 * c1 <= _ZERO) & (t >= _ZERO) else _INF


@jit
def _box_local(boxes, bcs, b, j, ox, oy):  # noqa: ANN001, ANN202
    """Origin o in the frame of robot box (b, j): (u, w, c, s), (c, s) = cos, sin of its heading."""
    rx = ox - boxes[b, j, 0]
    ry = oy - boxes[b, j, 1]
    c = bcs[b, j, 0]
    s = bcs[b, j, 1]
    return c * rx + s * ry, c * ry - s * rx, c, s


@jit
def _slab(p, d, half):  # noqa: ANN001, ANN202
    """A ray along one box axis (position p, direction component d) against the slab |x| < half:
    (entry, exit) ray parameters and False when the ray runs parallel to the slab outside it."""
    if d != _ZERO:
        inv = _ONE / d
        a1 = (-half - p) * inv
        a2 = (half - p) * inv
        return min(a1, a2), max(a1, a2), True
    return -_INF, _INF, -half < p < half


@jit
def _box_t(u, w, c, s, hl, hw, dx, dy):  # noqa: ANN001, ANN202
    """Ray vs box by slabs; (u, w): origin in the box frame, (c, s): the box heading. (distance or inf, axis)."""
    enter_u, leave_u, inside_u = _slab(u, c * dx + s * dy, hl)
    if not inside_u:
        return _INF, 0
    enter_w, leave_w, inside_w = _slab(w, c * dy - s * dx, hw)
    if not inside_w:
        return _INF, 0
    t = max(max(enter_u, enter_w), _ZERO)
    if t <= min(leave_u, leave_w):
        return t, (0 if enter_u >= enter_w else 1)
    return _INF, 0


@jit
def _disc_out(wx, wy, rad, limit, cone, e1x, e1y, e2x, e2y, ux, uy):  # noqa: ANN001, ANN202
    """True if no ray can hit the disc (centre - origin w, radius rad) at a distance <= limit.

    With ``cone`` the rays lie in the wedge from e1 to e2 (counter-clockwise) around u.
    """
    m = rad + _MARGIN * (rad + abs(wx) + abs(wy))
    lim = limit + m
    if wx * wx + wy * wy > lim * lim:
        return True
    if cone:
        if wx * ux + wy * uy < -m or e1x * wy - e1y * wx < -m or e2x * wy - e2y * wx > m:
            return True
    return False


@jit
def _segment_out(w0x, w0y, w1x, w1y, limit, cone, e1x, e1y, e2x, e2y, ux, uy):  # noqa: ANN001, ANN202
    """True if no ray can hit the segment (end points - origin w0, w1) at a distance <= limit."""
    m = _MARGIN * (abs(w0x) + abs(w0y) + abs(w1x) + abs(w1y))
    if cone:
        if w0x * ux + w0y * uy < -m and w1x * ux + w1y * uy < -m:  # behind
            return True
        if e1x * w0y - e1y * w0x < -m and e1x * w1y - e1y * w1x < -m:  # right of the first ray
            return True
        if e2x * w0y - e2y * w0x > m and e2x * w1y - e2y * w1x > m:  # left of the last ray
            return True
    # beyond the limit: the distance to the segment's line, |w0 x w1| / |p1 - p0|, is a lower bound
    ex = w1x - w0x
    ey = w1y - w0y
    tnum = w0x * w1y - w0y * w1x
    lim = limit * (1.0 + _MARGIN) + m
    return tnum * tnum > lim * lim * (ex * ex + ey * ey)


# ---------------------------------------------------------------------------------------------
# All origins of one world
# ---------------------------------------------------------------------------------------------


@jit
def trace_world(b, origins, bore, active, ray_rot, rmax, circ, ell, poly, pbound, seg, boxes,  # noqa: ANN001, ANN201
                robots, details, dirs, bcs, dist, cos_inc, hit_robot):
    """Nearest hits of the rays of every origin of world b (the shared core of both kernels).

    origins (B, N, G, 2); bore (B, N, G, 2) unit boresight directions or (B, N, G, 1) angles [rad];
    active (N, G) bool: origins to cast from (the others' outputs are left as they are); ray_rot
    (Rr, 2) cos, sin of the rays' rotations about the boresight; rmax (N,) [m]: farther hits are
    misses; ``robots``: whether the other robots' boxes are obstacles; without ``details`` only the
    distance is computed (cos_inc 1, hit_robot -1). Scratch: dirs (B, Rr, 2), bcs (B, N, 3).
    Writes dist, cos_inc (float64) and hit_robot (int64) (B, N, G) of world b: (inf, 1, -1) for
    no hit; cos 1 for a hit at distance 0.
    """
    nr, ng = origins.shape[1], origins.shape[2]
    rr = ray_rot.shape[0]
    angles = bore.shape[3] == 1
    nrob = nr if robots else 0
    cone = True  # the rays fan out counter-clockwise within +-90 degrees of the boresight
    for r in range(rr):
        if not ray_rot[r, 0] > _ZERO:
            cone = False
        if r > 0 and ray_rot[r - 1, 0] * ray_rot[r, 1] - ray_rot[r - 1, 1] * ray_rot[r, 0] < _ZERO:
            cone = False
    for j in range(nrob):
        bcs[b, j, 0] = np.cos(boxes[b, j, 2])
        bcs[b, j, 1] = np.sin(boxes[b, j, 2])
        bcs[b, j, 2] = np.sqrt(boxes[b, j, 3] * boxes[b, j, 3] + boxes[b, j, 4] * boxes[b, j, 4])
    for n in range(nr):
        for g in range(ng):
            if not active[n, g]:
                continue
            ox = origins[b, n, g, 0]
            oy = origins[b, n, g, 1]
            if angles:
                ux = np.cos(bore[b, n, g, 0])
                uy = np.sin(bore[b, n, g, 0])
            else:
                ux = bore[b, n, g, 0]
                uy = bore[b, n, g, 1]
            for r in range(rr):
                rc = ray_rot[r, 0]
                rs = ray_rot[r, 1]
                dirs[b, r, 0] = rc * ux - rs * uy
                dirs[b, r, 1] = rc * uy + rs * ux
            e1x = dirs[b, 0, 0]
            e1y = dirs[b, 0, 1]
            e2x = dirs[b, rr - 1, 0]
            e2y = dirs[b, rr - 1, 1]
            limit = rmax[n]  # no ray can use a hit farther than this
            # pass 1: the nearest distance over all rays and shapes, and the lowest ray index that
            # reaches it (any shape order gives the same; the other robots, likely near, come first)
            best = np.inf
            ray = rr
            for j in range(nrob):
                if j == n:
                    continue
                if _disc_out(boxes[b, j, 0] - ox, boxes[b, j, 1] - oy, bcs[b, j, 2], limit, cone, e1x, e1y, e2x,
                             e2y, ux, uy):
                    continue
                u, w, c, s = _box_local(boxes, bcs, b, j, ox, oy)
                hl = boxes[b, j, 3]
                hw = boxes[b, j, 4]
                for r in range(rr):
                    t = _box_t(u, w, c, s, hl, hw, dirs[b, r, 0], dirs[b, r, 1])[0]
                    if t < best or (t == best and r < ray):
                        best, ray = t, r
                limit = min(limit, best)
            for k in range(circ.shape[1]):
                wx, wy, cc = _circle_local(circ, b, k, ox, oy)
                if _disc_out(wx, wy, circ[b, k, 3], limit, cone, e1x, e1y, e2x, e2y, ux, uy):
                    continue
                for r in range(rr):
                    t = _ZERO if cc <= _ZERO else _circle_t(wx, wy, cc, dirs[b, r, 0], dirs[b, r, 1])
                    if t < best or (t == best and r < ray):
                        best, ray = t, r
                limit = min(limit, best)
            for k in range(ell.shape[1]):
                if _disc_out(ell[b, k, 0] - ox, ell[b, k, 1] - oy, ell[b, k, 6], limit, cone, e1x, e1y, e2x, e2y,
                             ux, uy):
                    continue
                px, py, cq, ca, sa, ia, ib = _ellipse_local(ell, b, k, ox, oy)
                for r in range(rr):
                    t = _ZERO if cq <= _ZERO else _ellipse_t(px, py, cq, ca, sa, ia, ib, dirs[b, r, 0], dirs[b, r, 1])
                    if t < best or (t == best and r < ray):
                        best, ray = t, r
                limit = min(limit, best)
            for k in range(poly.shape[1]):
                if _disc_out(pbound[b, k, 0] - ox, pbound[b, k, 1] - oy, pbound[b, k, 2], limit, cone, e1x, e1y,
                             e2x, e2y, ux, uy):
                    continue
                for r in range(rr):
                    t = _polygon_t(poly, b, k, ox, oy, dirs[b, r, 0], dirs[b, r, 1])[0]
                    if t < best or (t == best and r < ray):
                        best, ray = t, r
                limit = min(limit, best)
            for k in range(seg.shape[1]):
                w0x, w0y, w1x, w1y = _segment_local(seg, b, k, ox, oy)
                if _segment_out(w0x, w0y, w1x, w1y, limit, cone, e1x, e1y, e2x, e2y, ux, uy):
                    continue
                tnum = w0x * w1y - w0y * w1x
                for r in range(rr):
                    t = _segment_t(w0x, w0y, w1x, w1y, tnum, dirs[b, r, 0], dirs[b, r, 1])
                    if t < best or (t == best and r < ray):
                        best, ray = t, r
                limit = min(limit, best)
            if not best <= rmax[n]:
                dist[b, n, g] = np.inf
                cos_inc[b, n, g] = 1.0
                hit_robot[b, n, g] = -1
                continue
            if not details:
                dist[b, n, g] = best
                cos_inc[b, n, g] = 1.0
                hit_robot[b, n, g] = -1
                continue
            # pass 2: which shape the winning ray hit (the first one at its distance)
            dx = dirs[b, ray, 0]
            dy = dirs[b, ray, 1]
            kind = -1
            hit = 0
            aux = 0
            t_hit = np.inf
            for k in range(circ.shape[1]):
                wx, wy, cc = _circle_local(circ, b, k, ox, oy)
                if _disc_out(wx, wy, circ[b, k, 3], best, True, dx, dy, dx, dy, dx, dy):
                    continue
                t = _ZERO if cc <= _ZERO else _circle_t(wx, wy, cc, dx, dy)
                if t < t_hit:
                    t_hit, kind, hit = t, 0, k
            for k in range(ell.shape[1]):
                if _disc_out(ell[b, k, 0] - ox, ell[b, k, 1] - oy, ell[b, k, 6], best, True, dx, dy, dx, dy, dx, dy):
                    continue
                px, py, cq, ca, sa, ia, ib = _ellipse_local(ell, b, k, ox, oy)
                t = _ZERO if cq <= _ZERO else _ellipse_t(px, py, cq, ca, sa, ia, ib, dx, dy)
                if t < t_hit:
                    t_hit, kind, hit = t, 1, k
            for k in range(poly.shape[1]):
                if _disc_out(pbound[b, k, 0] - ox, pbound[b, k, 1] - oy, pbound[b, k, 2], best, True, dx, dy, dx, dy,
                             dx, dy):
                    continue
                t, e = _polygon_t(poly, b, k, ox, oy, dx, dy)
                if t < t_hit:
                    t_hit, kind, hit, aux = t, 2, k, e
            for k in range(seg.shape[1]):
                w0x, w0y, w1x, w1y = _segment_local(seg, b, k, ox, oy)
                if _segment_out(w0x, w0y, w1x, w1y, best, True, dx, dy, dx, dy, dx, dy):
                    continue
                t = _segment_t(w0x, w0y, w1x, w1y, w0x * w1y - w0y * w1x, dx, dy)
                if t < t_hit:
                    t_hit, kind, hit = t, 3, k
            for j in range(nrob):
                if j == n:
                    continue
                if _disc_out(boxes[b, j, 0] - ox, boxes[b, j, 1] - oy, bcs[b, j, 2], best, True, dx, dy, dx, dy, dx,
                             dy):
                    continue
                u, w, c, s = _box_local(boxes, bcs, b, j, ox, oy)
                t, a = _box_t(u, w, c, s, boxes[b, j, 3], boxes[b, j, 4], dx, dy)
                if t < t_hit:
                    t_hit, kind, hit, aux = t, 4, j, a
            dist[b, n, g] = best
            hit_robot[b, n, g] = hit if kind == 4 else -1
            if not best > 0.0:
                cos_inc[b, n, g] = 1.0
                continue
            # |cos| between the winning ray and the surface normal at the hit
            dx = float(dx)
            dy = float(dy)
            if kind == 0:
                nx = ox + best * dx - circ[b, hit, 0]
                ny = oy + best * dy - circ[b, hit, 1]
            elif kind == 1:
                ca = float(ell[b, hit, 2])
                sa = float(ell[b, hit, 3])
                ia = float(ell[b, hit, 4])
                ib = float(ell[b, hit, 5])
                hx = ox + best * dx - ell[b, hit, 0]
                hy = oy + best * dy - ell[b, hit, 1]
                lx = (ca * hx + sa * hy) * ia * ia  # gradient of the implicit function, ellipse frame
                ly = (ca * hy - sa * hx) * ib * ib
                nx = ca * lx - sa * ly
                ny = sa * lx + ca * ly
            elif kind == 2:
                nx = float(poly[b, hit, aux, 2])
                ny = float(poly[b, hit, aux, 3])
            elif kind == 3:
                nx = -(float(seg[b, hit, 3]) - float(seg[b, hit, 1]))
                ny = float(seg[b, hit, 2]) - float(seg[b, hit, 0])
            elif aux == 0:  # a box face across its heading
                nx = float(bcs[b, hit, 0])
                ny = float(bcs[b, hit, 1])
            else:
                nx = -float(bcs[b, hit, 1])
                ny = float(bcs[b, hit, 0])
            ci = abs(nx * dx + ny * dy) / math.sqrt(nx * nx + ny * ny)
            cos_inc[b, n, g] = ci if ci <= 1.0 else 1.0  # rounding above 1, or a zero normal (NaN)


# ---------------------------------------------------------------------------------------------
# Kernels
# ---------------------------------------------------------------------------------------------


@parallel_jit
def cast_kernel(origins, bore, ray_rot, rmax, circ, ell, poly, pbound, seg, boxes, robots,  # noqa: ANN001, ANN201
                dist, cos_inc, hit_robot):
    """Nearest hits of B x N x G ray origins, written into dist, cos_inc (float64) and hit_robot (int64).

    Arguments as in :func:`trace_world`; the scene arrays and boxes as in the module doc.
    """
    nb, nr, ng = origins.shape[0], origins.shape[1], origins.shape[2]
    rr = ray_rot.shape[0]
    active = np.ones((nr, ng), dtype=np.bool_)
    dirs = np.empty((nb, rr, 2), dtype=ray_rot.dtype)
    bcs = np.empty((nb, nr, 3), dtype=boxes.dtype)
    for b in prange(nb):
        trace_world(b, origins, bore, active, ray_rot, rmax, circ, ell, poly, pbound, seg, boxes, robots, True,
                    dirs, bcs, dist, cos_inc, hit_robot)


@parallel_jit
def sense_kernel(poses, boxes, circ, ell, poly, pbound, seg, ray_rot, sensor, consts, steps, ratio,  # noqa: ANN001, ANN201
                 z, u, previous, ranges, fired, true_ranges):
    """One sonar update of B worlds x N robots x S transducers (:func:`formation_env.sonar.sense`).

    Args:
        poses: (B, N, 3) x, y, theta; boxes: (B, N, 5); circ ... seg: the scene (module doc). The
            float type of ``poses`` is that of the intersection arithmetic.
        ray_rot: (Rr, 2) cos, sin of the cone's ray offsets.
        sensor: (N, S, 9) float64 transducer position in the body frame x, y [m], cos, sin of its
            mounting angle, range_min, range_max [m], valid (0/1), firing rank among the robot's
            valid transducers, number of valid transducers (>= 1).
        consts: (8,) float64 noise model code (``NOISE_*``), sigma_min, sigma_rel, cubic_coeff,
            dropout_probability, cos(dropout_critical_angle), firing mode (0 all, 1 sequential),
            tolerance of the firing schedule (fraction of fire_interval).
        steps: (B,) int64 step index (0: full scan); ratio: dt / fire_interval.
        z, u: (B, N, S) standard normal and uniform draws; previous: (B, N, S) float64 or None.
        ranges, fired, true_ranges: outputs (B, N, S) float64, bool, float64.

    Returns:
        The smallest step index if it is negative (then nothing is computed), else 0.
    """
    nb, nr, ns = z.shape[0], z.shape[1], z.shape[2]
    low = 0
    for b in range(nb):
        low = min(low, steps[b])
    if low < 0:
        return low
    rr = ray_rot.shape[0]
    model = int(consts[0])
    sigma_min = consts[1]
    sigma_rel = consts[2]
    cubic = consts[3]
    p_drop = consts[4]
    cos_crit = consts[5]
    sequential = consts[6] != 0.0
    eps = consts[7]
    active = np.empty((nr, ns), dtype=np.bool_)
    rmax = np.empty(nr)
    for n in range(nr):
        rmax[n] = sensor[n, 0, 5]
        for k in range(ns):
            active[n, k] = sensor[n, k, 6] != 0.0
    origins = np.empty((nb, nr, ns, 2), dtype=poses.dtype)
    bore = np.empty((nb, nr, ns, 2), dtype=poses.dtype)
    dist = np.empty((nb, nr, ns))
    cos_inc = np.empty((nb, nr, ns))
    hit = np.empty((nb, nr, ns), dtype=np.int64)
    dirs = np.empty((nb, rr, 2), dtype=ray_rot.dtype)
    bcs = np.empty((nb, nr, 3), dtype=boxes.dtype)
    for b in prange(nb):
        for n in range(nr):  # transducer positions and boresights in the world frame
            x = float(poses[b, n, 0])
            y = float(poses[b, n, 1])
            c = math.cos(poses[b, n, 2])
            s = math.sin(poses[b, n, 2])
            for k in range(ns):
                mx = sensor[n, k, 0]
                my = sensor[n, k, 1]
                mc = sensor[n, k, 2]
                ms = sensor[n, k, 3]
                origins[b, n, k, 0] = x + (c * mx - s * my)
                origins[b, n, k, 1] = y + (c * my + s * mx)
                bore[b, n, k, 0] = c * mc - s * ms
                bore[b, n, k, 1] = c * ms + s * mc
        trace_world(b, origins, bore, active, ray_rot, rmax, circ, ell, poly, pbound, seg, boxes, True, p_drop > 0.0,
                    dirs, bcs, dist, cos_inc, hit)
        step = steps[b]
        seq = sequential and step != 0
        n_prev = 0
        n_new = 0
        if seq:
            n_prev = np.int64(math.floor(max(step - 1, 0) * ratio + eps))
            n_new = np.int64(math.floor(step * ratio + eps)) - n_prev
        for n in range(nr):
            for k in range(ns):
                rmin = sensor[n, k, 4]
                rhi = sensor[n, k, 5]
                if not active[n, k]:  # padded transducer
                    ranges[b, n, k] = rhi
                    true_ranges[b, n, k] = rhi
                    fired[b, n, k] = False
                    continue
                fires = True
                if seq:
                    fires = (np.int64(sensor[n, k, 7]) - n_prev) % np.int64(sensor[n, k, 8]) < n_new
                t = dist[b, n, k]  # inf beyond range_max
                echo = t <= rhi
                r = min(t, rhi)
                true_ranges[b, n, k] = max(r, rmin)
                if model == NOISE_PROPORTIONAL:
                    r = r + max(sigma_rel * r, sigma_min) * z[b, n, k]
                elif model == NOISE_CUBIC:
                    r = r + math.sqrt(cubic * r * r * r) * z[b, n, k]
                if p_drop > 0.0 and not (cos_inc[b, n, k] >= cos_crit or u[b, n, k] >= p_drop):
                    echo = False
                fired[b, n, k] = fires
                if fires:
                    ranges[b, n, k] = min(max(r, rmin), rhi) if echo else rhi
                elif previous is None:
                    ranges[b, n, k] = rhi
                else:
                    ranges[b, n, k] = previous[b, n, k]
    return 0
