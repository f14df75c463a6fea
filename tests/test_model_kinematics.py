"""Forward kinematics, the tip frame and the tip Jacobian (embedded model and orthogonal model)."""

import numpy as np
import pytest

from thumbopt.model import load_model
from thumbopt.model.orthogonal import OrthogonalThumbModel


@pytest.fixture(scope="module")
def model():
    return load_model()


def random_q(model, n, seed=0):
    rng = np.random.default_rng(seed)
    lo = np.array([c.range_rad[0] for c in model.spec.coordinates])
    hi = np.array([c.range_rad[1] for c in model.spec.coordinates])
    return rng.uniform(lo, hi, size=(n, len(lo)))


def test_jacobian_matches_finite_differences_of_forward_kinematics(model):
    Q = random_q(model, 25)
    J = model.tip_jacobian(Q)  # (N, 6, 4) in the tip frame
    h = 1e-6
    pose = model.pose(Q)
    Rt = model.tip_rotation(pose)
    for j in range(model.n_q):
        dq = np.zeros(model.n_q)
        dq[j] = h
        pp, pm = model.pose(Q + dq), model.pose(Q - dq)
        v = (model.tip_position(Q + dq, pp) - model.tip_position(Q - dq, pm)) / (2 * h)
        v_tip = np.einsum("nji,nj->ni", Rt, v)
        assert np.abs(v_tip - J[:, :3, j]).max() < 1e-9
        # angular velocity: skew part of dR R^T
        Rp, Rm = model.tip_rotation(pp), model.tip_rotation(pm)
        W = (Rp - Rm) / (2 * h) @ np.swapaxes(Rt, -1, -2)
        w = np.stack([W[:, 2, 1], W[:, 0, 2], W[:, 1, 0]], axis=1)
        assert np.abs(np.einsum("nji,nj->ni", Rt, w) - J[:, 3:, j]).max() < 1e-7


def test_batched_equals_one_at_a_time(model):
    Q = random_q(model, 7, seed=3)
    C = model.c_matrix(Q)
    for i in range(len(Q)):
        assert np.allclose(model.c_matrix(Q[i : i + 1])[0], C[i], rtol=1e-12, atol=1e-12)


def test_tip_frame_is_orthonormal_right_handed_and_proximal(model):
    F = model.tip_frame
    assert np.allclose(F.T @ F, np.eye(3), atol=1e-12)
    assert np.linalg.det(F) == pytest.approx(1.0)
    # z points from the tip to the IP joint centre (the distal_thumb origin)
    tip = np.array(model.spec.tip_location_m)
    assert np.dot(F[:, 2], -tip) / np.linalg.norm(tip) == pytest.approx(1.0)


def test_tip_point_is_22_mm_from_the_ip_joint(model):
    # SUMMARY.md section 7: 22.0 mm along the IP-centre-to-centroid line; 22.1 mm as a distance
    assert np.linalg.norm(model.spec.tip_location_m) * 1000 == pytest.approx(22.1, abs=0.05)


@pytest.mark.parametrize("posture", ["lateral", "opposition"])
def test_extrinsic_muscles_push_where_pearlman_says(model, posture):
    """DESIGN.md frame check: FPL palmar, EPL ulnar and dorsal, APL radial (Pearlman 2004).

    Signs of the components DESIGN.md names; the full comparison (angles against Pearlman's
    direction SDs) is in docs/pearlman_check.md.
    """
    q = model.posture(posture)[None]
    F = model.endpoint_forces(q, map="auto")[0]
    col = {m: F[:, k] for k, m in enumerate(model.muscle_names)}
    assert col["FPL"][0] > 0
    assert col["EPL"][1] > 0 and col["EPL"][0] < 0
    assert col["APL"][1] < 0
    if posture == "lateral":
        assert col["FPL"][2] > 0  # proximal too (at opposition ours is 0.05 N/N distal: see the docs)


def test_index_finger_lies_on_the_ulnar_side(reference_dir, model):
    from thumbopt.model.osim import coordinate_values, ground_transform, parse_osim

    doc = parse_osim(reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim")
    for posture in ("lateral", "opposition"):
        q = model.posture(posture)
        vals = coordinate_values(
            doc, {**dict(zip(model.coordinate_names, q, strict=True)), "flexion": 0.0, "deviation": 0.0}
        )
        Rb, pb = ground_transform(doc, "trapezium", vals)
        pose = model.pose(q[None])
        tip, Rt = model.tip_position(q[None], pose)[0], model.tip_rotation(pose)[0]
        for body in ("secondmc", "2proxph", "2midph", "2distph"):
            R, p = ground_transform(doc, body, vals)
            y = (Rt.T @ (Rb.T @ (p - pb) - tip))[1]
            assert y > 0.02, f"{body} at y = {y * 1000:.1f} mm in the tip frame ({posture})"


def test_seed_postures_in_model_coordinates(model):
    assert np.degrees(model.posture("lateral")) == pytest.approx([20, -25, -45, -10])
    assert np.degrees(model.posture("opposition")) == pytest.approx([20, 20, -10, -45])


# ------------------------------------------------------------------ orthogonal model
def test_orthogonal_jacobian_matches_finite_differences():
    o = OrthogonalThumbModel()
    rng = np.random.default_rng(1)
    Q = rng.uniform(-0.8, 0.8, size=(20, 5))
    J = o.tip_jacobian(Q)
    h = 1e-6
    _, _, tip, R = o.frames(Q)
    for j in range(5):
        dq = np.zeros(5)
        dq[j] = h
        tp, tm = o.frames(Q + dq)[2], o.frames(Q - dq)[2]
        v = np.einsum("nji,nj->ni", R, (tp - tm) / (2 * h))
        assert np.abs(v - J[:, :3, j]).max() < 1e-9


def test_orthogonal_reference_posture_geometry():
    o = OrthogonalThumbModel()
    axes, centres, tip, R = o.frames(np.zeros((1, 5)))
    L = o._lengths(None, 1)[0]
    assert tip[0] == pytest.approx([0, 0, -L.sum()])
    # flexion moves the tip palmar (+x), abduction radial (-y)
    J = o.tip_jacobian(np.zeros((1, 5)))[0]
    assert J[0, 0] > 0 and J[1, 1] < 0


@pytest.mark.parametrize("posture", ["lateral", "opposition"])
def test_orthogonal_selected_jacobian_is_invertible_at_vc2003_postures(posture):
    o = OrthogonalThumbModel()
    assert o.jacobian_condition(o.posture(posture)[None])[0] < 1e5


def test_holzbaur_abduction_moves_the_tip_radially(model):
    """The orthogonal model's abduction axis choice follows the Holzbaur model (see orthogonal.py)."""
    j = model.coordinate_names.index("cmc_abduction")
    for posture in ("lateral", "opposition"):
        J = model.tip_jacobian(model.posture(posture)[None])[0]
        v = J[:3, j] * model.anatomical_sign[j]
        assert v[1] < 0 and abs(v[1]) > 0.5 * np.linalg.norm(v)
