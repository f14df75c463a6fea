"""Memory pages of the study's large arrays: numpy's transparent-huge-page advice switched off.

On Linux numpy advises the kernel to back every array of 4 MiB or more with transparent huge
pages (``madvise(MADV_HUGEPAGE)``; numpy's ``NUMPY_MADVISE_HUGEPAGE``). A study allocates such
arrays afresh in every task (the lowered LP arrays, the C matrices, the task tables) and touches
each once; on the development machine (THP ``madvise`` mode, 2 cores shared) the huge-page faults
made the lowering of the Wohlman study take 0.95-1.21 s instead of 0.33-0.39 s with 4 KiB pages
(same code, alternating runs, docs/study.md "Speed"). :func:`small_pages` switches the advice off
for a block and restores it after; the arrays and every result are the same either way.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager


def _switch():
    """numpy's setter of the advice (returns the previous setting), or None where it has none."""
    try:
        from numpy._core import multiarray
    except ImportError:  # numpy < 2
        from numpy.core import multiarray  # type: ignore[no-redef]
    return getattr(multiarray, "_set_madvise_hugepage", None)


@contextmanager
def small_pages() -> Iterator[None]:
    """No huge-page advice for the arrays numpy allocates in the block (and in processes forked
    in it); the previous setting afterwards."""
    switch = _switch()
    if switch is None:
        yield
        return
    before = bool(switch(False))
    try:
        yield
    finally:
        switch(before)
