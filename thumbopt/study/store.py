"""The results directory of a study: written per completed task, atomically; resumable.

Layout of ``DIR``:

- ``tasks/<cell>_<posture>.parquet`` and ``.json``: each finished (cell, posture), written to a
  temporary name and renamed (a crash never leaves a half-written file under the real name). The
  table carries the run's results fingerprint in its schema metadata; the record (``.json``,
  written second) carries it too, with the table's row count and sha256;
- ``progress.json``: the format tag :data:`FORMAT`, the results fingerprint and what it was made
  of (:meth:`~thumbopt.study.spec.StudySpec.fingerprint_inputs`), the finished tasks;
- at the end: ``samples.parquet`` (every task, in the spec's order), ``summary.csv``,
  ``table3.csv``, ``manifest.json`` and, for a model with fitted intrinsic paths,
  :data:`PATHFIT_FILE` (see :mod:`thumbopt.study.run`).

:meth:`ResultsStore.check` decides, without writing anything, whether a run may use ``DIR``: a
new run needs a new or empty directory; ``resume`` needs an empty one or a thumbopt results
directory of the same results fingerprint, whose every task is verified (record readable, same
fingerprint, the table's sha256 and row count as recorded, whole blocks of samples x directions)
and re-run, saying why, when it fails.
:meth:`ResultsStore.open` then creates the directory (when work starts, never before), locks it
against a second run, removes the failed tasks' files and stale temporary files, and writes
``progress.json``; :meth:`ResultsStore.rollback` removes all of it again when a run ends before
its first task is stored, so a refused or failed run leaves nothing behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import queue
import re
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from thumbopt import timing
from thumbopt.errors import ResultsError

# The atomic writers live in thumbopt.files (every layer writes through them); re-exported here.
from thumbopt.files import atomic_write, atomic_write_bytes, atomic_write_text, os_error_words  # noqa: F401
from thumbopt.model.orthogonal import ANATOMICAL_DOFS
from thumbopt.study.execute import TaskResult
from thumbopt.study.spec import Cell, StudySpec

#: Format tag of ``progress.json``: version 2 records fingerprints and checksums per task.
FORMAT = "thumbopt-study-2"
#: Schema-metadata key of a task table that holds the results fingerprint it was made under.
FINGERPRINT_KEY = b"thumbopt.results_fingerprint"
#: The path-fit figures' data (the seed's Fig. 4 and Fig. 5 analogs of the study's model), written at
#: the end of a run where the model has a fitted path for every intrinsic muscle: the report draws
#: those figures from it (:func:`thumbopt.pathfit.report.figures_from_data`; the report's reader,
#: which does not import this module, names it ``thumbopt.report.pathfit_hook.DATA_FILE``).
PATHFIT_FILE = "pathfit.json"
#: Files the store writes at the top of ``DIR`` (their stale temporary files are removed on resume).
TOP_FILES = ("progress.json", "samples.parquet", "summary.csv", "table3.csv", "manifest.json", PATHFIT_FILE)
#: Task tables kept in memory after they are stored, for samples.parquet (not read back from
#: tasks/), up to this many bytes in all; beyond it, and for tasks of an earlier run, they are read.
KEEP_TABLE_BYTES = 1 << 29
#: Rows the Parquet writer takes at a time in a per-task file (:func:`atomic_write_table` ``fast``;
#: pyarrow's default is 1024).
FAST_BATCH_ROWS = 1 << 16
#: What :func:`thumbopt.files.atomic_write` names a temporary file: ``.<name>.<random>.tmp``.
_TMP = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")
#: A RAM file system (tmpfs) for the tables workers hand over to the study's process
#: (:class:`HandedTask`), where there is one with room: when the study's process frees the tables
#: it mapped (at the end of a run) a removed file's pages are released there in a tenth of the time
#: a disk file system takes (ext4 on the development machine: 0.12 against 0.02 s for the 16
#: tables of a Wohlman study, 190 MB). Elsewhere the files go beside the task's files.
HANDOVER_RAM_DIR = Path("/dev/shm")
#: Free space the RAM file system must keep beyond a hand-over file: what the study's process may
#: keep mapped (:data:`KEEP_TABLE_BYTES`) and as much again for everything else that uses it.
HANDOVER_RAM_RESERVE_BYTES = 2 * (1 << 29)
#: Name of a hand-over file in the RAM file system: ``thumbopt-handover.<pid>.<task>.XXXXXXXX.arrow``,
#: pid that of the study's process (the files of a process that no longer runs are removed by the
#: next run: :func:`remove_stale_handover_files`).
HANDOVER_PREFIX = "thumbopt-handover."
_HANDOVER = re.compile(rf"^{re.escape(HANDOVER_PREFIX)}(?P<pid>[0-9]+)\..+\.arrow$")


def task_name(cell: Cell, posture: str) -> str:
    return f"{cell.key}_{posture}"


def atomic_write_table(
    path: Path, table: pa.Table, check=None, *, fast: bool = False, compression: str = "zstd"
) -> str | None:
    """``table`` as Parquet at ``path``, atomically, with ``compression``, the label columns
    dictionary-encoded. ``fast`` (the per-task files): lz4, no column statistics, no dictionaries,
    encoded in memory and written in one piece; returns the sha256 (hex) of the file's bytes (None
    without ``fast``). Every column reads back the same either way."""
    if not fast:
        strings = [f.name for f in table.schema if pa.types.is_string(f.type)]
        # dictionary-encode only the label columns: trying it on the float columns costs time
        atomic_write(
            path, lambda tmp: pq.write_table(table, tmp, use_dictionary=strings, compression=compression), check
        )
        return None
    sink = pa.BufferOutputStream()
    pq.write_table(
        table, sink, compression="lz4", write_statistics=False, use_dictionary=False, write_batch_size=FAST_BATCH_ROWS
    )
    data = sink.getvalue()
    digest = hashlib.sha256(data).hexdigest()

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    atomic_write(path, write, check)
    return digest


def _file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _anatomical_angles_deg(res: TaskResult) -> dict[str, np.ndarray]:
    s = res.samples
    N = s.q_rad.shape[0]
    out = {d: np.full(N, np.nan) for d in ANATOMICAL_DOFS}
    angles = s.angles_anatomical_deg
    for j, d in enumerate(s.anatomical_dofs):
        assert angles is not None  # (given with anatomical_dofs)
        out[d] = angles[:, j]
    return out


def _numbers(a) -> pa.Array:
    """A pyarrow array of the numbers (or booleans) ``a`` (1-d), made from its buffer (NaN stays a
    value, as ``pa.array`` makes it)."""
    a = np.ascontiguousarray(a)
    if a.dtype == np.bool_:
        return pa.Array.from_buffers(pa.bool_(), a.size, [None, pa.py_buffer(np.packbits(a, bitorder="little"))])
    return pa.Array.from_buffers(pa.from_numpy_dtype(a.dtype), a.size, [None, pa.py_buffer(a)])


def _words(words) -> pa.Array:
    """A pyarrow string array of a few distinct words (the dictionary of :func:`_strings`)."""
    data = [w.encode() for w in words]
    offsets = np.zeros(len(data) + 1, dtype=np.int32)
    np.cumsum([len(d) for d in data], out=offsets[1:])
    return pa.Array.from_buffers(pa.string(), len(data), [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(data))])


def word_codes(values) -> tuple[list[str], np.ndarray]:
    """``(words, codes)`` of a (rows,) array of words: the distinct words, sorted (as
    ``np.unique``), and each row's index into them (int32). Made for columns where one word is
    most rows (statuses: all ``optimal`` but a few): one comparison with the first row's word,
    and ``np.unique`` only of the rows that differ from it."""
    values = np.asarray(values)
    if values.dtype.kind != "U":
        values = values.astype(str)
    values = values.ravel()
    if not values.size:
        return [], np.zeros(0, dtype=np.int32)
    first = values[0]
    other = np.flatnonzero(values != first)
    if not other.size:
        return [str(first)], np.zeros(values.size, dtype=np.int32)
    words = np.unique(np.concatenate([values[:1], values[other]]))
    codes = np.full(values.size, int(np.searchsorted(words, first)), dtype=np.int32)
    codes[other] = np.searchsorted(words, values[other])
    return words.tolist(), codes


def _strings(values) -> pa.Array:
    """A pyarrow string array of ``values`` (a numpy array of str, or a list), through the codes of
    its distinct words (far faster than a Python list of strings, and without pandas)."""
    words, codes = word_codes(values)
    if len(words) == 1:
        return _runs(words, [codes.size])
    return _words(words).take(_numbers(codes))


def _runs(words: list[str], counts: list[int]) -> pa.Array:
    """A pyarrow string array of ``words[i]`` repeated ``counts[i]`` times, one after the other,
    made from its buffers (offsets and bytes; no take)."""
    data = [w.encode() for w in words]
    total = sum(len(d) * c for d, c in zip(data, counts, strict=True))
    if total >= 2**31:  # (beyond the int32 offsets of a string array: through its codes)
        codes = np.repeat(np.arange(len(words), dtype=np.int32), counts)
        return _words(words).take(_numbers(codes))
    offsets = np.zeros(sum(counts) + 1, dtype=np.int32)
    np.cumsum(np.repeat(np.array([len(d) for d in data], dtype=np.int32), counts), out=offsets[1:])
    joined = b"".join(d * c for d, c in zip(data, counts, strict=True))
    return pa.Array.from_buffers(pa.string(), len(offsets) - 1, [None, pa.py_buffer(offsets), pa.py_buffer(joined)])


def _repeated(word: str, n: int) -> pa.Array:
    return _runs([word], [n])


def task_table(res: TaskResult) -> pa.Table:
    """One row per method, direction and sample (the layout of ``samples.parquet``): the methods in
    the study's order, each with its directions in the spec's order, each with its samples."""
    s = res.samples
    N = s.q_rad.shape[0]
    D = len(res.directions)
    M = len(res.methods)
    R = N * D * M

    def rep(a) -> pa.ChunkedArray:
        """Per-sample values, every (method, direction) block alike: one chunk per block, each
        the same buffer (not D x M copies)."""
        one = _numbers(a)
        return pa.chunked_array([one] * (D * M), type=one.type)

    def per(field: str) -> np.ndarray:
        arrays = [getattr(m, field) for m in res.methods]
        return arrays[0] if M == 1 else np.concatenate(arrays)

    each = lambda value: _runs([getattr(m, value) for m in res.methods], [N * D] * M)  # noqa: E731
    cols: dict[str, Any] = {
        "simulation": np.full(R, s.cell.simulation, dtype=np.int8),
        "kinematics": _repeated(s.cell.kinematics, R),
        "moment_arms": _repeated(s.cell.moment_arms, R),
        "max_forces": _repeated(s.cell.max_forces, R),
        "posture": _repeated(s.posture, R),
        "direction": _runs(list(res.directions) * M, [N] * (D * M)),
        "sample": rep(np.arange(N, dtype=np.int32)),
        "method": each("label"),
        "problem": each("problem"),
        "solver": each("solver"),
        "target_N": per("target_N"),
        "force_N": per("force_along_N"),
        "objective": per("objective"),
        "status": _strings(per("status")),
        "certified": per("certified"),
        "primal_residual": per("primal_residual"),
        "dual_residual": per("dual_residual"),
        "gap": per("gap"),
    }
    F = per("force_N")
    for i, a in enumerate("xyz"):
        cols[f"force_{a}_N"] = F[:, i]
    T = per("torque_Nm")
    for i, name in enumerate(res.torque_names):
        cols[f"{name}_Nm"] = T[:, i]
    for c in ("torque_x", "torque_y", "torque_z"):
        cols.setdefault(f"{c}_Nm", np.full(R, np.nan))
    A = per("activations")
    for k, m in enumerate(s.muscle_names):
        cols[f"activation_{m}"] = A[:, k]
    for d, v in _anatomical_angles_deg(res).items():
        cols[f"angle_{d}_deg"] = rep(v)
    for k, m in enumerate(s.muscle_names):
        cols[f"max_force_{m}_N"] = rep(s.max_force_N[:, k])
    bones = s.bone_lengths_m if s.bone_lengths_m is not None else np.full((N, 3), np.nan)
    for i, b in enumerate(("metacarpal", "proximal_phalanx", "distal_phalanx")):
        cols[f"bone_{b}_m"] = rep(bones[:, i])
    cond = s.jacobian_condition if s.jacobian_condition is not None else np.full(N, np.nan)
    cols["jacobian_condition"] = rep(cond)
    return pa.Table.from_arrays(
        [v if isinstance(v, (pa.Array, pa.ChunkedArray)) else _numbers(v) for v in cols.values()], names=list(cols)
    )


def task_metadata(res: TaskResult) -> dict[str, Any]:
    """The task's record: top-level ``solver``, ``n_certified`` are those of the method Table 3 is
    about (``primary``); ``methods`` has every method's solver, time, problems, fallbacks, warnings
    and status counts; ``fallbacks`` adds up over the methods."""
    N = res.samples.q_rad.shape[0]
    primary = res.method(res.primary)
    methods = {}
    for m in res.methods:
        names, codes = word_codes(m.status)
        counts = np.bincount(codes, minlength=len(names))
        methods[m.label] = {
            "problem": m.problem,
            "solver": m.solver,
            "role": m.role,
            "kind": m.kind,
            "seconds": m.seconds,
            "problems": m.problems,
            "fallbacks": m.fallbacks,
            "warnings": list(m.warnings),
            "n_certified": int(m.certified.sum()),
            "statuses": {str(k): int(v) for k, v in zip(names, counts, strict=True)},
        }
    return {
        "cell": res.cell.key,
        "simulation": res.cell.simulation,
        "posture": res.posture,
        "solver": primary.solver,
        "fallbacks": res.fallbacks,
        "seconds": res.seconds,
        "warnings": list(res.warnings),
        "spawn_key": list(res.spawn_key),
        "notes": res.samples.notes,
        "n_singular": int(res.samples.singular.sum()),
        "n_certified": {d: int(primary.certified[i * N : (i + 1) * N].sum()) for i, d in enumerate(res.directions)},
        "primary": res.primary,
        "methods": methods,
    }


@dataclass(frozen=True)
class StoredTask:
    """A task whose files are written: its table (with the fingerprint in its metadata) and record
    (with fingerprint, row count and sha256), what the parent keeps for samples.parquet and the
    summaries."""

    cell: Cell
    posture: str
    table: pa.Table
    record: dict[str, Any]


def handover_location(tasks_dir: Path, name: str, nbytes: int, owner: int) -> tuple[Path, str, str]:
    """``(directory, prefix, suffix)`` of the hand-over file of task ``name`` (a table of
    ``nbytes``) for the study process ``owner`` (its pid): :data:`HANDOVER_RAM_DIR` where it is a
    writable directory with room for the file and :data:`HANDOVER_RAM_RESERVE_BYTES` more, named
    after the owner; else ``tasks_dir`` with the temporary-file name that resume removes."""
    try:
        if HANDOVER_RAM_DIR.is_dir() and os.access(HANDOVER_RAM_DIR, os.W_OK):
            st = os.statvfs(HANDOVER_RAM_DIR)
            if st.f_bavail * st.f_frsize >= 2 * nbytes + HANDOVER_RAM_RESERVE_BYTES:
                return HANDOVER_RAM_DIR, f"{HANDOVER_PREFIX}{owner}.{name}.", ".arrow"
    except OSError:
        pass
    return tasks_dir, f".{name}.arrow.", ".tmp"


def remove_stale_handover_files(pid: int | None = None) -> list[str]:
    """Remove the hand-over files in :data:`HANDOVER_RAM_DIR` of study processes that no longer
    run (a run killed between a worker's hand-over and its own reading of it leaves one), or with
    ``pid`` those of that process (its own, after its workers are gone); returns the names removed.
    A process that runs under another user counts as running."""
    removed: list[str] = []
    try:
        names = os.listdir(HANDOVER_RAM_DIR)
    except OSError:
        return removed
    for f in names:
        m = _HANDOVER.match(f)
        if m is None:
            continue
        owner = int(m.group("pid"))
        if pid is None:
            try:
                os.kill(owner, 0)
                continue  # (running)
            except PermissionError:
                continue  # (running, another user's)
            except OSError:
                pass
        elif owner != pid:
            continue
        try:
            os.unlink(HANDOVER_RAM_DIR / f)
            removed.append(f)
        except OSError:
            pass
    return removed


@dataclass(frozen=True)
class HandedTask:
    """A task a worker stored, on its way to the parent: its record, and its table in an Arrow IPC
    file (:func:`handover_location`: in a RAM file system, or beside the task's files as
    ``.<task>.arrow.XXXXXXXX.tmp``, a name resume removes), which :meth:`receive` maps into memory
    and removes.

    A worker returns this instead of the table itself: a pickled table (12 MB for a Wohlman task)
    is written into the pipe by the worker's own thread, which then waits for the parent to read
    it (20-80 ms a task on the development machine, beside the parent's other threads); the IPC
    file is written in a few milliseconds and read without a copy."""

    cell: Cell
    posture: str
    table_file: str
    record: dict[str, Any]
    #: the task's Parquet file (read instead where the IPC file cannot be)
    task_file: str

    def receive(self) -> StoredTask:
        """The StoredTask, its table mapped from the IPC file (which is removed; the mapping stays
        valid); from the task's Parquet file if the IPC file cannot be read."""
        try:
            table = pa.ipc.open_file(pa.memory_map(self.table_file)).read_all()
        except (OSError, pa.ArrowInvalid):
            table = pq.read_table(self.task_file)
        try:
            os.unlink(self.table_file)
        except OSError:  # (gone already; or a system that keeps a mapped file: resume removes it)
            pass
        return StoredTask(self.cell, self.posture, table, self.record)


@dataclass(frozen=True)
class TaskFiles:
    """The writer of a results directory's task files, for any process (picklable): the workers of
    the process executor store their own tasks with it, the parent then only counts them
    (:meth:`ResultsStore.stored`), so the tables are built and encoded in parallel.

    Every file is written atomically (a temporary name, then a rename): the table first, then the
    record that names its sha256 and row count, so a process killed at any point leaves either a
    temporary file (removed on resume), a table without its record (run again on resume) or both
    complete files.
    """

    tasks_dir: Path
    fingerprint: str
    #: the study's process (made there, the writer is pickled to the workers): its pid names the
    #: hand-over files, also when a worker outlives it (:func:`remove_stale_handover_files`)
    owner_pid: int = field(default_factory=os.getpid)

    def write(self, res: TaskResult) -> StoredTask:
        """Write the files of ``res`` (its feasible-set files first with the [forcesets] option).
        The record's ``seconds`` get phase ``task_files``: the wall and CPU time of building the
        table and writing the files up to the record itself."""
        start = timing.clock()
        name = task_name(res.cell, res.posture)
        if res.forcesets is not None:
            from thumbopt.forcesets.study import save_task

            save_task(self.tasks_dir, name, res.forcesets)
        record = task_metadata(res)
        table, record = self.write_table(name, task_table(res), record, start=start)
        return StoredTask(res.cell, res.posture, table, record)

    def write_and_hand_over(self, res: TaskResult) -> HandedTask | StoredTask:
        """:meth:`write`, then the table as an Arrow IPC file for the parent (:class:`HandedTask`);
        the StoredTask itself (its table pickled) if that file cannot be written (a full disk:
        the task's own files are written, which is what counts)."""
        stored = self.write(res)
        name = task_name(res.cell, res.posture)
        where, prefix, suffix = handover_location(self.tasks_dir, name, stored.table.nbytes, self.owner_pid)
        tmp = None
        try:
            fd, tmp = tempfile.mkstemp(dir=where, prefix=prefix, suffix=suffix)
            os.close(fd)
            with pa.OSFile(tmp, "wb") as sink, pa.ipc.new_file(sink, stored.table.schema) as writer:
                writer.write_table(stored.table)
        except OSError:
            if tmp is not None:
                try:
                    os.unlink(tmp)
                except OSError:
                    pass
            return stored
        return HandedTask(res.cell, res.posture, tmp, stored.record, str(self.tasks_dir / f"{name}.parquet"))

    def write_table(
        self, name: str, table: pa.Table, record: dict[str, Any], start: tuple[float, float] | None = None
    ) -> tuple[pa.Table, dict[str, Any]]:
        """Task ``name``'s table (the fingerprint in its schema metadata), then its record with the
        fingerprint, row count and the table's sha256; returns both as written. Raises OSError.
        ``start`` (a :func:`thumbopt.timing.clock`): the time since goes into the record's
        ``seconds.phases`` and ``seconds.phases_cpu`` as ``task_files``."""
        pq_path, js_path = self.tasks_dir / f"{name}.parquet", self.tasks_dir / f"{name}.json"
        table = table.replace_schema_metadata(
            {FINGERPRINT_KEY: self.fingerprint.encode(), b"thumbopt.task": name.encode()}
        )
        self.tasks_dir.mkdir(exist_ok=True)
        digest = atomic_write_table(pq_path, table, fast=True)  # (the sha256 of the bytes it wrote)
        if digest is None:  # (a writer that does not say: read back)
            digest = _file_sha256(pq_path)
        record = dict(record, results_fingerprint=self.fingerprint, rows=table.num_rows, parquet_sha256=digest)
        if start is not None and isinstance(record.get("seconds"), dict):
            now = timing.clock()
            seconds = record["seconds"] = dict(record["seconds"])
            for key, i in (("phases", 0), ("phases_cpu", 1)):
                seconds[key] = dict(seconds.get(key) or {}, task_files=now[i] - start[i])
        atomic_write_text(js_path, json.dumps(record, indent=2, default=float))
        return table, record


@dataclass
class Plan:
    """What :meth:`ResultsStore.check` found: the tasks to run and what to clean first."""

    todo: list[tuple[Cell, str]]
    done: list[str]
    notes: list[str] = field(default_factory=list)
    remove: list[Path] = field(default_factory=list)
    #: the directory holds no results yet (new, empty, or a stub progress.json)
    fresh: bool = True


def _methods_differ(old: list[dict[str, Any]], new: list[dict[str, Any]]) -> str:
    """The ``[[methods]]`` that differ, by label (``methods: removed A; added B; changed C``)."""
    a, b = ({m.get("label"): m for m in x if isinstance(m, dict)} for x in (old, new))
    parts = [
        f"{what} {', '.join(str(x) for x in labels)}"
        for what, labels in (
            ("removed", [k for k in a if k not in b]),
            ("added", [k for k in b if k not in a]),
            ("changed", [k for k in a if k in b and a[k] != b[k]]),
        )
        if labels
    ]
    return "methods: " + ("; ".join(parts) if parts else "their order")


def _inputs_differ(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    """What differs between two fingerprint inputs, in words (``seed 1 -> 2``)."""
    out = []
    a, b = old.get("spec") or {}, new.get("spec") or {}
    for k in sorted(set(a) | set(b)):
        if a.get(k) != b.get(k):
            if k == "problem":
                out.append("the problem spec's content")
            elif k == "model":
                out.append("the model file's content")
            elif k == "methods":
                out.append(_methods_differ(a.get(k) or [], b.get(k) or []))
            else:
                out.append(f"{k} {json.dumps(a.get(k))} -> {json.dumps(b.get(k))}")
    if old.get("problem_files") != new.get("problem_files") and "the problem spec's content" not in out:
        out.append("a referenced problem spec's content")
    if old.get("data") != new.get("data"):
        out.append("thumbopt's data files")
    if old.get("thumbopt") != new.get("thumbopt"):
        out.append(f"thumbopt {old.get('thumbopt')} -> {new.get('thumbopt')}")
    return out


#: samples.parquet's compression (written while the tasks run; :class:`_SamplesWriter`)
SAMPLES_COMPRESSION = "lz4"


class _SamplesWriter:
    """samples.parquet written by a thread while the tasks run: each task's table goes in as soon
    as every task before it (in the spec's order) is stored, as one row group, lz4 (the thread
    shares the cores with the workers: 0.25 s of CPU for the Wohlman study's 400,000 rows against
    zstd's 0.36 s, a file of 54 against 49 MB); through :func:`thumbopt.files.atomic_write`, so the file
    appears under its name only complete (a killed run leaves a temporary file that resume
    removes). A table whose columns differ from the first one's (stores of other versions) stops
    the writer without an error: the caller then writes the file from the whole table
    (:meth:`ResultsStore.assemble`).
    """

    _END = object()

    def __init__(self, path: Path, fingerprint: str) -> None:
        self.path = path
        self.fingerprint = fingerprint
        self.items: queue.Queue[Any] = queue.Queue()
        self.error: list[BaseException] = []
        self.gave_up = False
        self.stopped = False  # the caller's close was taken from the queue
        self.thread = threading.Thread(target=self._run, name="thumbopt-samples-parquet", daemon=True)
        self.thread.start()

    def put(self, item: pa.Table | Path) -> None:
        """The next task's table (or its file, for a task of an earlier run)."""
        self.items.put(item)

    def close(self, abort: bool = False) -> bool:
        """Wait for the file; ``abort``: remove what was written. True if samples.parquet is written."""
        self.items.put(_Abort if abort else self._END)
        self.thread.join()
        if self.error:
            raise self.error.pop()
        return not abort and not self.gave_up

    def _write(self, tmp: str) -> None:
        writer = None
        names: list[str] = []
        schema = pa.schema([])
        try:
            while True:
                item = self.items.get()
                if item is self._END:
                    self.stopped = True
                    break
                if item is _Abort:
                    self.stopped = True
                    raise _Abort()
                table = item if isinstance(item, pa.Table) else pq.read_table(item)
                if writer is None:
                    names = table.column_names
                    schema = table.schema.with_metadata({FINGERPRINT_KEY: self.fingerprint.encode()})
                    strings = [f.name for f in schema if pa.types.is_string(f.type)]
                    writer = pq.ParquetWriter(tmp, schema, compression=SAMPLES_COMPRESSION, use_dictionary=strings)
                elif sorted(table.column_names) != sorted(names) or not table.select(names).schema.equals(schema):
                    self.gave_up = True
                    raise _Abort()
                writer.write_table(table.select(names).replace_schema_metadata(schema.metadata))
        finally:
            if writer is not None:
                writer.close()

    def _run(self) -> None:
        try:
            atomic_write(self.path, self._write)
        except BaseException as exc:  # noqa: BLE001 - raised again by close()
            if not isinstance(exc, _Abort):
                self.error.append(exc)
            while not self.stopped:  # the rest of the tables, up to the caller's close
                item = self.items.get()
                self.stopped = item is self._END or item is _Abort


class _Abort(Exception):
    """Stops the samples.parquet writer (the run failed, or a table does not fit the first one's columns)."""


class ResultsStore:
    """A study's results directory (see the module docstring).

    ``fingerprint``: the results fingerprint (solver included) that every task is stored and
    verified under; ``samples_fingerprint``: the same without the solver choice (the manifest's
    ``fingerprint``, what ``thumbopt report --compare`` checks).
    """

    def __init__(self, directory: str | Path, spec: StudySpec) -> None:
        self.dir = Path(directory)
        self.spec = spec
        if hasattr(spec, "fingerprint_inputs"):
            self.inputs = spec.fingerprint_inputs()
            self.fingerprint = spec.fingerprint(self.inputs)
            self.samples_fingerprint = spec.samples_fingerprint(self.inputs)
            #: a task table holds whole blocks of samples x directions (one block per method solved)
            self.rows_per_task: int | None = spec.samples * len(spec.directions)
        else:  # another kind of run stored like a study (tasks, fingerprint, name)
            self.fingerprint = self.samples_fingerprint = spec.fingerprint()
            self.inputs = {"fingerprint": self.fingerprint}
            self.rows_per_task = None
        self._lock_fd: int | None = None
        self._created: list[Path] = []
        self._opened = False  # a fresh directory is locked for this run: rollback may remove its files
        self._stored = 0
        self.notes: list[str] = []  # why tasks are re-run (set by open)
        self._tables: dict[str, pa.Table] = {}  # stored this run, kept for samples.parquet
        self._kept = 0
        self._writer: threading.Thread | None = None
        self._write_error: list[BaseException] = []
        self._samples: _SamplesWriter | None = None  # samples.parquet while the tasks run
        self._fed = 0  # the tasks (spec order) given to it
        self._done_before: set[str] = set()  # tasks stored by earlier runs (set by open)

    @property
    def tasks_dir(self) -> Path:
        return self.dir / "tasks"

    def task_paths(self, cell: Cell, posture: str) -> tuple[Path, Path]:
        n = task_name(cell, posture)
        return self.tasks_dir / f"{n}.parquet", self.tasks_dir / f"{n}.json"

    # ------------------------------------------------------------------ deciding (no writes)
    def _stale_tmp(self) -> list[Path]:
        """Temporary files of the store's own writers (a run killed while writing leaves them)."""
        ours = {
            "": set(TOP_FILES),
            "tasks": {f"{task_name(c, p)}.{ext}" for c, p in self.spec.tasks() for ext in ("parquet", "json", "arrow")},
        }
        out = []
        for sub, names in ours.items():
            d = self.dir / sub if sub else self.dir
            if d.is_dir():
                for f in d.iterdir():
                    m = _TMP.match(f.name)
                    if m and m.group("name") in names and f.is_file():
                        out.append(f)
        return out

    def _entries(self) -> list[str]:
        stale = {p.name for p in self._stale_tmp() if p.parent == self.dir}
        return sorted(f.name for f in self.dir.iterdir() if f.name not in stale)

    def _is_stub(self, entries: list[str]) -> bool:
        """Only a progress.json and an empty tasks/: a run that stopped before its first task."""
        if not set(entries) <= {"progress.json", "tasks"}:
            return False
        return not self.tasks_dir.exists() or (
            self.tasks_dir.is_dir() and not any(f for f in self.tasks_dir.iterdir() if not _TMP.match(f.name))
        )

    def check(self, resume: bool) -> Plan:
        """May this run use the directory, and which tasks remain? Writes nothing (see the module
        docstring); ResultsError (one line, naming the file and option) when it may not."""
        all_tasks = list(self.spec.tasks())
        try:
            exists = self.dir.is_dir()
            entries = self._entries() if exists else []
        except OSError as exc:
            raise ResultsError(
                f"cannot read the results directory: {os_error_words(exc)}", file=str(self.dir), key="-o"
            ) from None
        if not entries:
            return Plan(all_tasks, [])
        prog = self.dir / "progress.json"
        if "progress.json" not in entries:
            if resume:
                raise ResultsError(
                    "not a thumbopt results directory (it has no progress.json), so --resume would "
                    "write among files it did not make",
                    file=str(self.dir),
                    key="--resume",
                    accepted="a directory written by thumbopt study run, or a new or empty directory",
                )
            raise ResultsError(
                "the output directory exists and is not empty",
                file=str(self.dir),
                key="-o",
                accepted="a new or empty directory, or --resume into a thumbopt results directory",
            )
        old = self._read_progress(prog, "--resume" if resume else "-o")
        if self._is_stub(entries):
            return Plan(
                all_tasks,
                [],
                notes=[f"{prog} lists no finished task (a run that stopped before its first task): starting over"],
            )
        if not resume:
            raise ResultsError(
                "this directory already holds study results; use --resume to continue them or choose a new directory",
                file=str(self.dir),
                key="-o",
            )
        if old.get("results_fingerprint") != self.fingerprint:
            what = _inputs_differ(old.get("fingerprint_inputs") or {}, self.inputs) or [
                f"fingerprint {old.get('results_fingerprint')} -> {self.fingerprint}"
            ]
            raise ResultsError(
                f"the results here were made by a different run ({'; '.join(what)}): resuming would mix their "
                "answers with this run's; use a new directory, or resume with the spec and options they were made "
                "with",
                file=str(prog),
                key="--resume",
            )
        return self._verify_tasks(old)

    def _read_progress(self, prog: Path, key: str) -> dict[str, Any]:
        try:
            old = json.loads(prog.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            why = os_error_words(exc) if isinstance(exc, OSError) else "not valid JSON"
            raise ResultsError(
                f"cannot read progress.json ({why}), so this directory cannot be trusted as thumbopt results",
                file=str(prog),
                key=key,
                accepted="a directory written by thumbopt study run, or a new or empty directory",
            ) from None
        fmt = old.get("format") if isinstance(old, dict) else None
        if fmt == FORMAT:
            return old
        if isinstance(fmt, str) and fmt.startswith("thumbopt-study-"):
            raise ResultsError(
                f"these results have the format {fmt!r} of another thumbopt version (this one writes "
                f"{FORMAT!r}, with a fingerprint and checksum per task); they cannot be resumed: run "
                "into a new directory",
                file=str(prog),
                key="--resume",
            )
        raise ResultsError(
            "progress.json has no thumbopt format tag: not a thumbopt results directory",
            file=str(prog),
            key=key,
            accepted="a directory written by thumbopt study run, or a new or empty directory",
        )

    def _verify_tasks(self, old: dict[str, Any]) -> Plan:
        listed = set(old.get("done") or []) if isinstance(old.get("done"), list) else set()
        plan = Plan([], [], fresh=False)
        for cell, posture in self.spec.tasks():
            name = task_name(cell, posture)
            pq_path, js_path = self.task_paths(cell, posture)
            why = self._task_problem(name, pq_path, js_path)
            if why is None and not self.is_done(cell, posture):  # the [forcesets] option's files
                why = "its feasible-set files (tasks/forcesets/) are missing"
            if why is None:
                plan.done.append(name)
                continue
            plan.todo.append((cell, posture))
            if why:
                plan.notes.append(f"re-running task {name}: {why}")
                plan.remove += [p for p in (pq_path, js_path) if p.exists()]
            elif name in listed:
                plan.notes.append(
                    f"re-running task {name}: progress.json lists it as finished but its files are missing"
                )
        return plan

    def _task_problem(self, name: str, pq_path: Path, js_path: Path) -> str | None:
        """None if the task verifies, "" if it has no files, else why it cannot be used."""
        has_pq, has_js = pq_path.is_file(), js_path.is_file()
        if not has_pq and not has_js:
            return ""
        if not has_js:
            return f"{pq_path.name} has no record {js_path.name} (the run stopped between the two writes)"
        if not has_pq:
            return f"{js_path.name} has no table {pq_path.name}"
        try:
            rec = json.loads(js_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            return f"{js_path.name} is not valid JSON"
        if not isinstance(rec, dict) or not isinstance(rec.get("results_fingerprint"), str):
            return f"{js_path.name} is not a task record of this thumbopt version"
        if rec["results_fingerprint"] != self.fingerprint:
            raise ResultsError(
                f"task {name} was made by a different run (results fingerprint {rec['results_fingerprint']}, this run "
                f"{self.fingerprint}, as progress.json says): the directory mixes results of different runs and cannot "
                "be resumed; use a new directory",
                file=str(js_path),
                key="--resume",
            )
        try:
            if _file_sha256(pq_path) != rec.get("parquet_sha256"):
                return f"{pq_path.name} differs from what was stored (sha256 checksum: truncated or changed)"
            meta = pq.read_metadata(pq_path)
        except (OSError, pa.ArrowException) as exc:
            return f"{pq_path.name} cannot be read as a Parquet table ({' '.join(str(exc).split()[:12])})"
        if meta.num_rows != rec.get("rows"):
            return f"{pq_path.name} has {meta.num_rows} rows, its record says {rec.get('rows')}"
        block = self.rows_per_task
        if block is not None and (meta.num_rows == 0 or meta.num_rows % block):
            return f"{pq_path.name} has {meta.num_rows} rows, not a whole number of {block} (samples x directions)"
        if (meta.metadata or {}).get(FINGERPRINT_KEY, b"").decode(errors="replace") != self.fingerprint:
            return f"{pq_path.name} does not carry this run's results fingerprint"
        return None

    # ------------------------------------------------------------------ writing
    def open(self, plan: Plan | bool) -> list[tuple[Cell, str]]:
        """Create and lock the directory, apply ``plan`` (remove failed tasks' files and stale
        temporary files), write progress.json; return the tasks to run. Call when work starts.
        ``plan`` may be the ``resume`` flag: then :meth:`check` decides here."""
        if not isinstance(plan, Plan):
            plan = self.check(bool(plan))
        self.notes = list(plan.notes)
        self._done_before = set(plan.done)
        try:
            missing = []
            d = self.dir
            while not d.exists() and d != d.parent:
                missing.append(d)
                d = d.parent
            for m in reversed(missing):
                m.mkdir()
                self._created.append(m)
            self._lock()
            self._opened = plan.fresh
            for f in plan.remove + self._stale_tmp():
                f.unlink(missing_ok=True)
            self._stored = len(plan.done)
            self._write_progress()
        except OSError as exc:
            self.rollback()
            raise ResultsError(
                f"cannot prepare the results directory: {os_error_words(exc)}",
                file=str(exc.filename or self.dir),
                key="-o",
            ) from None
        except BaseException:
            self.rollback()
            raise
        return plan.todo

    def _lock(self) -> None:
        """An exclusive lock on the directory for this run (released by close or at exit)."""
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock
            return
        fd = os.open(self.dir, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ResultsError(
                "another thumbopt run is writing into this directory now",
                file=str(self.dir),
                key="-o",
                accepted="a directory no other run uses",
            ) from None
        self._lock_fd = fd

    def close(self) -> None:
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, kind, exc, tb) -> None:
        """Around the run after :meth:`open`: release the lock; after an error, :meth:`rollback`
        (which removes what open made only when no task was stored)."""
        if exc is not None:
            self.stop_samples()
            self.rollback()
        self.close()

    def rollback(self) -> None:
        """Remove what :meth:`open` made when no task has been stored: progress.json, an empty
        tasks/, the directories it created. Results of earlier runs are never touched. Tasks that
        workers stored before this process counted them keep the directory (progress.json lists
        them, so it can be resumed)."""
        try:
            on_disk = self._opened and self._stored == 0 and any(self.is_done(c, p) for c, p in self.spec.tasks())
            if on_disk:
                self._write_progress()
            elif self._opened and self._stored == 0:
                (self.dir / "progress.json").unlink(missing_ok=True)
                for f in self._stale_tmp():
                    f.unlink(missing_ok=True)
                if self.tasks_dir.is_dir() and not any(self.tasks_dir.iterdir()):
                    self.tasks_dir.rmdir()
            for d in reversed(self._created):
                if d.is_dir() and not any(d.iterdir()):
                    d.rmdir()
        except OSError:
            pass
        finally:
            self._opened = False
            self.close()

    def is_done(self, cell: Cell, posture: str) -> bool:
        pq_path, js_path = self.task_paths(cell, posture)
        done = pq_path.exists() and js_path.exists()
        if done and getattr(self.spec, "forcesets", None) is not None:  # (stores of other runs have no option)
            from thumbopt.forcesets.study import task_done

            done = task_done(self.tasks_dir, task_name(cell, posture))
        return done

    def _write_progress(self) -> None:
        done = [task_name(c, p) for c, p in self.spec.tasks() if self.is_done(c, p)]
        atomic_write_text(
            self.dir / "progress.json",
            json.dumps(
                {
                    "format": FORMAT,
                    "study": self.spec.name,
                    "results_fingerprint": self.fingerprint,
                    "fingerprint_inputs": self.inputs,
                    "done": done,
                    "total": len(self.spec.tasks()),
                },
                indent=2,
            ),
        )

    @property
    def files(self) -> TaskFiles:
        """The writer of this directory's task files (what a worker process needs to store a task)."""
        return TaskFiles(self.tasks_dir, self.fingerprint)

    def save(self, res: TaskResult | StoredTask | HandedTask) -> None:
        """Store one finished study task (see :meth:`store_task`); with the [forcesets] option its
        files first (the task's own files mark it done). A :class:`StoredTask` or
        :class:`HandedTask` (a worker wrote its files, :meth:`TaskFiles.write_and_hand_over`) is
        only counted (:meth:`stored`)."""
        if isinstance(res, HandedTask):
            res = res.receive()
        if not isinstance(res, StoredTask):
            try:
                res = self.files.write(res)
            except OSError as exc:
                raise self.store_error(exc, task_name(res.cell, res.posture)) from None
        self.stored(res)

    def store_task(self, cell: Cell, posture: str, table: pa.Table, record: dict[str, Any]) -> None:
        """Store one finished task: its files (:meth:`TaskFiles.write_table`), then progress.json
        (:meth:`stored`). A failed write (a full disk) is a ResultsError naming the file; every task
        stored before it is kept."""
        name = task_name(cell, posture)
        try:
            table, record = self.files.write_table(name, table, record)
        except OSError as exc:
            raise self.store_error(exc, name) from None
        self.stored(StoredTask(cell, posture, table, record))

    def stored(self, task: StoredTask) -> None:
        """Count a task whose files are written: progress.json, and its table kept for samples.parquet."""
        name = task_name(task.cell, task.posture)
        try:
            self._stored += 1
            self._write_progress()
        except OSError as exc:
            raise self.store_error(exc, name) from None
        if self._kept + task.table.nbytes <= KEEP_TABLE_BYTES:
            self._tables[name] = task.table
            self._kept += task.table.nbytes
        self._feed(name, task.table)

    def store_error(self, exc: OSError, name: str | None = None) -> ResultsError:
        """The ResultsError of a failed write of task ``name`` (a worker's: named by the file)."""
        path = Path(exc.filename) if exc.filename else self.tasks_dir
        if name is None:
            name = _TMP.sub(r"\g<name>", path.name).rsplit(".", 1)[0]
        kept = self._stored
        return ResultsError(
            f"cannot store task {name}: {os_error_words(exc)}; "
            + (
                f"the {kept} tasks finished before it are kept in {self.dir}: free space and continue with --resume"
                if kept
                else "no task had finished before it"
            ),
            file=str(exc.filename or self.tasks_dir / f"{name}.parquet"),
        )

    def load_task_metadata(self) -> dict[str, dict[str, Any]]:
        out = {}
        for c, p in self.spec.tasks():
            _, js = self.task_paths(c, p)
            out[task_name(c, p)] = json.loads(js.read_text())
        return out

    def write_samples_while_running(self) -> None:
        """Start writing samples.parquet now, by a thread, each task as soon as the tasks before it
        are stored (:class:`_SamplesWriter`); :meth:`assemble` then only waits for it. Call after
        :meth:`open`."""
        self._samples = _SamplesWriter(self.dir / "samples.parquet", self.fingerprint)
        self._fed = 0
        self._feed()

    def _feed(self, name: str | None = None, table: pa.Table | None = None) -> None:
        """Give the writer every task of the stored prefix (spec order) it has not had."""
        if self._samples is None:
            return
        tasks = self.spec.tasks()
        while self._fed < len(tasks):
            c, p = tasks[self._fed]
            n = task_name(c, p)
            if n == name and table is not None:
                self._samples.put(table)
            elif n in self._tables:
                self._samples.put(self._tables[n])
            elif n in self._done_before:  # stored by an earlier run
                self._samples.put(self.task_paths(c, p)[0])
            else:
                return
            self._fed += 1

    def stop_samples(self) -> None:
        """Stop the samples.parquet writer of a run that failed (its temporary file is removed)."""
        if self._samples is not None:
            samples, self._samples = self._samples, None
            try:
                samples.close(abort=True)
            except BaseException:  # noqa: BLE001 - the run's own error is the one to report
                pass

    def assemble(self, wait: bool = True) -> pa.Table:
        """Every task's table, in the spec's order, written as samples.parquet (the tables stored
        by this run from memory, the others read from tasks/). ``wait=False``: the file is written
        by a thread (Parquet encoding releases the GIL) while the caller goes on; :meth:`written`
        waits for it and raises what the write raised."""
        missing = [task_name(c, p) for c, p in self.spec.tasks() if not self.is_done(c, p)]
        if missing:
            raise ResultsError(
                f"{len(missing)} tasks have no results yet ({missing[0]}, ...)", file=str(self.dir), key="--resume"
            )
        tables = [
            self._tables.get(task_name(c, p)) or pq.read_table(self.task_paths(c, p)[0]) for c, p in self.spec.tasks()
        ]
        table = pa.concat_tables(tables, promote_options="default").replace_schema_metadata(
            {FINGERPRINT_KEY: self.fingerprint.encode()}
        )
        samples, self._samples = self._samples, None
        if samples is not None and self._fed == len(tables):  # written while the tasks ran

            def finish() -> None:
                try:
                    if not samples.close():  # the tables did not fit one schema
                        atomic_write_table(self.dir / "samples.parquet", table, compression=SAMPLES_COMPRESSION)
                except BaseException as exc:  # noqa: BLE001 - raised again by written()
                    self._write_error.append(exc)

            if wait:
                finish()
                self.written()
                return table
            self._writer = threading.Thread(target=finish, name="thumbopt-samples-parquet-end")
            self._writer.start()
            return table
        if samples is not None:
            samples.close(abort=True)
        if wait:
            atomic_write_table(self.dir / "samples.parquet", table, compression=SAMPLES_COMPRESSION)
            return table

        def write() -> None:
            try:
                atomic_write_table(self.dir / "samples.parquet", table, compression=SAMPLES_COMPRESSION)
            except BaseException as exc:  # noqa: BLE001 - raised again by written()
                self._write_error.append(exc)

        self._writer = threading.Thread(target=write, name="thumbopt-samples-parquet")
        self._writer.start()
        return table

    def written(self) -> None:
        """Wait for samples.parquet (:meth:`assemble` with ``wait=False``); raise what its write raised."""
        if self._writer is not None:
            self._writer.join()
            self._writer = None
        if self._write_error:
            raise self._write_error.pop()

    def assemble_forcesets(self) -> dict[str, Any] | None:
        """With the [forcesets] option: forcesets.parquet, forcesets_map.parquet, forcesets_sets.json
        from the task files (thumbopt.forcesets.study); the manifest entry, or None without it."""
        if getattr(self.spec, "forcesets", None) is None:
            return None
        from thumbopt.forcesets.study import assemble

        return assemble(self.dir, self.tasks_dir, [task_name(c, p) for c, p in self.spec.tasks()], self.spec)
