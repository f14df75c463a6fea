"""Feasible force sets of N samples: :func:`feasible_sets` and the :class:`ForceSets` it returns.

For a sample's C (3 + n_t, n) (force rows, then tip torque rows; N and N m per unit activation)
and torque limits t, the set is ``{C_F a : a in [0, 1]^n, |C_T a| <= t}`` (one limit per torque
row; ``inf`` leaves that row free, so ``inf`` everywhere gives the plain zonotope of C_F). The
method (exact facets from generator pairs, triples and quadruples and complementary slackness;
docs/forcesets.md) runs in compiled code over the whole batch; sets of lower dimension are built
by :mod:`thumbopt.forcesets._lowdim`. The Chebyshev centre of every full-dimensional set is one
batched LP on the engine of :mod:`thumbopt.solvers.batched_simplex`, certified there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from thumbopt._jit import first_call
from thumbopt.errors import InputError
from thumbopt.forcesets import _kernel as K
from thumbopt.forcesets._lowdim import lowdim_set

#: Status words per sample.
STATUS_WORDS = ("ok", "degenerate", "invalid", "failed")
#: Default torque limit (N m): the seed's LP (Valero-Cuevas et al. 2003 simulation 1).
TORQUE_LIMIT_NM = 0.05
#: Most columns for the brute-force path (2^n activation corners); beyond it such a sample stays ``failed``.
BRUTE_FORCE_MAX_COLUMNS = 16


def torque_limits(torque_limit, n_torques: int, *, key: str = "torque_limit") -> np.ndarray:
    """(n_torques,) limits from a number (every torque row) or one number per row; ``inf`` = free.

    InputError for NaN, a negative limit or a wrong count.
    """
    arr = np.atleast_1d(np.asarray(torque_limit, dtype=float))
    if arr.size == 1:
        arr = np.full(n_torques, float(arr[0]))
    if arr.shape != (n_torques,):
        raise InputError(
            f"expected one torque limit or {n_torques}, got {arr.size}",
            key=key,
            accepted="a number >= 0 or inf, one for every torque row or one per row",
        )
    if np.isnan(arr).any() or (arr < 0).any():
        raise InputError(
            f"a torque limit must be >= 0 (N m) or inf, got {arr.tolist()}",
            key=key,
            accepted="a number >= 0, or inf for no limit",
        )
    return arr


@dataclass(frozen=True)
class ForceSet:
    """One feasible force set (tip frame, N).

    vertices_N : (V, 3). facet_normals : (F, 3) unit outward normals; facet_offsets_N : (F,);
    the set is ``facet_normals @ x <= facet_offsets_N``. facet_polygons : F arrays of vertex
    indices (each facet's corners, counter-clockwise seen from outside). volume_N3, chebyshev
    centre (3,) and radius (N) of the largest ball inside. dimension : 3, or less for a flat
    set. torque_limit_Nm : per torque row (inf = free). status : ``ok``, ``degenerate`` (lower
    dimensional), ``invalid`` (non-finite C) or ``failed``.
    """

    vertices_N: np.ndarray
    facet_normals: np.ndarray
    facet_offsets_N: np.ndarray
    facet_polygons: tuple[np.ndarray, ...]
    volume_N3: float
    chebyshev_center_N: np.ndarray
    chebyshev_radius_N: float
    dimension: int
    torque_limit_Nm: tuple[float, ...]
    status: str

    def to_dict(self) -> dict:
        """JSON-ready: vertices_N, facets (normals, offsets, polygons), volume_N3, chebyshev_*,
        torque_limit_Nm (null for a free torque row), dimension, status."""
        lim = [None if math.isinf(x) else float(x) for x in self.torque_limit_Nm]
        return {
            "vertices_N": self.vertices_N.tolist(),
            "facets": {
                "normals": self.facet_normals.tolist(),
                "offsets": self.facet_offsets_N.tolist(),
                "polygons": [p.tolist() for p in self.facet_polygons],
            },
            "volume_N3": float(self.volume_N3),
            "chebyshev_center_N": self.chebyshev_center_N.tolist(),
            "chebyshev_radius_N": float(self.chebyshev_radius_N),
            "torque_limit_Nm": lim[0] if len(lim) == 1 else lim,
            "dimension": int(self.dimension),
            "status": self.status,
        }


@dataclass(frozen=True)
class ForceSets:
    """N feasible force sets, packed (CSR-style: sample i owns rows ``start[i]:start[i + 1]``).

    status : (N,) str (:data:`STATUS_WORDS`). dimension : (N,) int. volume_N3 : (N,).
    chebyshev_center_N : (N, 3); chebyshev_radius_N : (N,); chebyshev_certified : (N,) bool (the
    LP answer certified by the engine; flat sets have radius 0 by definition, also True).
    vertices_N : (V, 3) with vertex_start (N + 1,). facet_normals (F, 3), facet_offsets_N (F,)
    with facet_start (N + 1,). facet_vertices (FV,) vertex indices local to the sample, with
    facet_vertex_start (F + 1,). edges (E, 2) local vertex indices with edge_start (N + 1,).
    scale_N : (N,) sum of the force column norms (tolerances are relative to it).
    rebuilt : (N,) bool, built by the brute-force path (a lower-dimensional set, or one that
    failed the closed-surface certificate or outgrew the kernel's buffers).
    torque_limit_Nm : per torque row of C (inf = free).
    """

    status: np.ndarray
    dimension: np.ndarray
    volume_N3: np.ndarray
    chebyshev_center_N: np.ndarray
    chebyshev_radius_N: np.ndarray
    chebyshev_certified: np.ndarray
    vertices_N: np.ndarray
    vertex_start: np.ndarray
    facet_normals: np.ndarray
    facet_offsets_N: np.ndarray
    facet_start: np.ndarray
    facet_vertices: np.ndarray
    facet_vertex_start: np.ndarray
    edges: np.ndarray
    edge_start: np.ndarray
    scale_N: np.ndarray
    rebuilt: np.ndarray
    torque_limit_Nm: tuple[float, ...]

    @property
    def N(self) -> int:
        return int(self.status.shape[0])

    def __len__(self) -> int:
        return self.N

    @property
    def n_vertices(self) -> np.ndarray:
        return np.diff(self.vertex_start)

    @property
    def n_facets(self) -> np.ndarray:
        return np.diff(self.facet_start)

    def __getitem__(self, i: int) -> ForceSet:
        i = int(i)
        if not -self.N <= i < self.N:
            raise IndexError(f"sample {i} of {self.N}")
        i %= self.N
        f0, f1 = self.facet_start[i], self.facet_start[i + 1]
        polys = tuple(
            self.facet_vertices[self.facet_vertex_start[f] : self.facet_vertex_start[f + 1]].copy()
            for f in range(f0, f1)
        )
        return ForceSet(
            vertices_N=self.vertices_N[self.vertex_start[i] : self.vertex_start[i + 1]].copy(),
            facet_normals=self.facet_normals[f0:f1].copy(),
            facet_offsets_N=self.facet_offsets_N[f0:f1].copy(),
            facet_polygons=polys,
            volume_N3=float(self.volume_N3[i]),
            chebyshev_center_N=self.chebyshev_center_N[i].copy(),
            chebyshev_radius_N=float(self.chebyshev_radius_N[i]),
            dimension=int(self.dimension[i]),
            torque_limit_Nm=self.torque_limit_Nm,
            status=str(self.status[i]),
        )

    def _selection(self, samples) -> np.ndarray:
        sel = np.arange(self.N) if samples is None else np.asarray(samples, dtype=np.int64).reshape(-1)
        if sel.size and (sel.min() < 0 or sel.max() >= self.N):
            raise IndexError(f"samples must be in 0..{self.N - 1}")
        return np.ascontiguousarray(sel, dtype=np.int64)

    def support(self, directions, samples=None) -> np.ndarray:
        """(N, M) support function max over the set of d.F for directions (M, 3) (normalized
        here); ``samples`` (K,) indices: only those rows, (K, M)."""
        D = unit_directions(directions)
        sel = self._selection(samples)
        out = np.empty((sel.size, D.shape[0]))
        K.support_vertices(self.vertex_start.astype(np.int64), np.ascontiguousarray(self.vertices_N), sel, D, out)
        return out

    def cone_max(self, directions, off_axis: float = 0.17, samples=None) -> np.ndarray:
        """(N, M) largest d.F over the set with each perpendicular component at most
        ``off_axis`` times it: the seed's LP in every direction (perpendiculars as
        :func:`thumbopt.forcesets.directions.cone_axes`); ``samples`` as for :meth:`support`."""
        from thumbopt.forcesets.directions import cone_axes

        if not (math.isfinite(off_axis) and off_axis >= 0):
            raise InputError(f"off_axis must be a finite number >= 0, got {off_axis!r}", key="off_axis")
        D = unit_directions(directions)
        P1, P2 = cone_axes(D)
        sel = self._selection(samples)
        out = np.empty((sel.size, D.shape[0]))
        K.cone_max(
            self.vertex_start.astype(np.int64),
            np.ascontiguousarray(self.vertices_N),
            self.facet_start.astype(np.int64),
            np.ascontiguousarray(self.facet_normals),
            np.ascontiguousarray(self.facet_offsets_N),
            self.edge_start.astype(np.int64),
            np.ascontiguousarray(self.edges, dtype=np.int64),
            self.scale_N,
            sel,
            D,
            P1,
            P2,
            float(off_axis),
            out,
        )
        out[self.status[sel] == "invalid"] = np.nan
        return out


def unit_directions(directions) -> np.ndarray:
    """(M, 3) unit rows from (3,) or (M, 3) finite, nonzero vectors; InputError otherwise."""
    D = np.atleast_2d(np.asarray(directions, dtype=float))
    if D.ndim != 2 or D.shape[1] != 3 or not np.isfinite(D).all():
        raise InputError(
            f"directions must be finite 3-vectors, shape (M, 3), got {np.shape(directions)}", key="directions"
        )
    norm = np.linalg.norm(D, axis=1)
    if (norm < 1e-12).any():
        raise InputError("a direction must not be zero", key="directions")
    return np.ascontiguousarray(D / norm[:, None])


def _as_batch(C) -> np.ndarray:
    C = np.asarray(C, dtype=float)
    if C.ndim == 2:
        C = C[None]
    if C.ndim != 3 or C.shape[1] < 3 or C.shape[1] > 5 or C.shape[2] < 1:
        raise InputError(
            f"C must have shape (N, 3 + n_torques, n_muscles) with 0 to 2 torque rows, got {C.shape}", key="C"
        )
    return np.ascontiguousarray(C)


def limited_rows(C: np.ndarray, torque_limit) -> tuple[np.ndarray, np.ndarray, tuple[float, ...]]:
    """``(C with only the limited torque rows, their limits (k,), all limits per torque row)``."""
    lim = torque_limits(torque_limit, C.shape[1] - 3)
    keep = [0, 1, 2] + [3 + j for j in range(lim.size) if math.isfinite(lim[j])]
    return (
        np.ascontiguousarray(C[:, keep, :]),
        np.ascontiguousarray(lim[np.isfinite(lim)]),
        tuple(float(x) for x in lim),
    )


def support_function(C, directions, torque_limit=TORQUE_LIMIT_NM) -> np.ndarray:
    """(N, M) support of the set in each direction, by LP duality from C alone (no set built):
    the optimum of ``max d.C_F a s.t. 0 <= a <= 1, |C_T a| <= t`` (exact; see
    :func:`thumbopt.forcesets._kernel.support_dual`). C (N, 3 + n_t, n) or (3 + n_t, n)."""
    C = _as_batch(C)
    CL, t, _ = limited_rows(C, torque_limit)
    D = unit_directions(directions)
    out = np.empty((C.shape[0], D.shape[0]))
    K.support_dual(CL, t, D, out)
    out[~np.isfinite(C).all(axis=(1, 2))] = np.nan
    return out


def feasible_sets(C, torque_limit=TORQUE_LIMIT_NM, *, chebyshev: bool = True, chunk_size: int = 1024) -> ForceSets:
    """The exact feasible force set of every sample of C.

    C : (N, 3 + n_t, n) or (3 + n_t, n): rows force_x, force_y, force_z (N per unit activation),
        then the tip torque rows (N m); 0, 1 or 2 torque rows.
    torque_limit : N m, one number for every torque row or one per row; ``inf`` leaves a row
        free (all ``inf``: the zonotope of the force rows).
    chebyshev : compute the Chebyshev centre and radius (one batched LP).
    chunk_size : samples per compiled call (memory only; results do not depend on it).
    """
    C = _as_batch(C)
    CL, t, limits = limited_rows(C, torque_limit)
    N, n = C.shape[0], C.shape[2]
    k = CL.shape[1] - 3
    FMAX = K.candidate_count(n, k)
    VMAX = 2 * FMAX + 8
    parts = []
    for s0 in range(0, N, max(1, int(chunk_size))):
        parts.append(_chunk(CL[s0 : s0 + chunk_size], t, FMAX, VMAX))
    packed = _concatenate(parts)
    # lower-dimensional sets, failed certificates, faces too large for the kernel's buffers: brute force
    rebuilt = np.zeros(N, dtype=bool)
    for i in np.flatnonzero((packed["status"] == K.STATUS_DEGENERATE) | (packed["status"] == K.STATUS_FAILED)):
        if n <= BRUTE_FORCE_MAX_COLUMNS:
            _replace_sample(packed, int(i), lowdim_set(CL[i], t))
            rebuilt[i] = True
    status = np.asarray(STATUS_WORDS, dtype=object)[packed["status"]].astype(str)
    center = np.full((N, 3), np.nan)
    radius = np.full(N, np.nan)
    certified = np.zeros(N, dtype=bool)
    flat = status == "degenerate"
    for i in np.flatnonzero(flat):
        center[i] = packed["vertices"][packed["vstart"][i] : packed["vstart"][i + 1]].mean(axis=0)
    radius[flat] = 0.0
    certified[flat] = True
    full = status == "ok"
    if chebyshev and full.any():
        from thumbopt.forcesets._chebyshev import chebyshev_balls

        norms = np.linalg.norm(packed["vertices"], axis=1)
        reach = np.zeros(N)
        nv = np.diff(packed["vstart"])
        starts = packed["vstart"][:-1][nv > 0]
        reach[nv > 0] = np.maximum.reduceat(norms, starts)
        c, r, ok = chebyshev_balls(packed["normals"], packed["offsets"], packed["fstart"], np.flatnonzero(full), reach)
        center[full], radius[full], certified[full] = c, r, ok
    return ForceSets(
        status=status,
        dimension=packed["dimension"],
        volume_N3=packed["volume"],
        chebyshev_center_N=center,
        chebyshev_radius_N=radius,
        chebyshev_certified=certified,
        vertices_N=packed["vertices"],
        vertex_start=packed["vstart"],
        facet_normals=packed["normals"],
        facet_offsets_N=packed["offsets"],
        facet_start=packed["fstart"],
        facet_vertices=packed["fv"],
        facet_vertex_start=packed["fvstart"],
        edges=packed["edges"],
        edge_start=packed["estart"],
        scale_N=packed["scale"],
        rebuilt=rebuilt,
        torque_limit_Nm=limits,
    )


def _chunk(C: np.ndarray, t: np.ndarray, FMAX: int, VMAX: int) -> dict:
    """Run the kernel on one chunk and pack its ragged outputs."""
    Nc = C.shape[0]
    status = np.empty(Nc, np.int64)
    nfac = np.empty(Nc, np.int64)
    normals = np.empty((Nc, FMAX, 3))
    offsets = np.empty((Nc, FMAX))
    pn = np.empty((Nc, FMAX), np.int64)
    pflat = np.empty((Nc, 8 * FMAX), np.int64)
    nvert = np.empty(Nc, np.int64)
    verts = np.empty((Nc, VMAX, 3))
    volume = np.empty(Nc)
    scale = np.empty(Nc)
    first_call(
        "the feasible-set kernel",
        K.sets_chunk,
        C,
        t,
        status,
        nfac,
        normals,
        offsets,
        pn,
        pflat,
        nvert,
        verts,
        volume,
        scale,
    )
    vo, no, oo, fv, pno, edges, nedge = K.pack_chunk(nfac, normals, offsets, pn, pflat, nvert, verts)
    ok = status == K.STATUS_OK
    return {
        "status": status,
        "dimension": np.where(ok, 3, -1),
        "volume": np.where(ok, volume, np.nan),
        "scale": scale,
        "vertices": vo,
        "nvert": nvert,
        "normals": no,
        "offsets": oo,
        "nfac": nfac,
        "fv": fv,
        "pn": pno,
        "edges": edges,
        "nedge": nedge,
    }


def _starts(counts: np.ndarray) -> np.ndarray:
    return np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)


def _concatenate(parts: Sequence[dict]) -> dict:
    cat = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return {
        "status": cat["status"],
        "dimension": cat["dimension"],
        "volume": cat["volume"],
        "scale": cat["scale"],
        "vertices": cat["vertices"].reshape(-1, 3),
        "vstart": _starts(cat["nvert"]),
        "normals": cat["normals"].reshape(-1, 3),
        "offsets": cat["offsets"],
        "fstart": _starts(cat["nfac"]),
        "fv": cat["fv"].astype(np.int64),
        "fvstart": _starts(cat["pn"]),
        "edges": cat["edges"].reshape(-1, 2).astype(np.int64),
        "estart": _starts(cat["nedge"]),
    }


def _replace_sample(packed: dict, i: int, low: dict) -> None:
    """Put a lower-dimensional set (from :func:`lowdim_set`) in place of sample i's (rare: rebuilt arrays)."""

    def splice(arr, start, new):
        return np.concatenate([arr[: start[i]], new, arr[start[i + 1] :]])

    V, Nrm, Off, polys = low["vertices"], low["normals"], low["offsets"], low["polygons"]
    f0, f1 = packed["fstart"][i], packed["fstart"][i + 1]
    fv_new = np.concatenate([np.asarray(p, dtype=np.int64) for p in polys]) if polys else np.zeros(0, np.int64)
    pn_new = np.array([len(p) for p in polys], dtype=np.int64)
    fv_old_counts = np.diff(packed["fvstart"])
    packed["fv"] = np.concatenate(
        [packed["fv"][: packed["fvstart"][f0]], fv_new, packed["fv"][packed["fvstart"][f1] :]]
    )
    packed["fvstart"] = _starts(np.concatenate([fv_old_counts[:f0], pn_new, fv_old_counts[f1:]]))
    edges = set()
    for p in polys:
        for a, b in zip(p, p[1:] + p[:1], strict=True):
            if a != b:
                edges.add((min(a, b), max(a, b)))
    E = np.array(sorted(edges), dtype=np.int64).reshape(-1, 2)
    for name, start, new in (
        ("vertices", "vstart", V),
        ("normals", "fstart", Nrm),
        ("offsets", "fstart", Off),
        ("edges", "estart", E),
    ):
        packed[name] = splice(packed[name], packed[start], new)
    for start, count in (("vstart", len(V)), ("fstart", len(Nrm)), ("estart", len(E))):
        counts = np.diff(packed[start])
        counts[i] = count
        packed[start] = _starts(counts)
    packed["dimension"][i] = low["dimension"]
    if low["dimension"] == 3:  # three-dimensional after all (a face too large for the kernel): the hull's volume
        from scipy.spatial import ConvexHull

        packed["volume"][i] = float(ConvexHull(V).volume)
        packed["status"][i] = K.STATUS_OK
    else:
        packed["volume"][i] = 0.0
        packed["status"][i] = K.STATUS_DEGENERATE
