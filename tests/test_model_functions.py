import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from thumbopt.model.functions import Constant, Linear, PiecewiseLinear, Polynomial, SimmSpline, function_from_dict

KNOTS = (-0.261799387799, 0.0, 0.0872664626, 0.183675134354, 0.37649246041, 0.78530318258)
VALUES = (-0.0032, 0.0, 0.00004, 0.000032, 0.000008, 0.0)  # Holzbaur FPLpt2 tx(cmc_flexion)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=2, max_size=7), st.integers(0, 10**6))
def test_simm_spline_interpolates_and_extrapolates_linearly(ys, seed):
    rng = np.random.default_rng(seed)
    x = np.cumsum(rng.uniform(0.1, 1.0, len(ys)))
    f = SimmSpline(tuple(x), tuple(ys))
    assert np.allclose(f(x), ys, atol=1e-12)
    # beyond the ends: straight lines with the end slopes
    d0, d1 = f.derivative(np.array([x[0]])), f.derivative(np.array([x[-1]]))
    assert np.allclose(f(x[0] - 0.5), ys[0] - 0.5 * d0, atol=1e-12)
    assert np.allclose(f(x[-1] + 0.5), ys[-1] + 0.5 * d1, atol=1e-12)
    # continuous value and slope across knots
    h = 1e-7
    for xi in x[1:-1]:
        assert abs(f(xi - h) - f(xi + h)) < 1e-5
        assert abs(f.derivative(xi - h) - f.derivative(xi + h)) < 1e-4 * (1 + abs(f.derivative(xi)))


def test_simm_spline_derivative_matches_central_differences():
    f = SimmSpline(KNOTS, VALUES)
    t = np.linspace(-0.5, 1.0, 61)
    h = 1e-6
    assert np.allclose((f(t + h) - f(t - h)) / (2 * h), f.derivative(t), atol=1e-7)


def test_simm_spline_is_the_fmm_cubic_with_third_derivative_end_conditions():
    # independent check: on the first and last segment the cubic's third derivative equals that
    # of the interpolating cubic through the four nearest knots (the FMM end condition)
    f = SimmSpline(KNOTS, VALUES)
    x, y = np.array(KNOTS), np.array(VALUES)
    c4_first = np.polyfit(x[:4], y[:4], 3)[0] * 6
    c4_last = np.polyfit(x[-4:], y[-4:], 3)[0] * 6
    d = f._coef[2]
    assert d[0] * 6 == pytest.approx(c4_first, rel=1e-6)
    assert d[-2] * 6 == pytest.approx(c4_last, rel=1e-6)


def test_two_knot_spline_is_a_line():
    f = SimmSpline((0.0, 2.0), (1.0, 5.0))
    assert np.allclose(f(np.array([-1.0, 0.5, 3.0])), [-1.0, 2.0, 7.0])


@pytest.mark.parametrize(
    "fn",
    [
        Constant(2.5),
        Linear(2.0, -1.0),
        SimmSpline(KNOTS, VALUES),
        PiecewiseLinear((0.0, 1.0, 3.0), (0.0, 2.0, 1.0)),
        Polynomial((1.0, -2.0, 0.5)),
    ],
)
def test_function_round_trip_and_derivative(fn):
    again = function_from_dict(fn.to_dict())
    t = np.linspace(-0.4, 3.4, 17)
    assert np.allclose(again(t), fn(t))
    h = 1e-6
    ok = np.ones_like(t, dtype=bool)
    if isinstance(fn, PiecewiseLinear):
        ok = np.min(np.abs(t[:, None] - np.array(fn.x)[None]), axis=1) > 1e-3
    assert np.allclose(((fn(t + h) - fn(t - h)) / (2 * h))[ok], fn.derivative(t)[ok], atol=1e-6)


def test_simm_spline_agrees_with_opensim():
    osim = pytest.importorskip("opensim", reason="the opensim package (test extra) is not installed")
    f = SimmSpline(KNOTS, VALUES)
    o = osim.SimmSpline()
    for a, b in zip(KNOTS, VALUES, strict=True):
        o.addPoint(a, b)
    t = np.linspace(-0.6, 1.1, 35)
    ref = np.array([o.calcValue(osim.Vector(1, float(v))) for v in t])
    assert np.abs(f(t) - ref).max() < 1e-15
