"""The design: SALib's Saltelli (Sobol') or Morris sample on the unit cube, in blocks.

A design for one context (a posture) is a :class:`Design`: unit values (rows, P) in SALib's
order and, per row, its *block* (the base sample of a Saltelli design: rows A, AB_1 .. AB_D, B;
the trajectory of a Morris design: D + 1 rows) and its *role* (``A``, ``B`` or the group whose
columns come from B; ``step0`` ..). Blocks are the unit of storage chunks, of dropping
(an uncertified row drops its whole block) and of the convergence check (the first N/4, N/2
blocks of a Sobol' sequence of N = 2^m points are themselves balanced designs).

Seeds: the design of context c is drawn with ``SeedSequence(seed, spawn_key=(stream, c))``
(stream: the cell's simulation number), so it depends only on the spec.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from thumbopt.sensitivity.space import ParameterSpace
from thumbopt.sensitivity.spec import DesignSettings


@dataclass(frozen=True)
class Design:
    """unit : (rows, P) in [0, 1]; block, role : (rows,); block_size : rows per block."""

    unit: np.ndarray
    block: np.ndarray
    role: np.ndarray
    block_size: int

    @property
    def n_blocks(self) -> int:
        return self.unit.shape[0] // self.block_size

    def rows_of_blocks(self, start: int, stop: int) -> slice:
        return slice(start * self.block_size, stop * self.block_size)


def stream_seed(seed: int, *key: int) -> int:
    """A positive 32-bit seed for SALib from the root seed and a spawn key (SALib treats 0 as unseeded)."""
    return int(np.random.SeedSequence(seed, spawn_key=tuple(int(k) for k in key)).generate_state(1)[0]) + 1


def make_design(space: ParameterSpace, settings: DesignSettings, seed: int) -> Design:
    """The whole design of one context (deterministic in ``seed``)."""
    from SALib.sample import morris as morris_sample
    from SALib.sample import sobol as sobol_sample

    problem = space.salib_problem()
    groups = space.group_names
    D = len(groups)
    if settings.method == "sobol":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # SALib's note on skip_values; N is a power of 2 (checked in the spec)
            unit = sobol_sample.sample(problem, settings.samples, calc_second_order=False, scramble=True, seed=seed)
        size = D + 2
        roles = np.array(("A",) + groups + ("B",), dtype=object)
        n = settings.samples
    else:
        unit = morris_sample.sample(problem, settings.trajectories, num_levels=settings.levels, seed=seed)
        size = D + 1
        roles = np.array([f"step{i}" for i in range(size)], dtype=object)
        n = settings.trajectories
    if unit.shape[0] != n * size:  # SALib's layout, relied on for blocks and dropping
        raise RuntimeError(f"unexpected SALib design of {unit.shape[0]} rows for {n} blocks of {size}")
    return Design(
        unit=np.asarray(unit, dtype=float),
        block=np.repeat(np.arange(n), size),
        role=np.tile(roles, n).astype(str),
        block_size=size,
    )


def morris_unit(unit: np.ndarray, levels: int) -> np.ndarray:
    """Morris grid levels {0, 1/(L-1), .., 1} moved to the probability midpoints of L equal bins,
    ``(0.5 + u (L - 1)) / L``, so an unbounded normal never meets the quantiles 0 and 1."""
    return (0.5 + np.asarray(unit) * (levels - 1)) / levels
