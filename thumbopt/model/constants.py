"""Names and constants of the model core that need no compiled kernel: the seed's postures, the
named tip directions and the option words of the orthogonal model.

They are here, apart from :mod:`thumbopt.model.thumb` and :mod:`thumbopt.model.orthogonal`
(which import numba's kernels and still offer every name below), so that the layers that only
name a posture, a direction or an option (study specs, the report, the command line) can read
them without loading numba.
"""

from __future__ import annotations

from thumbopt.errors import InputError

#: Seed Table 1 postures in anatomical angles (deg; flexion +, abduction +). The seed states them
#: in the Holzbaur convention (positive = extension or abduction): lateral CMC flexion 20, CMC
#: abduction -25, MCP flexion -45, IP flexion -10; opposition 20, 20, -10, -45.
POSTURES_ANATOMICAL_DEG = {
    "lateral": {"CMC_flexion": -20.0, "CMC_abduction": -25.0, "MP_flexion": 45.0, "IP_flexion": 10.0},
    "opposition": {"CMC_flexion": -20.0, "CMC_abduction": 20.0, "MP_flexion": 10.0, "IP_flexion": 45.0},
}
POSTURE_SOURCE = "Wohlman & Murray 2013 Table 1 (Holzbaur et al. 2005 generalized coordinates)"

#: Named tip directions in the tip frame (+x palmar, +y ulnar, +z proximal).
DIRECTIONS = {
    "palmar": (1.0, 0.0, 0.0),
    "dorsal": (-1.0, 0.0, 0.0),
    "medial": (0.0, 1.0, 0.0),
    "lateral": (0.0, -1.0, 0.0),
    "distal": (0.0, 0.0, -1.0),
}
DIRECTION_ALIASES = {"ulnar": "medial", "radial": "lateral"}
#: Every name a direction may be given by: the five, then the aliases.
DIRECTION_NAMES = tuple(DIRECTIONS) + tuple(DIRECTION_ALIASES)


def resolve_direction(direction: str) -> str:
    """The direction's name among :data:`DIRECTIONS` (an alias resolved); InputError if unknown."""
    d = DIRECTION_ALIASES.get(direction, direction)
    if d not in DIRECTIONS:
        raise InputError(f"unknown direction {direction!r}", key="direction", accepted=DIRECTION_NAMES)
    return d


# ----------------------------------------------------------------------- the orthogonal model's words
#: Generalized coordinates of the orthogonal model (anatomical: flexion +, abduction +).
COORDINATES = ("cmc_flexion", "cmc_abduction", "mp_flexion", "mp_abduction", "ip_flexion")
#: The same coordinates by their anatomical degree-of-freedom names.
ANATOMICAL_DOFS = ("CMC_flexion", "CMC_abduction", "MP_flexion", "MP_abduction", "IP_flexion")
#: Tip torque pairs J_s may keep (the third torque is assumed zero); x and y is the default (A6).
TORQUE_PAIRS = (("x", "y"), ("y", "z"), ("x", "z"))
#: Rotation order within the CMC and the MP joint.
JOINT_ORDERS = ("flexion_first", "abduction_first")
#: Where positive abduction moves the tip, in the distal phalanx frame (A11: radial).
ABDUCTION_SIDES = ("radial", "ulnar")
#: Extensor-mechanism variants of :func:`thumbopt.model.orthogonal.hood_moment_arms`.
HOOD_VARIANTS = ("linear", "none", "full")
