"""Moment arms against OpenSim 4.6 on the reference models (the opensim package is a test oracle).

OpenSim 4 reads a CustomJoint TransformAxis with a coordinate and no function as Constant 0,
where the OpenSim 1.9 file (and its SIMM original) means the identity: in the Holzbaur file
that freezes the FPLpt2 phantom point that follows cmc_flexion (docs/model.md). thumbopt reads
1.9 files as 1.9 meant them; OpenSim 4.6 is given a copy with those functions written out.
The Holzbaur FPL also gets the ARMS model's wrap ranges on both sides (the whole-path wraps give
forced wraps on forearm segments at some postures in OpenSim itself; docs/model.md).
"""

import numpy as np
import pytest

from support.osim_oracle import Oracle, patched_legacy_copy, with_fpl_wrap_ranges
from thumbopt.model import load_osim
from thumbopt.model.osim import coordinate_values, ground_transform, parse_osim
from thumbopt.model.thumb import ThumbModel

pytestmark = pytest.mark.opensim
TOL_M = 1e-4  # 0.1 mm
N_RANDOM = 60


@pytest.fixture(scope="module")
def osim_ok():
    pytest.importorskip("opensim", reason="the opensim package (test extra) is not installed")


def _cases(ref, tmp):
    H = ref / "model" / "Stanford_VA_upper_limb_model_0.osim"
    A = ref / "model" / "Hand_Wrist_Model_for_development.osim"
    Hr = with_fpl_wrap_ranges(H, tmp / "H_ranges.osim")
    return {
        "holzbaur-1.9-semantics": (Hr, "identity", patched_legacy_copy(Hr, tmp / "H_ranges_identity.osim")),
        "holzbaur-opensim4-semantics": (Hr, "zero", Hr),
        "arms": (A, "auto", A),
    }


@pytest.mark.parametrize("case", ["holzbaur-1.9-semantics", "holzbaur-opensim4-semantics", "arms"])
def test_moment_arms_agree_with_opensim(osim_ok, reference_dir, tmp_path, case):
    src, mode, oracle_file = _cases(reference_dir, tmp_path)[case]
    spec = load_osim(src, missing_transform_function=mode)
    model = ThumbModel(spec, muscles=tuple(m.name for m in spec.muscles))
    rng = np.random.default_rng(0)
    lo = np.array([c.range_rad[0] for c in spec.coordinates])
    hi = np.array([c.range_rad[1] for c in spec.coordinates])
    Q = np.vstack([model.posture("lateral"), model.posture("opposition"), rng.uniform(lo, hi, (N_RANDOM, 4))])
    R = model.geometric_moment_arms(Q)
    L = model.path_lengths(Q)
    oracle = Oracle(oracle_file)
    worst = 0.0
    for i, q in enumerate(Q):
        oracle.set(dict(zip(model.coordinate_names, q, strict=True)))
        for k, m in enumerate(model.muscle_names):
            assert abs(L[m][i] - oracle.length(m)) < 2e-5, f"{m} length at {np.degrees(q).round(1)} deg"
            for j, c in enumerate(model.coordinate_names):
                d = abs(R[i, j, k] - oracle.moment_arm(m, c))
                worst = max(worst, d)
                assert d < TOL_M, f"{m} about {c} at {np.degrees(q).round(1)} deg: {d * 1000:.4f} mm"
    assert worst < TOL_M


def test_raw_holzbaur_file_at_the_seed_postures(osim_ok, reference_dir, tmp_path):
    """The file as it is (whole-path FPL wraps), at the two seed postures."""
    H = reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim"
    spec = load_osim(H)
    model = ThumbModel(spec)
    oracle = Oracle(patched_legacy_copy(H, tmp_path / "H_identity.osim"))
    for posture in ("lateral", "opposition"):
        q = model.posture(posture)
        R = model.geometric_moment_arms(q[None])[0]
        oracle.set(dict(zip(model.coordinate_names, q, strict=True)))
        for k, m in enumerate(model.muscle_names):
            for j, c in enumerate(model.coordinate_names):
                assert abs(R[j, k] - oracle.moment_arm(m, c)) < TOL_M


@pytest.mark.parametrize("model_file", ["Stanford_VA_upper_limb_model_0.osim", "Hand_Wrist_Model_for_development.osim"])
def test_body_poses_agree_with_opensim(osim_ok, reference_dir, tmp_path, model_file):
    path = reference_dir / "model" / model_file
    doc = parse_osim(path)
    oracle_file = patched_legacy_copy(path, tmp_path / "m.osim") if doc.legacy else path
    post = {
        "flexion": 0.5,
        "deviation": 0.15,
        "cmc_flexion": -0.2,
        "cmc_abduction": -0.2,
        "mp_flexion": 0.4 if not doc.legacy else -0.4,
        "ip_flexion": 0.3 if not doc.legacy else -0.3,
    }
    if "pro_sup" in doc.coordinates:
        post["pro_sup"] = 0.7
    vals = coordinate_values(doc, post)
    oracle = Oracle(oracle_file)
    oracle.set(post)
    Rb, pb = ground_transform(doc, "trapezium", vals)
    Rob, pob = oracle.ground_pose("trapezium")
    for body in ("radius", "capitate", "firstmc", "proximal_thumb", "distal_thumb"):
        R, p = ground_transform(doc, body, vals)
        Ro, po = oracle.ground_pose(body)
        # relative to the trapezium (OpenSim assembles the shoulder couplers to ~1e-5)
        assert np.abs(Rb.T @ R - Rob.T @ Ro).max() < 1e-8
        assert np.abs(Rb.T @ (p - pb) - Rob.T @ (po - pob)).max() < 1e-8


def test_opensim4_freezes_the_holzbaur_fpl_phantom_point(osim_ok, reference_dir):
    """Documents the reading difference: with OpenSim 4 semantics FPLpt2 does not move."""
    H = reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim"
    legacy = ThumbModel(load_osim(H, missing_transform_function="identity"))
    frozen = ThumbModel(load_osim(H, missing_transform_function="zero"))
    q = np.radians([[-5.0, 0.0, 0.0, 0.0]])  # where the FPLpt2 spline is steep
    k = legacy.muscle_names.index("FPL")
    d = legacy.geometric_moment_arms(q)[0, 0, k] - frozen.geometric_moment_arms(q)[0, 0, k]
    assert abs(d) > 2e-3  # 3.7 mm of FPL moment arm about cmc_flexion
