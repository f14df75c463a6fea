"""thumbopt: thumb-tip force from the nine thumb muscles, posed as convex optimization.

Layers (one direction of data flow, see docs/architecture.md):

- :mod:`thumbopt.model`: kinematics, muscle paths, moment arms, tip Jacobian, C matrix (numpy only).
- :mod:`thumbopt.problems`: declarative task specs compiled once to CVXPY.
- :mod:`thumbopt.solvers`: solver backends with solver-independent certificates.
- :mod:`thumbopt.study`: Monte Carlo sampling, factorial designs, executors, results store.
- :mod:`thumbopt.pathfit`: intrinsic muscle paths fitted to cadaveric endpoint forces.
- :mod:`thumbopt.report`: figures and tables from a stored study result.
"""

__version__ = "0.2.0"
