"""Wrapping of one straight path segment over a surface, vectorized over segments.

Each function takes the segment end points ``p1``, ``p2`` of shape (K, 3) in the wrap object's
own frame and returns a :class:`SegmentWrap`: per segment a status, the two tangent points (in
the wrap frame) and the length of the path on the surface.

When a segment wraps is decided as in OpenSim (``WrapCylinder``/``WrapSphere`` ``wrapLine``):

- an end point inside the surface: no wrap (status ``INSIDE``);
- spheres and ellipsoids wrap only a segment that cuts them (``MANDATORY``); a quadrant only
  picks the side the path goes around;
- cylinders, unconstrained (quadrant ``all``): only a segment that cuts the (infinite)
  cylinder wraps (``MANDATORY``); constrained to a quadrant (axis ``a``, sign ``s``): if an end
  point lies on the active side, the segment wraps if it cuts the cylinder (``MANDATORY``) or
  if its end points lie on opposite sides and its closest approach lies on the inactive side
  (``WRAPPED``); if neither end point lies on the active side, it always wraps around the
  active side (``WRAPPED``);
- a cylinder wrap whose two tangent points both lie beyond the cylinder's length: no wrap.

Where it wraps, the path is the exact shortest path over the surface (not OpenSim's iterative
approximation of it): on a cylinder the helix that unrolls to a straight line, on a sphere the
great-circle arc. The winding is the shorter one (unconstrained) or the one whose arc lies on the
active side of the quadrant (constrained). Because the path is a true local shortest path, the
derivative of its length with respect to the end points is the sum of the straight parts'
directions (the envelope theorem), which :mod:`thumbopt.model.paths` uses for moment arms.

The geometry is computed by the compiled scalar functions of :mod:`thumbopt.model._path_kernel`
(the path kernel calls them for each candidate segment of each posture); the functions here
apply them to arrays of segments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.model import _path_kernel as K

NO_WRAP = K.NO_WRAP
INSIDE = K.INSIDE
WRAPPED = K.WRAPPED
MANDATORY = K.MANDATORY


@dataclass(frozen=True)
class SegmentWrap:
    """status (K,) int; t1, t2 (K, 3) tangent points in the wrap frame; surface_length_m (K,)."""

    status: np.ndarray
    t1: np.ndarray
    t2: np.ndarray
    surface_length_m: np.ndarray

    @property
    def wraps(self) -> np.ndarray:
        return self.status >= WRAPPED


def quadrant_axis_sign(quadrant: str) -> tuple[int | None, int]:
    """('all' -> (None, 0)), ('-x' -> (0, -1)), ('+y' -> (1, +1)), ..."""
    if quadrant == "all":
        return None, 0
    return "xyz".index(quadrant[1]), (1 if quadrant[0] == "+" else -1)


def _segments(
    kind: int,
    p1,
    p2,
    *,
    radius: float = 0.0,
    length: float = 0.0,
    dimensions=(0.0, 0.0, 0.0),
    quadrant: str = "all",
    grid: int = 24,
    refine: int = 30,
) -> SegmentWrap:
    p1 = np.ascontiguousarray(np.atleast_2d(np.asarray(p1, dtype=float)))
    p2 = np.ascontiguousarray(np.atleast_2d(np.asarray(p2, dtype=float)))
    Kn = p1.shape[0]
    axis, sign = quadrant_axis_sign(quadrant)
    status = np.empty(Kn, dtype=np.int64)
    t1, t2, surface = np.empty((Kn, 3)), np.empty((Kn, 3)), np.empty(Kn)
    K.wrap_segments(
        kind,
        p1,
        p2,
        float(radius),
        float(length),
        np.asarray(dimensions, dtype=float).reshape(3),
        -1 if axis is None else axis,
        sign,
        int(grid),
        int(refine),
        status,
        t1,
        t2,
        surface,
    )
    return SegmentWrap(status, t1, t2, surface)


def wrap_cylinder(p1: np.ndarray, p2: np.ndarray, radius: float, length: float, quadrant: str = "all") -> SegmentWrap:
    """Wrap segments over a cylinder of ``radius`` along the local z axis, centred at z = 0."""
    return _segments(K.CYLINDER, p1, p2, radius=radius, length=length, quadrant=quadrant)


def wrap_sphere(p1: np.ndarray, p2: np.ndarray, radius: float, quadrant: str = "all") -> SegmentWrap:
    """Wrap segments over a sphere of ``radius`` centred at the origin (great-circle path)."""
    return _segments(K.SPHERE, p1, p2, radius=radius, quadrant=quadrant)


def wrap_ellipsoid(
    p1: np.ndarray, p2: np.ndarray, dimensions: np.ndarray, quadrant: str = "all", grid: int = 24, refine: int = 30
) -> SegmentWrap:
    """Wrap segments over an ellipsoid with semi-axes ``dimensions`` (3,) centred at the origin.

    The segment wraps only if it cuts the ellipsoid (tested in coordinates scaled to the unit
    sphere). The path is the shortest one among paths lying in one plane through the two end
    points (under a quadrant restriction: the plane through the centre): tangent lines to the plane's
    ellipse section plus the elliptic arc between them, minimized over the plane's angle (a grid
    of ``grid`` angles refined by ``refine`` golden-section steps). For a sphere this is the exact
    geodesic; for an ellipsoid it is close to, not exactly, the geodesic, and its length
    derivative differs from the straight parts' directions by the plane constraint's share
    (docs/model.md "Wrapping"). No thumb coordinate of the shipped models depends on it.
    """
    return _segments(K.ELLIPSOID, p1, p2, dimensions=dimensions, quadrant=quadrant, grid=grid, refine=refine)
