"""Run a sensitivity design end to end: tasks, storage, indices, manifest (``thumbopt sensitivity run``).

A task is one chunk of blocks (``design.chunk`` base samples or trajectories) of one context
(posture): it regenerates the context's design from the seed, evaluates the chunk's rows and
returns a table that is stored at once, atomically (:class:`SensitivityStore`, the study
store's machinery). A task's result depends only on (spec, chunk, posture), so results are
identical in-process and with ``workers`` processes, and an interrupted run is continued with
``resume=True`` without repeating a finished chunk.

Results directory: ``samples.parquet`` (every design row: posture, row, block, role, per
direction the force, status, certificate, then the parameters in physical units and the design's
unit values ``u_<parameter>``), ``sobol.csv`` (or ``morris.csv``), ``convergence.csv`` (indices
at N/4, N/2, N), ``by_kind.csv`` (Sobol), ``manifest.json``, and ``tasks/``, ``progress.json``.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pyarrow as pa

from thumbopt.errors import InputError
from thumbopt.sensitivity.analysis import (
    MORRIS_COLUMNS,
    SOBOL_COLUMNS,
    OutputIndices,
    analyze_context,
    by_kind,
    format_csv,
    top_groups,
)
from thumbopt.sensitivity.design import make_design, morris_unit, stream_seed
from thumbopt.sensitivity.evaluate import Evaluator, ThumbEvaluator
from thumbopt.sensitivity.spec import DESIGN_KEYS, DesignSettings, SensitivitySpec
from thumbopt.study.store import ResultsStore, atomic_write_text

FORMAT = "thumbopt-sensitivity-1"


@dataclass(frozen=True)
class Chunk:
    """Blocks [start, stop) of a context's design."""

    index: int
    start: int
    stop: int

    @property
    def key(self) -> str:
        return f"chunk{self.index:03d}"


@dataclass(frozen=True)
class Plan:
    """What a run computes: the design settings and the evaluator (picklable, sent to workers)."""

    name: str
    settings: DesignSettings
    evaluator: Evaluator
    fingerprint_value: str
    path: str = ""
    spec_record: dict = field(default_factory=dict, hash=False, compare=False)

    def fingerprint(self) -> str:
        return self.fingerprint_value

    def chunks(self) -> tuple[Chunk, ...]:
        n, c = self.settings.base_count, self.settings.chunk
        return tuple(Chunk(i, s, min(s + c, n)) for i, s in enumerate(range(0, n, c)))

    def tasks(self) -> tuple[tuple[Chunk, str], ...]:
        return tuple((c, p) for p in self.evaluator.contexts for c in self.chunks())

    def design(self, context: str):
        ci = self.evaluator.contexts.index(context)
        space = self.evaluator.space(context)
        return space, make_design(space, self.settings, self.design_seed(ci))

    def design_seed(self, context_index: int) -> int:
        return stream_seed(self.settings.seed, self.evaluator.stream, context_index, 0)


def plan_of(spec: SensitivitySpec) -> Plan:
    return Plan(spec.name, spec.design, ThumbEvaluator(spec), spec.fingerprint(), spec.path, spec.to_dict())


@dataclass(frozen=True)
class ChunkResult:
    chunk: Chunk
    context: str
    table: pa.Table
    meta: dict


def run_chunk(plan: Plan, chunk: Chunk, context: str) -> ChunkResult:
    """Evaluate one chunk of one context's design (a pure function of its arguments)."""
    t0 = time.perf_counter()
    ev = plan.evaluator
    space, design = plan.design(context)
    rows = design.rows_of_blocks(chunk.start, chunk.stop)
    unit = design.unit[rows]
    res = ev.evaluate(context, morris_unit(unit, plan.settings.levels) if plan.settings.method == "morris" else unit)
    n = unit.shape[0]
    cols: dict = {
        "posture": [context] * n,
        "row": np.arange(rows.start, rows.stop, dtype=np.int32),
        "block": design.block[rows].astype(np.int32),
        "role": design.role[rows].tolist(),
    }
    for o in ev.outputs:
        cols[f"{o}_{ev.value_label}"] = res.values[o]
        cols[f"{o}_certified"] = res.certified[o]
        cols[f"{o}_status"] = np.asarray(res.status[o]).astype(str).tolist()
    cols.update(res.columns)
    for j, name in enumerate(space.names):
        cols[f"u_{name}"] = unit[:, j]
    meta = {
        "chunk": chunk.key,
        "posture": context,
        "blocks": [chunk.start, chunk.stop],
        "rows": [rows.start, rows.stop],
        "design_seed": plan.design_seed(ev.contexts.index(context)),
        "seconds": res.seconds | {"task": time.perf_counter() - t0},
        "notes": res.notes,
        "warnings": list(res.warnings),
        "n_certified": {o: int(np.sum(res.certified[o])) for o in ev.outputs},
        "fallbacks": res.notes.get("fallbacks", 0),
    }
    return ChunkResult(chunk, context, pa.table(cols), meta)


class SensitivityStore(ResultsStore):
    """The study store (atomic per-task files, progress.json, fingerprint, resume) for chunks.

    ResultsStore is used by duck typing (a Plan has ``name``, ``tasks()`` and ``fingerprint()``, a
    Chunk a ``key``) while its signatures name the study's types: hence the ignores below, until
    they take Protocols.
    """

    def save(self, res: ChunkResult) -> None:  # type: ignore[override]
        self.store_task(res.chunk, res.context, res.table, res.meta)  # type: ignore[arg-type]


def execute_chunks(plan: Plan, tasks, on_result: Callable[[ChunkResult], None], *, workers: int = 1) -> None:
    """Run ``tasks`` in this process (workers = 1) or in a pool; ``on_result`` runs here as each ends."""
    from thumbopt.study.execute import worker_init

    if workers < 1:
        raise InputError("--workers must be >= 1", key="--workers")
    if workers == 1:
        for c, p in tasks:
            on_result(run_chunk(plan, c, p))
        return
    with ProcessPoolExecutor(max_workers=workers, initializer=worker_init) as pool:
        futures = [pool.submit(run_chunk, plan, c, p) for c, p in tasks]
        try:
            for f in as_completed(futures):
                on_result(f.result())
        except BaseException:
            for f in futures:
                f.cancel()
            raise


@dataclass(frozen=True)
class SensitivityResult:
    """indices : {context: {n: [OutputIndices]}}; the full-N rows are ``final``."""

    plan: Plan
    indices: dict[str, dict[int, list[OutputIndices]]]
    groups: dict[str, tuple[str, ...]]
    kinds: dict[str, str]

    @property
    def final(self) -> list[OutputIndices]:
        return [r for per in self.indices.values() for r in per[max(per)]]

    @property
    def rows(self) -> list[dict]:
        return [x for r in self.final for x in r.rows]


def run_design(
    plan: Plan,
    out_dir: str | Path,
    *,
    resume: bool = False,
    workers: int = 1,
    on_progress: Callable[[ChunkResult], None] | None = None,
) -> SensitivityResult:
    """Run (or continue) ``plan`` into ``out_dir``; write samples, indices and the manifest."""
    store = SensitivityStore(out_dir, plan)  # type: ignore[arg-type]  # see SensitivityStore
    todo = store.open(resume)
    t0 = time.perf_counter()

    def on_result(res: ChunkResult) -> None:
        store.save(res)
        if on_progress is not None:
            on_progress(res)

    with store:  # releases the directory's lock; leaves nothing when no chunk was stored
        execute_chunks(plan, todo, on_result, workers=workers)
    wall = time.perf_counter() - t0
    table = store.assemble()
    t1 = time.perf_counter()
    result = analyze_table(plan, table, workers=workers)
    t_analysis = time.perf_counter() - t1
    write_outputs(
        plan,
        result,
        Path(out_dir),
        store,
        wall=wall,
        analysis_s=t_analysis,
        tasks_run=len(todo),
        workers=workers,
        resume=resume,
    )
    return result


def analyze_table(plan: Plan, table: pa.Table, *, workers: int = 1) -> SensitivityResult:
    """The indices of every context and output from the stored rows (see :mod:`.analysis`);
    contexts are analysed in ``workers`` processes when there are several."""
    ev = plan.evaluator
    posture = np.asarray(table.column("posture").to_pylist())
    row = table.column("row").to_numpy()
    parts = []
    for ci, context in enumerate(ev.contexts):
        sel = np.flatnonzero(posture == context)
        parts.append((ci, context, table.take(pa.array(sel[np.argsort(row[sel])]))))
    if workers > 1 and len(parts) > 1:
        with ProcessPoolExecutor(max_workers=min(workers, len(parts))) as pool:
            done = list(pool.map(_analyze_context, [plan] * len(parts), *zip(*parts, strict=True)))
    else:
        done = [_analyze_context(plan, *p) for p in parts]
    indices, groups, kinds = {}, {}, {}
    for (_, context, _), (idx, names, k) in zip(parts, done, strict=True):
        indices[context], groups[context] = idx, names
        kinds.update(k)
    return SensitivityResult(plan, indices, groups, kinds)


def _analyze_context(plan: Plan, context_index: int, context: str, sub: pa.Table):
    ev, s = plan.evaluator, plan.settings
    space = ev.space(context)
    unit = np.stack([sub.column(f"u_{n}").to_numpy() for n in space.names], axis=1)
    values = {o: sub.column(f"{o}_{ev.value_label}").to_numpy(zero_copy_only=False) for o in ev.outputs}
    cert = {o: sub.column(f"{o}_certified").to_numpy(zero_copy_only=False).astype(bool) for o in ev.outputs}
    idx = analyze_context(
        s.method,
        space.groups,
        unit,
        values,
        cert,
        s,
        context=context,
        context_index=context_index,
        stream=ev.stream,
        outputs=ev.outputs,
        n_blocks=s.base_count,
    )
    return idx, space.group_names, space.group_kinds()


def _columns(method: str) -> tuple[str, ...]:
    return SOBOL_COLUMNS if method == "sobol" else MORRIS_COLUMNS


def write_outputs(
    plan: Plan,
    result: SensitivityResult,
    d: Path,
    store: SensitivityStore,
    *,
    wall: float,
    analysis_s: float,
    tasks_run: int,
    workers: int,
    resume: bool,
) -> None:
    from thumbopt.assumptions import as_records
    from thumbopt.machine import machine_info
    from thumbopt.study.run import _versions

    s = plan.settings
    cols = _columns(s.method)
    atomic_write_text(d / f"{s.method}.csv", format_csv(result.rows, cols))
    conv = [{"samples": n} | x for per in result.indices.values() for n, rs in per.items() for r in rs for x in r.rows]
    atomic_write_text(d / "convergence.csv", format_csv(conv, ("samples",) + cols))
    outputs = ["samples.parquet", f"{s.method}.csv", "convergence.csv", "manifest.json"]
    if s.method == "sobol":
        atomic_write_text(
            d / "by_kind.csv",
            format_csv(
                by_kind(result.rows, result.kinds), ("posture", "direction", "kind", "groups", "sum_S1", "sum_ST")
            ),
        )
        outputs.insert(3, "by_kind.csv")
    meta = store.load_task_metadata()
    ev = plan.evaluator
    versions = _versions()
    try:
        from importlib.metadata import version

        versions["SALib"] = version("SALib")
    except Exception:  # noqa: BLE001 - a dependency; recorded when present
        pass
    spaces = {c: ev.space(c) for c in ev.contexts}
    manifest = {
        "format": "thumbopt-sensitivity-manifest-1",
        "study": plan.name,
        "spec": plan.spec_record or {"path": plan.path},
        "fingerprint": plan.fingerprint(),
        "method": s.method,
        "design": {
            "settings": {k: getattr(s, k) for k in DESIGN_KEYS},
            "base_count": s.base_count,
            "rows_per_posture": {
                c: s.base_count * (len(spaces[c].group_names) + (2 if s.method == "sobol" else 1)) for c in ev.contexts
            },
            "seeds": {c: plan.design_seed(i) for i, c in enumerate(ev.contexts)},
            "scheme": "SALib sample.sobol (scrambled Sobol', calc_second_order=False) or sample.morris, seed "
            "SeedSequence(seed, spawn_key=(simulation, posture index, 0)); bootstrap seeds "
            "spawn_key=(simulation, posture index, 1 + direction index, N)",
        },
        "seeds": {
            "seed": s.seed,
            "streams": {c: plan.design_seed(i) for i, c in enumerate(ev.contexts)},
            "scheme": "SALib design seed = SeedSequence(seed, spawn_key=(simulation, posture index, 0)) + 1",
        },
        "evaluator": ev.describe(),
        "parameters": {
            c: [
                {
                    "name": p.name,
                    "group": p.group(s.grouping),
                    "kind": p.kind,
                    "distribution": p.distribution,
                    "lo": p.lo,
                    "hi": p.hi,
                    "truncation": p.truncation,
                }
                for p in sp.parameters
            ]
            for c, sp in spaces.items()
        },
        "groups": {c: list(g) for c, g in result.groups.items()},
        "certification": {
            f"{r.context} {r.output}": {"blocks": r.n_blocks, "kept": r.n_kept, "dropped": r.dropped}
            for r in result.final
        },
        "checks": {f"{r.context} {r.output}": r.checks for r in result.final},
        "output_moments": {
            f"{r.context} {r.output}": {"mean": r.mean, "sd": r.sd, "cv": r.sd / r.mean if r.mean else None}
            for r in result.final
        },
        "top_groups": top_groups(result.final, s.method),
        "versions": versions,
        "machine": machine_info(),
        "executor": {"kind": "process" if workers > 1 else "inprocess", "workers": workers, "resumed": resume},
        "solver": {
            "name": ev.describe().get("solver"),
            "fallbacks": sum(int(v.get("fallbacks", 0)) for v in meta.values()),
            "warnings": sorted({w for v in meta.values() for w in v["warnings"]}),
        },
        "timings_s": {
            "this_run_wall": wall,
            "analysis": analysis_s,
            "tasks_run_now": tasks_run,
            "per_task": {k: v["seconds"] for k, v in meta.items()},
        },
        "sampling": {k: v["notes"] for k, v in meta.items()},
        "assumptions": as_records(),
        "outputs": outputs,
    } | getattr(ev, "manifest_extra", dict)()
    atomic_write_text(d / "manifest.json", json.dumps(manifest, indent=2, default=float))


def run_sensitivity(
    spec: SensitivitySpec,
    out_dir: str | Path,
    *,
    resume: bool = False,
    workers: int = 1,
    on_progress: Callable[[ChunkResult], None] | None = None,
) -> SensitivityResult:
    """Run (or continue) the sensitivity spec ``spec`` into ``out_dir``."""
    from thumbopt.solvers import get_backend

    get_backend(spec.study.solver)  # unknown solver: SolverError before any work
    return run_design(plan_of(spec), out_dir, resume=resume, workers=workers, on_progress=on_progress)
