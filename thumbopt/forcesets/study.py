"""The study option ``[forcesets]``: per-sample feasible-set summaries stored beside a study's LPs.

A study spec may hold::

    [forcesets]
    torque_limit_Nm = 0.05   # every output tip torque (problems/max_force_tip_torques.toml limits them all)
    off_axis = 0.17          # the seed's cone, for the maximal force within it
    map_step_deg = 10        # the latitude/longitude grid of the directional-max map
    map_samples = 500        # samples per task (the first ones) in the map's Monte Carlo spread

(``thumbopt study run --forcesets`` adds the table with these defaults). Per (cell, posture) task,
after its LPs, :func:`task_forcesets` computes, from the task's own C matrices:

- per sample (``forcesets.parquet``): status, dimension, whether the brute-force path built it,
  volume, Chebyshev radius and centre, the sum of the force column norms (``scale_N``), vertex
  and facet counts, the support (maximal force) in the
  26 fixed directions of :data:`thumbopt.forcesets.FIXED_NAMES` (``support_+x_N``, ...), the
  maximal force within the cone in the seed's five directions (``cone_max_<direction>_N``: the
  seed's LP, from the set), the largest force in any direction (``max_force_any_N``) and its
  direction, and the share of the set's volume that the hull of the origin and the five LP
  optimal forces of the sample covers (``seed_hull_share``);
- the map (``forcesets_map.parquet``): per grid direction, the mean, SD and 5/50/95 % quantiles
  over the first ``map_samples`` samples of the maximal force without and within the cone;
- the set at the mean parameters (``forcesets_sets.json``): every sampled parameter at the mean of
  its distribution (the task's sampling with nothing varied), its vertices, facets, volume,
  Chebyshev ball and its maxima in the five directions.

Per-task files are written with the task's other files (``tasks/forcesets/<task>.parquet``,
``<task>_map.parquet``, ``<task>.json``) and assembled at the end, so an interrupted study resumes
them like the rest.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from thumbopt.forcesets.directions import (
    FIXED_NAMES,
    FIXED_UNIT,
    SEED_DIRECTIONS,
    SEED_VECTORS,
    grid_directions,
    lonlat_grid,
    vectors_to_lonlat,
)
from thumbopt.forcesets.sets import ForceSets, feasible_sets

#: Files of the option in a results directory.
SAMPLES_FILE = "forcesets.parquet"
MAP_FILE = "forcesets_map.parquet"
SETS_FILE = "forcesets_sets.json"
KEYS = ("torque_limit_Nm", "off_axis", "map_step_deg", "map_samples")
QUANTILES = (0.05, 0.5, 0.95)


@dataclass(frozen=True)
class ForceSetOptions:
    """The ``[forcesets]`` table of a study spec (see the module docstring)."""

    torque_limit_Nm: float = 0.05
    off_axis: float = 0.17
    map_step_deg: float = 10.0
    map_samples: int = 500


def parse_options(d: Any, err) -> ForceSetOptions:
    """Options from the spec's table; ``err(message, key, accepted=None)`` builds the SpecError."""
    if not isinstance(d, dict):
        raise err("expected a table", "forcesets", accepted=", ".join(KEYS))
    for k in d:
        if k not in KEYS:
            raise err(f"unknown key {k!r}", f"forcesets.{k}", accepted=", ".join(KEYS))
    out = ForceSetOptions()
    vals = {}
    for k in KEYS:
        if k not in d:
            continue
        v = d[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (isinstance(v, float) and math.isnan(v)):
            raise err(f"expected a number, got {v!r}", f"forcesets.{k}")
        vals[k] = v
    lim = float(vals.get("torque_limit_Nm", out.torque_limit_Nm))
    if lim < 0:
        raise err(f"must be >= 0 (N m) or inf, got {lim}", "forcesets.torque_limit_Nm", accepted=">= 0, or inf")
    off = float(vals.get("off_axis", out.off_axis))
    if not (math.isfinite(off) and off >= 0):
        raise err(f"must be a finite number >= 0, got {off}", "forcesets.off_axis")
    step = float(vals.get("map_step_deg", out.map_step_deg))
    n_lat = round(180.0 / step) if math.isfinite(step) and step > 0 else 0
    if not (0 < step <= 90) or abs(n_lat * step - 180.0) > 1e-9:
        raise err(f"must divide 180 degrees, got {step}", "forcesets.map_step_deg", accepted="e.g. 5, 10, 15, 30")
    n = vals.get("map_samples", out.map_samples)
    if not isinstance(n, int) or n < 1:
        raise err(f"must be an integer >= 1, got {n!r}", "forcesets.map_samples")
    return ForceSetOptions(lim, off, step, int(n))


def options_dict(opt: ForceSetOptions) -> dict[str, Any]:
    """JSON-ready (``inf`` as the string ``"inf"``)."""
    return {
        "torque_limit_Nm": "inf" if math.isinf(opt.torque_limit_Nm) else opt.torque_limit_Nm,
        "off_axis": opt.off_axis,
        "map_step_deg": opt.map_step_deg,
        "map_samples": opt.map_samples,
    }


@dataclass
class ForceSetTask:
    """What one (cell, posture) adds: the per-sample table, the map table, the mean-parameter set."""

    samples: pa.Table
    map: pa.Table
    mean_set: dict[str, Any]
    seconds: float
    counts: dict[str, int]


def _hull_volume(P: np.ndarray, tol: np.ndarray) -> np.ndarray:
    """(N,) volume of the convex hull of the 6 points P (N, 6, 3), batched: every triangle whose
    other points lie on one side is a facet; the volume sums the tetrahedra from the centroid."""
    from itertools import combinations

    c = P.mean(axis=1)
    vol = np.zeros(P.shape[0])
    for tri in combinations(range(P.shape[1]), 3):
        a, b, d = P[:, tri[0]], P[:, tri[1]], P[:, tri[2]]
        n = np.cross(b - a, d - a)
        others = [j for j in range(P.shape[1]) if j not in tri]
        side = np.einsum("nk,njk->nj", n, P[:, others] - a[:, None, :])
        eps = tol[:, None] * np.linalg.norm(n, axis=1)[:, None]
        facet = (side <= eps).all(axis=1) | (side >= -eps).all(axis=1)
        vol += np.where(facet, np.abs(np.einsum("nk,nk->n", n, a - c)) / 6.0, 0.0)
    return vol


def _summaries(fs: ForceSets, opt: ForceSetOptions, lp_force: np.ndarray | None) -> dict[str, np.ndarray]:
    """Per-sample columns (see the module docstring); lp_force (N, 5, 3) the LP optima (NaN if none)."""
    N = fs.N
    cols: dict[str, np.ndarray] = {
        "status": fs.status,
        "dimension": fs.dimension.astype(np.int8),
        "rebuilt": fs.rebuilt,
        "volume_N3": fs.volume_N3,
        "chebyshev_radius_N": fs.chebyshev_radius_N,
        "chebyshev_certified": fs.chebyshev_certified,
    }
    for i, a in enumerate("xyz"):
        cols[f"chebyshev_center_{a}_N"] = fs.chebyshev_center_N[:, i]
    cols["scale_N"] = fs.scale_N  # sum of the force column norms: large where J_s is near singular
    cols["n_vertices"] = fs.n_vertices.astype(np.int32)
    cols["n_facets"] = fs.n_facets.astype(np.int32)
    sup = fs.support(FIXED_UNIT)
    for j, name in enumerate(FIXED_NAMES):
        cols[f"support_{name}_N"] = sup[:, j]
    cone = fs.cone_max(SEED_VECTORS, opt.off_axis)
    for j, d in enumerate(SEED_DIRECTIONS):
        cols[f"cone_max_{d}_N"] = cone[:, j]
    # the largest force in any direction: the farthest vertex
    norms = np.linalg.norm(fs.vertices_N, axis=1)
    far = np.full(N, np.nan)
    vec = np.full((N, 3), np.nan)
    has = fs.n_vertices > 0
    if has.any():
        idx = fs.vertex_start[:-1][has]
        best = np.maximum.reduceat(norms, idx) if norms.size else np.zeros(0)
        far[has] = best
        # the vertex attaining it
        owner = np.repeat(np.arange(N), fs.n_vertices)
        hit = norms >= far[owner] - 1e-12 * np.maximum(1.0, far[owner])
        first = np.full(N, -1)
        pos = np.flatnonzero(hit)
        first[owner[pos[::-1]]] = pos[::-1]
        vec[has] = fs.vertices_N[first[has]]
    lon, lat = vectors_to_lonlat(vec)
    cols["max_force_any_N"] = far
    cols["max_force_any_lon_deg"] = lon
    cols["max_force_any_lat_deg"] = lat
    share = np.full(N, np.nan)
    if lp_force is not None:
        P = np.concatenate([np.zeros((N, 1, 3)), lp_force], axis=1)
        ok = np.isfinite(P).all(axis=(1, 2)) & (fs.volume_N3 > 0)
        if ok.any():
            share[ok] = _hull_volume(P[ok], 1e-9 * fs.scale_N[ok]) / fs.volume_N3[ok]
    cols["seed_hull_share"] = share
    return cols


def _map_table(fs: ForceSets, opt: ForceSetOptions, key: dict[str, Any]) -> pa.Table:
    lon, lat = lonlat_grid(opt.map_step_deg)
    D = grid_directions(lon, lat)
    use = np.flatnonzero(fs.status != "invalid")[: opt.map_samples]
    sub = {"support": fs.support(D, samples=use), "cone": fs.cone_max(D, opt.off_axis, samples=use)}
    LON, LAT = np.meshgrid(lon, lat)
    M = D.shape[0]
    cols: dict[str, Any] = {k: [v] * M for k, v in key.items()}
    cols["lon_deg"] = LON.ravel()
    cols["lat_deg"] = LAT.ravel()
    cols["n_samples"] = np.full(M, use.size, dtype=np.int32)
    for name, arr in sub.items():
        ok = arr.shape[0] > 0
        cols[f"{name}_mean_N"] = arr.mean(axis=0) if ok else np.full(M, np.nan)
        cols[f"{name}_sd_N"] = arr.std(axis=0, ddof=1) if arr.shape[0] > 1 else np.full(M, np.nan)
        for q in QUANTILES:
            cols[f"{name}_p{round(100 * q):02d}_N"] = np.quantile(arr, q, axis=0) if ok else np.full(M, np.nan)
    return pa.table(cols)


def _mean_set(spec, cell, posture: str, model, opt: ForceSetOptions) -> dict[str, Any]:
    """The set at the mean parameters: the task's sampling with nothing varied (one sample)."""
    from thumbopt.study.sampling import sample_task

    s = sample_task(replace(spec, samples=1, vary=()), cell, posture, model)
    if s.singular[0]:
        return {"status": "singular"}
    fs = feasible_sets(s.C, opt.torque_limit_Nm)
    one = fs[0].to_dict()
    one["support_seed_N"] = dict(zip(SEED_DIRECTIONS, fs.support(SEED_VECTORS)[0].tolist(), strict=True))
    one["cone_max_seed_N"] = dict(
        zip(SEED_DIRECTIONS, fs.cone_max(SEED_VECTORS, opt.off_axis)[0].tolist(), strict=True)
    )
    one["angles_anatomical_deg"] = dict(
        zip(s.anatomical_dofs, np.asarray(s.angles_anatomical_deg)[0].tolist(), strict=True)
    )
    return one


def task_forcesets(spec, cell, posture: str, samples, lp_force: dict[str, np.ndarray], model) -> ForceSetTask:
    """The option's results for one task: ``samples`` is the task's TaskSamples; ``lp_force``
    {direction: (N, 3)} the LP optima (NaN where not certified)."""
    t0 = time.perf_counter()
    opt: ForceSetOptions = spec.forcesets
    C = np.where(samples.singular[:, None, None], np.nan, samples.C)
    fs = feasible_sets(C, opt.torque_limit_Nm)
    N = fs.N
    F = None
    if all(d in lp_force for d in SEED_DIRECTIONS):
        F = np.stack([lp_force[d] for d in SEED_DIRECTIONS], axis=1)
    key = {
        "simulation": cell.simulation,
        "kinematics": cell.kinematics,
        "moment_arms": cell.moment_arms,
        "max_forces": cell.max_forces,
        "posture": posture,
    }
    cols: dict[str, Any] = {k: [v] * N for k, v in key.items()}
    cols["simulation"] = np.full(N, cell.simulation, dtype=np.int8)
    cols["sample"] = np.arange(N, dtype=np.int32)
    cols.update(_summaries(fs, opt, F))
    status = cols["status"]
    cols["status"] = np.where(samples.singular, "singular", status).tolist()
    table = pa.table(cols)
    mtable = _map_table(fs, opt, key)
    mean = _mean_set(spec, cell, posture, model, opt)
    counts = {
        "ok": int((fs.status == "ok").sum()),
        "degenerate": int((fs.status == "degenerate").sum()),
        "singular": int(samples.singular.sum()),
        "failed": int((fs.status == "failed").sum()),
        "rebuilt_by_brute_force": int(fs.rebuilt.sum()),
        "chebyshev_certified": int(fs.chebyshev_certified.sum()),
    }
    return ForceSetTask(table, mtable, mean, time.perf_counter() - t0, counts)


# ------------------------------------------------------------------------------- storage
def task_paths(tasks_dir: Path, name: str) -> tuple[Path, Path, Path]:
    """The task's three files, in ``tasks/forcesets/`` (apart from the task files a report reads)."""
    d = tasks_dir / "forcesets"
    return d / f"{name}.parquet", d / f"{name}_map.parquet", d / f"{name}.json"


def save_task(tasks_dir: Path, name: str, res: ForceSetTask) -> None:
    from thumbopt.study.store import atomic_write_table, atomic_write_text

    a, b, c = task_paths(tasks_dir, name)
    atomic_write_table(a, res.samples)
    atomic_write_table(b, res.map)
    atomic_write_text(
        c, json.dumps({"mean_set": res.mean_set, "seconds": res.seconds, "counts": res.counts}, default=float)
    )


def task_done(tasks_dir: Path, name: str) -> bool:
    return all(p.exists() for p in task_paths(tasks_dir, name))


def assemble(directory: Path, tasks_dir: Path, names: list[str], spec) -> dict[str, Any]:
    """Write forcesets.parquet, forcesets_map.parquet and forcesets_sets.json from the task files;
    return the manifest entry."""
    from thumbopt.study.store import atomic_write_table, atomic_write_text

    samples = pa.concat_tables([pq.read_table(task_paths(tasks_dir, n)[0]) for n in names], promote_options="default")
    maps = pa.concat_tables([pq.read_table(task_paths(tasks_dir, n)[1]) for n in names], promote_options="default")
    meta = {n: json.loads(task_paths(tasks_dir, n)[2].read_text()) for n in names}
    atomic_write_table(directory / SAMPLES_FILE, samples)
    atomic_write_table(directory / MAP_FILE, maps)
    atomic_write_text(directory / SETS_FILE, json.dumps({n: m["mean_set"] for n, m in meta.items()}, default=float))
    totals: dict[str, int] = {}
    for m in meta.values():
        for k, v in m["counts"].items():
            totals[k] = totals.get(k, 0) + int(v)
    return {
        "options": options_dict(spec.forcesets),
        "set": "{C_F a : 0 <= a <= 1, |C_T a| <= torque_limit_Nm for every output tip torque}",
        "method": "exact facets from generator pairs, triples and quadruples with complementary slackness; "
        "closed-surface certificate; brute-force vertex enumeration for the rest (docs/forcesets.md)",
        "mean_parameters": "the task's sampling with nothing varied: every parameter at the mean of its distribution",
        "counts": totals,
        "seconds_per_task": {n: m["seconds"] for n, m in meta.items()},
        "fixed_directions": list(FIXED_NAMES),
        "outputs": [SAMPLES_FILE, MAP_FILE, SETS_FILE],
    }
