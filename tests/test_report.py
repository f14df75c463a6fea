"""Study reports: a tiny stored study, report files and sections, self-containment, Markdown links,
numbers against the summaries, layers (no solver imports), bad directories, the path-fit hook,
isolation of a failing part, and the page in headless Chromium."""

from __future__ import annotations

import base64
import csv
import json
import re
import shutil
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from types import ModuleType

import pytest
from matplotlib.figure import Figure

from support.browser import assert_images_decoded, check_in_chromium
from thumbopt.cli import main
from thumbopt.errors import ResultsError
from thumbopt.report import ReportWarning, build_report, load_results, pathfit_figures, pathfit_hook, write_report
from thumbopt.report import content as content_mod
from thumbopt.report import figures as figures_mod
from thumbopt.report import style as style_mod
from thumbopt.report.results import REQUIRED_FILES

REPO = Path(__file__).resolve().parents[1]
SECTION_IDS = (
    "overview",
    "fig3",
    "table3",
    "factors",
    "convergence",
    "activations",
    "forcesets",
    "solvers",
    "methods",
    "pathfit",
    "manifest",
    "versions",
    "machine",
    "timings",
    "sampling",
    "model",
    "data-sources",
    "assumptions",
    "manifest-json",
)


def tiny_spec(tmp: Path) -> Path:
    """quick.toml cut to two cells (sim 1 and sim 3: kinematics varies) and 12 samples, solved by highspy, with
    the feasible-force-set option (a coarse map)."""
    text = (REPO / "studies" / "quick.toml").read_text()
    text = text.replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    for old, new in (("samples = 300", "samples = 12"), ('solver = "batched-simplex"', 'solver = "highspy"')):
        assert old in text
        text = text.replace(old, new)
    text = re.sub(r"(?m)^moment_arms = \[.*\]", 'moment_arms = ["model"]', text)
    text = re.sub(r"(?m)^max_forces = \[.*\]", 'max_forces = ["imaging"]', text)
    text += "\n[forcesets]\nmap_step_deg = 30\n"
    p = tmp / "tiny.toml"
    p.write_text(text)
    return p


SOLVER_MODULES = ("cvxpy", "highspy", "clarabel", "osqp")
#: What a report's own process never needs: numba and what it loads (the model's compiled kernels, which
#: only the path-fit figures use, in their own child), scipy, the study runner, and pandas (which pyarrow
#: imports when a Python value is converted to Arrow or a column by its own ``to_numpy``).
KERNEL_MODULES = ("numba", "llvmlite", "scipy", "pandas")
KERNEL_THUMBOPT_MODULES = ("thumbopt._jit", "thumbopt.model.thumb", "thumbopt.study.run", "thumbopt.forcesets.sets")
#: Writes the report in a fresh interpreter (with two workers: the path-fit figures and the others in
#: forked children, on any number of cores) through the command line's parser, and prints the
#: solver/problem modules and the kernel modules it imported.
WRITE_AND_LIST_IMPORTS = f"""
import json, sys
import thumbopt.cli, thumbopt.report as r
from thumbopt.report.parallel import FigurePool
thumbopt.cli.build_parser()
workers = int(sys.argv[2]) if len(sys.argv) > 2 else 2
out = sys.argv[3] if len(sys.argv) > 3 else None
path = r.write_report(sys.argv[1], out, strict=True, svg=True, workers=workers)
bad = sorted(m for m in sys.modules if m.split('.')[0] in {SOLVER_MODULES!r}
             or m.startswith(('thumbopt.solvers', 'thumbopt.problems')))
kernels = sorted(m for m in sys.modules if m.split('.')[0] in {KERNEL_MODULES!r} or m in {KERNEL_THUMBOPT_MODULES!r})
print(json.dumps({{"path": str(path), "imported": bad, "kernels": kernels, "forked": FigurePool(2).parallel}}))
"""


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    """A stored tiny study (made by the CLI), and its report written by a fresh interpreter that must
    not import the solver or problem layers (recorded in ``study / 'imports.json'``)."""
    tmp = tmp_path_factory.mktemp("report")
    out = tmp / "results"
    assert main(["study", "run", str(tiny_spec(tmp)), "-o", str(out), "--quiet", "--no-report"]) == 0
    proc = subprocess.run(
        [sys.executable, "-c", WRITE_AND_LIST_IMPORTS, str(out)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    (tmp / "imports.json").write_text(proc.stdout.strip().splitlines()[-1])
    return out


@pytest.fixture
def fast_render(monkeypatch):
    """Figures are still built, but rendered to a constant tiny PNG/SVG (for tests of options, not pixels)."""
    fig = Figure(figsize=(0.1, 0.1))
    png, vector, size = style_mod.render(fig)
    monkeypatch.setattr(style_mod, "render", lambda f, svg=True: (png, vector if svg else None, size))


def figure_names(report_dir: Path) -> set[str]:
    return {p.stem for p in (report_dir / "figures").glob("*.png")}


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs: list[dict] = []
        self.tags: set[str] = set()
        self.hrefs: list[str] = []
        self.ids: list[str] = []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.add(tag)
        if tag == "img":
            self.imgs.append(a)
        if "href" in a:
            self.hrefs.append(a["href"])
        if "src" in a and tag != "img":
            self.hrefs.append(a["src"])
        if "id" in a:
            self.ids.append(a["id"])


def parse(html_text: str) -> _Page:
    p = _Page()
    p.feed(html_text)
    return p


# --------------------------------------------------------------------------------- the report files
def test_report_files(study):
    html_path = study / "report" / "report.html"
    assert html_path.exists() and (study / "report" / "report.md").exists()
    names = figure_names(study / "report")
    assert {
        "fig3_sim1",
        "fig3_all_cells",
        "table3",
        "factor_effects",
        "convergence_lateral",
        "convergence_opposition",
        "activations_sim1",
        "forceset_mean_sim1",
        "forceset_volumes",
        "forceset_map_sim1_lateral",
        "forceset_map_sim1_opposition",
    } <= names
    for n in names:  # (the fixture's report was written with svg=True)
        assert (study / "report" / "figures" / f"{n}.svg").read_bytes().lstrip().startswith((b"<?xml", b"<svg"))
        assert (study / "report" / "figures" / f"{n}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_study_run_calls_this_report_writer():
    from thumbopt.commands.study import _report_writer

    assert _report_writer() is write_report


def test_required_sections_and_no_problems(study):
    page = parse((study / "report" / "report.html").read_text())  # written with strict=True: no part failed
    assert [i for i in page.ids if i in SECTION_IDS] == list(SECTION_IDS)
    md = (study / "report" / "report.md").read_text()
    assert "could not be made" not in md
    for title in (
        "Fig. 3 analog",
        "Table 3 analog",
        "Factor effects",
        "Convergence",
        "Muscle activation patterns",
        "Solvers",
        "Path-fit figures",
        "Manifest",
        "Versions",
        "Data sources",
        "Assumptions",
        "Timings",
        "Machine",
    ):
        assert f"## {title}" in md or f"### {title}" in md or title in md, title


def test_html_is_self_contained(study):
    text = (study / "report" / "report.html").read_text()
    page = parse(text)
    assert not page.tags & {"script", "link", "iframe", "object", "embed"}
    assert all(h.startswith("#") for h in page.hrefs), page.hrefs
    assert "http://" not in text.split("<details>")[0] and "https://" not in text.split("<details>")[0]
    names = figure_names(study / "report")
    assert len(page.imgs) == len(names)
    for img in page.imgs:
        assert img["src"].startswith("data:image/png;base64,")
        png = base64.b64decode(img["src"].split(",", 1)[1])
        assert png == (study / "report" / "figures" / f"{img['data-figure']}.png").read_bytes()
        assert img["alt"]


def test_markdown_references_existing_files(study):
    md_path = study / "report" / "report.md"
    links = re.findall(r"\]\(([^)#][^)]*)\)", md_path.read_text())
    assert links
    for link in links:
        assert (md_path.parent / link).exists(), link
    images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md_path.read_text())
    assert {Path(i).stem for i in images} == figure_names(study / "report")


def test_numbers_are_the_stored_summaries(study):
    res = load_results(study)
    assert res.inconsistencies == ()
    md = (study / "report" / "report.md").read_text()
    with open(study / "table3.csv") as fh:
        for row in csv.DictReader(fh):
            ours = f"{float(row['mean_ratio']):.2f} ± {float(row['sd_ratio']):.2f}"
            assert ours in md
            if row["published_mean_ratio"] not in ("nan", ""):
                assert f"{float(row['published_mean_ratio']):.2f} ± {float(row['published_sd_ratio']):.2f}" in md
    manifest = json.loads((study / "manifest.json").read_text())
    k = manifest["factor_effects"]["kinematics"]
    assert f"{k['lateral']:.2f}" in md and f"{k['both']:.2f}" in md
    assert "| 3.2 |" in md  # the seed's stated kinematics effect beside ours
    assert "One solver: `highspy`" in md
    # the stored human reference appears beside the simulation (palmar, lateral pinch: VC2003 51.9 +- 20.4 N)
    assert "51.9 ± 20.4" in md


def test_stale_summary_is_reported(study, tmp_path, fast_render):
    d = tmp_path / "r"
    d.mkdir()
    for f in REQUIRED_FILES:
        shutil.copy(study / f, d / f)
    rows = list(csv.DictReader(open(d / "table3.csv")))
    rows[0]["mean_ratio"] = "9.99"
    with open(d / "table3.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    res = load_results(d)
    assert len(res.inconsistencies) == 1 and "table3.csv" in res.inconsistencies[0]
    rep = build_report(res, strict=True)
    assert any("table3.csv" in b.text for b in rep.sections[0].blocks if hasattr(b, "text"))


# ------------------------------------------------------------------------------------ options
def test_cell_selection_and_stale_figures(study, tmp_path, fast_render):
    out = tmp_path / "rep"
    write_report(study, out, cells="all", strict=True)
    assert {"fig3_sim1", "fig3_sim3", "activations_sim3"} <= figure_names(out)
    write_report(study, out, cells=[3], strict=True)
    names = figure_names(out)
    assert "fig3_sim3" in names and "fig3_sim1" not in names and "activations_sim1" not in names
    with pytest.raises(ResultsError, match="simulation 5 is not in this study"):
        build_report(study, cells=[5])
    assert main(["report", str(study), "-o", str(tmp_path / "x"), "--cell", "7"]) == 2


def test_svg_files_are_written_and_linked_exactly_when_asked_for(study, tmp_path, capsys):
    out = tmp_path / "rep"
    assert main(["report", str(study), "-o", str(out)]) == 0
    pngs = figure_names(out)
    assert pngs and not list((out / "figures").glob("*.svg"))
    html_text, md = (out / "report.html").read_text(), (out / "report.md").read_text()
    assert ".svg" not in html_text and ".svg" not in md
    assert main(["report", str(study), "-o", str(out), "--svg"]) == 0
    assert {p.stem for p in (out / "figures").glob("*.svg")} == pngs == figure_names(out)
    html_text, md = (out / "report.html").read_text(), (out / "report.md").read_text()
    assert html_text.count("<code>.svg</code>") == len(pngs)
    linked = set(re.findall(r"\(figures/([a-z0-9_-]+)\.svg\)", md))
    assert linked == pngs
    for n in linked:
        assert (out / "figures" / f"{n}.svg").read_bytes().lstrip().startswith((b"<?xml", b"<svg"))
    assert main(["report", str(study), "-o", str(out)]) == 0  # without --svg again: the SVGs it wrote are removed
    assert not list((out / "figures").glob("*.svg")) and figure_names(out) == pngs
    assert ".svg" not in (out / "report.md").read_text()


def _sleeps(*a, **k):
    import time

    time.sleep(60)


@pytest.mark.skipif(not content_mod.FigurePool(2).parallel, reason="figures are made in this process here")
def test_a_figure_that_hangs_is_stopped_and_reported(study, tmp_path, monkeypatch, capsys, fast_render):
    import time

    monkeypatch.setattr(figures_mod, "activation_heatmap", _sleeps)
    monkeypatch.setattr(
        content_mod, "pathfit_figures", lambda m, **k: pathfit_hook.PathfitFigures(absent_reason="a test")
    )
    t = time.monotonic()
    assert main(["report", str(study), "-o", str(tmp_path / "rep"), "--timeout", "5"]) == 1
    assert time.monotonic() - t < 45  # not the minute the figure sleeps
    err = capsys.readouterr().err
    problems = [line for line in err.splitlines() if line.startswith("thumbopt: report problem:")]
    assert len(problems) == 1 and re.fullmatch(
        r"thumbopt: report problem: figure `activations_sim1` could not be made: (thumbopt\.report\.parallel\.)?"
        r"FigureTimeout: the process making it did not finish within 5 s \(stopped\)",
        problems[0],
    ), problems
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "activations_sim1" not in figure_names(tmp_path / "rep") and "did not finish within 5 s" in page
    assert "fig3_sim1" in figure_names(tmp_path / "rep")


def test_solver_comparison_on_the_same_samples(study, tmp_path, fast_render):
    rep = build_report(study, compare=[study], strict=True)
    assert "solver_agreement" in rep.figures
    md_blocks = [b for s in rep.sections if s.id == "solvers" for b in s.blocks]
    table = next(b for b in md_blocks if getattr(b, "caption", "").startswith("Per-sample force differences"))
    assert all(r[3] == "0.00e+00" for r in table.rows)  # the same answers (the study compared with itself)
    other = tmp_path / "other"
    other.mkdir()
    for f in REQUIRED_FILES:
        shutil.copy(study / f, other / f)
    m = json.loads((other / "manifest.json").read_text())
    m["sampling_fingerprint"] = "0000000000000000"
    (other / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ResultsError, match="different spec"):
        build_report(study, compare=[other])


# ------------------------------------------------------------------------------------- layers
def test_report_never_imports_solvers_or_problems(study):
    record = json.loads((study.parent / "imports.json").read_text())
    assert Path(record["path"]) == study / "report" / "report.html"
    assert record["imported"] == []
    # and no module of the package names them in an import statement
    import ast

    for path in (REPO / "thumbopt" / "report").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            for n in names:
                assert not n.startswith(("thumbopt.solvers", "thumbopt.problems") + SOLVER_MODULES), (path, n)


def test_report_process_never_imports_numba(study):
    """The report's own process reads the results, builds the sections and writes the files without
    numba (nor the model's kernels, scipy, the study runner or pandas): only the path-fit figures of
    results without their stored data use the model's compiled path kernel, and they are drawn in a
    forked child (with the data, no process of the report imports numba: the test below)."""
    record = json.loads((study.parent / "imports.json").read_text())
    if not record["forked"]:
        pytest.skip(
            "figures are made in forked children on Linux only; here the path-fit figures load numba in-process"
        )
    assert (study / "report" / "figures" / "pathfit_fig4_moment_arms.png").exists()  # drawn in the child
    assert record["kernels"] == []
    assert not {"numba", "cvxpy", "thumbopt.solvers"} & set(record["imported"] + record["kernels"])


def test_figures_never_use_pyplot():
    """Figures are matplotlib Figure objects rendered by Agg/SVG: no pyplot, no GUI backend."""
    import ast

    for path in (REPO / "thumbopt" / "report").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                assert not any("pyplot" in a.name for a in node.names), path
            if isinstance(node, ast.ImportFrom):
                assert "pyplot" not in (node.module or "") and not any(a.name == "pyplot" for a in node.names), path


# --------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("missing", REQUIRED_FILES)
def test_missing_file_is_a_typed_error_naming_it(study, tmp_path, missing, capsys):
    d = tmp_path / "r"
    d.mkdir()
    for f in REQUIRED_FILES:
        if f != missing:
            shutil.copy(study / f, d / f)
    with pytest.raises(ResultsError, match=re.escape(missing)):
        load_results(d)
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("thumbopt: error:") and missing in err[0]


def test_other_bad_directories(study, tmp_path, capsys):
    with pytest.raises(ResultsError, match="no such results directory"):
        load_results(tmp_path / "absent")
    d = tmp_path / "r"
    d.mkdir()
    for f in REQUIRED_FILES:
        shutil.copy(study / f, d / f)
    (d / "manifest.json").write_text("{not json")
    with pytest.raises(ResultsError, match=r"manifest\.json.*not valid JSON"):
        load_results(d)
    (d / "manifest.json").write_text(json.dumps({"spec": {"name": "x"}}))
    with pytest.raises(ResultsError, match=r"spec\.postures"):
        load_results(d)
    shutil.copy(study / "manifest.json", d / "manifest.json")
    import pyarrow.parquet as pq

    pq.write_table(pq.read_table(study / "samples.parquet").drop(["certified"]), d / "samples.parquet")
    with pytest.raises(ResultsError, match=r"samples\.parquet.*'certified'"):
        load_results(d)
    (d / "samples.parquet").write_bytes(b"not parquet")
    assert main(["report", str(d)]) == 2
    assert "samples.parquet" in capsys.readouterr().err


def test_summary_of_an_older_version_says_so(study, tmp_path, capsys):
    d = tmp_path / "r"
    d.mkdir()
    for f in REQUIRED_FILES:
        shutil.copy(study / f, d / f)
    lines = (study / "summary.csv").read_text(encoding="utf-8").splitlines()
    header = lines[0].split(",")
    drop = {header.index("n_valid"), header.index("sample_set")}
    kept = [",".join(v for i, v in enumerate(line.split(",")) if i not in drop) for line in lines]
    (d / "summary.csv").write_text("\n".join(kept) + "\n", encoding="utf-8")
    with pytest.raises(ResultsError, match=r"summary\.csv.*missing column 'n_valid' \(and 1 more\).*another thumbopt"):
        load_results(d)
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "summary.csv" in err[0]


# ----------------------------------------------------------------------------------- path fit
def _unfitted(manifest: dict) -> dict:
    m = json.loads(json.dumps(manifest))
    for k in pathfit_hook.INTRINSIC:
        m["model"]["moment_arms_of_muscles"][k] = "table:smutz1998"
    return m


def test_pathfit_section_says_why_it_is_absent(study):
    m = _unfitted(json.loads((study / "manifest.json").read_text()))
    out = pathfit_figures(m)
    assert not out.figures and "no fitted path for 5 of the 5 intrinsic muscles" in out.absent_reason


def test_pathfit_figures_of_the_default_model_are_in_the_report(study):
    m = json.loads((study / "manifest.json").read_text())
    assert all(m["model"]["moment_arms_of_muscles"][k] == "path" for k in pathfit_hook.INTRINSIC)
    out = pathfit_figures(m)
    assert [f[0] for f in out.figures] == ["fig5_endpoint_forces", "fig4_moment_arms"] and out.problem == ""
    md = (study / "report" / "report.md").read_text()
    for name in ("fig5_endpoint_forces", "fig4_moment_arms"):
        assert f"figures/pathfit_{name}.png" in md
        assert (study / "report" / "figures" / f"pathfit_{name}.png").exists()


def test_pathfit_figures_are_drawn_from_the_studys_data_without_numba(study, tmp_path):
    """The study stored the path-fit figures' data of its model (``pathfit.json``); a report drawn
    all in one process (any system) then imports neither numba nor the model's kernels."""
    from thumbopt.model import load_spec
    from thumbopt.pathfit.report import figure_data
    from thumbopt.study.store import PATHFIT_FILE

    assert pathfit_hook.DATA_FILE == PATHFIT_FILE == "pathfit.json"  # (the reader's name and the writer's)
    stored = json.loads((study / "pathfit.json").read_text())
    assert stored == json.loads(json.dumps(figure_data(load_spec(None))))
    assert "pathfit.json" in json.loads((study / "manifest.json").read_text())["outputs"]
    proc = subprocess.run(
        [sys.executable, "-c", WRITE_AND_LIST_IMPORTS, str(study), "1", str(tmp_path / "rep")],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads(proc.stdout.strip().splitlines()[-1])
    assert record["kernels"] == [] and record["imported"] == []
    md = (tmp_path / "rep" / "report.md").read_text()
    assert "Drawn by `thumbopt.pathfit.report.figures_from_data` from the study's `pathfit.json`" in md
    for name in ("fig5_endpoint_forces", "fig4_moment_arms"):
        assert (tmp_path / "rep" / "figures" / f"pathfit_{name}.png").exists()


@pytest.mark.parametrize("damage", ["missing", "not json", "not the data", "a wrong vector"])
def test_pathfit_figures_without_usable_stored_data_come_from_the_model(study, tmp_path, damage):
    """Results of an earlier version (no ``pathfit.json``) or a damaged one: the figures are drawn from
    the model file, with a note saying why where the file is there but unusable."""
    d = tmp_path / "r"
    shutil.copytree(study, d, ignore=shutil.ignore_patterns("report", "tasks"))
    f = d / "pathfit.json"
    if damage == "missing":
        f.unlink()
    elif damage == "not json":
        f.write_text("{")
    elif damage == "not the data":
        f.write_text(json.dumps({"format": "something else"}))
    else:
        data = json.loads(f.read_text())
        data["forces"][0]["model_force_N"] = [1.0, 2.0]
        f.write_text(json.dumps(data))
    m = json.loads((d / "manifest.json").read_text())
    calls = []

    def load(manifest):
        from thumbopt.model import load_model

        calls.append("model")
        return load_model(None)

    out = pathfit_figures(m, results_dir=d, model_loader=load)
    assert [f[0] for f in out.figures] == ["fig5_endpoint_forces", "fig4_moment_arms"] and not out.problem
    assert calls == ["model"] and "the study's model file" in out.source
    if damage == "missing":
        assert out.notes == ()
    else:
        assert len(out.notes) == 1 and "pathfit.json" in out.notes[0] and "drawn from the model file" in out.notes[0]
    # and the stored data, where usable, is what is drawn: no model loaded
    if damage == "missing":
        shutil.copy(study / "pathfit.json", f)
        out = pathfit_figures(m, results_dir=d, model_loader=lambda _m: 1 / 0)
        assert len(out.figures) == 2 and "pathfit.json" in out.source and out.notes == ()


def _fitted(manifest: dict) -> dict:
    m = json.loads(json.dumps(manifest))
    for k in pathfit_hook.INTRINSIC:
        m["model"]["moment_arms_of_muscles"][k] = "path"
    return m


def test_pathfit_hook_interface(study, monkeypatch, fast_render):
    m = _fitted(json.loads((study / "manifest.json").read_text()))
    # the model has paths; without a provider module the section says so
    provider, why = pathfit_hook._provider()
    if provider is None:
        out = pathfit_figures(m)
        assert not out.figures and "thumbopt.pathfit.report" in out.absent_reason

    def provider(model):
        fig = Figure(figsize=(4, 3))
        fig.subplots().plot([0, 1], [0, 1])
        return [("fig4_moment_arms", fig, "Fitted moment arms beside Smutz 1998")]

    out = pathfit_figures(m, provider=provider, model_loader=lambda _m: "model")
    assert [f[0] for f in out.figures] == ["fig4_moment_arms"] and out.problem == ""
    out = pathfit_figures(m, provider=lambda model: [("Bad Name", None, "")], model_loader=lambda _m: "model")
    assert not out.figures and out.problem
    out = pathfit_figures(m, provider=lambda model: 1 / 0, model_loader=lambda _m: "model")
    assert "ZeroDivisionError" in out.problem

    # wired through the package module the report looks for, into a whole report
    fake = ModuleType("thumbopt.pathfit.report")
    fake.figures = provider
    monkeypatch.setitem(sys.modules, "thumbopt.pathfit.report", fake)
    monkeypatch.setattr(pathfit_hook.importlib.util, "find_spec", lambda name: object())
    monkeypatch.setattr(pathfit_hook, "_load_model", lambda manifest: "model")
    res = load_results(study)
    res = type(res)(**{**res.__dict__, "manifest": m})
    rep = build_report(res, strict=True)
    assert "pathfit_fig4_moment_arms" in rep.figures


# ----------------------------------------------------------------------------------- isolation
def test_a_failing_figure_is_reported_not_fatal(study, tmp_path, monkeypatch, capsys, fast_render):
    def broken(*a, **k):
        raise RuntimeError("boom")

    monkeypatch.setattr(figures_mod, "activation_heatmap", broken)
    with pytest.raises(RuntimeError, match="boom"):
        build_report(study, strict=True)
    with pytest.warns(ReportWarning, match="activations_sim1"):
        path = write_report(study, tmp_path / "rep")
    html_text = path.read_text()
    assert "could not be made: RuntimeError: boom" in html_text
    assert "fig3_sim1" in figure_names(tmp_path / "rep") and "activations_sim1" not in figure_names(tmp_path / "rep")
    assert main(["report", str(study), "-o", str(tmp_path / "cli")]) == 1
    assert "could not be made" in capsys.readouterr().err
    assert content_mod.figs is figures_mod


def test_the_report_is_the_same_made_in_children_or_in_one_process(study):
    one = build_report(study, workers=1, strict=True)
    many = build_report(study, workers=2, strict=True)  # in forked children where the system forks safely
    assert list(one.figures) == list(many.figures) and one.problems == many.problems == ()
    for name, f in one.figures.items():
        g = many.figures[name]
        assert (f.png, f.svg, f.size_px, f.caption, f.alt) == (g.png, g.svg, g.size_px, g.caption, g.alt), name
    assert one.sections == many.sections


# ----------------------------------------------------------------------------- headless Chromium
def test_report_renders_in_headless_chromium(study, tmp_path):
    report_dir = study / "report"
    check = check_in_chromium(report_dir / "report.html", tmp_path)
    assert check["title"].startswith("Study report:")
    assert check["sections"] == len(SECTION_IDS)
    assert check["resources"] == []  # nothing fetched: every figure is inline
    assert_images_decoded(check, report_dir)


# ----------------------------------------------------------------------------------- the benchmark
def test_bench_report_times_both_ways_and_each_figure(study, capsys):
    from thumbopt.bench.report import PHASES, TARGET_S, format_report

    assert main(["bench", "report", "--results", str(study), "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rows"] == load_results(study).table.num_rows and out["target_seconds"] == TARGET_S
    for key in ("one_process", "parallel"):
        (run,) = out[key]["runs"]
        assert set(run["phases_seconds"]) == set(PHASES) and all(v >= 0.0 for v in run["phases_seconds"].values())
        # (the phases, exit included, divide the wall time between them)
        assert sum(run["phases_seconds"].values()) == pytest.approx(run["wall_seconds"], rel=1e-9)
        assert run["cpu_seconds"] > 0.0
        assert run["files_mb"] > 0.0
    figs = out["one_process"]["runs"][0]["figures_seconds"]
    assert {"fig3_sim1", "activations_sim1", "convergence_* (every posture, one job)"} <= set(figs)
    assert "pathfit (both figures, one job)" in figs and out["parallel"]["runs"][0]["figures_seconds"] == {}
    assert out["meets_target"] == (out["parallel"]["best_wall_seconds"] < TARGET_S)
    text = format_report(out)
    assert "target: thumbopt report on these results" in text and ("NOT met" in text) != out["meets_target"]


def test_bench_report_refuses_a_directory_without_results(tmp_path, capsys):
    assert main(["bench", "report", "--results", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "samples.parquet" in err


def test_the_path_fit_figures_import_no_fit():
    code = (
        "import sys\n"
        "import thumbopt.pathfit.report, thumbopt.pathfit.figures\n"
        "from thumbopt.pathfit import PathfitReport, build_report\n"
        "before = {m for m in ('scipy.optimize', 'scipy.stats', 'thumbopt.pathfit.fit') if m in sys.modules}\n"
        "from thumbopt.pathfit import run_fit, FitOptions\n"
        "print(sorted(before), 'scipy.optimize' in sys.modules, callable(run_fit))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["[]", "True", "True"]
    import thumbopt.pathfit as pathfit

    with pytest.raises(AttributeError, match="no_such_name"):
        pathfit.no_such_name  # noqa: B018
