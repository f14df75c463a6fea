"""``thumbopt pathfit report`` and ``run``: the table and CSV, figures, the checks, the CLI forms."""

import csv
from dataclasses import replace

import numpy as np
import pytest

from support.numeric import assert_same_numbers
from thumbopt.cli import main
from thumbopt.model import literature, load_spec, read_spec, write_spec
from thumbopt.model.spec import INTRINSIC
from thumbopt.model.thumb import ThumbModel
from thumbopt.pathfit.report import CSV_COLUMNS, SEED_SIGN_MISMATCHES, build_report, write_report


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def report():
    return build_report(load_spec(None))


@pytest.mark.numerics
def test_csv_has_exactly_the_columns_and_the_model_forces(report, tmp_path):
    paths = write_report(report, tmp_path, figures=False)
    with open(tmp_path / "pathfit.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    assert (
        tuple(rows[0])
        == CSV_COLUMNS
        == (
            "muscle",
            "posture",
            "fit_palmar_N",
            "fit_ulnar_N",
            "fit_proximal_N",
            "target_palmar_N",
            "target_ulnar_N",
            "target_proximal_N",
            "magnitude_error_pct",
            "direction_error_deg",
        )
    )
    assert [(r[0], r[1]) for r in rows[1:]] == [(m, p) for m in INTRINSIC for p in ("lateral", "opposition")]
    model = ThumbModel(load_spec(None))
    for r in rows[1:]:
        m, p = r[0], r[1]
        ref = literature.pearlman(m, p)
        F = model.endpoint_forces(model.posture(p)[None], map="3x3")[0][:, model.muscle_names.index(m)] * ref["FMAX_N"]
        assert np.allclose([float(v) for v in r[2:5]], F, atol=1e-12)
        assert np.array_equal([float(v) for v in r[5:8]], ref["force_N"])
        t = np.linalg.norm(ref["force_N"])
        assert float(r[8]) == pytest.approx(100 * (np.linalg.norm(F) - t) / t)
        cos = F @ ref["force_N"] / (np.linalg.norm(F) * t)
        assert float(r[9]) == pytest.approx(np.degrees(np.arccos(np.clip(cos, -1, 1))), abs=1e-9)
    assert {p.name for p in paths} == {"pathfit.csv", "moment_arms.csv", "report.md"}


def test_figures_are_written_as_png_and_svg(report, tmp_path):
    paths = write_report(report, tmp_path, figures=True)
    names = {p.name for p in paths}
    for stem in ("fig5_endpoint_forces", "fig4_moment_arms"):
        for ext in (".png", ".svg"):
            assert stem + ext in names and (tmp_path / (stem + ext)).stat().st_size > 5000
    svg = (tmp_path / "fig4_moment_arms.svg").read_text()
    assert "moment arm (mm)" in svg and "#0072b2" in svg.lower()  # units on the axes, Okabe-Ito blue


def test_figures_keep_their_legend_titles_and_labels_inside_the_figure(report):
    """The study report renders these figures at their own size (no tight bounding box at save):
    a legend placed below the figure's edge would be cut off there."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from thumbopt.pathfit.figures import fig4_figure, fig5_figure

    for fig in (fig5_figure(report), fig4_figure(report)):
        canvas = FigureCanvasAgg(fig)
        canvas.draw()
        r = canvas.get_renderer()
        box = fig.bbox
        texts = [fig._suptitle] + [t for lg in fig.legends for t in lg.get_texts()]
        for ax in fig.axes:
            texts += [ax.title, ax.xaxis.label, ax.yaxis.label]
        artists = [a for a in [*fig.legends, *texts] if a is not None and (not hasattr(a, "get_text") or a.get_text())]
        assert fig.legends and len(artists) > 5
        for a in artists:
            e = a.get_window_extent(r)
            assert box.x0 - 0.5 <= e.x0 and e.x1 <= box.x1 + 0.5, a
            assert box.y0 - 0.5 <= e.y0 and e.y1 <= box.y1 + 0.5, a


def test_figure_data_reads_back_the_same_report_through_json(report):
    """What a study stores for its report's path-fit figures (``pathfit.json``) is the report itself:
    every number back exactly (JSON keeps a float's shortest repr), the figures drawn from it alone."""
    import json

    from thumbopt.pathfit.report import FIGURE_DATA_FORMAT, figures_from_data, report_data, report_from_data

    data = json.loads(json.dumps(report_data(report)))
    assert data["format"] == FIGURE_DATA_FORMAT
    back = report_from_data(data)
    assert back.moment_arms == report.moment_arms and back.muscles_with_path == report.muscles_with_path
    assert back.model_name == report.model_name and back.fitted_smutz_ratio == report.fitted_smutz_ratio
    pairs = [(a.comparison, b.comparison) for a, b in zip(back.forces, report.forces, strict=True)]
    pairs += list(zip(back.smutz.comparisons, report.smutz.comparisons, strict=True))
    assert len(pairs) == 20
    for a, b in pairs:
        for f in ("muscle", "posture", "map", "target_magnitude_sd_N", "angle_deg", "radial_view_sd_deg"):
            assert getattr(a, f) == getattr(b, f)
        assert np.array_equal(a.model_force_N, b.model_force_N) and np.array_equal(a.target_force_N, b.target_force_N)
    assert [name for name, _, _ in figures_from_data(data)] == ["fig5_endpoint_forces", "fig4_moment_arms"]
    for bad in ({**data, "format": "x"}, {k: v for k, v in data.items() if k != "forces"}, [data]):
        with pytest.raises(ValueError, match="path-fit figure data|not path-fit figure data"):
            report_from_data(bad)
    short = json.loads(json.dumps(data))
    short["smutz"][0]["target_force_N"] = [1.0, 2.0]
    with pytest.raises(ValueError, match="3-vectors"):
        report_from_data(short)


def test_moment_arms_signs_and_the_seed_list(report):
    model = ThumbModel(load_spec(None))
    for r in report.moment_arms:
        q = model.posture(r.posture)[None]
        i = next(j for j, c in enumerate(model.spec.coordinates) if c.anatomical_dof == r.dof)
        raw = model.moment_arms(q, extensor_hood=False)[0][i, model.muscle_names.index(r.muscle)] * 1e3
        assert r.model_mm == pytest.approx(raw * model.spec.coordinates[i].anatomical_sign, abs=1e-12)
        e = literature.smutz_moment_arms(r.posture).get((r.dof, r.muscle))
        assert (r.smutz_mean_mm is None) == (e is None)
        assert r.sign_opposite == (e is not None and r.model_mm * e.mean_mm < 0)
    assert {(r.muscle, r.dof, r.posture) for r in report.moment_arms} >= set(SEED_SIGN_MISMATCHES)


@pytest.mark.numerics
def test_smutz_check_is_the_literature_moment_arms_through_the_same_map(report):
    model = ThumbModel(load_spec(None))
    for c in report.smutz.comparisons:
        q = model.posture(c.posture)[None]
        mean, _ = model.literature_moment_arms(c.posture)
        k = model.muscle_names.index(c.muscle)
        J3 = model.tip_jacobian(q)[0][:3, :3]  # rows force; columns CMC x2, MCP (the IP joint rigid)
        F = np.linalg.solve(J3.T, mean[:3, k]) * literature.pearlman(c.muscle, c.posture)["FMAX_N"]
        assert np.allclose(c.model_force_N, F, atol=1e-12)
    assert report.smutz.mean_ratio == pytest.approx(np.mean(report.smutz.ratios))


def test_report_reads_the_model_it_is_given(capsys, tmp_path):
    # Move APB's fitted insertion 3 mm: the report must show the forces of this file, not refit.
    spec = load_spec(None)
    apb = spec.muscle("APB")
    pts = tuple(
        replace(p, location_m=tuple(np.add(p.location_m, (0.003, 0.0, 0.0)))) if p.name == "APB-insertion-fitted" else p
        for p in apb.points
    )
    moved = replace(spec, muscles=tuple(replace(m, points=pts) if m.name == "APB" else m for m in spec.muscles))
    write_spec(moved, tmp_path / "moved.toml")
    code, out, _ = run(
        capsys,
        "pathfit",
        "report",
        "--model",
        str(tmp_path / "moved.toml"),
        "-o",
        str(tmp_path / "rep"),
        "--no-figures",
        "--arms",
        "none",
    )
    assert code == 0 and "Smutz 1998" in out
    with open(tmp_path / "rep" / "pathfit.csv", newline="") as fh:
        rows = {(r["muscle"], r["posture"]): r for r in csv.DictReader(fh)}
    model = ThumbModel(read_spec(tmp_path / "moved.toml"))
    F = model.endpoint_forces(model.posture("lateral")[None], map="3x3")[0][:, model.muscle_names.index("APB")] * 10.5
    assert np.allclose([float(rows[("APB", "lateral")][c]) for c in CSV_COLUMNS[2:5]], F, atol=1e-12)
    F0 = ThumbModel(spec).endpoint_forces(model.posture("lateral")[None], map="3x3")[0][:, 4] * 10.5
    assert not np.allclose(F, F0, atol=1e-3)
    assert not (tmp_path / "rep" / "fig4_moment_arms.png").exists()


def test_report_of_the_default_with_the_arms_model(capsys, tmp_path, reference_dir):
    arms = reference_dir / "model" / "Hand_Wrist_Model_for_development.osim"
    code, _, _ = run(capsys, "pathfit", "report", "-o", str(tmp_path), "--no-figures", "--arms", str(arms))
    assert code == 0
    md = (tmp_path / "report.md").read_text()
    assert "ARMS hand-wrist model" in md and "The fit (record beside the model file)" in md
    with open(tmp_path / "moment_arms.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert all(r["arms_mm"] != "" for r in rows)


def test_run_fits_the_chosen_muscles_and_writes_model_and_record(capsys, tmp_path):
    out_file = tmp_path / "fit.toml"
    code, out, _ = run(capsys, "pathfit", "run", "--muscles", "ADPo", "--starts", "1", "-o", str(out_file))
    assert code == 0 and "ADPo" in out
    fitted = read_spec(out_file)
    default = load_spec(None)
    assert (tmp_path / "fit.pathfit.json").is_file()
    for m in default.muscles:
        if m.name != "ADPo":
            assert fitted.muscle(m.name) == m  # exact on purpose: copied through, TOML floats round-trip
    assert fitted.muscle("ADPo").has_path and "Pearlman" in fitted.muscle("ADPo").source


def test_run_from_a_record_rewrites_the_model_without_fitting(capsys, tmp_path):
    from thumbopt.model.default_model import default_model_path
    from thumbopt.pathfit.fitted import read_record, record_path

    out_file = tmp_path / "again.toml"
    code, out, _ = run(
        capsys, "pathfit", "run", "--from-record", str(record_path(default_model_path())), "-o", str(out_file)
    )
    assert code == 0 and "OPP" in out
    # the embedded model was rewritten this way: rewriting it again changes nothing beyond float noise
    assert_same_numbers(read_spec(out_file), load_spec(None), what="spec")
    again, shipped = read_record(out_file), read_record(default_model_path())
    assert again["solution_from"] == shipped["solution_from"] and again["proxies"] == shipped["proxies"]
    assert {m: d["x_mm"] for m, d in again["muscles"].items()} == {m: d["x_mm"] for m, d in shipped["muscles"].items()}


@pytest.mark.parametrize(
    "argv, words",
    [
        (("pathfit", "run", "--from-record", "x.pathfit.json", "--starts", "2"), ["--from-record", "--starts"]),
        (("pathfit", "run", "--from-record", "nowhere.pathfit.json"), ["nowhere.pathfit.json", "not found"]),
        (("pathfit", "run", "--muscles", "FPL"), ["--muscles", "APB"]),
        (("pathfit", "run", "--starts", "0"), ["--starts"]),
        (("pathfit", "report", "--model", "nowhere.toml"), ["nowhere.toml", "file not found"]),
        (("pathfit", "report", "--arms", "nowhere.osim"), ["nowhere.osim", "--arms"]),
    ],
)
def test_bad_input_prints_one_line_and_exits_2(capsys, tmp_path, argv, words):
    code, _, err = run(capsys, *argv, *(["-o", str(tmp_path / "x")] if argv[1] == "report" else []))
    assert code == 2
    assert len(err.strip().splitlines()) == 1
    for w in words:
        assert w in err
