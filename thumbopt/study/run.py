"""Run a study end to end: tasks, storage, summaries, manifest (``thumbopt study run``).

:func:`run_study` writes, in the results directory: ``samples.parquet``, ``summary.csv``,
``table3.csv``, ``manifest.json`` (and the per-task files it assembled them from; see
:mod:`thumbopt.study.store`). A task that finishes is stored at once; an interrupted study is
continued with ``resume=True`` and repeats no finished task.
"""

from __future__ import annotations

import gc
import hashlib
import json
import math
import multiprocessing
import os
import platform
import sys
import time
import warnings
from importlib import metadata, resources
from pathlib import Path
from typing import Any

from thumbopt import __version__, limits, timing
from thumbopt.assumptions import as_records
from thumbopt.errors import InputError, ResultsError, SolverError, SpecError
from thumbopt.files import os_error_words
from thumbopt.machine import machine_info
from thumbopt.pages import reuse_freed_memory, small_pages
from thumbopt.study.analysis import (
    SUMMARY_COLUMNS,
    TABLE3_COLUMNS,
    Summary,
    constant_mean,
    summarize_study,
    write_csv,
)
from thumbopt.study.compare import METHODS_SUMMARY_COLUMNS, method_rows, methods_summary
from thumbopt.study.execute import check_executor, check_study_methods, connect, execute, preflight, study_plan
from thumbopt.study.spec import StudySpec
from thumbopt.study.store import PATHFIT_FILE, ResultsStore, atomic_write_text, remove_stale_handover_files

PACKAGES = ("numpy", "scipy", "cvxpy", "highspy", "clarabel", "osqp", "pyarrow", "matplotlib", "dask", "distributed")
DATA_FILES = (
    "holzbaur2005_thumb.toml",
    "smutz_1998_moment_arms.csv",
    "muscle_parameters.csv",
    "valero_cuevas_2003_subject_forces.csv",
    "valero_cuevas_2003_kinematic_params.csv",
    "wohlman_2013_table3.csv",
    "pearlman_2004_endpoint_forces.csv",
    "valero_cuevas_2003_simulation_results.csv",
)


class _Progress:
    """A tqdm bar over the problems solved (LPs and QPs: every method, every sample and direction)
    on a terminal; silent otherwise."""

    def __init__(self, total: int, enabled: bool | None) -> None:
        self.bar = None
        if enabled is None:
            enabled = sys.stderr.isatty()
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="problems", unit_scale=True, desc="study", file=sys.stderr)

    def update(self, n: int, text: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.update(n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _versions() -> dict[str, str]:
    out = {"thumbopt": __version__, "python": platform.python_version()}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            pass
    return out


def _data_sources(spec: StudySpec) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for name in DATA_FILES:
        data = resources.files("thumbopt.data").joinpath(name).read_bytes()
        out[f"thumbopt/data/{name}"] = hashlib.sha256(data).hexdigest()
    for label, path in (("problem", spec.problem), ("study", spec.path)):
        p = Path(path)
        out[label] = {"path": str(p), "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
    if spec.model != "default":
        p = Path(spec.model)
        out["model"] = {"path": str(p), "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
    return out


#: How a study with several methods picks the one its summaries, Table 3 and factor effects are about.
PRIMARY_RULE = (
    "the first method (listed order, then added references) whose problem maximizes and has no "
    "targets (a maximal-force problem, as the seed's LP); else the first listed method"
)


def _methods_record(plan, meta: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """The manifest's ``methods``: every method with its role, problem, solver and options, what it
    references, and its problems, solve time, fallbacks, warnings and status counts over the tasks."""
    out = []
    for label in plan.labels:
        pm = plan[label]
        rec = [v["methods"][label] for v in meta.values() if label in (v.get("methods") or {})]
        statuses: dict[str, int] = {}
        for r in rec:
            for k, n in r["statuses"].items():
                statuses[k] = statuses.get(k, 0) + int(n)
        problems = sum(int(r["problems"]) for r in rec)
        seconds = sum(float(r["seconds"]) for r in rec)
        out.append(
            dict(
                pm.method.to_dict(),
                problem_name=pm.compiled.spec.name,
                kind=pm.kind,
                first_order=pm.method.first_order,
                primary=label == plan.primary,
                references={name: ref for name, ref in pm.references},
                problems=problems,
                seconds_solving=seconds,
                seconds_per_problem=seconds / problems if problems else float("nan"),
                n_certified=sum(int(r["n_certified"]) for r in rec),
                statuses=statuses,
                fallbacks=sum(int(r["fallbacks"]) for r in rec),
                warnings=sorted({w for r in rec for w in r["warnings"]}),
            )
        )
    return out


def run_study(
    spec: StudySpec,
    out_dir: str | Path,
    *,
    resume: bool = False,
    executor: str = "inprocess",
    workers: int = 1,
    scheduler: str | None = None,
    progress: bool | None = None,
) -> Summary:
    """Run (or continue) ``spec`` into ``out_dir`` and return its summary.

    Everything is checked before the results directory is created (docs/study.md, "Bad input
    and resume"): the executor options, the solver, the output path, the directory's state (a
    new run needs a new or empty directory; ``resume`` a thumbopt results directory of the same
    results fingerprint, whose tasks are verified), the memory the tasks need, and one sample of
    each cell through the tasks' own code (:func:`~thumbopt.study.execute.preflight`). A run that
    fails before its first task is stored leaves nothing behind; a failed write keeps every
    stored task. Why tasks are re-run on ``resume`` is issued as a :class:`ResultsWarning`.
    Every method of the spec is checked with the rest (:func:`~thumbopt.study.execute.check_study_methods`),
    and the summary is that of the method Table 3 is about (:func:`thumbopt.study.methods.primary_method`).
    """
    # the tasks' fresh large arrays in 4 KiB pages, freed ones kept for the next task (thumbopt.pages)
    with small_pages(), reuse_freed_memory():
        return _run_study(
            spec, out_dir, resume=resume, executor=executor, workers=workers, scheduler=scheduler, progress=progress
        )


def _run_study(
    spec: StudySpec,
    out_dir: str | Path,
    *,
    resume: bool,
    executor: str,
    workers: int,
    scheduler: str | None,
    progress: bool | None,
) -> Summary:
    from thumbopt.files import output_dir

    executor = check_executor(executor, workers, scheduler)
    if not spec.methods:
        _check_solver(spec)
    check_study_methods(spec)  # unknown solver, options, a solver that cannot solve its problem: SpecError
    n_methods = len(study_plan(spec).methods)
    output_dir(out_dir, what="results directory", key="-o", error=ResultsError, parents=True)
    store = ResultsStore(out_dir, spec)
    plan = store.check(resume)
    check_memory(spec, executor, workers, len(plan.todo))
    client = None
    if plan.todo:
        try:
            with timing.phase("preflight"):
                preflight(spec)
        except SolverError as exc:  # the solver cannot solve this problem
            file, key = spec.key_of("solver")
            raise SpecError(str(exc), file=file, key=key) from None
        if executor == "dask":
            assert scheduler is not None  # check_executor refuses a dask run without one
            client = connect(scheduler)
    gc.freeze()  # the objects of the set-up (modules, kernels, model) are not collected again during the run
    try:
        todo = store.open(plan)
        store.write_samples_while_running()
        with store:  # the lock is held until the outputs are written; nothing is left if no task is stored
            for note in plan.notes:  # once the directory is ours: a refused run prints one line only
                warnings.warn(note, ResultsWarning, stacklevel=2)
            t0 = time.perf_counter()
            per_task = spec.samples * len(spec.directions) * n_methods
            bar = _Progress(per_task * len(todo), progress)

            def on_result(res) -> None:
                with timing.phase("storage"):
                    store.save(res)
                bar.update(per_task, f"{res.cell.key} {res.posture}")

            remove_stale_handover_files()  # (what workers of a killed run left in the RAM file system)
            try:
                # process workers write their tasks' files (store.files), this process counts them
                execute(
                    spec,
                    todo,
                    on_result,
                    executor=executor,
                    workers=workers,
                    scheduler=scheduler,
                    client=client,
                    in_worker=store.files.write_and_hand_over if executor == "process" else None,
                )
            except OSError as exc:  # a worker could not write its task's files
                raise store.store_error(exc) from None
            finally:
                bar.close()
                if executor == "process":  # (the workers are gone: what a failed run did not receive)
                    remove_stale_handover_files(os.getpid())
            wall = time.perf_counter() - t0
            try:
                return _finish(
                    spec,
                    store,
                    wall=wall,
                    tasks_run=len(todo),
                    executor=executor,
                    workers=workers,
                    scheduler=scheduler,
                    resume=resume,
                )
            except OSError as exc:
                raise ResultsError(
                    f"cannot write the study's outputs: {os_error_words(exc)}; every task is stored: "
                    "free space and run the same command with --resume to write them",
                    file=str(exc.filename or out_dir),
                    key="--resume",
                ) from None
    finally:
        gc.unfreeze()
        if client is not None:
            client.close()


class ResultsWarning(UserWarning):
    """A stored task could not be used on --resume and is run again (the message says why)."""


def _check_solver(spec: StudySpec) -> None:
    from thumbopt.solvers import get_backend

    try:
        get_backend(spec.solver)
    except SolverError as exc:
        file, key = spec.key_of("solver")
        raise SpecError(str(exc), file=file, key=key) from None


def check_memory(spec: StudySpec, executor: str, workers: int, tasks: int) -> None:
    """Refuse a run whose tasks held at once would need more memory than the machine has
    available (:func:`thumbopt.limits.study_memory_bytes`); dask workers are the cluster's."""
    if executor == "dask" or not tasks:
        return
    at_once = min(workers, tasks) if executor == "process" else 1
    forked = "fork" in multiprocessing.get_all_start_methods()
    need = limits.study_memory_bytes(
        spec.samples, at_once, workers=at_once if executor == "process" else 0, forked=forked
    )
    have = limits.available_memory_bytes()
    if have is not None and need > have:
        per = f"{at_once} tasks at once (--workers {workers})" if at_once > 1 else "one task at a time"
        raise InputError(
            f"{spec.samples} samples per task need about {_size(need)} ({per}, about "
            f"{limits.STUDY_BYTES_PER_SAMPLE // 1000} kB per sample at a task's peak); this machine has "
            f"{_size(have)} available",
            file=spec.key_of("samples")[0],
            key=spec.key_of("samples")[1],
            accepted="fewer samples or fewer --workers",
        )


def _size(n: int) -> str:
    return f"{n / 2**30:.1f} GiB" if n >= 2**30 else f"{n / 2**20:.0f} MiB"


def _finish(
    spec: StudySpec,
    store: ResultsStore,
    *,
    wall: float,
    tasks_run: int,
    executor: str,
    workers: int,
    scheduler: str | None,
    resume: bool,
) -> Summary:
    """samples.parquet, summary.csv, table3.csv, methods_summary.csv and manifest.json from the
    stored tasks (the summaries of the method Table 3 is about)."""
    from thumbopt.solvers import registered_backends

    start, at_start, at_start_cpu = timing.clock(), timing.snapshot(), timing.snapshot(cpu=True)
    plan = study_plan(spec)
    with timing.phase("storage"):
        table = store.assemble(wait=False)  # samples.parquet is written by a thread while the summaries are made
        forcesets = store.assemble_forcesets()
    summary = summarize_study(method_rows(table, plan.primary), spec)
    d = store.dir
    atomic_write_text(d / "summary.csv", write_csv(summary.rows, SUMMARY_COLUMNS))
    atomic_write_text(d / "table3.csv", write_csv(summary.table3, TABLE3_COLUMNS))
    atomic_write_text(d / "methods_summary.csv", write_csv(methods_summary(table), METHODS_SUMMARY_COLUMNS))
    with timing.phase("storage"):
        store.written()
    meta = store.load_task_metadata()
    from thumbopt.model import load_spec

    mspec = load_spec(None if spec.model == "default" else spec.model)
    intrinsic_paths = {m.name: ("path" if m.has_path else f"table:{m.moment_arm_table}") for m in mspec.muscles}
    outputs = ["samples.parquet", "summary.csv", "table3.csv", "methods_summary.csv", "manifest.json"]
    pathfit_data, pathfit_error = _pathfit_data(mspec)
    if pathfit_data is not None:
        atomic_write_text(d / PATHFIT_FILE, json.dumps(pathfit_data, indent=1))
        outputs.append(PATHFIT_FILE)
    manifest = {
        "format": "thumbopt-study-manifest-1",
        "study": spec.name,
        "spec": spec.to_dict(),
        "fingerprint": store.samples_fingerprint,
        "results_fingerprint": store.fingerprint,
        "sampling_fingerprint": spec.sampling_fingerprint(store.inputs),
        "methods": _methods_record(plan, meta),
        "versions": _versions(),
        "machine": machine_info(),
        "seeds": {
            "seed": spec.seed,
            "streams": {k: v["spawn_key"] for k, v in meta.items()},
            "scheme": "numpy SeedSequence(seed, spawn_key=(simulation, posture index)), PCG64",
        },
        "solver": {
            "name": plan[plan.primary].method.solver,
            "solved_by": sorted({str(v.get("solver")) for v in meta.values()}),
            "registered": list(registered_backends()),
            "reference_solvers": plan.reference_solvers,
            "fallbacks": sum(v["fallbacks"] for v in meta.values()),
            "fallbacks_per_task": {k: v["fallbacks"] for k, v in meta.items()},
            "warnings": sorted({w for v in meta.values() for w in v["warnings"]}),
        },
        "timings_s": {
            "this_run_wall": wall,
            "tasks_run_now": tasks_run,
            "per_task": {k: v["seconds"] for k, v in meta.items()},
        },
        "executor": {
            "kind": executor,
            "workers": workers,
            "scheduler": scheduler,
            "resumed": resume,
            "rerun_on_resume": store.notes,
        },
        "sampling": {k: v["notes"] for k, v in meta.items()},
        "model": {
            "name": mspec.name,
            "source": mspec.source,
            "moment_arms_of_muscles": intrinsic_paths,
            "notes": list(mspec.notes),
        },
        "data_sources": dict(_data_sources(spec), problem_files=store.inputs.get("problem_files", {})),
        "assumptions": as_records(),
        "convergence": {
            "criterion": f"mean of the last {spec.last_fraction:.0%} of certified samples within "
            f"{spec.tolerance:.0%} of the final mean",
            "all_converged": summary.all_converged(),
            "failed": [
                f"sim{r['simulation']} {r['posture']} {r['direction']}" for r in summary.rows if not r["converged"]
            ],
            "running_mean_criterion": "the running mean within the tolerance of the final mean over the "
            "last fraction of samples (Valero-Cuevas 2003's wording)",
            "running_mean_failed": [
                f"sim{r['simulation']} {r['posture']} {r['direction']}"
                for r in summary.rows
                if not r["running_mean_converged"]
            ],
            "same_in_every_sample": [
                f"sim{r['simulation']} {r['posture']} {r['direction']}" for r in summary.rows if constant_mean(r)
            ],
            "undefined": [
                f"sim{r['simulation']} {r['posture']} {r['direction']}"
                for r in summary.rows
                if math.isnan(r["convergence_error"])
            ],
        },
        "factor_effects": summary.factor_effects,
        "analysis": {
            "method": plan.primary,
            "method_rule": PRIMARY_RULE,
            "sample_set": summary.sample_set,
            "headline": summary.headline,
            "samples_averaged": {
                f"sim{r['simulation']}_{r['posture']}": {"n_samples": r["n_samples"], "n_valid": r["n_valid"]}
                for r in summary.table3
            },
        },
        "outputs": outputs,
    }
    if pathfit_error:
        manifest["pathfit_figures_error"] = pathfit_error
    if forcesets is not None:
        manifest["forcesets"] = forcesets
        manifest["outputs"] += forcesets["outputs"]
    atomic_write_text(d / "manifest.json", json.dumps(manifest, indent=2, default=float))
    now = timing.clock()  # summaries: the time of _finish that is not storage
    timing.add(
        "summaries",
        now[0] - start[0] - timing.since(at_start).get("storage", 0.0),
        now[1] - start[1] - timing.since(at_start_cpu, cpu=True).get("storage", 0.0),
    )
    return summary


def _pathfit_data(mspec) -> tuple[dict[str, Any] | None, str]:
    """``(data, "")`` of :data:`~thumbopt.study.store.PATHFIT_FILE` where every intrinsic muscle of ``mspec`` has a fitted
    path, ``(None, "")`` where one has not (the report then says why the figures are absent), and
    ``(None, why)`` where the data could not be made (the stored tasks are what counts: the run goes
    on, the manifest says why, and the report draws the figures from the model file instead)."""
    from thumbopt.model.spec import INTRINSIC

    names = {m.name: m for m in mspec.muscles}
    if not all(m in names and names[m].has_path for m in INTRINSIC):
        return None, ""
    try:
        from thumbopt.pathfit.report import figure_data

        return figure_data(mspec), ""
    except Exception as exc:  # noqa: BLE001 - optional figure data never fails a run whose tasks are stored
        return None, f"{type(exc).__name__}: {exc}"
