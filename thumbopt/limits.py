"""How large a run may be: the limits the spec readers and the command line share, and why.

- :data:`MAX_STUDY_SAMPLES`: samples per (cell, posture) of a study. A task holds all its
  samples at once: their C matrices, the LP engine's working arrays and the solutions of every
  direction, :data:`STUDY_BYTES_PER_SAMPLE` at the task's peak (so about 20 GB at this limit).
- :data:`MAX_WORKERS`: worker processes a command starts (each a Python process with its own
  copy of the model); :data:`MAX_SEED`: seeds are unsigned 32-bit integers.
- :func:`available_memory_bytes`: what this machine can still give, so that a run whose tasks
  would not fit (samples x bytes per sample x tasks held at once) is refused before it starts
  rather than killed by the kernel part-way.

This module imports nothing but the standard library: the command line reads it at start-up.
"""

from __future__ import annotations

import os

#: Most samples per (cell, posture) of a study run (the spec's ``samples`` and ``--samples``).
MAX_STUDY_SAMPLES = 1_000_000
#: Most worker processes a command starts.
MAX_WORKERS = 256
#: Seeds are unsigned 32-bit integers (what every random source in thumbopt accepts).
MAX_SEED = 2**32 - 1
#: Peak memory of one study task per sample, five directions (bytes), rounded up from the peak
#: resident-set growth measured on 50,000-sample tasks of studies/wohlman2013.toml (12-17 kB per
#: sample with batched-simplex, experimental and orthogonal cells; tracemalloc peak 10-14 kB).
STUDY_BYTES_PER_SAMPLE = 20_000
#: Memory of a worker process beyond its task, bytes: a forked worker shares the parent's
#: Python, numpy, model and CVXPY pages (13-15 MiB private measured per worker of a --workers 2
#: study); a spawned one (no fork on the platform) imports them again, about 200 MiB.
STUDY_BYTES_PER_WORKER = 50 * 2**20
STUDY_BYTES_PER_SPAWNED_WORKER = 250 * 2**20


def available_memory_bytes() -> int | None:
    """Memory the kernel can give without swapping (Linux ``MemAvailable``), or None if unknown."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, OSError, ValueError):
        return None


def study_memory_bytes(samples: int, tasks_at_once: int, workers: int = 0, forked: bool = True) -> int:
    """Estimated peak memory a study still needs: ``tasks_at_once`` tasks of ``samples`` samples,
    and ``workers`` worker processes (0: the tasks run in this process, already running)."""
    per_worker = STUDY_BYTES_PER_WORKER if forked else STUDY_BYTES_PER_SPAWNED_WORKER
    return tasks_at_once * samples * STUDY_BYTES_PER_SAMPLE + workers * per_worker
