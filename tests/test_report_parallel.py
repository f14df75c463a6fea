"""Report figures made in forked children (thumbopt.report.parallel): the same bytes as in one
process, failures raised where the result is asked for (as the same exception), a child that
dies reported, not hung on. A whole report made both ways: tests/test_report.py."""

from __future__ import annotations

import os
import time

import pytest
from matplotlib.figure import Figure

from thumbopt.report.parallel import FigurePool, FigureTimeout, Outcome, render_built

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


def _sleep_then(seconds: float, value: str) -> str:
    time.sleep(seconds)
    return value


@pytest.mark.skipif(not FORKS, reason="figures are made in this process here")
def test_a_child_past_its_timeout_is_killed_and_fails_with_a_clear_error():
    t = time.monotonic()
    with FigurePool(2, timeout_s=1.0) as pool:
        hung, quick = pool.submit(_sleep_then, 60.0, "late"), pool.submit(_sleep_then, 0.0, "done")
        with pytest.raises(FigureTimeout, match="did not finish within 1 s"):
            hung()
        assert quick() == "done"
    assert time.monotonic() - t < 30


@pytest.mark.skipif(not FORKS, reason="figures are made in this process here")
def test_a_job_starts_in_a_free_child_and_queued_ones_longest_first():
    with FigurePool(2) as pool:
        busy = [pool.submit(_sleep_then, 0.5, "busy") for _ in range(2)]  # started at once: both children busy
        assert len(pool._running) == 2 and not pool._queued
        queued = {c: pool.submit(os.getpid, cost=c) for c in (0.1, 0.5, 0.3)}
        assert [j.cost for j in pool._queued] == [0.1, 0.5, 0.3]
        pids = [j() for j in queued.values()]
        assert [b() for b in busy] == ["busy", "busy"]
        started = {c: job.__self__.deadline for c, job in queued.items()}  # (start + timeout)
    assert started[0.5] < started[0.3] < started[0.1]
    assert len(set(pids)) == 3 and os.getpid() not in pids


def test_a_failed_report_stops_its_children():
    with pytest.raises(KeyError), FigurePool(2, timeout_s=600) as pool:
        started = pool.call(_sleep_then, 60.0, "late")
        if not pool.parallel:
            raise KeyError("nothing started")
        raise KeyError("the report failed")
    assert started is None or not pool._running
