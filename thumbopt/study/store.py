"""The results directory of a study: written per completed task, atomically; resumable.

Layout of ``DIR``:

- ``tasks/<cell>_<posture>.parquet`` and ``.json``: each finished (cell, posture), written to a
  temporary name and renamed (a crash never leaves a half-written file under the real name);
- ``progress.json``: the spec fingerprint and the finished tasks (``--resume`` checks it);
- at the end: ``samples.parquet`` (every task, in the spec's order), ``summary.csv``,
  ``table3.csv``, ``manifest.json`` (see :mod:`thumbopt.study.run`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from thumbopt.errors import ResultsError
# The atomic writers live in thumbopt.files (every layer writes through them); re-exported here.
from thumbopt.files import atomic_write, atomic_write_bytes, atomic_write_text  # noqa: F401
from thumbopt.model.orthogonal import ANATOMICAL_DOFS
from thumbopt.study.execute import TaskResult
from thumbopt.study.spec import Cell, StudySpec

FORMAT = "thumbopt-study-1"


def task_name(cell: Cell, posture: str) -> str:
    return f"{cell.key}_{posture}"


def atomic_write_table(path: Path, table: pa.Table) -> None:
    strings = [f.name for f in table.schema if pa.types.is_string(f.type)]
    # dictionary-encode only the label columns: trying it on the float columns costs time
    atomic_write(path, lambda tmp: pq.write_table(table, tmp, compression="zstd", use_dictionary=strings))


def _anatomical_angles_deg(res: TaskResult) -> dict[str, np.ndarray]:
    s = res.samples
    N = s.q_rad.shape[0]
    out = {d: np.full(N, np.nan) for d in ANATOMICAL_DOFS}
    for j, d in enumerate(s.anatomical_dofs):
        out[d] = s.angles_anatomical_deg[:, j]
    return out


def task_table(res: TaskResult) -> pa.Table:
    """One row per sample and direction (the layout of ``samples.parquet``)."""
    s = res.samples
    N = s.q_rad.shape[0]
    D = len(res.directions)
    rep = lambda a: np.tile(np.asarray(a), D)  # noqa: E731 - sample-major within each direction block
    cols: dict[str, Any] = {
        "simulation": np.full(N * D, s.cell.simulation, dtype=np.int8),
        "kinematics": [s.cell.kinematics] * (N * D),
        "moment_arms": [s.cell.moment_arms] * (N * D),
        "max_forces": [s.cell.max_forces] * (N * D),
        "posture": [s.posture] * (N * D),
        "direction": [d for d in res.directions for _ in range(N)],
        "sample": rep(np.arange(N, dtype=np.int32)),
        "force_N": np.concatenate([res.objective[d] for d in res.directions]),
        "status": np.concatenate([res.status[d] for d in res.directions]).tolist(),
        "certified": np.concatenate([res.certified[d] for d in res.directions]),
        "primal_residual": np.concatenate([res.primal_residual[d] for d in res.directions]),
        "dual_residual": np.concatenate([res.dual_residual[d] for d in res.directions]),
        "gap": np.concatenate([res.gap[d] for d in res.directions]),
    }
    F = np.concatenate([res.force_N[d] for d in res.directions])
    for i, a in enumerate("xyz"):
        cols[f"force_{a}_N"] = F[:, i]
    T = np.concatenate([res.torque_Nm[d] for d in res.directions])
    for i, name in enumerate(res.torque_names):
        cols[f"{name}_Nm"] = T[:, i]
    for c in ("torque_x", "torque_y", "torque_z"):
        cols.setdefault(f"{c}_Nm", np.full(N * D, np.nan))
    A = np.concatenate([res.activations[d] for d in res.directions])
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
    return pa.table(cols)


def task_metadata(res: TaskResult) -> dict[str, Any]:
    return {
        "cell": res.cell.key, "simulation": res.cell.simulation, "posture": res.posture,
        "solver": res.solver, "fallbacks": res.fallbacks, "seconds": res.seconds, "warnings": list(res.warnings),
        "spawn_key": list(res.spawn_key), "notes": res.samples.notes,
        "n_singular": int(res.samples.singular.sum()),
        "n_certified": {d: int(res.certified[d].sum()) for d in res.directions},
    }


class ResultsStore:
    """A study's results directory (see the module docstring)."""

    def __init__(self, directory: str | Path, spec: StudySpec) -> None:
        self.dir = Path(directory)
        self.spec = spec
        self.fingerprint = spec.fingerprint()

    @property
    def tasks_dir(self) -> Path:
        return self.dir / "tasks"

    def task_paths(self, cell: Cell, posture: str) -> tuple[Path, Path]:
        n = task_name(cell, posture)
        return self.tasks_dir / f"{n}.parquet", self.tasks_dir / f"{n}.json"

    def open(self, resume: bool) -> list[tuple[Cell, str]]:
        """Prepare the directory; return the tasks still to run. Refuses to overwrite results."""
        prog = self.dir / "progress.json"
        if prog.exists():
            try:
                old = json.loads(prog.read_text())
            except json.JSONDecodeError:
                raise ResultsError("progress.json is not valid JSON", file=str(prog)) from None
            if not resume:
                raise ResultsError("this directory already holds study results; use --resume to continue them or "
                                   "choose a new directory", file=str(self.dir), key="-o")
            if old.get("fingerprint") != self.fingerprint:
                raise ResultsError(
                    f"the results here come from a different spec (fingerprint {old.get('fingerprint')}, this spec "
                    f"{self.fingerprint}: samples, seed, factors, sampling, model or problem differ); use a new directory",
                    file=str(prog), key="--resume")
        elif self.dir.exists() and any(self.dir.iterdir()) and not resume:
            raise ResultsError("the output directory exists and is not empty", file=str(self.dir), key="-o",
                               accepted="a new or empty directory, or --resume")
        self.dir.mkdir(parents=True, exist_ok=True)
        todo = [(c, p) for c, p in self.spec.tasks() if not self.is_done(c, p)]
        self._write_progress()
        return todo

    def is_done(self, cell: Cell, posture: str) -> bool:
        pq_path, js_path = self.task_paths(cell, posture)
        return pq_path.exists() and js_path.exists()

    def _write_progress(self) -> None:
        done = [task_name(c, p) for c, p in self.spec.tasks() if self.is_done(c, p)]
        atomic_write_text(self.dir / "progress.json", json.dumps(
            {"format": FORMAT, "study": self.spec.name, "fingerprint": self.fingerprint, "done": done,
             "total": len(self.spec.tasks())}, indent=2))

    def save(self, res: TaskResult) -> None:
        pq_path, js_path = self.task_paths(res.cell, res.posture)
        atomic_write_table(pq_path, task_table(res))
        atomic_write_text(js_path, json.dumps(task_metadata(res), indent=2, default=float))
        self._write_progress()

    def load_task_metadata(self) -> dict[str, dict[str, Any]]:
        out = {}
        for c, p in self.spec.tasks():
            _, js = self.task_paths(c, p)
            out[task_name(c, p)] = json.loads(js.read_text())
        return out

    def assemble(self) -> pa.Table:
        """Every task's table, in the spec's order, written as samples.parquet."""
        missing = [task_name(c, p) for c, p in self.spec.tasks() if not self.is_done(c, p)]
        if missing:
            raise ResultsError(f"{len(missing)} tasks have no results yet ({missing[0]}, ...)", file=str(self.dir),
                               key="--resume")
        tables = [pq.read_table(self.task_paths(c, p)[0]) for c, p in self.spec.tasks()]
        table = pa.concat_tables(tables, promote_options="default")
        atomic_write_table(self.dir / "samples.parquet", table)
        return table
