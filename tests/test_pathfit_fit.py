"""The path fit: its force model equals the model core's, it recovers a known path, the fitted
paths clear the bones, and the connecting points leave the moment arms unchanged."""

from dataclasses import replace

import numpy as np
import pytest

from thumbopt.errors import SpecError
from thumbopt.model import load_spec
from thumbopt.model.spec import INTRINSIC, Muscle, PathPoint
from thumbopt.model.thumb import ThumbModel
from thumbopt.pathfit.fit import POSTURES, FitOptions, SegmentModel, _Problem, fit_muscle, with_fit_bodies
from thumbopt.pathfit.proxies import load_proxies, read_vtp, segment_hits_triangles, segment_segment_distance
from thumbopt.pathfit.regions import PointRegion, anatomical_frame, setup

pytestmark = pytest.mark.numerics  # the shipped model and proxies against bounds at float-noise level


@pytest.fixture(scope="module")
def spec():
    return load_spec(None)


@pytest.fixture(scope="module")
def proxies():
    return load_proxies()


def _two_point_spec(spec, a_body, a, b_body, b, name="TEST"):
    m = Muscle(name, 10.0, points=(PathPoint(a_body, tuple(a)), PathPoint(b_body, tuple(b))))
    return replace(spec, muscles=spec.muscles + (m,))


def test_segment_forces_and_moment_arms_equal_the_model_core(spec, proxies):
    spec = with_fit_bodies(spec, proxies)
    seg = SegmentModel(spec, "trapezium", "proximal_thumb", proxies)
    rng = np.random.default_rng(2)
    A = rng.uniform(-0.02, 0.02, (4, 3)) + [0.0, 0.0, -0.012]
    B = rng.uniform(-0.01, 0.01, (4, 3))
    F = seg.forces_per_N(A, B)  # (4, 2, 3)
    R = seg.moment_arms(A, B)
    Q = np.stack([ThumbModel(spec, muscles=()).posture(p) for p in POSTURES])
    for k in range(4):
        model = ThumbModel(_two_point_spec(spec, "trapezium", A[k], "proximal_thumb", B[k]), muscles=("TEST",))
        assert np.allclose(F[k], model.endpoint_forces(Q, map="3x3")[:, :, 0], rtol=1e-12, atol=1e-14)
        assert np.allclose(R[k], model.geometric_moment_arms(Q)[:, :, 0], rtol=1e-12, atol=1e-15)
        # partial velocities are -dL/dq: central differences of the path length
        h = 1e-6
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = h
            fd = -(model.path_lengths(Q + dq)["TEST"] - model.path_lengths(Q - dq)["TEST"]) / (2 * h)
            assert np.allclose(R[k][:, j], fd, atol=1e-9)
    assert np.array_equal(seg.forces_per_N(A[0], B[0]), F[0])  # single points give (2, 3); same arithmetic, exact


def test_fit_recovers_a_known_path_from_a_perturbed_start(spec, proxies):
    # A known ADPo-like path, well clear of the bones: its forces are the targets.
    prob = _Problem(with_fit_bodies(spec, proxies), "ADPo", setup("ADPo"), proxies, FitOptions())
    x_true = np.array([9.0, 6.0, 22.0, 8.5, -3.0, 4.5])
    assert prob.clearance(x_true).min() > 5e-4
    target = prob.force(x_true)
    start = x_true + np.array([2.0, -2.0, 3.0, -1.5, 1.5, 2.0])
    fit = fit_muscle(spec, "ADPo", proxies=proxies, starts_mm=start[None], target_N=target, fmax_N=prob.fmax)
    assert np.abs(fit.fitted_force_N - target).max() <= 1e-6
    assert fit.starts[0].stop == "force change <= tol"
    assert fit.clears_bone
    # six equations, six unknowns: the path itself is recovered (to the force tolerance's precision)
    assert np.abs(np.array(fit.x_mm) - x_true).max() < 1e-3


def test_the_bone_penalty_is_zero_when_clear_and_the_fitted_default_paths_clear_every_proxy(spec, proxies):
    model = ThumbModel(spec)
    caps = proxies.proxies
    for posture in POSTURES:
        q = model.posture(posture)[None]
        pose = model.pose(q)
        a = np.stack([pose.R[p.body][0] @ np.array(p.axis_start_m) + pose.p[p.body][0] for p in caps])
        b = np.stack([pose.R[p.body][0] @ np.array(p.axis_end_m) + pose.p[p.body][0] for p in caps])
        r = np.array([p.radius_m for p in caps])
        for m in INTRINSIC:
            pts = model.spec.muscle(m).points
            X = np.stack([pose.R[p.body][0] @ np.array(p.location_m) + pose.p[p.body][0] for p in pts])
            clear = segment_segment_distance(X[:-1, None], X[1:, None], a[None], b[None]) - r  # (segments, proxies)
            for s in range(len(pts) - 1):
                for k, cap in enumerate(caps):
                    touching = pts[s].body == cap.body and pts[s + 1].body == cap.body  # a connecting segment
                    assert clear[s, k] >= (-1e-12 if touching else 0.0), (m, posture, s, cap.bone)
    # The fit's penalty keeps a 0.1 mm margin; the solutions sit at most a few micrometres inside it
    # (a penalty below 0.01 N). Without the margin the penalty is exactly zero at them.
    for m in INTRINSIC:
        named = {p.name: p.location_m for p in spec.muscle(m).points}
        x = None
        for margin, bound in ((1e-4, 1e-2), (0.0, 0.0)):
            f = _Problem(with_fit_bodies(spec, proxies), m, setup(m), proxies, FitOptions(clearance_margin_m=margin))
            x = np.concatenate(
                [f.fo.from_body(named[f"{m}-origin-fitted"]), f.fi.from_body(named[f"{m}-insertion-fitted"])]
            )
            assert np.all(f.residuals(x)[6:] <= bound), (m, margin)
        assert f.clearance(x).min() > 0.09e-3


def test_fitted_default_paths_do_not_cross_the_bone_meshes(spec, reference_dir):
    model = ThumbModel(spec)
    meshes = {
        b: read_vtp(reference_dir / "model" / "geometry" / f)
        for b, f in [
            ("trapezium", "trapezium.vtp"),
            ("firstmc", "1mc.vtp"),
            ("proximal_thumb", "thumbprox.vtp"),
            ("distal_thumb", "thumbdist.vtp"),
        ]
    }
    for posture in POSTURES:
        pose = model.pose(model.posture(posture)[None])
        for m in INTRINSIC:
            X = np.stack(
                [pose.R[p.body][0] @ np.array(p.location_m) + pose.p[p.body][0] for p in spec.muscle(m).points]
            )
            for body, mesh in meshes.items():
                V = mesh.vertices @ pose.R[body][0].T + pose.p[body][0]
                assert not segment_hits_triangles(X[:-1], X[1:], V, mesh.triangles).any(), (m, posture, body)


def test_connecting_points_do_not_change_moment_arms(spec):
    rng = np.random.default_rng(3)
    model = ThumbModel(spec)
    lo = np.array([c.range_rad[0] for c in spec.coordinates])
    hi = np.array([c.range_rad[1] for c in spec.coordinates])
    Q = np.vstack([model.posture(p) for p in POSTURES] + [rng.uniform(lo, hi, (20, 4))])
    for m in INTRINSIC:
        mu = spec.muscle(m)
        assert len(mu.points) in (3, 4)
        fitted = tuple(p for p in mu.points if p.name.endswith("-fitted"))
        assert len(fitted) == 2
        bare = replace(spec, muscles=tuple(replace(x, points=fitted) if x.name == m else x for x in spec.muscles))
        R_full = model.geometric_moment_arms(Q)[:, :, model.muscle_names.index(m)]
        R_bare = ThumbModel(bare).geometric_moment_arms(Q)[:, :, model.muscle_names.index(m)]
        assert np.allclose(R_full, R_bare, rtol=0, atol=1e-15)
        L_full = model.path_lengths(Q)[m]
        L_bare = ThumbModel(bare).path_lengths(Q)[m]
        assert np.ptp(L_full - L_bare) < 1e-15  # the connecting segments have constant length


def test_anatomical_frames(spec, proxies):
    spec = with_fit_bodies(spec, proxies)
    for body in ("trapezium", "capitate", "thirdmc", "firstmc", "proximal_thumb"):
        f = anatomical_frame(spec, body)
        R = np.array(f.rotation)
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0)
    # carpal axes: the finger flexors lie palmar (-z) in the carpal tunnel and the index finger's deep
    # flexor radial (+x) of the little finger's; EPL crosses the capitate dorsally, FPL palmarly
    lm = {m.name: np.array(m.location_m) for m in proxies.landmarks}
    cap = anatomical_frame(spec, "capitate")

    def pal(x):
        return cap.from_body(x)[0]

    assert all(pal(lm[f"{m} tendon at the capitate"]) > 0 for m in ("FDPL", "FDPR", "FDPM", "FDPI"))
    assert cap.from_body(lm["FDPI tendon at the capitate"])[1] > cap.from_body(lm["FDPL tendon at the capitate"])[1]
    on_cap = {m: next(p for p in spec.muscle(m).points if p.body == "capitate").location_m for m in ("EPL", "FPL")}
    assert pal(on_cap["EPL"]) < 0 < pal(on_cap["FPL"])
    # thumb bones: FPL runs on the palmar side, EPL and EPB on the dorsal side
    for body in ("firstmc", "proximal_thumb"):
        f = anatomical_frame(spec, body)
        for m, sign in (("FPL", 1), ("EPL", -1), ("EPB", -1)):
            for p in spec.muscle(m).points:
                if p.body == body:
                    assert sign * f.from_body(p.location_m)[0] > 0, (m, body)


def test_setup_errors_are_spec_errors(spec, proxies):
    with pytest.raises(SpecError, match="accepted: APB, FPB, OPP, ADPo, ADPt"):
        setup("FPL")
    s = setup("FPB")
    bad = replace(s, insertion=PointRegion("proximal_thumb", (1.0, 1.0, 1.0), (1.0, 2.0, 2.0), "empty"))
    with pytest.raises(SpecError, match="empty box"):
        fit_muscle(spec, "FPB", proxies=proxies, msetup=bad)
