"""``thumbopt bench ...``: benchmarks that measure time on this machine.

Each benchmark lives in a module of :mod:`thumbopt.bench` exposing ``register(subparsers)``;
it reports ratios against a baseline measured in the same run (never a timed test).
"""

from __future__ import annotations

import importlib

#: Benchmark modules, each adding one ``thumbopt bench NAME`` command.
BENCH_MODULES: tuple[str, ...] = (
    "thumbopt.bench.lp",
    "thumbopt.bench.model",
    "thumbopt.bench.problems",
    "thumbopt.bench.qp",
    "thumbopt.bench.study",
    "thumbopt.bench.forcesets",
    "thumbopt.bench.report",
)


def register(sub) -> None:
    parser = sub.add_parser("bench", help="measure speed on this machine (ratios against a same-run baseline)")
    bench_sub = parser.add_subparsers(dest="bench", metavar="BENCHMARK")
    bench_sub.required = True
    for name in BENCH_MODULES:
        importlib.import_module(name).register(bench_sub)
