"""The compiled per-sample kernels of the model core (thumbopt/model/_sample_kernel.py and the
all-paths call of the muscle-path kernel) give the numbers of the numpy code they replaced, kept
in tests/support/model_reference.py: poses, tip Jacobians (both kinematics, every option of the
orthogonal thumb), moment arms of all paths in one call, and on every sample of the Wohlman
study the C matrices, singular flags and both condition numbers.

Tolerance: RTOL 1e-12 of each number plus ATOL 1e-14 of the array's scale (per sample for C).
Where J_s is ill-conditioned the two LU solves (numpy's LAPACK and the kernel's) and the two
singular-value methods (LAPACK's SVD and one-sided Jacobi) each carry a rounding error of about
float epsilon times the condition number, so there they are compared with that bound, and both
with a solve in extended precision (long double) to show which is the closer: on the study's
80,000 samples the binding tolerance holds for C on every sample whose 1-norm condition is below
1e6 (all but 7), and for the unit-free condition number where it is below 1e3."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from support import model_reference as ref
from support.numeric import assert_same_numbers
from support.paths_reference import MusclePath as ReferencePath
from thumbopt.model import load_model, load_osim
from thumbopt.model.conditioning import jacobian_condition
from thumbopt.model.orthogonal import ABDUCTION_SIDES, JOINT_ORDERS, TORQUE_PAIRS, OrthogonalThumbModel
from thumbopt.model.thumb import ThumbModel, wrench_matrix
from thumbopt.study.execute import cached_model
from thumbopt.study.sampling import sample_task
from thumbopt.study.spec import load_study

EPS = np.finfo(float).eps
RTOL, ATOL = 1e-12, 1e-14


def close(got: np.ndarray, want: np.ndarray, scale: np.ndarray | float) -> np.ndarray:
    """Cells within RTOL of themselves plus ATOL of ``scale`` (NaN equal to NaN)."""
    with np.errstate(invalid="ignore"):
        ok = np.abs(got - want) <= RTOL * np.maximum(np.abs(got), np.abs(want)) + ATOL * scale
    return ok | (np.isnan(got) & np.isnan(want))


def random_q(spec, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([c.range_rad[0] for c in spec.coordinates]) - 0.2
    hi = np.array([c.range_rad[1] for c in spec.coordinates]) + 0.2
    return rng.uniform(lo, hi, size=(n, len(lo)))


def _models(reference_dir=None):
    yield load_model()
    if reference_dir is not None:
        for name in ("Stanford_VA_upper_limb_model_0.osim", "Hand_Wrist_Model_for_development.osim"):
            spec = load_osim(reference_dir / "model" / name)
            yield ThumbModel(spec, muscles=tuple(m.name for m in spec.muscles))


def same_kinematics(model: ThumbModel, Q: np.ndarray) -> None:
    got, want = model.pose(Q), ref.pose(model.chain, Q)
    for b in want.R:
        assert np.all(close(got.R[b], want.R[b], 1.0)), b
        assert np.all(close(got.p[b], want.p[b], np.abs(want.p[b]).max())), b
    assert np.all(close(got.axis, want.axis, 1.0))
    assert np.all(close(got.centre, want.centre, np.abs(want.centre).max()))
    J, J0 = model.tip_jacobian(Q), ref.tip_jacobian(model, Q)
    assert np.all(close(J, J0, np.abs(J0).max(axis=(1, 2), keepdims=True)))


@pytest.mark.numerics
def test_pose_and_tip_jacobian_equal_the_numpy_implementation():
    model = load_model()
    same_kinematics(model, np.vstack([model.posture("lateral"), random_q(model.spec, 2000, 3)]))


@pytest.mark.numerics
def test_pose_and_tip_jacobian_of_the_osim_models_equal_the_numpy_implementation(reference_dir):
    for model in list(_models(reference_dir))[1:]:
        same_kinematics(model, random_q(model.spec, 500, 4))


@pytest.mark.numerics
def test_orthogonal_jacobian_equals_the_numpy_implementation_for_every_option():
    rng = np.random.default_rng(5)
    Q = rng.uniform(-1.5, 1.5, size=(400, 5))
    bones = rng.uniform(0.02, 0.06, size=(400, 3))
    for pair, cmc, mp, side in itertools.product(TORQUE_PAIRS, JOINT_ORDERS, JOINT_ORDERS, ABDUCTION_SIDES):
        o = OrthogonalThumbModel(torque_components=pair, cmc_order=cmc, mp_order=mp, abduction_moves_tip=side)
        for b in (None, bones):
            J, J0 = o.tip_jacobian(Q, b), ref.orthogonal_tip_jacobian(o, Q, b)
            assert np.all(close(J, J0, np.abs(J0).max(axis=(1, 2), keepdims=True))), (pair, cmc, mp, side)


@pytest.mark.numerics
@pytest.mark.parametrize("threads", ["1", "2"])
def test_all_paths_in_one_call_equal_each_path_alone(monkeypatch, threads):
    """geometric_moment_arms (one compiled call for every path, split over threads or not) gives
    each muscle's moment arms as its numpy path on the numpy pose."""
    monkeypatch.setenv("THUMBOPT_THREADS", threads)
    model = load_model()
    Q = np.vstack([model.posture("opposition"), random_q(model.spec, 600, 6)])  # >= PARALLEL_MIN_SAMPLES
    R = model.geometric_moment_arms(Q)
    pose = ref.pose(model.chain, Q)
    by = {m.name: m for m in model.spec.muscles}
    for k, name in enumerate(model.muscle_names):
        want = ReferencePath(by[name], model.chain, model.spec).evaluate(pose, Q).moment_arm_m
        assert np.all(close(R[:, :, k], want, np.abs(want).max())), name
        # a pose made of dicts only (no stacked arrays) is stacked for the kernel
        alone = model.paths[name].evaluate(pose, Q).moment_arm_m
        assert np.all(close(alone, want, np.abs(want).max())), name


def test_wrench_and_conditions_of_special_matrices():
    eye = np.eye(4)[None]
    rank3 = np.diag([1.0, 2.0, 3.0, 0.0])[None]
    zero_row = np.diag([1.0, 1.0, 1.0, 0.0])[None]
    nan = np.full((1, 4, 4), np.nan)
    Js = np.concatenate([eye * 2.0, rank3, zero_row, nan, np.diag([1.0, 1.0, 1.0, 1e-9])[None]])
    tau = np.ones((5, 4, 3))
    C, singular = wrench_matrix(Js, tau, 1e8)
    assert singular.tolist() == [False, True, True, True, True]  # the last: condition 1e9 > 1e8
    assert np.array_equal(C[0], np.full((4, 3), 0.5)) and np.isnan(C[1:]).all()
    C0, s0, _ = ref.wrench_matrix(Js, tau, 1e8)
    assert np.array_equal(singular, s0)
    cond = jacobian_condition(Js)
    assert cond[0] == pytest.approx(1.0, rel=1e-15) and np.isinf(cond[1:4]).all()
    assert cond[4] == pytest.approx(1.0, rel=1e-15)  # rows of unit length: the scaling is undone
    near = np.array([[[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1e-7]]])
    assert jacobian_condition(near)[0] == pytest.approx(ref.jacobian_condition(near)[0], rel=1e-8)
    assert jacobian_condition(near)[0] > 1e7


@pytest.fixture(scope="module")
def study_samples(repo_dir):
    """Every sample of studies/wohlman2013.toml (16 tasks x 5000) with its J_s from the numpy
    kinematics and the numpy reference's C, singular flags and condition numbers."""
    spec = load_study(repo_dir / "studies" / "wohlman2013.toml")
    model = cached_model(spec.model)
    out = []
    for cell, posture in spec.tasks():
        s = sample_task(spec, cell, posture, model)
        if cell.kinematics == "experimental":
            Js = ref.tip_jacobian(model, s.q_rad)[:, model._selected_rows(), :]
        else:
            o = OrthogonalThumbModel(muscles=s.muscle_names, **spec.orthogonal.model_options())
            Js = ref.orthogonal_tip_jacobian(o, s.q_rad, s.bone_lengths_m)[:, o.selected_rows, :]
        tau = s.moment_arms_m * s.max_force_N[:, None, :]
        C0, singular0, cond1 = ref.wrench_matrix(Js, tau, model.singular_condition)
        out.append((s, Js, tau, C0, singular0, cond1, ref.jacobian_condition(Js)))
    return out


@pytest.mark.numerics
def test_study_c_matrices_equal_the_numpy_solve(study_samples):
    # Two LU solves of J_s^T C = tau (the kernel's and LAPACK's, whose kernels differ per CPU) agree
    # to within their rounding, about eps x condition x scale. Cell by cell to RTOL where that
    # rounding is at most a tenth of RTOL (condition <= ~450, half the samples); within the
    # rounding bound everywhere.
    n_ill = 0
    for s, Js, tau, C0, singular0, cond1, _ in study_samples:
        assert np.array_equal(s.singular, singular0)
        scale = np.nanmax(np.abs(C0), axis=(1, 2), initial=0.0)[:, None, None]
        ok = close(s.C, C0, scale)
        well = EPS * cond1 <= 0.1 * RTOL
        n_ill += int((cond1 >= 1e6).sum())
        assert ok[well].all(), f"{s.cell} {s.posture}: {int((~ok[well]).sum())} cells"
        # everywhere: within the rounding bound of an LU solve, eps x condition x scale
        bound = EPS * cond1[:, None, None] * scale
        assert np.all(np.abs(s.C - C0)[~s.singular] <= bound[~s.singular])
        # the kernel's C from the study's own J_s (its kinematics) as well
        C1, singular1 = wrench_matrix(Js, tau, 1e8)
        assert np.array_equal(singular1, singular0) and np.all(close(C1, C0, scale)[well])
    assert n_ill <= 20  # (7 of the 80,000 samples at the time of writing)


@pytest.mark.numerics
def test_ill_conditioned_c_matrices_are_as_close_to_an_extended_precision_solve(study_samples):
    for s, Js, tau, C0, _, cond1, _ in study_samples:
        pick = np.flatnonzero(cond1 >= 1e5)[:40]
        if pick.size == 0:
            continue
        exact = ref.solve_extended(np.swapaxes(Js[pick], 1, 2), tau[pick]).astype(float)
        scale = np.abs(exact).max(axis=(1, 2))[:, None, None]
        bound = EPS * cond1[pick, None, None] * scale
        assert np.all(np.abs(s.C[pick] - exact) <= bound)
        assert np.all(np.abs(C0[pick] - exact) <= bound)  # (numpy's error is of the same size)


@pytest.mark.numerics
def test_study_condition_numbers_equal_the_svd(study_samples):
    for s, Js, _, _, _, _, cond0 in study_samples:
        got = s.jacobian_condition
        assert got is not None
        well = EPS * cond0 <= 0.1 * RTOL  # (to RTOL where the SVD's own rounding is far below it)
        assert np.all(close(got, cond0, 0.0)[well]), f"{s.cell} {s.posture}"
        # everywhere: LAPACK's own error in the smallest singular value is about eps x condition
        # (and the study's J_s, from the compiled kinematics, differs from Js in its last bits)
        assert np.all(np.abs(got - cond0) <= (RTOL + 4 * EPS * cond0) * cond0)
        same = jacobian_condition(Js)
        assert np.all(np.abs(same - cond0) <= (RTOL + 2 * EPS * cond0) * cond0)
        pick = np.argsort(cond0)[-20:]  # the worst conditioned, against extended precision
        exact = ref.condition_extended(Js[pick])
        assert np.all(np.abs(same[pick] - exact) <= EPS * cond0[pick] * exact)
        assert np.all(np.abs(cond0[pick] - exact) <= 2 * EPS * cond0[pick] * exact)


def test_study_notes_report_the_condition_numbers(study_samples):
    for s, *_, cond0 in study_samples:
        assert_same_numbers(s.notes["jacobian_condition_median"], float(f"{np.median(cond0):.4g}"), rtol=1e-3)
        assert s.notes["singular_postures"] == int(s.singular.sum())
