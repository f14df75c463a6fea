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

from __future__ import annotations

from typing import TYPE_CHECKING

from thumbopt._lazy import lazy_names

if TYPE_CHECKING:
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

#: The package's names, each imported from its module when first used (PEP 562): the directions
#: (numpy only) without the set construction's compiled kernels.
_LAZY = {
    "FIXED_NAMES": "thumbopt.forcesets.directions",
    "FIXED_UNIT": "thumbopt.forcesets.directions",
    "SEED_DIRECTIONS": "thumbopt.forcesets.directions",
    "SEED_VECTORS": "thumbopt.forcesets.directions",
    "cone_axes": "thumbopt.forcesets.directions",
    "grid_directions": "thumbopt.forcesets.directions",
    "lonlat_grid": "thumbopt.forcesets.directions",
    "lonlat_to_vectors": "thumbopt.forcesets.directions",
    "vectors_to_lonlat": "thumbopt.forcesets.directions",
    "STATUS_WORDS": "thumbopt.forcesets.sets",
    "TORQUE_LIMIT_NM": "thumbopt.forcesets.sets",
    "ForceSet": "thumbopt.forcesets.sets",
    "ForceSets": "thumbopt.forcesets.sets",
    "feasible_sets": "thumbopt.forcesets.sets",
    "support_function": "thumbopt.forcesets.sets",
    "torque_limits": "thumbopt.forcesets.sets",
    "unit_directions": "thumbopt.forcesets.sets",
}


__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)
