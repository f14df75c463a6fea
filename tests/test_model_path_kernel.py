"""The compiled muscle-path kernel gives the lengths, moment arms and wrap flags of the numpy
implementation it replaced (tests/support/paths_reference.py and wrapping_reference.py, kept for
these tests only) to 1e-12 relative: every muscle of the default model, the Holzbaur model and
the ARMS hand-wrist model (every wrap kind and quadrant it has), at postures over the whole range
of every coordinate; and each wrap function on random segments."""

from __future__ import annotations

import numpy as np
import pytest

from support import wrapping_reference as ref_wrap
from support.paths_reference import MusclePath as ReferencePath
from thumbopt.model import load_model, load_osim, wrapping
from thumbopt.model.thumb import ThumbModel

REL = 1e-12


def random_q(spec, n, seed, margin=0.2):
    rng = np.random.default_rng(seed)
    lo = np.array([c.range_rad[0] for c in spec.coordinates]) - margin
    hi = np.array([c.range_rad[1] for c in spec.coordinates]) + margin
    return rng.uniform(lo, hi, size=(n, len(lo)))


def same_paths(model: ThumbModel, Q: np.ndarray) -> None:
    pose = model.pose(Q)
    by = {m.name: m for m in model.spec.muscles}
    for name, path in model.paths.items():
        want = ReferencePath(by[name], model.chain, model.spec).evaluate(pose, Q)
        got = path.evaluate(pose, Q)
        np.testing.assert_array_equal(got.wrapped, want.wrapped, err_msg=name)
        assert got.passes == want.passes, name
        np.testing.assert_allclose(got.length_m, want.length_m, rtol=REL, atol=0, err_msg=name)
        scale = np.abs(want.moment_arm_m).max()  # relative to the muscle's largest moment arm
        np.testing.assert_allclose(got.moment_arm_m, want.moment_arm_m, rtol=0, atol=REL * scale, err_msg=name)


@pytest.mark.numerics
def test_default_model_paths_equal_the_numpy_implementation():
    model = load_model()
    Q = np.vstack([model.posture("lateral"), model.posture("opposition"), random_q(model.spec, 3000, 1)])
    same_paths(model, Q)


@pytest.mark.numerics
def test_holzbaur_and_arms_model_paths_equal_the_numpy_implementation(reference_dir):
    for name in ("Stanford_VA_upper_limb_model_0.osim", "Hand_Wrist_Model_for_development.osim"):
        spec = load_osim(reference_dir / "model" / name)
        model = ThumbModel(spec, muscles=tuple(m.name for m in spec.muscles))
        same_paths(model, random_q(spec, 1500, 2))


def _segments(rng, n, scale):
    return rng.normal(size=(n, 3)) * scale, rng.normal(size=(n, 3)) * scale


def same_wrap(got, want) -> None:
    np.testing.assert_array_equal(got.status, want.status)
    np.testing.assert_array_equal(np.isnan(got.t1), np.isnan(want.t1))
    fin = ~np.isnan(want.t1)
    np.testing.assert_allclose(got.t1[fin], want.t1[fin], rtol=0, atol=1e-13)
    np.testing.assert_allclose(got.t2[fin], want.t2[fin], rtol=0, atol=1e-13)
    np.testing.assert_allclose(got.surface_length_m, want.surface_length_m, rtol=REL, atol=1e-15)


@pytest.mark.parametrize("quadrant", ["all", "+x", "-x", "+y", "-y", "+z", "-z"])
def test_wrap_functions_equal_the_numpy_implementation(quadrant):
    rng = np.random.default_rng(hash(quadrant) % 2**32)
    p1, p2 = _segments(rng, 4000, 0.02)
    same_wrap(
        wrapping.wrap_cylinder(p1, p2, 0.01, 0.03, quadrant), ref_wrap.wrap_cylinder(p1, p2, 0.01, 0.03, quadrant)
    )
    same_wrap(wrapping.wrap_sphere(p1, p2, 0.01, quadrant), ref_wrap.wrap_sphere(p1, p2, 0.01, quadrant))
    dims = np.array([0.016, 0.01, 0.008])
    q1, q2 = p1[:800], p2[:800]
    got, want = wrapping.wrap_ellipsoid(q1, q2, dims, quadrant), ref_wrap.wrap_ellipsoid(q1, q2, dims, quadrant)
    if quadrant != "all":
        same_wrap(got, want)
        return
    # Without a quadrant the plane is found by a golden-section search (30 steps: the plane angle
    # to about 1e-7 rad); the search branches on comparisons of nearly equal lengths, so two
    # evaluations that round differently end on planes up to that far apart. The path length
    # they minimize agrees to second order (1e-12 relative); the tangent points to first order.
    np.testing.assert_array_equal(got.status, want.status)
    w = want.wraps

    def total(r):
        return np.linalg.norm(r.t1[w] - q1[w], axis=1) + r.surface_length_m[w] + np.linalg.norm(q2[w] - r.t2[w], axis=1)

    assert w.any()
    np.testing.assert_allclose(total(got), total(want), rtol=REL, atol=0)
    np.testing.assert_allclose(got.t1[w], want.t1[w], rtol=0, atol=1e-6 * dims.max())
