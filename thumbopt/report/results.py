"""A stored study results directory, read back for a report (never rerun).

:func:`load_results` reads ``samples.parquet``, ``summary.csv``, ``table3.csv`` and
``manifest.json`` (and, when present, the per-task ``tasks/*.json``), checks that each is there
and has what the report needs, and recomputes the summaries from the samples with
:func:`thumbopt.study.analysis.summarize` (pure numpy). A missing or malformed file raises
:class:`~thumbopt.errors.ResultsError` naming the file (and the column or key).

The stored ``summary.csv`` and ``table3.csv`` are compared with the recomputed values; any
disagreement is kept in :attr:`StoredResults.inconsistencies` for the report to show (a stale CSV
is worth knowing about, not worth refusing to look at the samples).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from thumbopt.errors import ResultsError
from thumbopt.pages import system_memory_pool
from thumbopt.study.analysis import SUMMARY_COLUMNS, TABLE3_COLUMNS, Summary, human_forces, summarize
from thumbopt.study.columns import is_text, numbers
from thumbopt.study.compare import column_codes, method_labels, method_rows, numpy_column
from thumbopt.study.spec import SIMULATION_NUMBER
from thumbopt.study.validity import filter_of_spec

#: The files every results directory must hold (written by ``thumbopt study run``).
REQUIRED_FILES = ("samples.parquet", "summary.csv", "table3.csv", "manifest.json")
#: Columns of samples.parquet that the report reads (besides ``activation_<muscle>``).
REQUIRED_COLUMNS = (
    "simulation",
    "kinematics",
    "moment_arms",
    "max_forces",
    "posture",
    "direction",
    "sample",
    "force_N",
    "status",
    "certified",
)
#: Columns read when present (studies with several methods; docs/study.md).
METHOD_COLUMNS = ("method", "problem", "solver", "target_N", "objective")
#: Manifest keys the report reads.
REQUIRED_MANIFEST_KEYS = ("spec",)
REQUIRED_SPEC_KEYS = ("name", "postures", "directions", "last_fraction", "tolerance")

#: Relative tolerance of the stored-CSV versus recomputed comparison.
CONSISTENCY_RTOL = 1e-9


@dataclass(frozen=True)
class StoredResults:
    """What a results directory holds, plus the summaries recomputed from its samples.

    ``table``: the rows of samples.parquet (one per sample and direction) of the method Table 3
    is about (``method``; every row in a one-method study); ``all_methods``: every row of every
    method; ``summary``: recomputed :class:`~thumbopt.study.analysis.Summary` of ``table``;
    ``tasks``: ``{task name: tasks/<name>.json}`` (empty when the per-task files are gone);
    ``inconsistencies``: sentences naming each disagreement of summary.csv / table3.csv with the
    recomputed values.
    """

    directory: Path
    table: pa.Table
    manifest: dict[str, Any]
    summary: Summary
    tasks: dict[str, dict[str, Any]] = field(default_factory=dict)
    inconsistencies: tuple[str, ...] = ()
    all_methods: pa.Table | None = None
    method: str = ""
    _columns: dict[str, np.ndarray] = field(default_factory=dict, repr=False, compare=False)
    _codes: dict[str, tuple[np.ndarray, list]] = field(default_factory=dict, repr=False, compare=False)

    # --- the spec, as stored -------------------------------------------------------------------
    @property
    def spec(self) -> dict[str, Any]:
        return self.manifest["spec"]

    @property
    def name(self) -> str:
        return str(self.spec.get("name", self.directory.name))

    @property
    def postures(self) -> tuple[str, ...]:
        return tuple(self.spec["postures"])

    @property
    def directions(self) -> tuple[str, ...]:
        return tuple(self.spec["directions"])

    @property
    def simulations(self) -> tuple[int, ...]:
        """The cells (seed Table 3 numbers) present in the samples, ascending."""
        return tuple(sorted({int(r["simulation"]) for r in self.summary.rows}))

    @property
    def baseline(self) -> int:
        """Simulation 1 (the seed's model) when present, otherwise the lowest cell number."""
        sims = self.simulations
        return 1 if 1 in sims else sims[0]

    @property
    def muscles(self) -> tuple[str, ...]:
        return tuple(c[len("activation_") :] for c in self.table.column_names if c.startswith("activation_"))

    def column(self, name: str) -> np.ndarray:
        """One column of samples.parquet as a numpy array (text as fixed-width str), read once."""
        if name not in self._columns:
            self._columns[name] = numpy_column(self.table, name)
        return self._columns[name]

    def codes(self, name: str) -> tuple[np.ndarray, list]:
        """``(codes, values)`` of one column: per row the index of its value in ``values`` (text:
        in the order of first appearance; numbers: ascending), made once (a figure's child forked
        after the first use has them)."""
        if name not in self._codes:
            self._codes[name] = column_codes(self.table, name)
        return self._codes[name]

    def rows(self, simulation: int, posture: str | None = None) -> list[dict[str, Any]]:
        """Summary rows (per direction) of one cell, optionally one posture."""
        return [
            r
            for r in self.summary.rows
            if r["simulation"] == simulation and (posture is None or r["posture"] == posture)
        ]


def cell_label(simulation: int) -> str:
    """``sim 1 (experimental, model, imaging)``: the seed's number and the factor levels."""
    levels = {v: k for k, v in SIMULATION_NUMBER.items()}.get(simulation)
    return f"sim {simulation}" + (f" ({', '.join(levels)})" if levels else "")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ResultsError(f"not valid JSON ({exc.msg} at line {exc.lineno})", file=str(path)) from None
    except OSError as exc:
        raise ResultsError(f"cannot read the file ({exc.strerror})", file=str(path)) from None


def _read_csv(path: Path, columns: tuple[str, ...]) -> list[dict[str, str]]:
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise ResultsError(f"cannot read the file ({exc.strerror})", file=str(path)) from None
    header = tuple(rows[0]) if rows else ()
    missing = [c for c in columns if c not in header]
    if missing:
        more = f" (and {len(missing) - 1} more)" if len(missing) > 1 else ""
        raise ResultsError(
            f"missing column {missing[0]!r}{more}: written by another thumbopt version? run the study "
            "again with this one",
            file=str(path),
            accepted=", ".join(columns),
        )
    return rows


def _close(a: float, b: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    return math.isclose(a, b, rel_tol=CONSISTENCY_RTOL, abs_tol=1e-12)


def _compare(
    stored: list[dict[str, str]], recomputed: list[dict], keys: tuple[str, ...], values: tuple[str, ...], file: str
) -> list[str]:
    def key_of(r) -> tuple:
        return tuple(str(r[k]) for k in keys)

    new = {key_of(r): r for r in recomputed}
    old = {key_of(r): r for r in stored}
    out = []
    if set(new) != set(old):
        out.append(
            f"{file} has {len(old)} rows, the samples give {len(new)} "
            f"({len(set(old) - set(new))} stored rows unknown to the samples, {len(set(new) - set(old))} missing)"
        )
    bad = []
    for k in sorted(set(new) & set(old)):
        for v in values:
            try:
                a = float(old[k][v])
            except ValueError:
                bad.append((k, v))
                continue
            if not _close(a, float(new[k][v])):
                bad.append((k, v))
    if bad:
        k, v = bad[0]
        out.append(
            f"{file}: {len(bad)} values differ from those recomputed from samples.parquet "
            f"(first: {v} of {' '.join(k)}); the report shows the recomputed values"
        )
    return out


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The manifest of a results directory, after checking that the directory holds every file
    :func:`load_results` reads and that the manifest has the keys the report reads."""
    d = Path(directory)
    if not d.exists():
        raise ResultsError(
            "no such results directory", file=str(d), accepted="a directory written by thumbopt study run"
        )
    if not d.is_dir():
        raise ResultsError("not a directory", file=str(d), accepted="a directory written by thumbopt study run")
    for name in REQUIRED_FILES:
        if not (d / name).is_file():
            hint = (
                " (the study has not finished: continue it with thumbopt study run --resume)"
                if (d / "progress.json").exists()
                else ""
            )
            raise ResultsError(
                f"missing {name}: not a complete study results directory{hint}",
                file=str(d / name),
                accepted=", ".join(REQUIRED_FILES),
            )
    manifest = _read_json(d / "manifest.json")
    if not isinstance(manifest, dict):
        raise ResultsError("the manifest is not a JSON object", file=str(d / "manifest.json"))
    for k in REQUIRED_MANIFEST_KEYS:
        if not isinstance(manifest.get(k), dict):
            raise ResultsError(f"missing key {k!r}", file=str(d / "manifest.json"), key=k)
    for k in REQUIRED_SPEC_KEYS:
        if k not in manifest["spec"]:
            raise ResultsError(f"missing key {k!r}", file=str(d / "manifest.json"), key=f"spec.{k}")
    return manifest


def load_results(directory: str | Path) -> StoredResults:
    """Read a results directory written by ``thumbopt study run`` (see the module docstring)."""
    d = Path(directory)
    manifest = read_manifest(d)
    try:
        # (not read_table: its dataset layer imports pandas)
        with system_memory_pool():
            schema = pq.read_schema(d / "samples.parquet")
            # only what the report reads: the factor levels, keys, force, status and activations
            wanted = [
                c for c in schema.names if c in REQUIRED_COLUMNS or c in METHOD_COLUMNS or c.startswith("activation_")
            ]
            # text as the file stores it, dictionary-encoded (a few words over 400,000 rows): half the
            # memory of the plain strings, whose making was most of the reading's time
            text = [c for c in wanted if is_text(schema.field(c))]
            with pq.ParquetFile(d / "samples.parquet", read_dictionary=text) as parquet:
                table = parquet.read(columns=wanted)
    except (OSError, pa.ArrowException) as exc:
        raise ResultsError(f"cannot read the Parquet table ({exc})", file=str(d / "samples.parquet")) from None
    missing = [c for c in REQUIRED_COLUMNS if c not in table.column_names]
    if missing:
        raise ResultsError(
            f"missing column {missing[0]!r}", file=str(d / "samples.parquet"), accepted=", ".join(REQUIRED_COLUMNS)
        )
    if table.num_rows == 0:
        raise ResultsError("the samples table has no rows", file=str(d / "samples.parquet"))
    all_methods = table
    labels = method_labels(table)
    method = str((manifest.get("analysis") or {}).get("method") or labels[0])
    if method not in labels:
        raise ResultsError(
            f"the manifest's method {method!r} has no rows",
            file=str(d / "samples.parquet"),
            key="analysis.method",
            accepted=", ".join(labels),
        )
    table = method_rows(table, method)
    spec = manifest["spec"]
    postures, directions = tuple(spec["postures"]), tuple(spec["directions"])
    sims = {int(s) for s in np.unique(numbers(table, "simulation"))}  # (pyarrow's to_numpy imports pandas)
    unknown = sims - set(SIMULATION_NUMBER.values())
    if unknown:
        raise ResultsError(
            f"unknown simulation number {sorted(unknown)[0]}",
            file=str(d / "samples.parquet"),
            key="simulation",
            accepted="1-8 (the seed's Table 3 numbering)",
        )
    summary = summarize(
        table,
        directions=directions,
        postures=postures,
        last_fraction=float(spec["last_fraction"]),
        tolerance=float(spec["tolerance"]),
        human=spec.get("human", "valero_cuevas_2003"),
        published=spec.get("published", "wohlman_2013"),
        sample_filter=filter_of_spec(spec.get("analysis") or {}, human_forces(spec.get("human", "valero_cuevas_2003"))),
    )
    stored_summary = _read_csv(d / "summary.csv", SUMMARY_COLUMNS)
    stored_t3 = _read_csv(d / "table3.csv", TABLE3_COLUMNS)
    issues = _compare(
        stored_summary,
        summary.rows,
        ("simulation", "posture", "direction"),
        ("force_mean_N", "force_sd_N", "ratio"),
        "summary.csv",
    )
    issues += _compare(stored_t3, summary.table3, ("simulation", "posture"), ("mean_ratio", "sd_ratio"), "table3.csv")
    tasks = {}
    tdir = d / "tasks"
    if tdir.is_dir():
        for p in sorted(tdir.glob("*.json")):
            meta = _read_json(p)
            if isinstance(meta, dict):
                tasks[p.stem] = meta
    return StoredResults(
        directory=d,
        table=table,
        manifest=manifest,
        summary=summary,
        tasks=tasks,
        inconsistencies=tuple(issues),
        all_methods=all_methods,
        method=method,
    )
