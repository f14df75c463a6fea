"""Phase timers: process-wide sums of the seconds spent in named phases (``thumbopt bench study``).

The study's hot paths wrap their phases in :func:`phase` (the LP kernel and the certificate in
each chunk, the lowering, the C matrices); :func:`snapshot` reads the sums, and a task records the
difference over its own run (``seconds`` of each task record), so that a benchmark can say where
the time went, per phase, also for tasks run in other processes. Each phase has two sums: wall
time of the calling thread (``time.perf_counter``) and CPU time of the calling thread
(``time.thread_time``; on a shared machine the wall time includes waiting for a core, the CPU time
does not; helper threads a phase starts are not in it: the model's moment arms run on a thread
pool, so theirs is a lower bound). A few hundred nanoseconds per phase entered.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

_WALL: dict[str, float] = {}
_CPU: dict[str, float] = {}
_LOCK = threading.Lock()


def clock() -> tuple[float, float]:
    """(wall, CPU of this thread) now, in seconds: the two clocks of :func:`add`."""
    return time.perf_counter(), time.thread_time()


def add(name: str, seconds: float, cpu_seconds: float = 0.0) -> None:
    """Add ``seconds`` of wall time and ``cpu_seconds`` of CPU time to phase ``name``."""
    with _LOCK:
        _WALL[name] = _WALL.get(name, 0.0) + seconds
        _CPU[name] = _CPU.get(name, 0.0) + cpu_seconds


def add_since(name: str, start: tuple[float, float]) -> tuple[float, float]:
    """Add the time since ``start`` (a :func:`clock`) to phase ``name``; returns :func:`clock` now."""
    now = clock()
    add(name, now[0] - start[0], now[1] - start[1])
    return now


@contextmanager
def phase(name: str) -> Iterator[None]:
    """Time the block as phase ``name``."""
    start = clock()
    try:
        yield
    finally:
        add_since(name, start)


def snapshot(cpu: bool = False) -> dict[str, float]:
    """The sums so far, per phase: wall time, or CPU time with ``cpu``."""
    with _LOCK:
        return dict(_CPU if cpu else _WALL)


def since(before: dict[str, float], cpu: bool = False) -> dict[str, float]:
    """Seconds per phase since ``before`` (a :func:`snapshot` of the same clock), phases with time only."""
    now = snapshot(cpu)
    return {k: v - before.get(k, 0.0) for k, v in now.items() if v - before.get(k, 0.0) > 0.0}
