"""``thumbopt model c-matrix``, ``thumbopt forceset`` and ``thumbopt forceset map``: outputs equal
the library's numbers, formats parse, figures are written, bad input exits 2 with one line."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest

from thumbopt.cli import main
from thumbopt.forcesets import SEED_DIRECTIONS, SEED_VECTORS, feasible_sets
from thumbopt.model import load_model


@pytest.fixture(scope="module")
def lateral_C():
    m = load_model()
    return m, m.c_matrix(m.posture("lateral")[None])


def run(capsys, *argv) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_c_matrix_csv_and_json_are_the_models(capsys, lateral_C):
    model, C = lateral_C
    rc, out, _ = run(capsys, "model", "c-matrix", "--posture", "lateral", "--format", "csv")
    assert rc == 0
    rows = list(csv.reader(io.StringIO(out)))
    assert rows[0] == ["output", *model.muscle_names]
    assert [r[0] for r in rows[1:]] == ["force_x", "force_y", "force_z", "torque_z"]
    assert np.allclose(np.array([[float(v) for v in r[1:]] for r in rows[1:]]), C[0], rtol=1e-12, atol=0)
    rc, out, _ = run(capsys, "model", "c-matrix", "--posture", "lateral", "--format", "json")
    d = json.loads(out)
    assert rc == 0 and d["outputs"] == list(model.output_names) and d["muscles"] == list(model.muscle_names)
    assert np.allclose(d["C"], C[0], rtol=1e-12, atol=0) and d["units"]["torque_z"] == "N m per unit activation"


def test_forceset_json_is_the_librarys(capsys, lateral_C):
    _, C = lateral_C
    rc, out, _ = run(capsys, "forceset", "--posture", "lateral", "--format", "json")
    assert rc == 0
    d = json.loads(out)
    for key in ("vertices_N", "facets", "volume_N3", "chebyshev_center_N", "chebyshev_radius_N", "torque_limit_Nm"):
        assert key in d
    ref = feasible_sets(C, 0.05)
    assert d["torque_limit_Nm"] == 0.05 and len(d["vertices_N"]) == ref.n_vertices[0]
    assert d["volume_N3"] == pytest.approx(ref.volume_N3[0], rel=1e-9)
    N, h, V = np.array(d["facets"]["normals"]), np.array(d["facets"]["offsets"]), np.array(d["vertices_N"])
    assert (V @ N.T - h).max() <= 1e-8 * ref.scale_N[0]
    cone = ref.cone_max(SEED_VECTORS)[0]
    assert [r["direction"] for r in d["seed_directions"]] == list(SEED_DIRECTIONS)
    assert np.allclose([r["max_force_cone_N"] for r in d["seed_directions"]], cone, rtol=1e-9)


def test_forceset_csv_table_and_inf(capsys):
    rc, out, _ = run(capsys, "forceset", "--posture", "opposition", "--format", "csv", "--torque-limit", "inf")
    rows = list(csv.DictReader(io.StringIO(out)))
    kinds = {r["kind"] for r in rows}
    assert rc == 0 and kinds == {"vertex", "facet"}
    assert sum(r["kind"] == "facet" for r in rows) == 72  # the zonotope of nine generic columns
    rc, out, _ = run(capsys, "forceset", "--posture", "lateral")
    assert rc == 0 and "palmar" in out and "Chebyshev" in out


def test_forceset_map(capsys, lateral_C):
    _, C = lateral_C
    rc, out, _ = run(capsys, "forceset", "map", "--posture", "lateral", "--step-deg", "30", "--format", "json")
    d = json.loads(out)
    assert rc == 0 and len(d["lat_deg"]) == 6 and len(d["lon_deg"]) == 12
    sup, cone = np.array(d["max_force_N"]), np.array(d["max_force_cone_N"])
    assert sup.shape == cone.shape == (6, 12) and (cone <= sup + 1e-9).all() and (cone >= 0).all()
    assert d["strongest_max_force_N"] == pytest.approx(sup.max())
    rc, out, _ = run(capsys, "forceset", "map", "--posture", "lateral", "--step-deg", "45", "--format", "csv")
    rows = list(csv.DictReader(io.StringIO(out)))
    assert rc == 0 and len(rows) == 4 * 8
    ref = feasible_sets(C, 0.05)
    D = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in rows])
    assert np.allclose([float(r["max_force_N"]) for r in rows], ref.support(D)[0], rtol=1e-9)


def test_plots_are_written(capsys, tmp_path):
    png, svg = tmp_path / "set.png", tmp_path / "map.svg"
    assert run(capsys, "forceset", "--posture", "lateral", "--plot", str(png))[0] == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert run(capsys, "forceset", "map", "--posture", "opposition", "--step-deg", "15", "--plot", str(svg))[0] == 0
    assert svg.read_bytes().lstrip().startswith((b"<?xml", b"<svg"))


@pytest.mark.parametrize(
    "argv, key",
    [
        (["forceset", "--posture", "lateral", "--torque-limit", "-0.1"], "--torque-limit"),
        (["forceset", "--posture", "lateral", "--torque-limit", "nan"], "--torque-limit"),
        (["forceset", "--posture", "lateral", "--torque-limit", "x"], "--torque-limit"),
        (["forceset", "--posture", "lateral", "--off-axis", "inf"], "--off-axis"),
        (["forceset"], "--posture"),
        (["forceset", "--coords", "cmc_flexion=nan,cmc_abduction=0,mp_flexion=0,ip_flexion=0"], "--coords"),
        (["forceset", "--coords", "nope=1"], "--coords"),
        (["forceset", "map", "--posture", "lateral", "--step-deg", "7"], "--step-deg"),
        (["forceset", "--posture", "lateral", "--plot", "x.jpg"], "--plot"),
        (["forceset", "--posture", "lateral", "--plot", "/no/such/dir/x.png"], "--plot"),
        (["model", "c-matrix", "--coords", "cmc_flexion=inf,cmc_abduction=0,mp_flexion=0,ip_flexion=0"], "--coords"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, argv, key):
    rc, out, err = run(capsys, *argv)
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("thumbopt: error:") and key in lines[0], err
