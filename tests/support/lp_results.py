"""The per-LP arrays of a BatchedLPResult that the engine's tests compare across chunk sizes,
thread counts and layouts."""

RESULT_ARRAYS = (
    "status",
    "x",
    "y",
    "objective",
    "iterations",
    "certified",
    "fallback",
    "primal_residual",
    "dual_residual",
    "gap",
    "farkas",
    "ray",
)
