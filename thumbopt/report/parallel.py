"""Building and rendering a report's figures in processes beside the report's own (the builder
starts each figure, goes on with the next sections, and collects them at the end).

Building a figure and saving it as PNG and SVG is most of a report's time and runs in Python under
the GIL, so each figure is made in a child process forked from the report's process, at most one
per core at a time, while the report's own process goes on. A forked child has the loaded results
and the figure's build function as they are (nothing is pickled on the way there; only the PNG and
SVG bytes come back), starts in milliseconds, and never re-runs the caller's ``__main__`` (which a
``spawn``/``forkserver`` worker would, breaking a script without a main guard). The child renders
with :func:`thumbopt.report.style.render`: the same rcParams, the same bytes as in this process.

A job starts at once when a child is free; otherwise it waits in a queue, and when a child is
free the longest queued job (by the ``cost`` each is given, seconds measured on a study of the
seed's size) takes it, so that the children end at about the same time. A child that has not
answered within ``timeout_s`` seconds is killed and its job fails with :class:`FigureTimeout` (a
hung figure never hangs the report).

Everything stays in this process with one worker and where ``fork`` is not the safe default (other
systems than Linux). A failure in a child is raised where the result is asked for, as the same
exception (or a RuntimeError with its text if it cannot be pickled).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import wait
from typing import Any

from matplotlib.figure import Figure

from thumbopt.report import style as st

#: (PNG bytes, SVG bytes or None when no SVG was asked for, PNG size in pixels)
Rendered = tuple[bytes, bytes | None, tuple[int, int]]
#: Seconds a child may take for one job before it is killed (figures take about a second each).
DEFAULT_TIMEOUT_S = 120.0


class FigureTimeout(RuntimeError):
    """A job's child did not answer within the pool's timeout (it was killed)."""


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def render_built(build: Callable[[], Figure], svg: bool = True) -> Rendered:
    """Build the figure and render it (PNG, SVG or None without ``svg``, PNG size)."""
    return st.render(build(), svg=svg)


@dataclass(frozen=True)
class Outcome:
    """A result made here: calling it gives ``value`` or raises ``error`` (picklable, unlike a closure)."""

    value: Any = None
    error: BaseException | None = None

    def __call__(self) -> Any:
        if self.error is not None:
            raise self.error
        return self.value


def _child(fn: Callable[..., Any], args: tuple, conn) -> None:
    try:
        out: tuple[str, Any] = ("ok", fn(*args))
    except BaseException as exc:  # noqa: BLE001 - sent back and raised in the parent
        out = ("err", exc)
    try:
        data = pickle.dumps(out)
    except Exception:  # noqa: BLE001 - an exception (or a value) that does not pickle: its text
        kind, value = out
        what = (
            f"{type(value).__name__}: {value}" if kind == "err" else f"a result that cannot be pickled ({type(value)})"
        )
        data = pickle.dumps(("err", RuntimeError(what)))
    conn.send_bytes(data)
    conn.close()


class _Job:
    """A function to run in a forked child: queued, then :meth:`start`-ed, then :meth:`receive`-d
    (or :meth:`stop`-ped at its deadline)."""

    def __init__(self, pool: FigurePool, fn: Callable[..., Any], args: tuple, cost: float) -> None:
        self.pool, self.fn, self.args, self.cost = pool, fn, args, cost
        self.conn: Any = None
        self.proc: Any = None
        self.deadline = float("inf")
        self._out: tuple[str, Any] | None = None

    def start(self) -> None:
        ctx = mp.get_context("fork")
        self.conn, child_end = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_child, args=(self.fn, self.args, child_end), daemon=True)
        self.proc.start()
        child_end.close()
        self.deadline = time.monotonic() + self.pool.timeout_s

    def receive(self) -> None:
        """The child's answer (its conn is readable: it answered or ended). A child that answered is
        reaped later (:meth:`FigurePool._reap`): its exit (0.05 s each, measured on the Wohlman
        results) overlaps the next job and the report's own work instead of delaying them."""
        try:
            self._out = pickle.loads(self.conn.recv_bytes())
        except (EOFError, OSError):
            self.proc.join()
            self._out = ("err", RuntimeError(f"the process making it ended with exit code {self.proc.exitcode}"))
        self.conn.close()

    def stop(self, why: BaseException) -> None:
        """Kill the child (if started) and fail with ``why``."""
        if self.proc is not None:
            self.proc.kill()
            self.proc.join()
            self.conn.close()
        self._out = ("err", why)

    def finish(self) -> tuple[str, Any]:
        """Wait for the job (starting it when its turn comes); ("ok", value) or ("err", exception)."""
        while self._out is None:
            self.pool._step()
        return self._out

    def result(self) -> Any:
        kind, value = self.finish()
        if kind == "err":
            raise value
        return value


class FigurePool:
    """Runs figure builds (:meth:`render`) and other jobs (:meth:`call`) in at most ``workers``
    forked children at a time, the longest queued job first, each within ``timeout_s`` seconds."""

    def __init__(self, workers: int | None = None, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self.workers = default_workers() if workers is None else max(1, int(workers))
        self.timeout_s = float(timeout_s)
        self._queued: list[_Job] = []
        self._running: list[_Job] = []
        self._ended: list[_Job] = []  # answered, their processes not yet reaped

    @property
    def parallel(self) -> bool:
        return self.workers > 1 and sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()

    def _fill(self) -> None:
        """Start queued jobs, the costliest first, while a child is free."""
        while self._queued and len(self._running) < self.workers:
            job = max(self._queued, key=lambda j: j.cost)  # (the first of equal costs)
            self._queued.remove(job)
            job.start()
            self._running.append(job)

    def _step(self, block: bool = True) -> None:
        """Start what can start, then wait (``block``; else only look) for running jobs to answer or
        pass their deadline, and start what can start then."""
        self._fill()
        if not self._running:
            return
        now = time.monotonic()
        timeout = max(0.0, min(j.deadline for j in self._running) - now) if block else 0.0
        ready = wait([j.conn for j in self._running], timeout=timeout)
        now = time.monotonic()
        for job in list(self._running):
            if job.conn in ready:
                job.receive()
            elif now >= job.deadline:
                job.stop(FigureTimeout(f"the process making it did not finish within {self.timeout_s:g} s (stopped)"))
            else:
                continue
            self._running.remove(job)
            self._ended.append(job)
        self._fill()
        self._reap(block=False)

    def _reap(self, block: bool = True) -> None:
        """Join the children that have answered (``block``: wait for each; else only those that
        have exited)."""
        for job in list(self._ended):
            job.proc.join(None if block else 0)
            if job.proc.exitcode is not None:
                self._ended.remove(job)

    def _submit(self, fn: Callable[..., Any], args: tuple, cost: float) -> _Job:
        """Queue a job; it starts now if a child is free (after collecting those that have ended)."""
        job = _Job(self, fn, args, cost)
        self._queued.append(job)
        self._step(block=False)
        return job

    def render(self, build: Callable[[], Figure], *, svg: bool = True, cost: float = 1.0) -> Callable[[], Rendered]:
        """Start building and rendering a figure in a free child, or queue it (``cost``: its expected
        seconds: of the queued jobs, the costliest starts first when a child is free); the returned
        function waits for (PNG, SVG or None, PNG size) or raises."""
        return self.submit(render_built, build, svg, cost=cost)

    def submit(self, fn: Callable[..., Any], *args: Any, cost: float = 1.0) -> Callable[[], Any]:
        """Queue ``fn(*args)`` (its result picklable) like :meth:`render` (here, when not parallel)."""
        if self.parallel:
            return self._submit(fn, args, cost).result
        try:
            return Outcome(fn(*args))
        except Exception as exc:  # noqa: BLE001 - raised where the result is asked for, as in a child
            return Outcome(error=exc)

    def call(self, fn: Callable[..., Any], *args: Any, cost: float = 1.0) -> Callable[[], Any] | None:
        """``fn(*args)`` started in a child now (its result picklable), or None when not parallel."""
        return self._submit(fn, args, cost).result if self.parallel else None

    def close(self) -> None:
        """Wait for the running jobs; queued ones nobody asked for are dropped."""
        self._queued.clear()
        while self._running:
            self._step()
        self._reap()

    def terminate(self) -> None:
        """Kill the running jobs and drop the queued ones."""
        self._queued.clear()
        for job in self._running:
            job.stop(RuntimeError("stopped: the report failed"))
        self._running.clear()
        self._reap()

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, exc_type: object, *exc: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.terminate()
