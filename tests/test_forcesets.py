"""Feasible force sets: the support function against HiGHS, the H- and V-representations against
each other, volumes against scipy's ConvexHull and the zonotope formula, the cone maximum
against the seed LP, Chebyshev balls, and the degenerate cases (zero and parallel columns, a
slab that meets the box only at the origin, flat sets, torque limits 0 and inf, NaN)."""

from __future__ import annotations

from itertools import combinations

import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from thumbopt.errors import InputError
from thumbopt.forcesets import SEED_DIRECTIONS, SEED_VECTORS, cone_axes, feasible_sets, support_function
from thumbopt.forcesets._lowdim import projected_vertices
from thumbopt.model import load_model
from thumbopt.model.orthogonal import OrthogonalThumbModel

#: HiGHS's default primal and dual feasibility tolerance is 1e-7 (absolute, on scaled data): its
#: optimal objective is trusted to that times the size of the data.
HIGHS_TOL = 1e-7
#: Our own geometric tolerance (thumbopt.forcesets._kernel.REL_TOL) times a margin for sums of
#: up to a few hundred terms.
GEOM_TOL = 1e-8


def lp_support(C: np.ndarray, d: np.ndarray, t: np.ndarray) -> float:
    """max d.C_F a s.t. 0 <= a <= 1, -t <= C_T a <= t, solved by HiGHS (scipy.optimize.linprog)."""
    k = C.shape[0] - 3
    A = np.vstack([C[3:], -C[3:]]) if k else None
    b = np.concatenate([t, t]) if k else None
    res = linprog(-(d @ C[:3]), A_ub=A, b_ub=b, bounds=[(0.0, 1.0)] * C.shape[1], method="highs")
    assert res.status == 0, res.message
    return -res.fun


def random_C(rng, k: int, n: int = 9) -> np.ndarray:
    """Thumb-like scales: forces ~ 20 N, torques ~ 0.1 N m per unit activation."""
    return rng.normal(size=(3 + k, n)) * np.r_[np.full(3, 20.0), np.full(k, 0.1)][:, None]


def unit(rng, m: int) -> np.ndarray:
    D = rng.normal(size=(m, 3))
    return D / np.linalg.norm(D, axis=1)[:, None]


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def model_C(model):
    """C (2, 4, 9) at the lateral and opposition postures."""
    return model.c_matrix(np.stack([model.posture("lateral"), model.posture("opposition")]))


@pytest.fixture(scope="module")
def orthogonal_C():
    """C (2, 5, 9) of the 5-DOF orthogonal thumb (Smutz 1998 moment arms) at both postures."""
    from thumbopt.model import literature

    orth = OrthogonalThumbModel()
    out = []
    for p in ("lateral", "opposition"):
        R, _ = orth.literature_moment_arms(p)
        F = literature.max_forces("cadaveric", orth.muscles)
        out.append(orth.c_matrix(orth.posture(p)[None], moment_arms=R[None], max_force_N=F)[0])
    return np.stack(out)


def check_representations(fs, C, t) -> None:
    """Every vertex satisfies every facet; each facet's corners lie on it; volume = oracle hull."""
    for i in range(fs.N):
        s = fs[i]
        assert s.status == "ok" and s.dimension == 3
        scale = fs.scale_N[i]
        V, Nrm, h = s.vertices_N, s.facet_normals, s.facet_offsets_N
        assert np.allclose(np.linalg.norm(Nrm, axis=1), 1.0)
        assert (V @ Nrm.T - h).max() <= GEOM_TOL * scale
        on = np.abs(V @ Nrm.T - h) <= GEOM_TOL * scale  # (V, F)
        for f, poly in enumerate(s.facet_polygons):
            assert len(poly) >= 3 and on[poly, f].all()
        assert (on.sum(axis=1) >= 3).all()  # a vertex of a 3-D polytope lies on 3 facets at least
        # the oracle: every vertex of the activation polytope, projected (a superset of the vertices)
        P = projected_vertices(C[i], t)
        assert s.volume_N3 == pytest.approx(ConvexHull(P).volume, rel=GEOM_TOL)
        assert s.volume_N3 == pytest.approx(ConvexHull(V).volume, rel=GEOM_TOL)
        # the same polytope: the oracle's points satisfy our facets, and our vertices are oracle points
        assert (P @ Nrm.T - h).max() <= GEOM_TOL * scale
        dist = np.linalg.norm(V[:, None, :] - P[None, :, :], axis=2)
        assert dist.min(axis=1).max() <= GEOM_TOL * scale


# ----------------------------------------------------------------------------- support = LP
def test_support_is_the_lp_optimum_on_the_model(model_C):
    rng = np.random.default_rng(0)
    D = np.vstack([SEED_VECTORS, unit(rng, 40)])
    fs = feasible_sets(model_C, 0.05)
    from_set, dual = fs.support(D), support_function(model_C, D, 0.05)
    for i in range(2):
        lp = np.array([lp_support(model_C[i], d, np.array([0.05])) for d in D])
        scale = np.abs(model_C[i, :3]).sum()
        assert np.abs(from_set[i] - lp).max() <= HIGHS_TOL * scale
        assert np.abs(dual[i] - from_set[i]).max() <= GEOM_TOL * scale


@pytest.mark.parametrize("k", [0, 1, 2])
def test_support_is_the_lp_optimum_on_random_C(k):
    rng = np.random.default_rng(10 + k)
    C = np.stack([random_C(rng, k) for _ in range(12)])
    t = rng.uniform(0.02, 0.3, size=k)
    D = unit(rng, 15)
    fs = feasible_sets(C, t if k else np.inf)
    assert (fs.status == "ok").all()
    got, dual = fs.support(D), support_function(C, D, t if k else np.inf)
    for i in range(C.shape[0]):
        lp = np.array([lp_support(C[i], d, t) for d in D])
        scale = np.abs(C[i, :3]).sum()
        assert np.abs(got[i] - lp).max() <= HIGHS_TOL * scale
        assert np.abs(dual[i] - lp).max() <= HIGHS_TOL * scale


def test_support_of_the_orthogonal_thumb_limits_both_torques(orthogonal_C):
    rng = np.random.default_rng(3)
    D = unit(rng, 20)
    fs = feasible_sets(orthogonal_C, 0.05)
    got = fs.support(D)
    only_second = feasible_sets(orthogonal_C, [np.inf, 0.05]).support(D)
    for i in range(2):
        lp = np.array([lp_support(orthogonal_C[i], d, np.array([0.05, 0.05])) for d in D])
        lp_second = np.array([lp_support(orthogonal_C[i][[0, 1, 2, 4]], d, np.array([0.05])) for d in D])
        scale = np.abs(orthogonal_C[i, :3]).sum()
        assert np.abs(got[i] - lp).max() <= HIGHS_TOL * scale
        assert np.abs(only_second[i] - lp_second).max() <= HIGHS_TOL * scale
    assert (only_second >= got - 1e-9).all()  # freeing a torque row can only enlarge the set


# ----------------------------------------------------------------------- H-rep, V-rep, volume
def test_representations_and_volume_on_the_model(model_C):
    check_representations(feasible_sets(model_C, 0.05), model_C, np.array([0.05]))


@pytest.mark.parametrize("k", [1, 2])
def test_representations_and_volume_on_random_C(k):
    rng = np.random.default_rng(20 + k)
    C = np.stack([random_C(rng, k) for _ in range(6)])
    t = rng.uniform(0.02, 0.3, size=k)
    check_representations(feasible_sets(C, t), C, t)


def test_representations_of_the_orthogonal_thumb(orthogonal_C):
    check_representations(feasible_sets(orthogonal_C, 0.05), orthogonal_C, np.array([0.05, 0.05]))


def test_torque_limit_inf_is_the_force_zonotope(model_C):
    """Facets, vertices and volume of a zonotope of n generic generators in R^3."""
    fs = feasible_sets(model_C, np.inf)
    F = model_C[0, :3]
    n = F.shape[1]
    s = fs[0]
    assert len(s.facet_normals) == 2 * n * (n - 1) // 2
    assert len(s.vertices_N) == 2 * (1 + (n - 1) + (n - 1) * (n - 2) // 2)
    volume = sum(abs(np.linalg.det(F[:, list(c)])) for c in combinations(range(n), 3))
    assert s.volume_N3 == pytest.approx(volume, rel=GEOM_TOL)
    assert fs.torque_limit_Nm == (np.inf,)
    limited = feasible_sets(model_C, 0.05)
    assert (limited.volume_N3 < fs.volume_N3).all()


def test_torque_limit_zero(model_C):
    fs = feasible_sets(model_C, 0.0)
    check_representations(fs, model_C, np.array([0.0]))
    D = unit(np.random.default_rng(5), 10)
    lp = np.array([lp_support(model_C[0], d, np.array([0.0])) for d in D])
    assert np.abs(fs.support(D)[0] - lp).max() <= HIGHS_TOL * np.abs(model_C[0, :3]).sum()
    assert (fs.volume_N3 <= feasible_sets(model_C, 0.05).volume_N3).all()


def test_a_zero_column_changes_nothing(model_C):
    C = model_C[:1]
    zero = np.concatenate([C, np.zeros((1, 4, 1))], axis=2)
    a, b = feasible_sets(C, 0.05)[0], feasible_sets(zero, 0.05)[0]
    assert b.status == "ok" and b.volume_N3 == pytest.approx(a.volume_N3, rel=1e-12)
    assert len(a.vertices_N) == len(b.vertices_N)


def test_parallel_columns_act_as_one(model_C):
    """Two equal columns g, g span the same set as one column 2g."""
    C = model_C[0]
    twice = np.concatenate([C, C[:, :1]], axis=1)
    doubled = C.copy()
    doubled[:, 0] *= 2.0
    a, b = feasible_sets(twice, 0.05)[0], feasible_sets(doubled, 0.05)[0]
    assert a.status == b.status == "ok"
    assert a.volume_N3 == pytest.approx(b.volume_N3, rel=GEOM_TOL)
    assert len(a.vertices_N) == len(b.vertices_N)
    D = unit(np.random.default_rng(6), 10)
    lp = np.array([lp_support(twice, d, np.array([0.05])) for d in D])
    assert np.abs(feasible_sets(twice, 0.05).support(D)[0] - lp).max() <= HIGHS_TOL * np.abs(twice[:3]).sum()


def test_a_slab_that_meets_the_box_only_at_the_origin():
    """Every activation adds torque of one sign and t = 0: only a = 0 is feasible. (The slab can
    never miss the box: a = 0 always lies in it, so the set always holds the zero force.)"""
    rng = np.random.default_rng(7)
    C = random_C(rng, 1)
    C[3] = np.abs(C[3]) + 0.01
    s = feasible_sets(C, 0.0)[0]
    assert s.status == "degenerate" and s.dimension == 0 and s.volume_N3 == 0.0
    assert np.allclose(s.vertices_N, 0.0) and s.chebyshev_radius_N == 0.0
    assert feasible_sets(C, 1e-3)[0].status == "ok"  # any positive limit opens it


def test_a_flat_set():
    """Force columns in one plane: a polygon, its facets are both sides and its edges."""
    rng = np.random.default_rng(8)
    C = random_C(rng, 1)
    C[2] = 0.0
    fs = feasible_sets(C, 0.05)
    s = fs[0]
    assert s.status == "degenerate" and s.dimension == 2 and s.volume_N3 == 0.0
    P = projected_vertices(C, np.array([0.05]))
    hull = ConvexHull(P[:, :2])
    assert len(s.vertices_N) == len(hull.vertices)
    assert (s.vertices_N @ s.facet_normals.T - s.facet_offsets_N).max() <= GEOM_TOL * fs.scale_N[0]
    assert (P @ s.facet_normals.T - s.facet_offsets_N).max() <= GEOM_TOL * fs.scale_N[0]
    D = unit(rng, 8)
    lp = np.array([lp_support(C, d, np.array([0.05])) for d in D])
    assert np.abs(fs.support(D)[0] - lp).max() <= HIGHS_TOL * np.abs(C[:3]).sum()


def test_all_zero_C_is_the_origin():
    s = feasible_sets(np.zeros((4, 9)), 0.05)[0]
    assert s.status == "degenerate" and s.dimension == 0 and np.allclose(s.vertices_N, 0.0)


def test_non_finite_C_is_invalid_not_an_error(model_C):
    C = model_C.copy()
    C[1, 0, 0] = np.nan
    fs = feasible_sets(C, 0.05)
    assert list(fs.status) == ["ok", "invalid"]
    assert np.isnan(fs.volume_N3[1]) and np.isnan(fs.chebyshev_radius_N[1]) and fs.n_vertices[1] == 0
    assert np.isnan(fs.cone_max(SEED_VECTORS)[1]).all() and np.isfinite(fs.cone_max(SEED_VECTORS)[0]).all()


@pytest.mark.parametrize("bad", [-0.01, np.nan, [0.05, 0.05]])
def test_bad_torque_limits_are_input_errors(model_C, bad):
    with pytest.raises(InputError, match="torque"):
        feasible_sets(model_C, bad)


def test_chunks_do_not_change_the_answer(model_C):
    rng = np.random.default_rng(9)
    C = np.concatenate([model_C, np.stack([random_C(rng, 1) for _ in range(5)])])
    a, b = feasible_sets(C, 0.05, chunk_size=1), feasible_sets(C, 0.05, chunk_size=100)
    assert np.array_equal(a.vertex_start, b.vertex_start) and np.array_equal(a.facet_start, b.facet_start)
    assert np.allclose(a.vertices_N, b.vertices_N, rtol=0, atol=1e-9) and np.allclose(a.volume_N3, b.volume_N3)


# ------------------------------------------------------------------------------- Chebyshev
def test_chebyshev_ball_is_inside_and_largest(model_C):
    fs = feasible_sets(model_C, 0.05)
    assert fs.chebyshev_certified.all()
    for i in range(fs.N):
        s = fs[i]
        c, r = s.chebyshev_center_N, s.chebyshev_radius_N
        assert r > 0 and (s.facet_normals @ c + r - s.facet_offsets_N).max() <= GEOM_TOL * fs.scale_N[i]
        A = np.hstack([s.facet_normals, np.ones((len(s.facet_normals), 1))])
        ref = linprog(
            [0, 0, 0, -1], A_ub=A, b_ub=s.facet_offsets_N, bounds=[(None, None)] * 3 + [(0, None)], method="highs"
        )
        assert r == pytest.approx(-ref.fun, rel=HIGHS_TOL)


# ------------------------------------------------------------------------------ cone maximum
def test_cone_max_is_the_seed_lp_in_every_direction(model, model_C):
    """The largest force within the 17 % cone, from the set, equals the seed LP (HiGHS) for the
    five named directions and random ones, per sample."""
    from thumbopt.problems import MaxForce, TaskData, solve

    rng = np.random.default_rng(11)
    D = np.vstack([SEED_VECTORS, unit(rng, 25)])
    fs = feasible_sets(model_C, 0.05)
    got = fs.cone_max(D, off_axis=0.17)
    N, M = model_C.shape[0], D.shape[0]
    C = np.repeat(model_C, M, axis=0)
    data = TaskData.build(
        C,
        output_names=model.output_names,
        muscle_names=model.muscle_names,
        max_force_N=model.max_force_N,
        pcsa_cm2=model.pcsa_cm2,
        direction=np.tile(D, (N, 1)),
    )
    sol = solve(MaxForce(off_axis=0.17, torque_limit=0.05), data, solver="highspy")
    assert sol.is_optimal(1e-6).all()
    lp = sol.objective.reshape(N, M)
    assert np.abs(got - lp).max() <= HIGHS_TOL * np.abs(model_C[:, :3]).sum(axis=(1, 2)).max()
    assert (got <= fs.support(D) + 1e-9).all()
    named = {d: i for i, d in enumerate(SEED_DIRECTIONS)}
    data5 = TaskData.build(
        model_C[:1],
        output_names=model.output_names,
        muscle_names=model.muscle_names,
        max_force_N=model.max_force_N,
        pcsa_cm2=model.pcsa_cm2,
        direction="distal",
    )
    assert solve(MaxForce(), data5, solver="highspy").objective[0] == pytest.approx(got[0, named["distal"]], rel=1e-7)


def test_cone_axes_are_the_problem_layers(model):
    from thumbopt.problems import direction_vectors

    rng = np.random.default_rng(12)
    D = np.vstack([SEED_VECTORS, unit(rng, 30), [[1, 1, 0]] / np.sqrt(2)])
    P1, P2 = cone_axes(D)
    for d, p1, p2 in zip(D, P1, P2, strict=True):
        r = direction_vectors(d)
        assert np.allclose(p1, r[1]) and np.allclose(p2, r[2])


def test_zero_off_axis_is_the_ray():
    rng = np.random.default_rng(13)
    C = random_C(rng, 1)
    fs = feasible_sets(C, 0.1)
    d = unit(rng, 6)
    got = fs.cone_max(d, off_axis=0.0)[0]
    # the ray's exit point: the largest s with s d in the set
    for x, di in zip(got, d, strict=True):
        assert (fs[0].facet_normals @ (x * di) - fs[0].facet_offsets_N).max() <= GEOM_TOL * fs.scale_N[0]
        assert (fs[0].facet_normals @ ((x + 1e-6 * fs.scale_N[0]) * di) - fs[0].facet_offsets_N).max() > 0


def test_one_set_as_json(model_C):
    d = feasible_sets(model_C[0], 0.05)[0].to_dict()
    assert {"vertices_N", "facets", "volume_N3", "chebyshev_center_N", "chebyshev_radius_N", "torque_limit_Nm"} <= set(
        d
    )
    assert set(d["facets"]) >= {"normals", "offsets"} and d["torque_limit_Nm"] == 0.05
    assert feasible_sets(model_C[0], np.inf)[0].to_dict()["torque_limit_Nm"] is None


# ------------------------------------------------------------------ certificate and fallback
def test_watertight_certificate():
    """The facets of a cube close up; without one facet, or with one edge reversed, they do not."""
    from thumbopt.forcesets._kernel import _watertight

    faces = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]]

    def check(fs):
        flat = np.array([v for f in fs for v in f], dtype=np.int64)
        pn = np.array([len(f) for f in fs], dtype=np.int64)
        return _watertight(flat, pn, len(fs), 8, np.empty(flat.size, np.int64))

    assert check(faces)
    assert not check(faces[:-1])
    assert not check(faces[:-1] + [faces[-1][::-1]])


def test_a_set_that_fails_its_certificate_is_rebuilt_by_brute_force(model_C, monkeypatch):
    from thumbopt.forcesets import _kernel as K
    from thumbopt.forcesets import sets as sets_mod

    rng = np.random.default_rng(14)
    D = unit(rng, 12)
    ref = feasible_sets(model_C, 0.05)
    real = sets_mod._chunk

    def failing(C, t, FMAX, VMAX):
        out = real(C, t, FMAX, VMAX)
        out["status"][0] = K.STATUS_FAILED
        return out

    monkeypatch.setattr(sets_mod, "_chunk", failing)
    got = feasible_sets(model_C, 0.05)
    assert list(got.status) == ["ok", "ok"] and list(got.rebuilt) == [True, False] and not ref.rebuilt.any()
    assert got.volume_N3 == pytest.approx(ref.volume_N3, rel=GEOM_TOL)
    assert np.abs(got.support(D) - ref.support(D)).max() <= GEOM_TOL * ref.scale_N.max()
    assert np.abs(got.cone_max(D) - ref.cone_max(D)).max() <= GEOM_TOL * ref.scale_N.max()
    assert got.chebyshev_radius_N == pytest.approx(ref.chebyshev_radius_N, rel=1e-7)
