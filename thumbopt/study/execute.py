"""Running the (cell, posture) tasks of a study: one task = sample, build C, solve every direction.

:func:`run_task` is a pure function of (spec, cell, posture): its result depends on nothing
else, which is what makes results identical across executors and worker counts. Executors:

- ``inprocess`` (default): tasks one after another in this process;
- ``process``: a pool of ``workers`` processes (``--workers N``);
- ``dask``: an existing dask.distributed cluster (``--executor dask --scheduler ADDRESS``).

Each finished task is handed to a callback in the parent process (which stores it at once), so
an interrupted study keeps every completed task. Worker processes die with the process that
started them, even a SIGKILLed one (:func:`worker_init`). :func:`check_executor` and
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
from typing import TYPE_CHECKING, Any

import numpy as np

from thumbopt import timing
from thumbopt.errors import InputError
from thumbopt.study.sampling import TaskSamples, sample_task, task_seed
from thumbopt.study.spec import Cell, StudySpec

if TYPE_CHECKING:
    from thumbopt.solvers.base import SolutionBatch

EXECUTORS = ("inprocess", "process", "dask")


@dataclass
class MethodResult:
    """One method's answers in one task: arrays over the N x D rows (direction-major: all samples
    of the first direction, then the next), singular postures included (status ``singular``).

    objective : (rows,) in the problem's sense; force_along_N : (rows,) the tip force along the
    row's direction; force_N : (rows, 3); torque_Nm : (rows, n_torques); activations : (rows, n_m);
    target_N : (rows,) the problem's first target (NaN when it has none, or where its reference was
    not certified); status, certified, primal/dual residual, gap : (rows,).
    seconds : wall time of this method's solve in this task; problems : rows solved.
    """

    label: str
    problem: str  # the problem spec's name
    solver: str
    role: str
    kind: str
    objective: np.ndarray
    force_along_N: np.ndarray
    force_N: np.ndarray
    torque_Nm: np.ndarray
    activations: np.ndarray
    target_N: np.ndarray
    status: np.ndarray
    certified: np.ndarray
    primal_residual: np.ndarray
    dual_residual: np.ndarray
    gap: np.ndarray
    seconds: float
    problems: int
    fallbacks: int = 0
    warnings: tuple[str, ...] = ()


@dataclass
class TaskResult:
    """Everything one (cell, posture) produced: its samples and every method's answers on them."""

    cell: Cell
    posture: str
    samples: TaskSamples
    directions: tuple[str, ...]
    methods: tuple[MethodResult, ...]
    primary: str
    torque_names: tuple[str, ...]
    seconds: dict[str, Any] = field(default_factory=dict)  # seconds by phase, "lps" a count, "phases" a dict
    warnings: tuple[str, ...] = ()
    spawn_key: tuple[int, ...] = ()
    forcesets: Any = None  # thumbopt.forcesets.study.ForceSetTask with the [forcesets] option

    def method(self, label: str) -> MethodResult:
        return next(m for m in self.methods if m.label == label)

    @property
    def solver(self) -> str:
        """The solver of the method Table 3 is about."""
        return self.method(self.primary).solver

    @property
    def fallbacks(self) -> int:
        return sum(m.fallbacks for m in self.methods)


@lru_cache(maxsize=4)
def cached_model(path: str):
    """The model of a spec's ``model`` key (``"default"``: the embedded one), loaded once per process
    (the study's tasks, the sensitivity designs, the benchmarks)."""
    from thumbopt.model import load_model

    return load_model(None if path == "default" else path)


@lru_cache(maxsize=8)
def cached_problem(problem_path: str, output_names: tuple[str, ...], muscle_names: tuple[str, ...]):
    """The compiled problem of a spec file (one-method callers: the sensitivity designs, bench study)."""
    from thumbopt.problems import compile_problem, load_spec

    return compile_problem(load_spec(problem_path), output_names, muscle_names)


#: A sample counts as certified when its objective is finite and its relative residuals and gap are
#: all at most this (``SolutionBatch.is_optimal``); the study's tasks and the sensitivity designs use it.
CERTIFY_EPS = 1e-6


def task_shapes(spec: StudySpec) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """The distinct (output names, muscle names) of the study's cells (what its problems are
    compiled for): the Holzbaur thumb's outputs for experimental kinematics, the orthogonal
    thumb's (with the spec's tip torques) for orthogonal kinematics."""
    from thumbopt.model.orthogonal import OrthogonalThumbModel

    out = []
    for kin in spec.factors["kinematics"]:
        if kin == "experimental":
            names = tuple(cached_model(spec.model).output_names)
        else:
            names = tuple(OrthogonalThumbModel(muscles=spec.muscles, **spec.orthogonal.model_options()).output_names)
        if (names, spec.muscles) not in out:
            out.append((names, spec.muscles))
    return out


def check_study_methods(spec: StudySpec) -> None:
    """SpecError, before any work, for a method that cannot run on every cell of ``spec``
    (:func:`thumbopt.study.methods.check_methods`)."""
    from thumbopt.study.methods import check_methods

    check_methods(spec.study_methods(), task_shapes(spec), file=spec.path)


def study_plan(spec: StudySpec):
    """The :class:`~thumbopt.study.methods.MethodPlan` of the study's first cell shape (which
    methods run, which are references, which one Table 3 is about)."""
    from thumbopt.study.methods import method_plan

    outputs, muscles = task_shapes(spec)[0]
    return method_plan(spec.study_methods(), outputs, muscles)


def directions_batch(samples: TaskSamples, directions: tuple[str, ...]):
    """The :class:`~thumbopt.problems.TaskData` of ``samples`` in every direction, one after the
    other (N x len(directions) problems, direction-major); singular postures get C = 0 (their
    rows are marked ``singular`` by the caller, whatever the solver says of them).

    Equal to ``TaskData.concatenate`` of one ``TaskData.build`` per direction, made in one copy
    of each array (the per-sample arrays tiled, the direction vectors repeated)."""
    from thumbopt.problems import TaskData
    from thumbopt.problems.data import direction_vectors

    C = np.asarray(samples.C, dtype=float)
    if samples.singular.any():
        C = np.where(~samples.singular[:, None, None], C, 0.0)
    N, D, n_m = C.shape[0], len(directions), C.shape[2]
    vectors = [direction_vectors(d) for d in directions]
    names = {v[3] for v in vectors}
    # direction, perp1, perp2: (D, 3) each
    axes = (np.stack([v[0] for v in vectors]), np.stack([v[1] for v in vectors]), np.stack([v[2] for v in vectors]))

    def tiled(a) -> np.ndarray:
        return np.tile(np.broadcast_to(np.asarray(a, dtype=float), (N, n_m)), (D, 1))

    def repeated(i: int) -> np.ndarray:
        return np.repeat(axes[i], N, axis=0)

    return TaskData(
        C=np.tile(C, (D, 1, 1)),
        output_names=tuple(samples.output_names),
        muscle_names=tuple(samples.muscle_names),
        max_force_N=tiled(samples.max_force_N),
        pcsa_cm2=tiled(samples.pcsa_cm2),
        direction=repeated(0),
        perp1=repeated(1),
        perp2=repeated(2),
        direction_name=names.pop() if len(names) == 1 else None,
    )


def run_task(spec: StudySpec, cell: Cell, posture: str) -> TaskResult:
    """Sample (cell, posture) once, build its C matrices and solve every method of the study on
    them, in every direction (references first: a fraction target is a fraction of that sample's
    reference answer in that direction)."""
    from thumbopt.problems import resolve_targets, solve
    from thumbopt.study.methods import method_plan

    t0 = time.perf_counter()
    phases, phases_cpu = timing.snapshot(), timing.snapshot(cpu=True)
    with timing.phase("sampling_and_C"):
        model = cached_model(spec.model)
        samples = sample_task(spec, cell, posture, model)
    t_sample = time.perf_counter() - t0
    plan = method_plan(spec.study_methods(), samples.output_names, samples.muscle_names)
    N, D = spec.samples, len(spec.directions)
    ok = np.tile(~samples.singular, D)
    every = bool(ok.all())  # no singular posture: the answers are kept as they are (no copies)

    def rows_ok(a: np.ndarray) -> np.ndarray:
        """``a`` (rows, ...) with NaN on the rows of singular postures."""
        return a if every else np.where(ok.reshape(-1, *[1] * (a.ndim - 1)), a, np.nan)

    # All directions in one batch (per-sample direction vectors), through the problem layer's one
    # solve path: targets resolved by resolve_targets, then solve (lowering, backend, certificate).
    data = directions_batch(samples, spec.directions)
    solutions: dict[str, SolutionBatch] = {}
    results = {}
    warnings: list[str] = []
    t1 = time.perf_counter()
    for pm in plan.methods:
        t = time.perf_counter()
        targets = dict(pm.compiled.spec.targets)
        refs = {targets[name].reference: solutions[label] for name, label in pm.references}
        data_m, notes = resolve_targets(pm.compiled, data, references=refs)
        sol = solve(pm.compiled, data_m, solver=pm.method.solver, **pm.method.options_dict)
        seconds = time.perf_counter() - t
        solutions[pm.label] = sol
        names = pm.compiled.spec.target_names
        target = data_m.targets[names[0]] if names else np.full(data.N, np.nan)
        method_warnings = tuple(dict.fromkeys(tuple(notes) + tuple(sol.warnings)))
        warnings.extend(f"{pm.label}: {w}" for w in method_warnings)
        results[pm.label] = MethodResult(
            label=pm.label,
            problem=pm.compiled.spec.name,
            solver=sol.solver,
            role=pm.method.role,
            kind=pm.kind,
            objective=rows_ok(sol.objective),
            force_along_N=rows_ok(np.einsum("nk,nk->n", sol.force_N, data.direction)),
            force_N=rows_ok(sol.force_N),
            torque_Nm=rows_ok(sol.torque_Nm),
            activations=rows_ok(sol.activations),
            target_N=rows_ok(target),
            status=sol.status if every else np.where(ok, sol.status, "singular"),
            certified=sol.is_optimal(CERTIFY_EPS) & ok,
            primal_residual=rows_ok(sol.primal_residual),
            dual_residual=rows_ok(sol.dual_residual),
            gap=rows_ok(sol.gap),
            seconds=seconds,
            problems=data.N,
            fallbacks=int(sol.fallbacks),
            warnings=method_warnings,
        )
    t_solve = time.perf_counter() - t1
    ordered = tuple(results[label] for label in plan.labels)
    fsets = None
    if spec.forcesets is not None:  # the study option: feasible-set summaries of the same samples
        from thumbopt.forcesets.study import task_forcesets

        lp = results[plan.primary]  # the maximal-force LP the summaries are about
        lp_force = {
            d: np.where(lp.certified[i * N : (i + 1) * N, None], lp.force_N[i * N : (i + 1) * N], np.nan)
            for i, d in enumerate(spec.directions)
        }
        fsets = task_forcesets(spec, cell, posture, samples, lp_force, model)
    return TaskResult(
        forcesets=fsets,
        cell=cell,
        posture=posture,
        samples=samples,
        directions=spec.directions,
        methods=ordered,
        primary=plan.primary,
        torque_names=tuple(solutions[plan.primary].torque_names),
        warnings=tuple(warnings),
        seconds={
            "sampling_and_C": t_sample,
            "solving": t_solve,
            "total": time.perf_counter() - t0,
            "lps": N * D * len(ordered),
            "phases": timing.since(phases),
            "phases_cpu": timing.since(phases_cpu, cpu=True),
        },
        spawn_key=tuple(task_seed(spec, cell, posture).spawn_key),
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
#: The study process of this worker (set by :func:`worker_init`; None outside a worker).
_PARENT_PID: int | None = None


def worker_init(parent_pid: int | None = None) -> None:
    """Initializer of every study worker process.

    - one process per core: each process's model evaluation stays single-threaded;
    - a worker dies with the process that started it, even when that one is SIGKILLed (which
      runs no clean-up): on Linux the kernel sends SIGTERM (``prctl(PR_SET_PDEATHSIG)``);
      everywhere a daemon thread exits the worker once its parent process id changes, and a
      worker whose parent is gone starts no further task (:func:`_run_then`).
    """
    os.environ.setdefault("THUMBOPT_THREADS", "1")
    global _PARENT_PID
    first_parent = _PARENT_PID = os.getppid()
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        except (OSError, AttributeError):
            pass
    if parent_pid is not None and first_parent != parent_pid:  # the parent died before prctl
        os._exit(1)
    threading.Thread(
        target=_exit_when_orphaned, args=(first_parent,), name="thumbopt-parent-watch", daemon=True
    ).start()


def _exit_if_orphaned(parent: int) -> None:
    """End this worker at once where its parent is no longer ``parent`` (the study process died)."""
    if os.getppid() != parent:
        os._exit(1)


def _exit_when_orphaned(parent: int) -> None:
    while True:
        time.sleep(PARENT_POLL_S)
        _exit_if_orphaned(parent)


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
        raise InputError(f"the worker count must be an integer >= 1, got {workers!r}", key="--workers", accepted=">= 1")
    if executor == "inprocess" and workers > 1:
        executor = "process"
    if executor == "dask":
        if not scheduler:
            raise InputError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)", key="--scheduler")
        try:
            import dask.distributed  # noqa: F401
        except ImportError as exc:
            raise InputError(
                f"dask.distributed is not installed ({exc}); pip install 'thumbopt[dask]'", key="--executor"
            ) from None
    return executor


def connect(scheduler: str):
    """A dask.distributed Client of ``scheduler``; InputError naming ``--scheduler`` if it fails."""
    from dask.distributed import Client

    try:
        return Client(scheduler, timeout="10s")
    except Exception as exc:  # noqa: BLE001 - any connection failure is bad input here
        raise InputError(f"cannot connect to the dask scheduler at {scheduler}: {exc}", key="--scheduler") from None


def _run_then(then: Callable[[TaskResult], Any], spec: StudySpec, cell: Cell, posture: str) -> Any:
    """In a worker: ``then(run_task(spec, cell, posture))``; the worker exits instead where the
    study's process is gone (killed: the tasks already queued to the worker would be run and
    written for nobody; resume runs them)."""
    if _PARENT_PID is not None:
        _exit_if_orphaned(_PARENT_PID)
    return then(run_task(spec, cell, posture))


def execute(
    spec: StudySpec,
    tasks: Iterable[tuple[Cell, str]],
    on_result: Callable[[TaskResult], None],
    *,
    executor: str = "inprocess",
    workers: int = 1,
    scheduler: str | None = None,
    client=None,
    in_worker: Callable[[TaskResult], Any] | None = None,
) -> None:
    """Run ``tasks`` and call ``on_result`` in this process as each one finishes (``client``: a
    connected dask Client, else :func:`connect` is called for ``executor="dask"``).

    ``in_worker`` (picklable): with the process executor, applied to each task's result in the
    worker that ran it, and ``on_result`` gets what it returns (the study's workers write their
    task files themselves: :class:`thumbopt.study.store.TaskFiles`); the other executors give
    ``on_result`` the TaskResult.
    """
    tasks = list(tasks)
    executor = check_executor(executor, workers, scheduler)
    if executor == "inprocess":
        for cell, posture in tasks:
            on_result(run_task(spec, cell, posture))
        return
    if executor == "process":
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=_pool_context(), initializer=worker_init, initargs=(os.getpid(),)
        ) as pool:
            if in_worker is None:
                pending = {pool.submit(run_task, spec, c, p) for c, p in tasks}
            else:
                pending = {pool.submit(_run_then, in_worker, spec, c, p) for c, p in tasks}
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
    if client is None:
        assert scheduler is not None  # check_executor refuses a dask run without one
        client = connect(scheduler)
    try:
        futures = [client.submit(run_task, spec, c, p, pure=False) for c, p in tasks]
        for f in as_completed(futures):
            on_result(f.result())
    finally:
        if own:
            client.close()
