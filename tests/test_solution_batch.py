"""SolutionBatch.take / where / concatenate / not_solved: sub-batches, filling, joining."""

from __future__ import annotations

import numpy as np
import pytest

from thumbopt.problems import MaxForce, solve
from thumbopt.problems.synthetic import synthetic_task_data
from thumbopt.solvers import SolutionBatch
from thumbopt.solvers.base import SAMPLE_FIELDS


@pytest.fixture(scope="module")
def sol():
    return solve(MaxForce().spec, synthetic_task_data(6, direction="palmar", seed=4), solver="highspy")


def same(a: SolutionBatch, b: SolutionBatch) -> bool:
    return all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=f != "status") for f in SAMPLE_FIELDS)


def test_take_by_index_mask_and_slice(sol):
    idx = np.array([4, 1])
    part = sol.take(idx)
    assert part.N == 2 and part.solver == sol.solver and part.muscle_names == sol.muscle_names
    np.testing.assert_array_equal(part.activations, sol.activations[idx])
    mask = np.array([True, False, True, False, False, True])
    assert same(sol.take(mask), sol.take(np.flatnonzero(mask)))
    assert same(sol.take(slice(2, 5)), sol.take(np.arange(2, 5)))
    assert sol.take(slice(0, 0)).N == 0


def test_where_scatters_a_sub_batch_and_fills_with_not_solved(sol):
    mask = np.array([True, False, True, True, False, True])
    full = sol.take(mask).where(mask)  # a sub-batch back on its rows
    assert full.N == 6
    assert same(full.take(mask), sol.take(mask))
    assert list(full.status[~mask]) == ["not_solved"] * 2
    assert np.isnan(full.objective[~mask]).all() and np.isinf(full.gap[~mask]).all()
    assert not full.is_optimal()[~mask].any() and full.is_optimal()[mask].all()
    # a full-size batch keeps its own rows where the mask is true and takes the other's elsewhere
    other = SolutionBatch.not_solved(6, solver="x", muscle_names=sol.muscle_names, torque_names=sol.torque_names)
    mixed = other.where(~mask, sol)
    assert same(mixed.take(mask), sol.take(mask)) and list(mixed.status[~mask]) == ["not_solved"] * 2
    with pytest.raises(ValueError, match="rows for a mask"):
        sol.take(np.arange(3)).where(mask)


def test_concatenate_joins_in_order(sol):
    a, b = sol.take(slice(0, 2)), sol.take(slice(2, 6))
    joined = SolutionBatch.concatenate([a, b])
    assert same(joined, sol) and joined.solver == sol.solver
    assert SolutionBatch.concatenate([a, a.where(np.ones(2, bool))]).fallbacks == 0
    other = SolutionBatch.not_solved(
        1, solver="other", muscle_names=sol.muscle_names, torque_names=sol.torque_names, warnings=("w",)
    )
    mixed = SolutionBatch.concatenate([a, other])
    assert mixed.solver == f"{sol.solver}+other" and mixed.warnings == ("w",) and mixed.N == 3
    with pytest.raises(ValueError, match="muscle or torque names"):
        SolutionBatch.concatenate(
            [a, SolutionBatch.not_solved(1, solver="x", muscle_names=("a",), torque_names=sol.torque_names)]
        )
    with pytest.raises(ValueError, match="at least one part"):
        SolutionBatch.concatenate([])


def test_status_words_keep_a_str_array_and_convert_anything_else():
    from thumbopt.solvers.contract import LPAnswer, status_words

    words = np.array(["optimal", "infeasible"], dtype="<U16")
    assert status_words(words, 2) is words
    for given in (["optimal", "infeasible"], np.array(["optimal", "infeasible"], dtype=object)):
        out = status_words(given, 2)
        assert out.dtype.kind == "U" and out.tolist() == ["optimal", "infeasible"]
    assert status_words("failed", 3).tolist() == ["failed"] * 3
    with pytest.raises(ValueError, match="status"):
        status_words(words, 3)
    answer = LPAnswer(x=np.zeros((2, 1)), y=None, status=[b"optimal", "failed"], seconds=0.0)
    assert answer.status.tolist() == ["optimal", "failed"]  # (numpy's str of each, as before)
