"""The duality gap at a zero optimum whose vertex has large row multipliers.

A Wohlman-study LP (simulation 2, opposition posture, lateral direction, sample 3528 of the
shipped seed): the thumb cannot push laterally at all in that posture, so the maximum is 0, reached
at x = 0, where the direction-cone rows are nearly dependent and the optimal row multipliers are
of order 1e5 for forces of order 1e2 N. The reduced costs c - G'y are then exact only to about
1e-10, so the gap (relative to 1e-4 of the objective's reach, about 2e-2 N) was about 1e-8 for
every solver's answer, above the engine's 1e-9: the engine and its HiGHS fallback both reported
``inaccurate`` for a correct answer. The certificate now leaves the rounding error bound of
computing f and D out of the gap (thumbopt.solvers.certificate).
"""

from __future__ import annotations

import numpy as np
import pytest

from thumbopt.solvers.base import StandardLP, lp_certificate
from thumbopt.solvers.batched_simplex import solve_standard_lp

# the LP's data as the study lowers it (max c.x s.t. G x <= h, 0 <= x <= 1): 4 direction-cone rows
# (h = 0) and the tip torque's two bounds (h = 0.05 N m)
C = [
    28.664440337251346,
    -0.42140882875742064,
    -22.306324898939973,
    22.58920677218499,
    5.0900167758932815,
    15.975720603356805,
    115.86405748114595,
    3.201780276721293,
    8.100998847800186,
]
G = [
    [
        -0.8678387499332736,
        -0.017883080931781176,
        -8.291817595836442,
        18.73060754879271,
        -1.8797971406350302,
        2.0525571439926376,
        -13.060361045521745,
        0.305313757676718,
        0.5171328316186963,
    ],
    [
        -8.878070964732185,
        0.1611620827093042,
        15.875968061476033,
        -26.41093785133561,
        0.1491914368313143,
        -7.484302149133952,
        -26.33341849806788,
        -1.3939190517619575,
        -3.27147243987076,
    ],
    [
        21.72263753506889,
        0.08959364889012598,
        -17.24006876449895,
        31.75370867618694,
        -0.06576928966908901,
        8.268568407396295,
        28.597045938804587,
        1.7334414860664868,
        11.402535848914138,
    ],
    [
        -31.46854724973435,
        0.05368535288739705,
        24.82421923013854,
        -39.43403897872984,
        -1.6648364141346268,
        -13.70031341253761,
        -67.99082548239421,
        -2.8220467801517266,
        -14.156875457166201,
    ],
    [
        -1.1767453045830112,
        0.026302677621966256,
        0.8019824641847567,
        -1.5308701635479947,
        -0.45634774458192445,
        -1.4010148635793715,
        -6.4323262711195035,
        -0.24962625006128608,
        -0.5565660700706142,
    ],
    [
        1.1767453045830112,
        -0.026302677621966256,
        -0.8019824641847567,
        1.5308701635479947,
        0.45634774458192445,
        1.4010148635793715,
        6.4323262711195035,
        0.24962625006128608,
        0.5565660700706142,
    ],
]
H = [-0.0, 0.0, -0.0, 0.0, 0.05, 0.05]


def _lp() -> StandardLP:
    return StandardLP(c=np.array([C]), G=np.array([G]), h=np.array([H]), lb=np.zeros((1, 9)), ub=np.ones((1, 9)))


def test_the_zero_optimum_is_certified_by_the_engine_without_fallback():
    lp = _lp()
    r = solve_standard_lp(lp, fallback=False)
    assert r.status[0] == "optimal"
    reach = float(np.abs(lp.c).sum())  # what the objective can reach over the box (N)
    assert abs(r.objective[0]) <= 1e-12 * reach
    pr, du, gp = lp_certificate(lp, r.x, r.y)
    assert pr[0] <= 1e-9 and du[0] <= 1e-9 and gp[0] <= 1e-9
    assert np.abs(r.y).max() > 1e4  # the case this is about: large multipliers at the vertex


def test_highs_answer_is_certified_too():
    from thumbopt.solvers._highs_single import HighsSingle

    lp = _lp()
    a = HighsSingle(feasibility_tol=1e-10).solve(lp.c[0], lp.G[0], lp.h[0], lp.lb[0], lp.ub[0])
    assert a.status == "optimal" and a.x is not None and a.y is not None
    pr, du, gp = lp_certificate(lp, a.x[None, :], a.y[None, :])
    assert max(pr[0], du[0], gp[0]) <= 1e-9


@pytest.mark.parametrize("factor", [1.0 + 1e-6, 1.0 - 1e-6, 1.001])
def test_a_perturbed_dual_is_not_certified(factor):
    # the rounding allowance is about 4e-15 of the terms' magnitude (1e7 here): a dual off by 1e-6
    # of itself leaves bound multipliers of order 1, which the gap sees
    lp = _lp()
    r = solve_standard_lp(lp, fallback=False)
    pr, du, gp = lp_certificate(lp, r.x, r.y * factor)
    assert gp[0] > 1e-9
