"""A task's samples in every direction built the plain way: one ``TaskData.build`` per direction,
joined by ``TaskData.concatenate`` (what ``thumbopt.study.execute.directions_batch`` makes in one
copy; the tests compare against it)."""

from __future__ import annotations

import numpy as np

from thumbopt.problems import TaskData


def joined_directions(samples, directions, C: np.ndarray | None = None) -> TaskData:
    """(N x len(directions)) problems of ``samples`` (a TaskSamples), direction-major; ``C``
    (N, n_out, n_m) instead of the samples' own."""
    C = samples.C if C is None else C
    return TaskData.concatenate(
        [
            TaskData.build(
                C,
                output_names=samples.output_names,
                muscle_names=samples.muscle_names,
                max_force_N=samples.max_force_N,
                pcsa_cm2=samples.pcsa_cm2,
                direction=d,
            )
            for d in directions
        ]
    )
