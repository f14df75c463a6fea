"""Muscle paths: moment arms against central differences of path length; wrapping geometry."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thumbopt.model import load_model, load_osim
from thumbopt.model.thumb import ThumbModel
from thumbopt.model.wrapping import MANDATORY, WRAPPED, wrap_cylinder, wrap_ellipsoid, wrap_sphere

H = 1e-6  # central-difference step (rad); documented in docs/model.md


def fd_moment_arms(model, Q, h=H):
    out = np.zeros((len(Q), model.n_q, len(model.paths)))
    for j in range(model.n_q):
        dq = np.zeros(model.n_q)
        dq[j] = h
        Lp, Lm = model.path_lengths(Q + dq), model.path_lengths(Q - dq)
        for k, m in enumerate(model.paths):
            out[:, j, k] = -(Lp[m] - Lm[m]) / (2 * h)
    return out


def check_against_fd(model, Q, tol_m=1e-6):
    R = model.geometric_moment_arms(Q)
    cols = [model.muscle_names.index(m) for m in model.paths]
    fd = fd_moment_arms(model, Q)
    err = np.abs(R[:, :, cols] - fd)
    # A posture within one step of a wrap switching on/off has no derivative: skip those.
    pose = model.pose(Q)
    smooth = np.ones(len(Q), dtype=bool)
    for p in model.paths.values():
        w0 = p.evaluate(pose, Q).wrapped
        for j in range(model.n_q):
            dq = np.zeros(model.n_q)
            dq[j] = H
            smooth &= (p.evaluate(model.pose(Q + dq), Q + dq).wrapped == w0).all(axis=1)
            smooth &= (p.evaluate(model.pose(Q - dq), Q - dq).wrapped == w0).all(axis=1)
    assert smooth.mean() > 0.9
    assert err[smooth].max() < tol_m, f"max |r - fd| = {err[smooth].max() * 1000:.5f} mm"


def random_q(spec, n, seed):
    rng = np.random.default_rng(seed)
    lo = np.array([c.range_rad[0] for c in spec.coordinates])
    hi = np.array([c.range_rad[1] for c in spec.coordinates])
    return rng.uniform(lo, hi, size=(n, len(lo)))


def test_default_model_moment_arms_equal_minus_dL_dq():
    model = load_model()
    check_against_fd(
        model, np.vstack([model.posture("lateral"), model.posture("opposition"), random_q(model.spec, 60, 0)])
    )


def test_arms_model_moment_arms_equal_minus_dL_dq(reference_dir):
    spec = load_osim(reference_dir / "model" / "Hand_Wrist_Model_for_development.osim")
    model = ThumbModel(spec, muscles=tuple(m.name for m in spec.muscles))
    check_against_fd(model, random_q(spec, 60, 1))


def test_wraps_are_used_at_the_seed_postures():
    model = load_model()
    for posture in ("lateral", "opposition"):
        q = model.posture(posture)[None]
        pose = model.pose(q)
        assert model.paths["EPL"].evaluate(pose, q).wrapped.any()
        assert model.paths["EPB"].evaluate(pose, q).wrapped.any()


# ------------------------------------------------------------------ wrapping geometry
points = st.lists(st.floats(-0.04, 0.04), min_size=6, max_size=6)


@settings(max_examples=60, deadline=None)
@given(points, st.sampled_from(["all", "-x", "+y"]))
def test_cylinder_path_is_a_tangent_helix(xyz, quadrant):
    p1 = np.array([xyz[:3]])
    p2 = np.array([xyz[3:]])
    w = wrap_cylinder(p1, p2, 0.01, 1.0, quadrant)
    if not w.wraps[0]:
        return
    T1, T2 = w.t1[0], w.t2[0]
    assert np.hypot(T1[0], T1[1]) == pytest.approx(0.01) and np.hypot(T2[0], T2[1]) == pytest.approx(0.01)
    for P, T in ((p1[0], T1), (p2[0], T2)):
        d = T - P
        if np.linalg.norm(d) < 1e-9:
            continue  # an end point on the surface is its own tangent point
        radial = np.array([T[0], T[1], 0.0]) / 0.01
        assert abs(np.dot(d / np.linalg.norm(d), radial)) < 1e-9  # tangent to the surface
    # the unrolled path is straight: equal slope on both straight parts
    h1, h2 = np.hypot(*(T1 - p1[0])[:2]), np.hypot(*(p2[0] - T2)[:2])
    if min(h1, h2) > 1e-6:
        assert (T1[2] - p1[0, 2]) / h1 == pytest.approx((p2[0, 2] - T2[2]) / h2, abs=1e-9)


@settings(max_examples=40, deadline=None)
@given(points)
def test_cylinder_length_derivative_is_the_straight_directions(xyz):
    """Envelope theorem: d(total length)/d(end point) = unit vector of the straight part."""
    p1 = np.array([xyz[:3]])
    p2 = np.array([xyz[3:]])
    w = wrap_cylinder(p1, p2, 0.01, 1.0)
    if w.status[0] != MANDATORY:
        return
    u12 = p2[0, :2] - p1[0, :2]
    if abs(p1[0, 0] * u12[1] - p1[0, 1] * u12[0]) / np.linalg.norm(u12) < 1e-4:
        return  # the line meets the axis: both windings are equally short, no derivative
    if np.linalg.norm(p1[0, :2]) - 0.01 < 1e-6:
        return  # p1 on the surface: a step of h can put it inside, where no wrap (and no derivative) exists

    def total(a, b):
        r = wrap_cylinder(a, b, 0.01, 1.0)
        return (np.linalg.norm(r.t1 - a, axis=1) + r.surface_length_m + np.linalg.norm(b - r.t2, axis=1))[0]

    u = (p1[0] - w.t1[0]) / np.linalg.norm(p1[0] - w.t1[0])
    h = 1e-7
    grad = np.array([(total(p1 + h * e, p2) - total(p1 - h * e, p2)) / (2 * h) for e in np.eye(3)])
    assert np.allclose(grad, u, atol=1e-5)


def test_segment_clear_of_the_cylinder_does_not_wrap_unless_forced():
    p1 = np.array([[0.05, 0.03, 0.0]])
    p2 = np.array([[-0.05, 0.03, 0.0]])  # passes at y = 0.03 > r
    assert wrap_cylinder(p1, p2, 0.01, 0.1, "all").status[0] == 0
    # the same segment on the +y side must go around the -y side when the quadrant says so
    w = wrap_cylinder(p1, p2, 0.01, 0.1, "-y")
    assert w.status[0] == WRAPPED and w.t1[0, 1] < 0 and w.t2[0, 1] < 0


def test_cylinder_wrap_beyond_its_length_is_ignored():
    p1 = np.array([[0.05, 0.0, 0.2]])
    p2 = np.array([[-0.05, 0.0, 0.2]])
    assert wrap_cylinder(p1, p2, 0.01, 0.02).status[0] == 0
    assert wrap_cylinder(p1 - [0, 0, 0.2], p2 - [0, 0, 0.2], 0.01, 0.02).status[0] == MANDATORY


@pytest.mark.parametrize("quadrant", ["all", "-x", "+z"])
def test_spheres_and_ellipsoids_wrap_only_segments_that_cut_them(quadrant):
    rng = np.random.default_rng(5)
    p1 = rng.normal(size=(400, 3)) * 0.03
    p2 = rng.normal(size=(400, 3)) * 0.03
    u = p2 - p1
    t = np.clip(-np.einsum("ki,ki->k", p1, u) / np.einsum("ki,ki->k", u, u), 0, 1)
    cuts = np.linalg.norm(p1 + t[:, None] * u, axis=1) < 0.01
    outside = (np.linalg.norm(p1, axis=1) > 0.01) & (np.linalg.norm(p2, axis=1) > 0.01)
    for w in (wrap_sphere(p1, p2, 0.01, quadrant), wrap_ellipsoid(p1, p2, np.array([0.01, 0.01, 0.01]), quadrant)):
        assert np.array_equal(w.wraps[outside], cuts[outside])
        if quadrant != "all":  # the quadrant picks the side: the tangent points lie on the active side
            ax, sg = "xyz".index(quadrant[1]), 1 if quadrant[0] == "+" else -1
            mid = (w.t1 + w.t2)[w.wraps]
            assert (np.sign(mid[:, ax]) == sg).mean() > 0.9


@pytest.mark.parametrize("quadrant", ["all", "-x", "+z"])
def test_ellipsoid_with_equal_axes_is_the_sphere(quadrant):
    rng = np.random.default_rng(2)
    p1 = rng.normal(size=(400, 3)) * 0.03
    p2 = rng.normal(size=(400, 3)) * 0.03
    a = wrap_sphere(p1, p2, 0.01, quadrant)
    b = wrap_ellipsoid(p1, p2, np.array([0.01, 0.01, 0.01]), quadrant)
    assert (a.status == b.status).all()
    m = a.wraps
    La = np.linalg.norm(a.t1 - p1, axis=1) + a.surface_length_m + np.linalg.norm(p2 - a.t2, axis=1)
    Lb = np.linalg.norm(b.t1 - p1, axis=1) + b.surface_length_m + np.linalg.norm(p2 - b.t2, axis=1)
    assert np.abs(La - Lb)[m].max() < 1e-12


def test_ellipsoid_path_touches_the_surface_and_beats_a_detour():
    dims = np.array([0.016, 0.01, 0.01])
    p1 = np.array([[0.03, 0.002, 0.001]])
    p2 = np.array([[-0.03, -0.001, 0.002]])
    w = wrap_ellipsoid(p1, p2, dims)
    assert w.status[0] == MANDATORY
    for T in (w.t1[0], w.t2[0]):
        assert np.sum((T / dims) ** 2) == pytest.approx(1.0, abs=1e-9)
    L = np.linalg.norm(w.t1 - p1) + w.surface_length_m[0] + np.linalg.norm(p2 - w.t2)
    # shorter than going around the circumscribed sphere of radius 16 mm
    big = wrap_sphere(p1, p2, 0.016)
    Lbig = np.linalg.norm(big.t1 - p1) + big.surface_length_m[0] + np.linalg.norm(p2 - big.t2)
    assert L < Lbig
