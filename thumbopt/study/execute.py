"""Running the (cell, posture) tasks of a study: one task = sample, build C, solve every direction.

:func:`run_task` is a pure function of (spec, cell, posture): its result depends on nothing
else, which is what makes results identical across executors and worker counts. Executors:

- ``inprocess`` (default): tasks one after another in this process;
- ``process``: a pool of ``workers`` processes (``--workers N``);
- ``dask``: an existing dask.distributed cluster (``--executor dask --scheduler ADDRESS``).

Each finished task is handed to a callback in the parent process (which stores it at once), so
an interrupted study keeps every completed task. Worker processes die with the process that
started them, even a SIGKILLed one (:func:`_worker_init`). :func:`check_executor` and
:func:`preflight` refuse bad options and a model, problem or solver that cannot work before
anything is written.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import numpy as np

from thumbopt.errors import InputError
from thumbopt.study.sampling import TaskSamples, sample_task, task_seed
from thumbopt.study.spec import Cell, StudySpec

EXECUTORS = ("inprocess", "process", "dask")


@dataclass
class TaskResult:
    """Everything one (cell, posture) produced. Arrays are (N,) or (N, k), per direction."""

    cell: Cell
    posture: str
    samples: TaskSamples
    directions: tuple[str, ...]
    objective: dict[str, np.ndarray]
    force_N: dict[str, np.ndarray]
    torque_Nm: dict[str, np.ndarray]
    activations: dict[str, np.ndarray]
    status: dict[str, np.ndarray]
    primal_residual: dict[str, np.ndarray]
    dual_residual: dict[str, np.ndarray]
    gap: dict[str, np.ndarray]
    certified: dict[str, np.ndarray]
    torque_names: tuple[str, ...]
    solver: str
    fallbacks: int
    seconds: dict[str, float] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()
    spawn_key: tuple[int, ...] = ()
    forcesets: Any = None  # thumbopt.forcesets.study.ForceSetTask with the [forcesets] option


@lru_cache(maxsize=4)
def _model(path: str):
    from thumbopt.model import load_model

    return load_model(None if path == "default" else path)


@lru_cache(maxsize=8)
def _problem(problem_path: str, output_names: tuple[str, ...], muscle_names: tuple[str, ...]):
    from thumbopt.problems import compile_problem, load_spec

    return compile_problem(load_spec(problem_path), output_names, muscle_names)


CERTIFY_EPS = 1e-6


def run_task(spec: StudySpec, cell: Cell, posture: str) -> TaskResult:
    """Sample (cell, posture), build its C matrices and solve the problem in every direction."""
    from thumbopt.problems import TaskData, solve

    t0 = time.perf_counter()
    model = _model(spec.model)
    samples = sample_task(spec, cell, posture, model)
    t_sample = time.perf_counter() - t0
    problem = _problem(spec.problem, samples.output_names, samples.muscle_names)
    N = spec.samples
    ok = ~samples.singular
    C = np.where(ok[:, None, None], samples.C, 0.0)
    res = {k: {} for k in ("objective", "force_N", "torque_Nm", "activations", "status", "primal_residual",
                           "dual_residual", "gap", "certified")}
    warnings: list[str] = []
    t1 = time.perf_counter()
    # All directions in one batch (per-sample direction vectors): one solve per task, through the
    # problem layer's one solve path (targets, e.g. fractions of each sample's maximum, included).
    data = TaskData.concatenate([
        TaskData.build(C, output_names=samples.output_names, muscle_names=samples.muscle_names,
                       max_force_N=samples.max_force_N, pcsa_cm2=samples.pcsa_cm2, direction=d)
        for d in spec.directions])
    sol = solve(problem, data, solver=spec.solver)
    fallbacks = int(sol.fallbacks)
    warnings.extend(sol.warnings)
    torque_names = tuple(sol.torque_names)
    for i, d in enumerate(spec.directions):
        part = sol.take(slice(i * N, (i + 1) * N))
        res["status"][d] = np.where(ok, part.status.astype("<U16"), "singular")
        res["certified"][d] = part.is_optimal(CERTIFY_EPS) & ok
        res["objective"][d] = np.where(ok, part.objective, np.nan)
        res["force_N"][d] = np.where(ok[:, None], part.force_N, np.nan)
        res["torque_Nm"][d] = np.where(ok[:, None], part.torque_Nm, np.nan)
        res["activations"][d] = np.where(ok[:, None], part.activations, np.nan)
        res["primal_residual"][d] = np.where(ok, part.primal_residual, np.nan)
        res["dual_residual"][d] = np.where(ok, part.dual_residual, np.nan)
        res["gap"][d] = np.where(ok, part.gap, np.nan)
    t_solve = time.perf_counter() - t1
    fsets = None
    if spec.forcesets is not None:  # the study option: feasible-set summaries of the same samples
        from thumbopt.forcesets.study import task_forcesets

        lp_force = {d: np.where(res["certified"][d][:, None], res["force_N"][d], np.nan) for d in spec.directions}
        fsets = task_forcesets(spec, cell, posture, samples, lp_force, model)
    return TaskResult(
        forcesets=fsets,
        cell=cell, posture=posture, samples=samples, directions=spec.directions, torque_names=torque_names,
        solver=sol.solver, fallbacks=fallbacks, warnings=tuple(warnings),
        seconds={"sampling_and_C": t_sample, "solving": t_solve, "total": time.perf_counter() - t0, "lps": N * len(spec.directions)},
        spawn_key=tuple(task_seed(spec, cell, posture).spawn_key), **res,
    )


def preflight(spec: StudySpec) -> None:
    """Everything a task needs, checked on one sample of each cell before any work: the model
    loads, the problem spec loads and compiles for the cell's outputs, and the solver can solve it
    (the tasks' own code path, so what fails here would fail in every task). Raises the typed
    error of the layer that refuses (ModelFormatError, SpecError, SolverError)."""
    one = replace(spec, samples=1)
    for cell in spec.cells:
        _dry_run(one, cell, spec.postures[0])


_dry_run = run_task  # preflight's reference to the task function (tests may wrap run_task)

#: Seconds between a worker's checks that its parent is still alive (the portable fallback).
PARENT_POLL_S = 0.5
_PR_SET_PDEATHSIG = 1


def _worker_init(parent_pid: int | None = None) -> None:
    """Initializer of every study worker process.

    - one process per core: each process's model evaluation stays single-threaded;
    - a worker dies with the process that started it, even when that one is SIGKILLed (which
      runs no clean-up): on Linux the kernel sends SIGTERM (``prctl(PR_SET_PDEATHSIG)``);
      everywhere a daemon thread exits the worker once its parent process id changes.
    """
    os.environ.setdefault("THUMBOPT_THREADS", "1")
    first_parent = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if parent_pid is not None and first_parent != parent_pid:  # the parent died before prctl
        os._exit(1)
    threading.Thread(target=_exit_when_orphaned, args=(first_parent,), name="thumbopt-parent-watch",
                     daemon=True).start()


def _exit_when_orphaned(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        if os.getppid() != parent:
            os._exit(1)


def _pool_context():
    """fork where the platform has it (the model and the compiled problem are inherited), else spawn."""
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def check_executor(executor: str, workers: int, scheduler: str | None) -> str:
    """The executor that will run (``inprocess`` with ``workers > 1`` is ``process``); InputError
    naming the option for an unknown executor, a worker count below 1, a dask run without
    ``--scheduler`` or without dask installed. Call before any work."""
    if executor not in EXECUTORS:
        raise InputError(f"unknown executor {executor!r}", key="--executor", accepted=EXECUTORS)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"the worker count must be an integer >= 1, got {workers!r}", key="--workers",
                         accepted=">= 1")
    if executor == "inprocess" and workers > 1:
        executor = "process"
    if executor == "dask":
        if not scheduler:
            raise InputError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)",
                             key="--scheduler")
        try:
            import dask.distributed  # noqa: F401
        except ImportError as exc:
            raise InputError(f"dask.distributed is not installed ({exc}); pip install 'thumbopt[dask]'",
                             key="--executor") from None
    return executor


def connect(scheduler: str):
    """A dask.distributed Client of ``scheduler``; InputError naming ``--scheduler`` if it fails."""
    from dask.distributed import Client

    try:
        return Client(scheduler, timeout="10s")
    except Exception as exc:  # noqa: BLE001 - any connection failure is bad input here
        raise InputError(f"cannot connect to the dask scheduler at {scheduler}: {exc}", key="--scheduler") from None


def execute(
    spec: StudySpec,
    tasks: Iterable[tuple[Cell, str]],
    on_result: Callable[[TaskResult], None],
    *,
    executor: str = "inprocess",
    workers: int = 1,
    scheduler: str | None = None,
    client=None,
) -> None:
    """Run ``tasks`` and call ``on_result`` in this process as each one finishes (``client``: a
    connected dask Client, else :func:`connect` is called for ``executor="dask"``)."""
    tasks = list(tasks)
    executor = check_executor(executor, workers, scheduler)
    if executor == "inprocess":
        for cell, posture in tasks:
            on_result(run_task(spec, cell, posture))
        return
    if executor == "process":
        with ProcessPoolExecutor(max_workers=workers, mp_context=_pool_context(), initializer=_worker_init,
                                 initargs=(os.getpid(),)) as pool:
            pending = {pool.submit(run_task, spec, c, p) for c, p in tasks}
            try:
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for f in done:
                        on_result(f.result())
            except BaseException:
                for f in pending:
                    f.cancel()
                raise
        return
    from dask.distributed import as_completed

    own = client is None
    client = connect(scheduler) if own else client
    try:
        futures = [client.submit(run_task, spec, c, p, pure=False) for c, p in tasks]
        for f in as_completed(futures):
            on_result(f.result())
    finally:
        if own:
            client.close()
