"""Batched QP engine: small dense strictly convex QPs, one per numba thread iteration, certified.

Solves a :class:`~thumbopt.solvers.qp.StandardQP` (N QPs of one shape: minimize
``1/2 x'Px + q.x`` s.t. ``G x <= h``, ``A x == b``, ``lb <= x <= ub``) with a Goldfarb-Idnani
dual active-set method compiled by numba, certifies every answer from the original data with
:func:`~thumbopt.solvers.qp.qp_certificate` (a Farkas vector for infeasible QPs), and re-solves
what does not certify by the ``clarabel`` backend, one QP at a time. Modules, one job each:

- :mod:`._kernel`: the numba kernel (one QP; a block of QPs; blocks over threads);
- :mod:`.certify`: the certificates of the kernel's answers (calls the project's certificates);
- :mod:`.engine`: :func:`solve_standard_qp`, the driver, and :class:`BatchedQPResult`.

The registry backend ``batched-qp`` is :mod:`thumbopt.solvers.batched_qp_backend`.
"""

from thumbopt.solvers.batched_qp.engine import DEFAULT_TOL, BatchedQPResult, solve_standard_qp

__all__ = ["BatchedQPResult", "DEFAULT_TOL", "solve_standard_qp"]
