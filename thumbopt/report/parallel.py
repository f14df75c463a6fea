"""Building and rendering a report's figures in processes beside the report's own (the builder
starts each figure, goes on with the next sections, and collects them at the end).

Building a figure and saving it as PNG and SVG is most of a report's time and runs in Python under
the GIL, so each figure is made in a child process forked from the report's process, at most one
per core at a time, while the report's own process goes on. A forked child has the loaded results
and the figure's build function as they are (nothing is pickled on the way there; only the PNG and
SVG bytes come back), starts in milliseconds, and never re-runs the caller's ``__main__`` (which a
``spawn``/``forkserver`` worker would, breaking a script without a main guard). The child renders
with :func:`thumbopt.report.style.render`: the same rcParams, the same bytes as in this process.

Everything stays in this process with one worker and where ``fork`` is not the safe default (other
systems than Linux). A failure in a child is raised where the result is asked for, as the same
exception (or a RuntimeError with its text if it cannot be pickled).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from matplotlib.figure import Figure

from thumbopt.report import style as st

Rendered = tuple[bytes, bytes, tuple[int, int]]


def default_workers() -> int:
    """The cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def render_built(build: Callable[[], Figure]) -> Rendered:
    """Build the figure and render it (PNG, SVG, PNG size)."""
    return st.render(build())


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
    """A function running in a forked child; :meth:`result` waits for it."""

    def __init__(self, ctx, fn: Callable[..., Any], args: tuple) -> None:
        self.conn, child_end = ctx.Pipe(duplex=False)
        self.proc = ctx.Process(target=_child, args=(fn, args, child_end), daemon=True)
        self.proc.start()
        child_end.close()
        self._out: tuple[str, Any] | None = None

    def finish(self) -> tuple[str, Any]:
        """Wait for the child; ("ok", value) or ("err", exception)."""
        if self._out is None:
            try:
                self._out = pickle.loads(self.conn.recv_bytes())
            except (EOFError, OSError):
                self.proc.join()
                self._out = ("err", RuntimeError(f"the process making it ended with exit code {self.proc.exitcode}"))
            self.conn.close()
            self.proc.join()
        return self._out

    def result(self) -> Any:
        kind, value = self.finish()
        if kind == "err":
            raise value
        return value


class FigurePool:
    """Runs figure builds (:meth:`render`) and other jobs (:meth:`call`) in at most ``workers``
    forked children at a time."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = default_workers() if workers is None else max(1, int(workers))
        self._running: list[_Job] = []

    @property
    def parallel(self) -> bool:
        return self.workers > 1 and sys.platform.startswith("linux") and "fork" in mp.get_all_start_methods()

    def _start(self, fn: Callable[..., Any], args: tuple) -> _Job:
        while len(self._running) >= self.workers:  # wait for the oldest (they take about as long)
            self._running.pop(0).finish()
        job = _Job(mp.get_context("fork"), fn, args)
        self._running.append(job)
        return job

    def render(self, build: Callable[[], Figure]) -> Callable[[], Rendered]:
        """Start building and rendering a figure; the returned function gives (PNG, SVG, PNG size) or raises."""
        if self.parallel:
            return self._start(render_built, (build,)).result
        try:
            return Outcome(render_built(build))
        except Exception as exc:  # noqa: BLE001 - raised where the result is asked for, as in a child
            return Outcome(error=exc)

    def call(self, fn: Callable[..., Any], *args: Any) -> Callable[[], Any] | None:
        """``fn(*args)`` started in a child (its result picklable), or None when not parallel."""
        return self._start(fn, args).result if self.parallel else None

    def close(self) -> None:
        for job in self._running:
            job.finish()
        self._running.clear()

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
