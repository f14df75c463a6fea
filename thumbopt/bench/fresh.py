"""A benchmark run in a fresh interpreter (``python -m MODULE ARGS... RESULT``): the parent's
side (:func:`run_fresh`: wall time, the CPU time of the child and all it waited for, its JSON
result) and the child's (:func:`quiet_cli`: a CLI command with its stdout discarded)."""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class FreshRun:
    """``result``: what the child wrote to its RESULT file; ``started`` and ``ended``: the parent's
    ``time.time()`` around the child; ``cpu_seconds``: user plus system time of the child and of
    the processes it waited for."""

    result: dict[str, Any]
    started: float
    ended: float
    cpu_seconds: float

    @property
    def wall_seconds(self) -> float:
        return self.ended - self.started


def run_fresh(module: str, args: list[str], result: Path, what: str) -> FreshRun:
    """``python -m module *args result``; RuntimeError naming ``what`` (with the end of the child's
    stderr) when it fails or its result's ``code`` is not 0."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.time()
    proc = subprocess.run([sys.executable, "-m", module, *args, str(result)], capture_output=True, text=True)
    t1 = time.time()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0 or not result.exists():
        raise RuntimeError(f"{what} failed: {proc.stderr.strip()[-2000:]}")
    r = json.loads(result.read_text())
    if r["code"] != 0:
        raise RuntimeError(f"{what} exited with {r['code']}: {proc.stderr.strip()[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return FreshRun(r, t0, t1, cpu)


def quiet_cli(argv: list[str]) -> int:
    """``thumbopt ARGV`` in this process with its standard output discarded; its exit status."""
    from thumbopt import cli

    with open(os.devnull, "w") as devnull:
        stdout, sys.stdout = sys.stdout, devnull
        try:
            return cli.main(argv)
        finally:
            sys.stdout = stdout
