"""Generated garbage for the readers' property tests: TOML values of every type (NaN, huge
numbers, empty strings, nested lists and tables) and mutations of a TOML mapping (delete a key,
replace a value)."""

from __future__ import annotations

import copy
import math

import tomli_w
from hypothesis import assume
from hypothesis import strategies as st

SCALARS = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([math.nan, math.inf, -math.inf, 1e300, -1e300, 0, -1, 0.0, 1e-300]),
    st.text(max_size=12),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4),
    max_leaves=12,
)


def key_paths(d, prefix=()):
    """Every key path into the TOML mapping ``d`` (tuples of keys and list indices)."""
    items = d.items() if isinstance(d, dict) else enumerate(d) if isinstance(d, list) else ()
    for k, v in items:
        yield prefix + (k,)
        yield from key_paths(v, prefix + (k,))


def mutations_of(d: dict, max_size: int = 3):
    """Lists of ``(path, "delete" | "replace", value)`` for :func:`mutate`."""
    return st.lists(
        st.tuples(st.sampled_from(tuple(key_paths(d))), st.sampled_from(["delete", "replace"]), VALUES),
        min_size=1,
        max_size=max_size,
    )


def mutate(d: dict, mutations) -> dict:
    """A copy of ``d`` with ``mutations`` applied (one whose path an earlier one removed is skipped)."""
    d = copy.deepcopy(d)
    for path, action, value in mutations:
        parent = d
        try:
            for k in path[:-1]:
                parent = parent[k]
            parent[path[-1]]
        except (KeyError, IndexError, TypeError):
            continue  # an earlier mutation removed or replaced this path
        if action == "delete":
            del parent[path[-1]]
        else:
            parent[path[-1]] = value
    return d


def dump(d) -> str:
    """``d`` as TOML text; a mapping TOML cannot represent is not an example (hypothesis assume)."""
    try:
        return tomli_w.dumps(d)
    except (TypeError, ValueError):
        assume(False)  # not representable as TOML
