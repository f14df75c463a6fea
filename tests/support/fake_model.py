"""A small stand-in for the thumb model with the API the solve commands use (``posture``,
``c_matrix``, names, ``max_force_N``, ``pcsa_cm2``), on synthetic C matrices, so that command tests
do not depend on the embedded model's numbers."""

from __future__ import annotations

import numpy as np
import pytest

from thumbopt.problems.synthetic import MUSCLES, OUTPUTS, synthetic_c_matrices


class FakeModel:
    muscle_names = MUSCLES
    output_names = OUTPUTS

    def __init__(self) -> None:
        C, F = synthetic_c_matrices(2, np.random.default_rng(7))
        self._C = {"lateral": C[0], "opposition": C[1]}
        self.max_force_N = F[0]
        self.pcsa_cm2 = np.linspace(0.5, 4.0, 9)

    def posture(self, name):
        return np.array([0.1, 0.2, 0.3, 0.4]) if name == "lateral" else np.array([0.5, 0.6, 0.7, 0.8])

    def c_matrix(self, q):
        name = "lateral" if np.allclose(q[0], [0.1, 0.2, 0.3, 0.4]) else "opposition"
        return self._C[name][None]


@pytest.fixture
def fake_model(monkeypatch):
    """``thumbopt solve`` / ``compare`` on the FakeModel instead of the embedded thumb."""
    from thumbopt.commands import solve as solve_cmd

    monkeypatch.setattr(solve_cmd, "_load_model", lambda path: FakeModel())


def run_cli(capsys, *argv) -> tuple[int, str, str]:
    """``(exit status, stdout, stderr)`` of ``thumbopt ARGV`` run in-process."""
    from thumbopt import cli

    status = cli.main(list(argv))
    out = capsys.readouterr()
    return status, out.out, out.err
