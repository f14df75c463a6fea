"""Phase timers: process-wide sums of the seconds spent in named phases (``thumbopt bench study``).

The study's hot paths wrap their phases in :func:`phase` (the LP kernel and the certificate in
each chunk, the lowering, the C matrices); :func:`snapshot` reads the sums, and a task records the
difference over its own run (``seconds`` of each task record), so that a benchmark can say where
the time went, per phase, also for tasks run in other processes. Wall time of the calling thread
(``time.perf_counter``); a few hundred nanoseconds per phase entered.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

_TIMES: dict[str, float] = {}
_LOCK = threading.Lock()


def add(name: str, seconds: float) -> None:
    """Add ``seconds`` to phase ``name``."""
    with _LOCK:
        _TIMES[name] = _TIMES.get(name, 0.0) + seconds


@contextmanager
def phase(name: str) -> Iterator[None]:
    """Time the block as phase ``name``."""
    t = time.perf_counter()
    try:
        yield
    finally:
        add(name, time.perf_counter() - t)


def snapshot() -> dict[str, float]:
    """The sums so far, per phase."""
    with _LOCK:
        return dict(_TIMES)


def since(before: dict[str, float]) -> dict[str, float]:
    """Seconds per phase since ``before`` (a :func:`snapshot`), phases with time only."""
    now = snapshot()
    return {k: v - before.get(k, 0.0) for k, v in now.items() if v - before.get(k, 0.0) > 0.0}
