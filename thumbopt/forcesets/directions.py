"""Directions in the tip frame (+x palmar, +y ulnar, +z proximal): the seed's five, a fixed set
of 26 for per-sample summaries, latitude/longitude grids for force maps, and the cone axes.

Map coordinates: longitude is the angle in the x-y plane from palmar (+x, 0 deg) toward ulnar
(+y, 90 deg); dorsal is 180 deg and radial (the seed's "lateral") -90 deg; latitude is the
elevation toward proximal (+z, 90 deg), so distal is -90 deg.
"""

from __future__ import annotations

from itertools import product

import numpy as np

from thumbopt.errors import InputError
from thumbopt.model.constants import DIRECTIONS

#: The seed's five directions (names of thumbopt.model.thumb.DIRECTIONS), as (5, 3).
SEED_DIRECTIONS = tuple(DIRECTIONS)
SEED_VECTORS = np.array([DIRECTIONS[d] for d in SEED_DIRECTIONS], dtype=float)


def _sign_name(v) -> str:
    return "".join(f"{'+' if c > 0 else '-'}{a}" for c, a in zip(v, "xyz", strict=True) if c != 0)


#: 26 directions: the 6 axes, 12 edge and 8 corner diagonals of a cube about the tip, named by
#: their signs ("+x", "-x+y", "+x-y+z", ...); the five seed directions are among them.
FIXED_VECTORS = np.array([v for v in product((-1, 0, 1), repeat=3) if any(v)], dtype=float)
FIXED_VECTORS = FIXED_VECTORS[
    np.lexsort((FIXED_VECTORS[:, 2], FIXED_VECTORS[:, 1], FIXED_VECTORS[:, 0], np.abs(FIXED_VECTORS).sum(axis=1)))
]
FIXED_NAMES = tuple(_sign_name(v) for v in FIXED_VECTORS)
FIXED_UNIT = FIXED_VECTORS / np.linalg.norm(FIXED_VECTORS, axis=1)[:, None]
#: seed direction name -> its fixed-set name (palmar -> "+x", distal -> "-z", ...).
SEED_FIXED_NAME = {d: _sign_name(DIRECTIONS[d]) for d in SEED_DIRECTIONS}


def cone_axes(D: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(perp1, perp2), each (M, 3), for unit directions D (M, 3): the rule of the problem layer
    (thumbopt.problems.data): perp1 = the tip-frame axis least aligned with d (smallest |d_i|,
    first on ties) made perpendicular to d and normalized, perp2 = d x perp1. For the five named
    directions this gives the same cone as their named perpendiculars."""
    D = np.atleast_2d(np.asarray(D, dtype=float))
    e = np.eye(3)[np.argmin(np.abs(D), axis=1)]
    p1 = e - np.sum(e * D, axis=1)[:, None] * D
    p1 /= np.linalg.norm(p1, axis=1)[:, None]
    return np.ascontiguousarray(p1), np.ascontiguousarray(np.cross(D, p1))


def lonlat_to_vectors(lon_deg: np.ndarray, lat_deg: np.ndarray) -> np.ndarray:
    """(..., 3) unit vectors for longitudes and latitudes in degrees (module docstring)."""
    lon, lat = np.radians(lon_deg), np.radians(lat_deg)
    return np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], axis=-1)


def vectors_to_lonlat(V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(longitude, latitude) in degrees of vectors V (..., 3) (any length but zero)."""
    V = np.asarray(V, dtype=float)
    lon = np.degrees(np.arctan2(V[..., 1], V[..., 0]))
    lat = np.degrees(np.arctan2(V[..., 2], np.hypot(V[..., 0], V[..., 1])))
    return lon, lat


def lonlat_grid(step_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres ``(lon (n_lon,), lat (n_lat,))`` of a latitude/longitude grid of ``step_deg``
    cells (longitude -180..180, latitude -90..90); ``step_deg`` must divide 180."""
    if not (np.isfinite(step_deg) and 0 < step_deg <= 90):
        raise InputError(f"the map step must be in (0, 90] degrees, got {step_deg!r}", key="--step-deg")
    n_lat = round(180.0 / step_deg)
    if abs(n_lat * step_deg - 180.0) > 1e-9:
        raise InputError(
            f"the map step must divide 180 degrees, got {step_deg!r}",
            key="--step-deg",
            accepted="e.g. 1, 2, 2.5, 3, 5, 6, 10, 15, 30",
        )
    lat = -90.0 + step_deg * (np.arange(n_lat) + 0.5)
    lon = -180.0 + step_deg * (np.arange(2 * n_lat) + 0.5)
    return lon, lat


def grid_directions(lon: np.ndarray, lat: np.ndarray) -> np.ndarray:
    """(n_lat * n_lon, 3) unit vectors of the grid, latitude-major (reshape to (n_lat, n_lon))."""
    LON, LAT = np.meshgrid(lon, lat)
    return np.ascontiguousarray(lonlat_to_vectors(LON, LAT).reshape(-1, 3))
