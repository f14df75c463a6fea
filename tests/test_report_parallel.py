"""Report figures made in forked children (thumbopt.report.parallel): the same bytes as in one
process, failures raised where the result is asked for (as the same exception), a child that
dies reported, not hung on. A whole report made both ways: tests/test_report.py."""

from __future__ import annotations

import os

import pytest
from matplotlib.figure import Figure

from thumbopt.report.parallel import FigurePool, Outcome, render_built

FORKS = FigurePool(2).parallel  # Linux: figures are made in children


def _figure() -> Figure:
    fig = Figure(figsize=(2, 1.5))
    fig.subplots().plot([0, 1, 2], [0, 1, 4])
    return fig


def _raise_value_error() -> Figure:
    raise ValueError("no such cell")


class _Unpicklable(Exception):
    def __reduce__(self):
        raise TypeError("cannot pickle this one")


def _raise_unpicklable() -> Figure:
    raise _Unpicklable("local state")


def _die() -> Figure:
    os._exit(3)


@pytest.mark.skipif(not FORKS, reason="figures are made in this process here")
def test_children_render_the_same_bytes_as_this_process():
    with FigurePool(2) as pool:
        jobs = [pool.render(_figure) for _ in range(3)]  # more than two: the third waits for a free slot
        got = [job() for job in jobs]
    here = render_built(_figure)
    assert all(g == here for g in got)


@pytest.mark.skipif(not FORKS, reason="figures are made in this process here")
def test_a_failure_in_a_child_is_raised_where_the_result_is_asked_for():
    with FigurePool(2) as pool:
        bad, unpicklable, dead, good = (pool.render(f) for f in (_raise_value_error, _raise_unpicklable, _die, _figure))
        with pytest.raises(ValueError, match="no such cell"):
            bad()
        with pytest.raises(RuntimeError, match="_Unpicklable: local state"):
            unpicklable()
        with pytest.raises(RuntimeError, match="exit code 3"):
            dead()
        assert good()[2] == (288, 216)  # 2 x 1.5 in at 144 dpi


def test_in_one_process_a_failure_is_an_outcome():
    pool = FigurePool(1)
    assert not pool.parallel and pool.call(len, "abc") is None
    out = pool.render(_raise_value_error)
    assert isinstance(out, Outcome)
    with pytest.raises(ValueError):
        out()
