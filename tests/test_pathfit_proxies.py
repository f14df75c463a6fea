"""Bone proxies: re-derived from the meshes, containing them; the geometry helpers."""

import tomllib

import numpy as np
import pytest

from support.numeric import assert_same_numbers
from thumbopt.errors import SpecError
from thumbopt.model import load_spec
from thumbopt.model.osim import coordinate_values, ground_transform, parse_osim
from thumbopt.model.thumb import ThumbModel
from thumbopt.pathfit.fit import with_fit_bodies
from thumbopt.pathfit.proxies import (
    DECIMALS_M,
    closest_point_on_capsule,
    default_proxy_path,
    derive_proxies,
    load_proxies,
    point_segment_distance,
    proxy_file_text,
    read_vtp,
    segment_hits_triangles,
    segment_segment_distance,
)

#: The file's resolution: a rederived number may sit one unit of it away from the shipped one when
#: the float noise of another machine (< 1e-16 m) straddles a rounding boundary.
RESOLUTION_M = 10.0**-DECIMALS_M


def _header(text):
    return [ln for ln in text.splitlines() if ln.startswith("#")]


@pytest.mark.numerics
def test_shipped_proxy_file_is_rederived_from_the_meshes_and_the_osim(reference_dir):
    text = proxy_file_text(
        reference_dir / "model" / "geometry", reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim"
    )
    shipped_text = default_proxy_path().read_text(encoding="utf-8")
    # parsed, then compared number by number (never as text: a rounded number can flip a digit)
    assert_same_numbers(tomllib.loads(text), tomllib.loads(shipped_text), rtol=0, atol=1.01 * RESOLUTION_M, what="file")
    assert_same_numbers(_header(text), _header(shipped_text), what="header")
    shipped = load_proxies()
    assert_same_numbers(
        derive_proxies(reference_dir / "model" / "geometry"),
        shipped.proxies,
        rtol=0,
        atol=1.01 * RESOLUTION_M,
        what="proxies",
    )
    assert [p.bone for p in shipped.proxies] == ["trapezium", "first_metacarpal", "proximal_phalanx", "distal_phalanx"]


@pytest.mark.numerics
def test_each_capsule_is_the_smallest_about_its_axis_that_contains_its_mesh(reference_dir):
    for p in load_proxies().proxies:
        mesh = read_vtp(reference_dir / "model" / "geometry" / p.mesh)
        assert mesh.sha256 == p.mesh_sha256 and len(mesh.vertices) == p.n_vertices
        d = point_segment_distance(mesh.vertices, np.array(p.axis_start_m), np.array(p.axis_end_m))
        assert d.max() <= p.radius_m + 1e-15  # every vertex (hence every triangle) inside, to float noise
        # and the radius is attained: it was rounded up to the file's resolution
        assert p.radius_m - RESOLUTION_M - 1e-15 <= d.max()
        # shortening the axis at either end would leave a vertex outside
        u = (np.array(p.axis_end_m) - np.array(p.axis_start_m)) / p.length_m
        for a, b in (
            (np.array(p.axis_start_m) + 1e-6 * u, np.array(p.axis_end_m)),
            (np.array(p.axis_start_m), np.array(p.axis_end_m) - 1e-6 * u),
        ):
            assert point_segment_distance(mesh.vertices, a, b).max() > p.radius_m


@pytest.mark.numerics
def test_third_metacarpal_pose_is_the_osim_one(reference_dir):
    osim = reference_dir / "model" / "Stanford_VA_upper_limb_model_0.osim"
    doc = parse_osim(osim)
    values = coordinate_values(doc, {"flexion": 0.0, "deviation": 0.0})  # the default model's fixed posture
    Rt, pt = ground_transform(doc, "trapezium", values)
    R3, p3 = ground_transform(doc, "thirdmc", values)
    spec = with_fit_bodies(load_spec(None))
    pose = ThumbModel(spec, muscles=()).chain.pose(np.zeros((1, 4)))
    assert np.allclose(pose.R["thirdmc"][0], Rt.T @ R3, atol=1e-12)
    assert np.allclose(pose.p["thirdmc"][0], Rt.T @ (p3 - pt), atol=1e-12)


def test_segment_distance_against_dense_sampling_and_degenerate_cases():
    rng = np.random.default_rng(1)
    n = 120
    P1, Q1, P2, Q2 = (rng.normal(size=(n, 3)) for _ in range(4))
    Q1[:20] = P1[:20]  # point vs segment
    Q2[20:40] = P2[20:40]  # segment vs point
    Q1[40:50], Q2[40:50] = P1[40:50], P2[40:50]  # point vs point
    Q2[50:80] = P2[50:80] + 0.7 * (Q1[50:80] - P1[50:80])  # parallel
    d = segment_segment_distance(P1, Q1, P2, Q2)
    t = np.linspace(0.0, 1.0, 201)
    for i in range(n):
        a = P1[i] + t[:, None] * (Q1[i] - P1[i])
        b = P2[i] + t[:, None] * (Q2[i] - P2[i])
        brute = np.linalg.norm(a[:, None] - b[None], axis=2).min()
        assert d[i] <= brute + 1e-12  # never more than an attained distance
        assert brute - d[i] <= 0.02 * (np.linalg.norm(Q1[i] - P1[i]) + np.linalg.norm(Q2[i] - P2[i]) + 1e-9)
    assert d[40] == pytest.approx(np.linalg.norm(P1[40] - P2[40]))
    # crossing segments touch
    assert segment_segment_distance(
        np.array([-1.0, 0, 0]), np.array([1.0, 0, 0]), np.array([0, -1.0, 0]), np.array([0, 1.0, 0])
    ) == pytest.approx(0.0)


def test_closest_point_on_capsule_and_triangle_hits():
    a, b, r = np.zeros(3), np.array([0.0, 0.0, 2.0]), 0.5
    x = np.array([[3.0, 0.0, 1.0], [0.0, 0.0, 5.0], [1.0, 1.0, -1.0]])
    c = closest_point_on_capsule(x, a, b, r)
    assert np.allclose(point_segment_distance(c, a, b), r)
    assert np.allclose(c[0], [0.5, 0.0, 1.0]) and np.allclose(c[1], [0.0, 0.0, 2.5])
    V = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    T = np.array([[0, 1, 2]])
    hits = segment_hits_triangles(
        np.array([[0.2, 0.2, -1.0], [0.8, 0.8, -1.0], [0.2, 0.2, 0.5]]),
        np.array([[0.2, 0.2, 1.0], [0.8, 0.8, 1.0], [0.2, 0.2, 2.0]]),
        V,
        T,
    )
    assert hits.tolist() == [True, False, False]


def test_bad_proxy_files_are_spec_errors_naming_file_and_key(tmp_path):
    p = tmp_path / "p.toml"
    p.write_text('format = "something-else"\n')
    with pytest.raises(SpecError, match=r"p\.toml.*\[format\].*accepted: thumbopt-bone-proxies-1"):
        load_proxies(p)
    text = default_proxy_path().read_text().replace("radius_m = 0.00791", "radius_m = -0.00791", 1)
    p.write_text(text)
    with pytest.raises(SpecError, match=r"\[proxy\[0\]\.radius_m\]"):
        load_proxies(p)
    with pytest.raises(SpecError, match="not found"):
        load_proxies(tmp_path / "missing.toml")
