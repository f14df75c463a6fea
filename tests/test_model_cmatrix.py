"""C matrix, endpoint forces, literature moment arms, extensor hood, maximal forces."""

import warnings

import numpy as np
import pytest

from thumbopt.errors import InputError, NearSingularWarning
from thumbopt.model import literature, load_model
from thumbopt.model.spec import INTRINSIC
from thumbopt.model.thumb import ThumbModel, hood_fractions

pytestmark = pytest.mark.numerics  # identities of the C matrix at 1e-12


@pytest.fixture(scope="module")
def model():
    return load_model()


def test_c_columns_are_endpoint_force_times_max_force(model):
    Q = np.vstack([model.posture("lateral"), model.posture("opposition")])
    C = model.c_matrix(Q)
    F = model.endpoint_forces(Q, map="4x4")  # no hood: compare with a hood-free C
    Cn = ThumbModel(model.spec, extensor_hood=False).c_matrix(Q)
    assert np.allclose(Cn[:, :3, :], F * model.max_force_N[None, None, :], rtol=1e-12, atol=1e-12)
    # the hood changes only APB and ADPo
    diff = np.abs(C - Cn).max(axis=(0, 1)) > 1e-9
    assert [m for m, d in zip(model.muscle_names, diff, strict=True) if d] == ["APB", "ADPo"]


def test_c_matrix_is_the_inverse_transpose_jacobian_map(model):
    q = model.posture("lateral")[None]
    C = model.c_matrix(q)[0]
    J = model.selected_jacobian(q)[0]
    R = model.moment_arms(q)[0]
    # J^T w = tau: every column's wrench reproduces the joint torques
    assert np.allclose(J.T @ C, R * model.max_force_N[None, :], atol=1e-10)


def test_three_by_three_map_keeps_the_ip_joint_rigid(model):
    q = model.posture("opposition")[None]
    F3 = model.endpoint_forces(q, map="3x3")[0]
    J = model.tip_jacobian(q)[0]
    R = model.moment_arms(q, extensor_hood=False)[0]
    keep = [0, 1, 2]
    assert np.allclose(J[:3, keep].T @ F3, R[keep], atol=1e-12)
    auto = model.endpoint_forces(q, map="auto")[0]
    k = model.muscle_names.index("APB")
    assert np.allclose(auto[:, k], F3[:, k])
    k = model.muscle_names.index("FPL")
    assert np.allclose(auto[:, k], model.endpoint_forces(q, map="4x4")[0][:, k])


def test_literature_moment_arms_follow_the_anatomical_signs(model):
    mean, sd = model.literature_moment_arms("lateral")
    k = model.muscle_names.index("FPL")
    # Smutz: FPL flexes (+14.3 mm CMC, +10.9 MP, +8.0 IP); Holzbaur flexion coordinates are extension-positive
    assert mean[:, k] * 1000 == pytest.approx([-14.3, 0.2, -10.9, -8.0])
    assert sd[:, k] * 1000 == pytest.approx([4.0, 4.9, 1.74, 1.52])
    # ADD maps to both adductor heads (exact: one table entry copied to both)
    assert np.array_equal(mean[:, model.muscle_names.index("ADPt")], mean[:, model.muscle_names.index("ADPo")])


def test_intrinsic_muscles_without_paths_use_the_table(model):
    # The pre-fit default (as build_default_spec makes it): the intrinsic muscles added with Smutz 1998
    # moment arms and no path. The embedded default has fitted paths (thumbopt pathfit run).
    from thumbopt.model.default_model import with_literature_intrinsics

    extrinsic = tuple(m for m in model.spec.muscles if m.name not in INTRINSIC)
    prefit = ThumbModel(with_literature_intrinsics(model.spec.with_muscles(extrinsic)))
    assert prefit.muscle_names == model.muscle_names
    assert not any(prefit.spec.muscle(m).has_path for m in INTRINSIC)
    q = prefit.posture("opposition")[None]
    R = prefit.moment_arms(q, extensor_hood=False)[0]
    mean, _ = prefit.literature_moment_arms("opposition")
    for m in ("APB", "ADPt", "ADPo", "FPB", "OPP"):
        k = prefit.muscle_names.index(m)
        assert np.array_equal(R[:, k], mean[:, k])  # exact: the table's values through the same sign conversion


def test_extensor_hood_fractions_and_effect(model):
    f = hood_fractions()
    assert f["APB"] == pytest.approx(np.sin(np.radians(25)) * np.cos(np.radians(30)) / np.sin(np.radians(40)))
    assert f["ADPo"] == pytest.approx(np.cos(np.radians(35)))
    q = model.posture("lateral")[None]
    with_h = model.moment_arms(q)[0]
    without = model.moment_arms(q, extensor_hood=False)[0]
    ip = model.ip_index
    epl = model.muscle_names.index("EPL")
    for m in ("APB", "ADPo"):
        k = model.muscle_names.index(m)
        assert with_h[ip, k] - without[ip, k] == pytest.approx(f[m] * without[ip, epl])


def test_max_force_sets():
    names = ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP")
    imaging = literature.max_forces("imaging", names)
    cadaveric = literature.max_forces("cadaveric", names)
    assert imaging[:4] == pytest.approx([116.7, 46.0, 88.3, 201.0])  # MoBL-ARMS 4.1
    pcsa, _ = literature.pcsa_cm2(names)
    assert imaging[4:] == pytest.approx(pcsa[4:] * 50.8)
    assert cadaveric == pytest.approx(pcsa * 35.4)
    with pytest.raises(InputError, match="accepted: imaging, cadaveric"):
        literature.max_forces("guess", names)


def test_near_singular_postures_are_flagged_not_inverted(model):
    strict = ThumbModel(model.spec, singular_condition=1.0)  # every posture counts as near singular
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        C = strict.c_matrix(model.posture("lateral")[None])
    assert np.isnan(C).all()
    assert any(issubclass(x.category, NearSingularWarning) for x in w)
    assert np.isfinite(model.c_matrix(model.posture("lateral")[None])).all()
    assert model.jacobian_condition(model.posture("lateral")[None])[0] < 1e4


def test_bad_q_shape_is_an_input_error(model):
    with pytest.raises(InputError, match=r"shape \(N, 4\)"):
        model.c_matrix(np.zeros((3, 5)))
