"""Solution methods compared on the same samples: ``thumbopt study compare`` and the report's section.

Pure functions of stored results (pyarrow and numpy; no solver or problem imports):

- :func:`method_rows`: the rows of one method of a ``samples.parquet`` table;
- :func:`methods_summary`: per method, cell, posture and direction: certified counts, force,
  objective and target means (``methods_summary.csv`` of a study);
- :func:`load_comparison`: the rows and the methods of one or several results directories; several
  are accepted only when their samples share a sampling fingerprint (the same draws);
- :class:`Comparison`: :meth:`~Comparison.pairs` (``compare.csv``: per cell, posture, direction
  and pair of methods, over the samples both certify), :meth:`~Comparison.differences` (the
  per-sample differences of one pair) and :meth:`~Comparison.timings` (``methods.csv``: per method,
  seconds per problem, certified share, status counts, first-order flag).

Conventions. A pair's numbers are over the samples (same cell, posture, direction and sample
index) that thumbopt certifies for both methods. ``objective_max_rel_diff``: the largest
``|o_a - o_b| / max(|o_a|, |o_b|)`` (0 where both are 0); NaN when the two methods solve
different problems (their objectives are different quantities). ``force_max_rel_diff``: the same
for the tip force along the direction (N). ``activation_rms_diff``: the root mean square over
those samples and the muscles of ``a_a - a_b``. ``certified_share``: certified rows over rows
with a solvable posture (``singular`` rows are counted apart).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, replace
from itertools import combinations
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from thumbopt.errors import ResultsError
from thumbopt.study.columns import array_numbers, is_text, text_codes
from thumbopt.study.methods import default_label, is_first_order

#: samples.parquet columns the comparison reads (besides ``activation_<muscle>``).
COMPARE_INPUT_COLUMNS = (
    "simulation",
    "posture",
    "direction",
    "sample",
    "method",
    "problem",
    "solver",
    "target_N",
    "force_N",
    "objective",
    "status",
    "certified",
)
METHODS_SUMMARY_COLUMNS = (
    "method",
    "problem",
    "solver",
    "simulation",
    "kinematics",
    "moment_arms",
    "max_forces",
    "posture",
    "direction",
    "n_samples",
    "n_singular",
    "n_certified",
    "certified_share",
    "force_mean_N",
    "force_sd_N",
    "objective_mean",
    "target_mean_N",
    "target_max_rel_error",
)
PAIR_COLUMNS = (
    "simulation",
    "posture",
    "direction",
    "method_a",
    "problem_a",
    "solver_a",
    "method_b",
    "problem_b",
    "solver_b",
    "n_samples",
    "n_certified_a",
    "n_certified_b",
    "n_both_certified",
    "objective_max_rel_diff",
    "force_max_rel_diff",
    "activation_rms_diff",
    "objective_max_abs_diff",
    "force_max_abs_diff_N",
)
TIMING_COLUMNS = (
    "method",
    "directory",
    "problem",
    "solver",
    "kind",
    "role",
    "first_order",
    "problems",
    "seconds_solving",
    "seconds_per_problem",
    "problems_per_second",
    "n_singular",
    "n_certified",
    "certified_share",
    "n_not_certified",
    "statuses",
    "fallbacks",
    "target_max_rel_error",
)


def numpy_column(table: pa.Table, name: str) -> np.ndarray:
    """One column as a numpy array; text as fixed-width str, through pyarrow's dictionary encoding
    (a few distinct words over many rows: several times faster than converting row by row)."""
    col = table.column(name)
    if is_text(col):
        codes, values = text_codes(col)
        words = np.asarray(values, dtype=str)
        return words[codes] if words.size else np.empty(len(codes), dtype=str)
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    a = array_numbers(arr)
    return a.astype(str) if a.dtype == object else a


def column_codes(table: pa.Table, name: str) -> tuple[np.ndarray, list]:
    """``(codes, values)`` of a column: per row the index of its value in ``values`` (string
    columns through pyarrow's dictionary encoding, far faster than numpy strings)."""
    col = table.column(name)
    if is_text(col):
        return text_codes(col)
    arr = col.combine_chunks() if isinstance(col, pa.ChunkedArray) else col
    values, codes = np.unique(array_numbers(arr), return_inverse=True)
    return codes.ravel().astype(np.int64), values.tolist()


def _word(col: tuple[np.ndarray, list], row: int) -> Any:
    """The value of a coded column ``(codes, values)`` (:func:`column_codes`) at ``row``."""
    return col[1][col[0][row]]


def method_labels(table: pa.Table) -> tuple[str, ...]:
    """The methods of a table in the order of their first rows (one unnamed method: ``("",)``)."""
    if "method" not in table.column_names:
        return ("",)
    return tuple(str(v) for v in pc.unique(table.column("method")).to_pylist())  # (in order of appearance)


def method_rows(table: pa.Table, label: str) -> pa.Table:
    """The rows of method ``label`` (the whole table when it has a single method, or no column)."""
    if "method" not in table.column_names or len(method_labels(table)) == 1:
        return table
    col = table.column("method")
    # (compared with the column's own Arrow value: a Python str converted to Arrow imports pandas)
    value = next((v for v in pc.unique(col) if v.as_py() == label), None)
    if value is None:
        raise ResultsError(f"no rows of method {label!r}", key="method", accepted=", ".join(method_labels(table)))
    return table.filter(pc.equal(col, value))


#: Relative differences are over max(|a|, |b|, FLOOR x the largest max(|a|, |b|) of the values
#: compared in one cell, posture and direction). Like the certificate's gap, which is relative to
#: the larger of the objective and 1e-4 of what the objective can reach over the box: a zero
#: optimum (the muscles cannot push that way at all) is 0 in one solver and 1e-25 in another, which
#: is agreement, not a 100 % difference; the group's largest optimum stands for what can be reached.
FLOOR = 1e-4


def _rel(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(n,) |a - b| / max(|a|, |b|, FLOOR x max of max(|a|, |b|)); 0 where all of it is 0."""
    scale = np.maximum(np.abs(a), np.abs(b))
    if not scale.size:
        return scale
    scale = np.maximum(scale, FLOOR * float(np.max(scale)))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(scale > 0, np.abs(a - b) / np.where(scale > 0, scale, 1.0), 0.0)


def _target_error(force: np.ndarray, target: np.ndarray, certified: np.ndarray) -> float:
    """Largest relative miss of the target force, :func:`_rel` of force and target, over certified
    rows with a target (NaN if none)."""
    use = certified & np.isfinite(target)
    if not use.any():
        return float("nan")
    return float(np.max(_rel(force[use], target[use])))


def methods_summary(table: pa.Table) -> list[dict[str, Any]]:
    """Per method, cell, posture and direction (the rows of ``methods_summary.csv``): the methods in
    the order of their first rows, within each its cells, postures and directions likewise."""
    n = table.num_rows
    names = table.column_names
    none = (np.zeros(n, dtype=np.int64), [""])
    label, posture, direction = (
        column_codes(table, c) if c in names else none for c in ("method", "posture", "direction")
    )
    sim = column_codes(table, "simulation")
    force, cert, status = (
        numpy_column(table, "force_N").astype(float),
        numpy_column(table, "certified").astype(bool),
        column_codes(table, "status"),
    )
    objective = numpy_column(table, "objective").astype(float) if "objective" in names else force
    target = numpy_column(table, "target_N").astype(float) if "target_N" in names else np.full(force.size, np.nan)
    levels = {
        c: column_codes(table, c) if c in names else none
        for c in ("kinematics", "moment_arms", "max_forces", "problem", "solver")
    }
    singular_code = status[1].index("singular") if "singular" in status[1] else -1
    # nested order of first appearance: methods, then within each its cells, postures, directions
    levels_codes = [label[0], sim[0], posture[0], direction[0]]
    key = np.zeros(n, dtype=np.int64)
    for c in levels_codes:
        key = key * (int(c.max(initial=0)) + 1) + c
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)  # per group: its first row
    tuples = np.stack([c[first] for c in levels_codes], axis=1)  # (groups, 4) codes
    firsts = []
    for j in range(1, 5):  # the first row of each group's method, (method, cell), ...: over the groups
        parent: dict[tuple[int, ...], int] = {}
        for g, t in enumerate(map(tuple, tuples[:, :j])):
            parent[t] = min(parent.get(t, first[g]), first[g])
        firsts.append([parent[tuple(t)] for t in tuples[:, :j]])
    rank = np.empty(first.size, dtype=np.int64)
    rank[np.lexsort(tuple(reversed(firsts)))] = np.arange(first.size)
    order = np.argsort(rank[inv.ravel()], kind="stable")  # rows by group, each group in row order
    bounds = np.flatnonzero(np.diff(rank[inv.ravel()][order])) + 1
    out = []
    for idx in np.split(order, bounds) if n else []:
        c = cert[idx]
        singular = int((status[0][idx] == singular_code).sum())
        vals = force[idx][c]
        row = int(idx[0])  # the group's first row
        out.append(
            {
                "method": _word(label, row),
                "problem": _word(levels["problem"], row),
                "solver": _word(levels["solver"], row),
                "simulation": int(_word(sim, row)),
                **{k: _word(levels[k], row) for k in ("kinematics", "moment_arms", "max_forces")},
                "posture": _word(posture, row),
                "direction": _word(direction, row),
                "n_samples": int(idx.size),
                "n_singular": singular,
                "n_certified": int(c.sum()),
                "certified_share": float(c.sum() / max(1, idx.size - singular)),
                "force_mean_N": float(np.mean(vals)) if vals.size else float("nan"),
                "force_sd_N": float(np.std(vals, ddof=1)) if vals.size > 1 else float("nan"),
                "objective_mean": float(np.mean(objective[idx][c])) if c.any() else float("nan"),
                "target_mean_N": float(np.nanmean(target[idx][c]))
                if np.isfinite(target[idx][c]).any()
                else float("nan"),
                "target_max_rel_error": _target_error(force[idx], target[idx], c),
            }
        )
    return out


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MethodInfo:
    """A method of a comparison, from its results directory's manifest (and rows)."""

    label: str
    directory: str
    problem: str
    solver: str
    kind: str = "?"
    role: str = "method"
    first_order: bool = False
    problems: int = 0
    seconds_solving: float = float("nan")
    fallbacks: int = 0


@dataclass(frozen=True)
class _Rows:
    """One method's rows, sorted by key (simulation, posture, direction, sample)."""

    key: np.ndarray
    simulation: np.ndarray
    posture: np.ndarray
    direction: np.ndarray
    objective: np.ndarray
    force: np.ndarray
    target: np.ndarray
    certified: np.ndarray
    status: np.ndarray
    activations: np.ndarray  # (rows, n_muscles)


@dataclass(frozen=True)
class Comparison:
    """The methods of one or several results directories on the same samples."""

    directories: tuple[str, ...]
    sampling_fingerprint: str
    methods: tuple[MethodInfo, ...]
    muscles: tuple[str, ...]
    rows: dict[str, _Rows] = field(repr=False)
    postures: tuple[str, ...] = ()
    directions: tuple[str, ...] = ()
    #: the method the first directory's Table 3 is about (the reference of the figures)
    primary: str = ""

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(m.label for m in self.methods)

    def info(self, label: str) -> MethodInfo:
        return next(m for m in self.methods if m.label == label)

    def groups(self) -> list[tuple[int, str, str]]:
        """(simulation, posture, direction) present, in the studies' order."""
        seen: list[tuple[int, str, str]] = []
        for r in self.rows.values():
            for s, p, d in zip(*_group_starts(r), strict=True):
                if (s, p, d) not in seen:
                    seen.append((s, p, d))
        pi = {p: i for i, p in enumerate(self.postures)}
        di = {d: i for i, d in enumerate(self.directions)}
        return sorted(seen, key=lambda g: (g[0], pi.get(g[1], 99), di.get(g[2], 99)))

    def differences(self, a: str, b: str, group: tuple[int, str, str] | None = None) -> dict[str, np.ndarray]:
        """Per-sample differences of methods ``a`` and ``b`` where both are certified, in one
        (simulation, posture, direction) group or in every group (relative differences are taken
        per group, :data:`FLOOR`): ``objective_rel`` and ``objective_abs`` (NaN for different
        problems), ``force_rel`` and ``force_abs`` (N, along the direction), ``activation_rms`` (over
        muscles), ``activations_a`` / ``_b``, ``direction``, ``posture``, and the counts
        ``n_samples``, ``n_certified_a``, ``n_certified_b`` (over the samples both have)."""
        if group is None:
            parts = [self.differences(a, b, g) for g in self.groups()]
            if not parts:
                return self._differences_in(a, b, None)
            return {
                k: (np.sum([p[k] for p in parts]) if k.startswith("n_") else np.concatenate([p[k] for p in parts]))
                for k in parts[0]
            }
        return self._differences_in(a, b, group)

    def _differences_in(self, a: str, b: str, group: tuple[int, str, str] | None) -> dict[str, np.ndarray]:
        ra, rb = self.rows[a], self.rows[b]
        _, ia, ib = np.intersect1d(ra.key, rb.key, assume_unique=True, return_indices=True)
        if group is not None:
            s, p, d = group
            keep = (ra.simulation[ia] == s) & (ra.posture[ia] == p) & (ra.direction[ia] == d)
            ia, ib = ia[keep], ib[keep]
        else:
            ia, ib = ia[:0], ib[:0]
        both = ra.certified[ia] & rb.certified[ib]
        ja, jb = ia[both], ib[both]
        same_problem = self.info(a).problem == self.info(b).problem
        nan = np.full(ja.size, np.nan)
        oa, ob = ra.objective[ja], rb.objective[jb]
        act = np.sqrt(np.mean((ra.activations[ja] - rb.activations[jb]) ** 2, axis=1)) if ja.size else np.zeros(0)
        return {
            "objective_rel": _rel(oa, ob) if same_problem else nan,
            "objective_abs": np.abs(oa - ob) if same_problem else nan,
            "force_rel": _rel(ra.force[ja], rb.force[jb]),
            "force_abs": np.abs(ra.force[ja] - rb.force[jb]),
            "activation_rms": act,
            "activations_a": ra.activations[ja],
            "activations_b": rb.activations[jb],
            "direction": ra.direction[ja],
            "posture": ra.posture[ja],
            "n_samples": np.array(ia.size),
            "n_certified_a": np.array(int(ra.certified[ia].sum())),
            "n_certified_b": np.array(int(rb.certified[ib].sum())),
        }

    def pairs(self) -> list[dict[str, Any]]:
        """The rows of ``compare.csv``: per (simulation, posture, direction) and pair of methods (in
        the order of :attr:`labels`), with the per-muscle mean activations of both over the samples
        both certify (``mean_activation_<muscle>_a`` / ``_b``)."""
        out = []
        for group in self.groups():
            for a, b in combinations(self.labels, 2):
                diff = self.differences(a, b, group)
                if int(diff["n_samples"]) == 0:
                    continue
                ia, ib = self.info(a), self.info(b)
                n = diff["force_rel"].size
                row = {
                    "simulation": group[0],
                    "posture": group[1],
                    "direction": group[2],
                    "method_a": a,
                    "problem_a": ia.problem,
                    "solver_a": ia.solver,
                    "method_b": b,
                    "problem_b": ib.problem,
                    "solver_b": ib.solver,
                    "n_certified_a": int(diff["n_certified_a"]),
                    "n_certified_b": int(diff["n_certified_b"]),
                    **_pair_numbers(diff),
                }
                for k, m in enumerate(self.muscles):
                    row[f"mean_activation_{m}_a"] = float(np.mean(diff["activations_a"][:, k])) if n else float("nan")
                    row[f"mean_activation_{m}_b"] = float(np.mean(diff["activations_b"][:, k])) if n else float("nan")
                out.append(row)
        return out

    def pair_summary(self) -> list[dict[str, Any]]:
        """Per pair of methods over every cell, posture and direction: the samples, those both
        certify, the largest relative objective and force differences, the activation RMS difference."""
        out = []
        for a, b in combinations(self.labels, 2):
            diff = self.differences(a, b)
            out.append(
                {
                    "method_a": a,
                    "method_b": b,
                    "same_problem": self.info(a).problem == self.info(b).problem,
                    **_pair_numbers(diff),
                }
            )
        return out

    def pair_columns(self) -> tuple[str, ...]:
        return PAIR_COLUMNS + tuple(f"mean_activation_{m}_{s}" for m in self.muscles for s in "ab")

    def mean_activations(self, simulation: int, posture: str, direction: str) -> tuple[np.ndarray, int]:
        """``(means, n)``: (n_methods, n_muscles) mean activation of every method (in the order of
        :attr:`labels`) over the ``n`` samples of one group that every method certifies (so that the
        patterns are of the same samples; NaN if there is none)."""
        common = None
        for r in self.rows.values():
            use = r.certified & (r.simulation == simulation) & (r.posture == posture) & (r.direction == direction)
            common = r.key[use] if common is None else np.intersect1d(common, r.key[use], assume_unique=True)
        means = np.full((len(self.labels), len(self.muscles)), np.nan)
        if common is None or not common.size:
            return means, 0
        for i, label in enumerate(self.labels):
            r = self.rows[label]
            means[i] = r.activations[np.searchsorted(r.key, common)].mean(axis=0)
        return means, int(common.size)

    def timings(self) -> list[dict[str, Any]]:
        """The rows of ``methods.csv``: per method, problems and seconds per problem (as recorded by
        the study, on its machine), certified share, status counts, fallbacks, first-order flag and
        the largest relative miss of a target force among certified answers."""
        out = []
        for m in self.methods:
            r = self.rows[m.label]
            singular = int((r.status == "singular").sum())
            names, counts = np.unique(r.status, return_counts=True)
            n_cert = int(r.certified.sum())
            per = m.seconds_solving / m.problems if m.problems else float("nan")
            out.append(
                {
                    "method": m.label,
                    "directory": m.directory,
                    "problem": m.problem,
                    "solver": m.solver,
                    "kind": m.kind,
                    "role": m.role,
                    "first_order": m.first_order,
                    "problems": m.problems,
                    "seconds_solving": m.seconds_solving,
                    "seconds_per_problem": per,
                    "problems_per_second": 1.0 / per if per and np.isfinite(per) and per > 0 else float("nan"),
                    "n_singular": singular,
                    "n_certified": n_cert,
                    "certified_share": n_cert / max(1, r.certified.size - singular),
                    "n_not_certified": int(r.certified.size - singular - n_cert),
                    "statuses": "; ".join(
                        f"{k} {v}"
                        for k, v in sorted(zip(names.tolist(), counts.tolist(), strict=True), key=lambda kv: -kv[1])
                    ),
                    "fallbacks": m.fallbacks,
                    "target_max_rel_error": _max(
                        np.array(
                            [_target_error(*(x[g] for x in (r.force, r.target, r.certified))) for g in _group_masks(r)]
                        )
                    ),
                }
            )
        return out


def _pair_numbers(diff: dict[str, np.ndarray]) -> dict[str, Any]:
    """The counts and largest differences of one pair (:meth:`Comparison.differences`)."""
    n = diff["force_rel"].size
    rms = float(np.sqrt(np.mean((diff["activations_a"] - diff["activations_b"]) ** 2))) if n else float("nan")
    return {
        "n_samples": int(diff["n_samples"]),
        "n_both_certified": n,
        "objective_max_rel_diff": _max(diff["objective_rel"]),
        "force_max_rel_diff": _max(diff["force_rel"]),
        "objective_max_abs_diff": _max(diff["objective_abs"]),
        "force_max_abs_diff_N": _max(diff["force_abs"]),
        "activation_rms_diff": rms,
    }


def _max(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else float("nan")


def _group_masks(r: _Rows) -> list[np.ndarray]:
    """Boolean masks of the rows of each (simulation, posture, direction) group of ``r``."""
    return [
        (r.simulation == s) & (r.posture == p) & (r.direction == d) for s, p, d in zip(*_group_starts(r), strict=True)
    ]


def _group_starts(r: _Rows):
    if r.key.size == 0:
        return [], [], []
    change = np.concatenate(
        [
            [True],
            (r.simulation[1:] != r.simulation[:-1])
            | (r.posture[1:] != r.posture[:-1])
            | (r.direction[1:] != r.direction[:-1]),
        ]
    )
    return (
        [int(x) for x in r.simulation[change]],
        [str(x) for x in r.posture[change]],
        [str(x) for x in r.direction[change]],
    )


def _read_manifest(d: Path) -> dict[str, Any]:
    path = d / "manifest.json"
    try:
        m = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ResultsError(
            "missing manifest.json: not a complete study results directory",
            file=str(path),
            accepted="a directory written by thumbopt study run",
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ResultsError(f"cannot read the manifest ({type(exc).__name__})", file=str(path)) from None
    if not isinstance(m, dict) or not isinstance(m.get("spec"), dict):
        raise ResultsError("the manifest has no spec", file=str(path), key="spec")
    return m


def sampling_fingerprint_of(manifest: dict[str, Any]) -> str | None:
    """The manifest's sampling fingerprint (older results: their fingerprint, which covered the
    samples and the problem but not the solver)."""
    return manifest.get("sampling_fingerprint") or manifest.get("fingerprint")


def _columns(table: pa.Table) -> dict[str, np.ndarray]:
    """Every column of ``table`` as a numpy array (text as str), converted once."""
    return {name: numpy_column(table, name) for name in table.column_names}


def _labels_of(cols: dict[str, np.ndarray], n: int) -> np.ndarray:
    return cols["method"] if "method" in cols else np.full(n, "")


def _methods_of(
    manifest: dict[str, Any], cols: dict[str, np.ndarray], labels: tuple[str, ...], directory: str
) -> list[MethodInfo]:
    """The methods of one directory: the manifest's ``methods`` records (older one-method results:
    the spec's problem and solver, the tasks' solving times)."""
    recorded = {m.get("label"): m for m in manifest.get("methods") or [] if isinstance(m, dict)}
    spec = manifest["spec"]
    n = len(cols["sample"])
    label_col = _labels_of(cols, n)
    out = []
    for label in labels:
        first = int(np.argmax(label_col == label))
        problem = str(cols["problem"][first]) if "problem" in cols else Path(str(spec.get("problem", "?"))).stem
        solver = str(cols["solver"][first]) if "solver" in cols else str(spec.get("solver", "?"))
        rec = recorded.get(label)
        if rec is None:
            per_task = ((manifest.get("timings_s") or {}).get("per_task") or {}).values()
            rec = {
                "problems": sum(int(v.get("lps", 0)) for v in per_task),
                "seconds_solving": sum(float(v.get("solving", 0.0)) for v in per_task),
            }
        out.append(
            MethodInfo(
                label=label or default_label(problem, solver),
                directory=directory,
                problem=problem,
                solver=solver,
                kind=str(rec.get("kind", "?")),
                role=str(rec.get("role", "method")),
                first_order=bool(rec.get("first_order", is_first_order(solver))),
                problems=int(rec.get("problems", 0)),
                seconds_solving=float(rec.get("seconds_solving", float("nan"))),
                fallbacks=int(rec.get("fallbacks", 0)),
            )
        )
    return out


def method_infos(directory: str, table: pa.Table, manifest: dict[str, Any]) -> tuple[MethodInfo, ...]:
    """The methods of one results directory, named as :func:`comparison_of` names them, from the
    first row of each (without converting the table's columns: cheap, for a one-method study)."""
    labels = method_labels(table)
    col = table.column("method") if "method" in table.column_names else None
    # (searched for as Arrow scalars and taken as slices: converting a Python value or list to Arrow
    # imports pandas, 0.15-0.4 s, which a report never needs otherwise; pc.index has no kernel for a
    # dictionary column)
    first = [0] if col is None else [pc.indices_nonzero(pc.equal(col, value))[0].as_py() for value in pc.unique(col)]
    cols = table.select([c for c in ("sample", "method", "problem", "solver") if c in table.column_names])
    head = pa.concat_tables([cols.slice(i, 1) for i in first])
    return tuple(_methods_of(manifest, _columns(head), labels, directory))


def _rows_of(
    cols: dict[str, np.ndarray], label: str, muscles: tuple[str, ...], postures: list[str], directions: list[str]
) -> _Rows:
    n = len(cols["sample"])
    m = _labels_of(cols, n) == label
    sim = cols["simulation"][m].astype(np.int64)
    posture, direction = cols["posture"][m].astype(str), cols["direction"][m].astype(str)
    sample = cols["sample"][m].astype(np.int64)
    p_index = {p: i for i, p in enumerate(postures)}
    d_index = {d: i for i, d in enumerate(directions)}
    p_names, p_inv = np.unique(posture, return_inverse=True)
    d_names, d_inv = np.unique(direction, return_inverse=True)
    p_code = np.array([p_index[p] for p in p_names], dtype=np.int64)[p_inv]
    d_code = np.array([d_index[d] for d in d_names], dtype=np.int64)[d_inv]
    key = ((sim * 16 + p_code) * 16 + d_code) * (1 << 32) + sample
    if np.unique(key).size != key.size:
        raise ResultsError(f"method {label!r} has two rows for the same sample", key="method")
    order = np.argsort(key, kind="stable")
    force = cols["force_N"][m].astype(float)
    objective = cols["objective"][m].astype(float) if "objective" in cols else force
    target = cols["target_N"][m].astype(float) if "target_N" in cols else np.full(force.size, np.nan)
    acts = (
        np.stack([cols[f"activation_{x}"][m].astype(float) for x in muscles], axis=1)
        if muscles
        else np.zeros((force.size, 0))
    )
    return _Rows(
        key[order],
        sim[order],
        posture[order],
        direction[order],
        objective[order],
        force[order],
        target[order],
        cols["certified"][m].astype(bool)[order],
        cols["status"][m].astype(str)[order],
        acts[order],
    )


def comparison_of(tables: list[tuple[str, pa.Table, dict[str, Any]]]) -> Comparison:
    """A :class:`Comparison` of ``(directory, samples table, manifest)`` triples whose samples share
    a sampling fingerprint (ResultsError naming the two directories otherwise). Methods with the
    same label in two directories get ``@<directory name>`` appended."""
    first_dir, _, first_m = tables[0]
    fp = sampling_fingerprint_of(first_m)
    for d, _, m in tables[1:]:
        other = sampling_fingerprint_of(m)
        if not fp or other != fp:
            raise ResultsError(
                f"the samples of {d} and {first_dir} are not the same draws (sampling fingerprints "
                f"{other} and {fp}): their methods cannot be compared sample by sample",
                file=str(Path(d) / "manifest.json"),
                key="DIR",
                accepted="results directories of specs with the same model, samples, seed, postures, "
                "factors and sampling",
            )
    muscles = None
    postures: list[str] = []
    directions: list[str] = []
    methods: list[MethodInfo] = []
    rows: dict[str, _Rows] = {}
    for d, table, manifest in tables:
        ms = tuple(c[len("activation_") :] for c in table.column_names if c.startswith("activation_"))
        if muscles is None:
            muscles = ms
        elif ms != muscles:
            raise ResultsError(f"the muscles of {d} differ from those of {first_dir}", file=str(d), key="DIR")
        for p in manifest["spec"].get("postures", []):
            postures.append(p) if p not in postures else None
        for x in manifest["spec"].get("directions", []):
            directions.append(x) if x not in directions else None
        cols = _columns(table)
        for p in np.unique(cols["posture"].astype(str)):
            postures.append(str(p)) if p not in postures else None
        for x in np.unique(cols["direction"].astype(str)):
            directions.append(str(x)) if x not in directions else None
        labels = method_labels(table)
        for info, label in zip(_methods_of(manifest, cols, labels, d), labels, strict=True):
            name = info.label
            if name in rows:
                name = f"{name}@{Path(d).name}"
            rows[name] = _rows_of(cols, label, muscles, postures, directions)
            methods.append(replace(info, label=name))
    primary = str((first_m.get("analysis") or {}).get("method") or "")
    names = [m.label for m in methods]
    return Comparison(
        tuple(d for d, _, _ in tables),
        fp or "",
        tuple(methods),
        muscles or (),
        rows,
        tuple(postures),
        tuple(directions),
        primary if primary in names else names[0],
    )


def load_comparison(directories: list[str | Path]) -> Comparison:
    """The :class:`Comparison` of results directories written by ``thumbopt study run``."""
    if not directories:
        raise ResultsError("no results directory given", key="DIR", accepted="one or more results directories")
    tables = []
    for d in directories:
        d = Path(d)
        if not d.is_dir():
            raise ResultsError(
                "not a results directory", file=str(d), key="DIR", accepted="a directory written by thumbopt study run"
            )
        manifest = _read_manifest(d)
        path = d / "samples.parquet"
        try:
            names = pq.read_schema(path).names
            table = pq.read_table(
                path, columns=[c for c in names if c in COMPARE_INPUT_COLUMNS or c.startswith("activation_")]
            )
        except FileNotFoundError:
            raise ResultsError(
                "missing samples.parquet: not a complete study results directory",
                file=str(path),
                accepted="a directory written by thumbopt study run",
            ) from None
        except (OSError, pa.ArrowException) as exc:
            raise ResultsError(
                f"cannot read the Parquet table ({' '.join(str(exc).split()[:12])})", file=str(path)
            ) from None
        missing = [
            c
            for c in ("simulation", "posture", "direction", "sample", "force_N", "status", "certified")
            if c not in table.column_names
        ]
        if missing:
            raise ResultsError(f"missing column {missing[0]!r}", file=str(path))
        tables.append((str(d), table, manifest))
    return comparison_of(tables)
