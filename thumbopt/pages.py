"""Memory pages of the study's large arrays: numpy's transparent-huge-page advice switched off,
and freed memory kept by the allocator for the next task.

On Linux numpy advises the kernel to back every array of 4 MiB or more with transparent huge
pages (``madvise(MADV_HUGEPAGE)``; numpy's ``NUMPY_MADVISE_HUGEPAGE``). A study allocates such
arrays afresh in every task (the lowered LP arrays, the C matrices, the task tables) and touches
each once; on the development machine (THP ``madvise`` mode, 2 cores shared) the huge-page faults
made the lowering of the Wohlman study take 0.95-1.21 s instead of 0.33-0.39 s with 4 KiB pages
(same code, alternating runs, docs/study.md "Speed"). :func:`small_pages` switches the advice off
for a block and restores it after; the arrays and every result are the same either way.

Each task also allocates and frees the same large arrays as the task before it. glibc's malloc
gives an array above its mmap threshold (128 KiB at first, raised as such arrays are freed, at
most 32 MiB) pages of its own and returns them on free, and trims the heap's free top beyond its
trim threshold: the next task's arrays are then faulted in again, page by page, zero-filled by the
kernel (the Wohlman study in one process: about 250,000 page faults, 0.8-1.2 s of system time).
:func:`reuse_freed_memory` keeps freed memory in the process for a block (``mallopt``: arrays up
to 32 MiB from the heap, no trimming; 80,000 faults, 0.4 s), then restores glibc's defaults and
hands the free memory back (``malloc_trim``). Where the C library is not glibc it does nothing.

pyarrow allocates its buffers (the task tables, their Parquet encoding) from its own pool,
mimalloc by default, which hands freed pages back to the system within milliseconds; each task's
buffers then cost system calls and fresh pages again (the Wohlman study: 0.7-1.2 s of system time
with 2 workers against 0.5-0.6 s with pyarrow on the system allocator, 2.80-3.25 against
2.58-2.96 s wall, alternating runs). In the block pyarrow's default pool is the system allocator
(glibc's malloc, which then keeps freed memory as above); the previous pool afterwards.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import sys
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext

#: glibc's ``mallopt`` parameters (malloc.h) and values: the largest mmap threshold glibc accepts
#: on 64-bit systems (``HEAP_MAX_SIZE / 2``), the largest trim threshold mallopt can be given (2 GiB), and the
#: defaults restored after the block (glibc's initial 128 KiB for both).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
KEEP_MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
KEEP_TRIM_THRESHOLD_BYTES = 2**31 - 1  # (mallopt takes a C int)
DEFAULT_THRESHOLD_BYTES = 128 * 1024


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


def _glibc():
    """The C library with ``mallopt`` and ``malloc_trim`` (glibc on Linux), or None."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt, trim = libc.mallopt, libc.malloc_trim
    except (OSError, AttributeError):  # musl and others: no mallopt/malloc_trim
        return None
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    return libc


@contextmanager
def reuse_freed_memory() -> Iterator[bool]:
    """Freed memory stays in the process for reuse during the block (and in processes forked in
    it), pyarrow's buffers included (its default pool is the system allocator in the block);
    glibc's default thresholds and pyarrow's pool afterwards, and the free memory returned to the
    system. Yields whether the allocator took the settings (False where it is not glibc: then
    nothing is changed)."""
    libc = _glibc()
    kept = bool(
        libc is not None
        and libc.mallopt(M_MMAP_THRESHOLD, KEEP_MMAP_THRESHOLD_BYTES) == 1
        and libc.mallopt(M_TRIM_THRESHOLD, KEEP_TRIM_THRESHOLD_BYTES) == 1
    )
    try:
        with system_memory_pool() if kept else nullcontext():
            yield kept
    finally:
        if libc is not None:
            libc.mallopt(M_MMAP_THRESHOLD, DEFAULT_THRESHOLD_BYTES)
            libc.mallopt(M_TRIM_THRESHOLD, DEFAULT_THRESHOLD_BYTES)
            libc.malloc_trim(0)


@contextmanager
def system_memory_pool() -> Iterator[None]:
    """pyarrow allocates from the C library's allocator meanwhile (and from the previous pool after;
    arrays made meanwhile stay valid).

    Its default pool (mimalloc) hands freed pages back within milliseconds: reading the seed-size
    samples table through it cost 0.5 to 1.5 s of system time on the project's 2-core virtual
    machine, through the system pool 0.1 s (docs/report.md, "Measured"); a study's task tables
    likewise (:func:`reuse_freed_memory`)."""
    import pyarrow as pa

    previous = pa.default_memory_pool()
    pa.set_memory_pool(pa.system_memory_pool())
    try:
        yield
    finally:
        pa.set_memory_pool(previous)
