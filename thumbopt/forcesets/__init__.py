"""Feasible force sets: the exact set of thumb-tip forces per posture and sample.

For a C matrix (force rows, then tip torque rows) and torque limits t, the feasible set is
``{C_F a : 0 <= a <= 1, |C_T a| <= t}``: the projection onto force space of the muscle box cut by
the torque slab in activation space (not the force zonotope cut by a plane). This package
builds it exactly, batched over samples (docs/forcesets.md has the method and its proof):

>>> from thumbopt.forcesets import feasible_sets
>>> fs = feasible_sets(C, torque_limit=0.05)       # C (N, 4, 9) from ThumbModel.c_matrix
>>> fs.volume_N3, fs.chebyshev_radius_N            # (N,), (N,)
>>> fs[0].vertices_N, fs[0].facet_normals          # V- and H-representation of sample 0
>>> fs.support(directions), fs.cone_max(directions)  # (N, M): max force, without / within the 17 % cone

It sits beside the problem layer, on the model core and the LP engine (the Chebyshev centres),
and never imports the problem layer. Plots: :mod:`thumbopt.forcesets.plot`; the study option:
:mod:`thumbopt.forcesets.study`.
"""

from thumbopt.forcesets.directions import (
    FIXED_NAMES,
    FIXED_UNIT,
    SEED_DIRECTIONS,
    SEED_VECTORS,
    cone_axes,
    grid_directions,
    lonlat_grid,
    lonlat_to_vectors,
    vectors_to_lonlat,
)
from thumbopt.forcesets.sets import (
    STATUS_WORDS,
    TORQUE_LIMIT_NM,
    ForceSet,
    ForceSets,
    feasible_sets,
    support_function,
    torque_limits,
    unit_directions,
)

__all__ = [
    "FIXED_NAMES",
    "FIXED_UNIT",
    "SEED_DIRECTIONS",
    "SEED_VECTORS",
    "STATUS_WORDS",
    "TORQUE_LIMIT_NM",
    "ForceSet",
    "ForceSets",
    "cone_axes",
    "feasible_sets",
    "grid_directions",
    "lonlat_grid",
    "lonlat_to_vectors",
    "support_function",
    "torque_limits",
    "unit_directions",
    "vectors_to_lonlat",
]
