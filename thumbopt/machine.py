"""What machine a benchmark or a study ran on (for reports, manifests and JSON output).

A neutral module: the study layer (run manifests) and the benchmarks both use it, and neither
imports the other.
"""

from __future__ import annotations

import os
import platform
import sys


def machine_info() -> dict[str, object]:
    """CPU model (/proc/cpuinfo), usable cores, load averages, Python and numpy versions."""
    cpu = platform.processor() or "unknown"
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    try:
        nproc = len(os.sched_getaffinity(0))
    except AttributeError:
        nproc = os.cpu_count() or 1
    import numpy

    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "nproc": nproc,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "platform": platform.platform(),
        "load_average": load,
        "loadavg_1_5_15": " ".join(f"{x:.2f}" for x in load) if load else "unknown",
        # False under PYTHONDONTWRITEBYTECODE: modules without a .pyc are compiled at every start
        "writes_bytecode": not sys.dont_write_bytecode,
    }
