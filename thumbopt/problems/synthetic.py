"""Synthetic C matrices for tests and benchmarks (not a thumb: random, well-conditioned).

``C = (J^T)^-1 R diag(F)`` with a random 4x4 Jacobian of ~0.05 m lengths (identity-dominated, so
well conditioned), moment arms R ~ N(0, 10 mm) of shape (4, 9) and maximal forces F of 20-200 N:
the same magnitudes as the thumb model, so solver behaviour is representative.
"""

from __future__ import annotations

import numpy as np

from thumbopt.problems.data import TaskData

MUSCLES = ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP")
OUTPUTS = ("force_x", "force_y", "force_z", "torque_z")


def synthetic_c_matrices(N: int, rng: np.random.Generator, n_muscles: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """``(C, F)``: C (N, 4, n_muscles) wrench per unit activation, F (N, n_muscles) in N."""
    J = 0.05 * (np.eye(4) + 0.25 * rng.normal(size=(N, 4, 4)))
    R = rng.normal(0.0, 0.010, size=(N, 4, n_muscles))
    F = rng.uniform(20.0, 200.0, size=(N, n_muscles))
    C = np.linalg.solve(np.swapaxes(J, 1, 2), R) * F[:, None, :]
    return C, F


def synthetic_task_data(N: int, direction="palmar", seed: int = 0, targets=None) -> TaskData:
    """TaskData over synthetic C, with PCSA 0.5-5 cm^2 and the given direction."""
    rng = np.random.default_rng(seed)
    C, F = synthetic_c_matrices(N, rng)
    pcsa = rng.uniform(0.5, 5.0, size=(N, C.shape[2]))
    return TaskData.build(
        C,
        output_names=OUTPUTS,
        muscle_names=MUSCLES,
        max_force_N=F,
        pcsa_cm2=pcsa,
        direction=direction,
        targets=targets,
    )
