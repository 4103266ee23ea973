"""Exact early-out for the stock collision test of a fast road (:mod:`sb3_trustcomm.envs.fastsim.roads`).

Stock ``Road.step`` calls ``handle_collisions`` on O(N^2) pairs. Pairs that are too far apart are pruned by the road
mixin (:mod:`sb3_trustcomm.envs.fastsim.traffic`); for the remaining ones a cheap float re-computation,
:func:`surely_apart`, decides the stock separating-axis test, but only when it clears the decision boundary by a margin
(:data:`COLLISION_MARGIN`) many orders of magnitude above the rounding difference; otherwise it defers to the stock call.
"""

from __future__ import annotations

import math
from typing import Any

from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import RoadObject

__all__ = ["COLLISION_MARGIN", "surely_apart"]


COLLISION_MARGIN: float = 1e-9
"""Relative margin of :func:`surely_apart` (see there); float rounding differences are ~1e-15 relative."""

_STOCK_VELOCITY = (Vehicle.velocity, RoadObject.velocity)
_STOCK_GEOMETRY: dict[type, bool] = {}


def _stock_geometry(cls: type) -> bool:
    """Whether ``cls`` uses the stock collision code and geometry that :func:`surely_apart` recomputes."""
    ok = _STOCK_GEOMETRY.get(cls)
    if ok is None:
        ok = _STOCK_GEOMETRY[cls] = (
            cls.handle_collisions is RoadObject.handle_collisions
            and cls._is_colliding is RoadObject._is_colliding
            and cls.polygon is RoadObject.polygon
            and cls.direction is RoadObject.direction
            and cls.velocity in _STOCK_VELOCITY
        )
    return ok


def surely_apart(a: Any, b: Any, dt: float) -> bool:
    """True only if stock ``a.handle_collisions(b, dt)`` has no effect because its separating-axis test
    (``utils.are_polygons_intersecting(a.polygon(), b.polygon(), a.velocity * dt, b.velocity * dt)``) returns
    "not intersecting" and "will not intersect". False means "don't know": the caller runs the stock call.

    The stock test projects both polygons (and ``a``'s displacement relative to ``b``) on the unit normals of their
    edges, i.e. on ``±(cos h, sin h)`` and ``±(-sin h, cos h)`` of either heading. A positive interval gap on one axis
    sets ``intersecting = False`` (static polygons) and ``will_intersect = False`` (a's interval swept by the relative
    displacement, which contains the static one), and then ``handle_collisions`` does nothing. We recompute those gaps in
    Python floats from the same positions, headings, sizes and speeds; they differ from the stock numpy ones by
    rounding only: a few ulps of the coordinates (``scale``) plus the stock normal's direction error (a few ulps of
    ``scale`` over the shortest edge) times the pair's extent (``local``). A gap above
    ``COLLISION_MARGIN * scale * (1 + local / shortest edge)`` -- many orders of magnitude above that -- is therefore
    positive for stock too. Non-stock classes, non-finite values and edges shorter than 1 cm are never decided here.
    """
    if not (_stock_geometry(type(a)) and _stock_geometry(type(b))):
        return False
    try:
        ax, ay = float(a.position[0]), float(a.position[1])
        bx, by = float(b.position[0]), float(b.position[1])
        ha, hb = float(a.heading), float(b.heading)
        la, wa, lb, wb = float(a.LENGTH) / 2, float(a.WIDTH) / 2, float(b.LENGTH) / 2, float(b.WIDTH) / 2
        da, db = float(a.speed) * float(dt), float(b.speed) * float(dt)
    except (TypeError, ValueError, IndexError):
        return False
    shortest = min(la, wa, lb, wb)
    local = abs(ax - bx) + abs(ay - by) + la + wa + lb + wb + abs(da) + abs(db)
    scale = 1.0 + abs(ax) + abs(ay) + abs(bx) + abs(by) + local + abs(ha) + abs(hb)
    if not (math.isfinite(scale) and shortest >= 0.005):
        return False
    eps = COLLISION_MARGIN * scale * (1.0 + local / shortest)
    ca, sa, cb, sb = math.cos(ha), math.sin(ha), math.cos(hb), math.sin(hb)
    rx, ry = da * ca - db * cb, da * sa - db * sb  # a's displacement relative to b
    for nx, ny in ((ca, sa), (-sa, ca), (cb, sb), (-sb, cb)):
        ra = la * abs(ca * nx + sa * ny) + wa * abs(-sa * nx + ca * ny)  # half extent of a on the axis
        rb = lb * abs(cb * nx + sb * ny) + wb * abs(-sb * nx + cb * ny)
        pa, pb = ax * nx + ay * ny, bx * nx + by * ny
        min_a, max_a, min_b, max_b = pa - ra, pa + ra, pb - rb, pb + rb
        if max(min_b - max_a, min_a - max_b) <= eps:
            continue
        vp = rx * nx + ry * ny
        if vp < 0:
            min_a += vp
        else:
            max_a += vp
        if max(min_b - max_a, min_a - max_b) > eps:
            return True
    return False
