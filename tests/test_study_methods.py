"""Several solution methods in one study (``[[methods]]``, ``studies/methods.toml``) and
``thumbopt study compare``: the same samples for every method, the one solve path, fraction
targets resolved per sample, refusals before any work, fingerprints, the comparison's files."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from support.directions import joined_directions
from support.fake_model import run_cli as run
from thumbopt.errors import ResultsError, SpecError
from thumbopt.problems import load_spec, solve
from thumbopt.study import load_study, run_study
from thumbopt.study.compare import PAIR_COLUMNS, load_comparison
from thumbopt.study.execute import cached_model
from thumbopt.study.sampling import sample_task

REPO = Path(__file__).resolve().parents[1]
SAMPLES = 10
MAX_FORCE = "max_force_tip_torques"
TARGET_TASKS = ("min_stress_squared", "min_activation_squared", "min_max_activation")


def column(table, name):
    a = table.column(name).to_numpy(zero_copy_only=False)
    return a.astype(str) if a.dtype == object else a


def methods_text(samples: int = SAMPLES, **replace_lines: str) -> str:
    """studies/methods.toml with absolute problem paths and ``samples``."""
    text = (REPO / "studies" / "methods.toml").read_text()
    text = text.replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    text = text.replace("samples = 1000", f"samples = {samples}")
    for old, new in replace_lines.items():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def write(tmp_path: Path, text: str, name: str = "methods.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def methods_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("methods")
    spec = load_study(write(tmp, methods_text()))
    run_study(spec, tmp / "a", progress=False)
    return spec, tmp / "a", pq.read_table(tmp / "a" / "samples.parquet")


def test_methods_toml_ships_the_design():
    spec = load_study(REPO / "studies" / "methods.toml")
    assert [c.simulation for c in spec.cells] == [1] and spec.samples == 1000
    assert spec.postures == ("lateral", "opposition") and len(spec.directions) == 5
    by_problem: dict[str, list[str]] = {}
    for m in spec.study_methods():
        by_problem.setdefault(load_spec(m.problem).name, []).append(m.solver)
    assert {"batched-simplex", "highspy", "clarabel", "osqp"} <= set(by_problem[MAX_FORCE])
    assert {"batched-qp", "clarabel"} <= set(by_problem["min_stress_squared"])
    for name in TARGET_TASKS:
        ((target_name, target),) = load_spec(REPO / "problems" / f"{name}.toml").targets
        assert target_name == "target_N" and target.fraction == 0.5 and target.reference.name == MAX_FORCE
        assert name in by_problem


def test_every_method_solves_the_same_samples(methods_run):
    spec, out, table = methods_run
    labels = list(dict.fromkeys(column(table, "method")))
    assert labels == [m.label for m in spec.study_methods()]  # every reference is a listed method here
    assert table.num_rows == len(labels) * 2 * 5 * SAMPLES
    first = column(table, "method") == labels[0]
    for label in labels[1:]:
        rows = column(table, "method") == label
        for name in ("posture", "direction", "sample", "angle_MP_flexion_deg", "max_force_FPL_N", "jacobian_condition"):
            x, y = column(table, name)[rows], column(table, name)[first]
            assert np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), (label, name)
    problem = column(table, "problem")
    assert np.isnan(column(table, "target_N")[problem == MAX_FORCE]).all()
    assert np.isfinite(column(table, "target_N")[np.isin(problem, TARGET_TASKS)]).mean() > 0.99
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["analysis"]["method"] == f"{MAX_FORCE}/batched-simplex"
    assert {m["label"]: m["references"] for m in manifest["methods"]}[f"{TARGET_TASKS[0]}/clarabel"] == {
        "target_N": f"{MAX_FORCE}/batched-simplex"
    }
    # summary.csv and Table 3 are those of the first max-force method's rows alone
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 5 and all(int(r["n_samples"]) == SAMPLES for r in rows)
    with open(out / "methods_summary.csv") as fh:
        assert len(list(csv.DictReader(fh))) == len(labels) * 2 * 5


def test_a_study_and_problems_solve_give_the_same_answers(methods_run):
    """The one solve path: each method's rows of one task are thumbopt.problems.solve on that task's
    C (all directions in one batch, as the study batches them), with that method's solver."""
    spec, _, table = methods_run
    cell, posture = spec.tasks()[1]
    s = sample_task(spec, cell, posture, cached_model(spec.model))
    data = joined_directions(s, spec.directions)
    here = (column(table, "simulation") == cell.simulation) & (column(table, "posture") == posture)
    ok = np.tile(~s.singular, len(spec.directions))
    for m in spec.study_methods():
        direct = solve(load_spec(m.problem), data, solver=m.solver, **m.options_dict)
        rows = here & (column(table, "method") == m.label)
        assert np.array_equal(column(table, "status")[rows][ok], direct.status[ok].astype(str)), m.label
        assert np.array_equal(column(table, "certified")[rows][ok], direct.is_optimal(1e-6)[ok]), m.label
        for name, ref in (
            ("objective", direct.objective),
            ("activation_FPL", direct.activations[:, 3]),
            ("gap", direct.gap),
        ):
            np.testing.assert_allclose(
                column(table, name)[rows][ok], ref[ok], rtol=1e-12, atol=1e-12, err_msg=f"{m.label} {name}"
            )


def test_fraction_targets_are_half_of_each_samples_maximum(methods_run):
    _, _, table = methods_run
    method = column(table, "method")
    ref = method == f"{MAX_FORCE}/batched-simplex"
    for label in [x for x in dict.fromkeys(method) if x.split("/")[0] in TARGET_TASKS]:
        rows = method == label
        target, maximum = column(table, "target_N")[rows], column(table, "force_N")[ref]
        cert_ref = column(table, "certified")[ref]
        np.testing.assert_allclose(target[cert_ref], 0.5 * maximum[cert_ref], rtol=1e-12, atol=1e-12)
        assert np.isnan(target[~cert_ref]).all()
        # each certified answer meets its target force (relative to the largest force of its group)
        cert = column(table, "certified")[rows]
        force = column(table, "force_N")[rows]
        scale = np.nanmax(np.abs(maximum))
        assert np.all(np.abs(force[cert] - target[cert]) <= 1e-6 * np.maximum(np.abs(target[cert]), 1e-4 * scale))


def test_the_max_force_lp_agrees_across_backends(methods_run):
    _, out, _ = methods_run
    cmp = load_comparison([out])
    base = f"{MAX_FORCE}/batched-simplex"
    for other in ("highspy", "clarabel", "osqp"):
        d = cmp.differences(base, f"{MAX_FORCE}/{other}")
        assert d["objective_rel"].size == d["force_rel"].size > 0
        # the two simplex engines agree to 1e-6; an interior-point or first-order answer certified at
        # 1e-6 may lie up to 1e-6 of the scale from the optimum on the other side: 2e-6 apart at most
        assert d["objective_rel"].max() <= (1e-6 if other == "highspy" else 2e-6), other


def test_osqp_is_flagged_and_its_failures_counted(methods_run):
    _, out, table = methods_run
    manifest = json.loads((out / "manifest.json").read_text())
    rec = {m["label"]: m for m in manifest["methods"]}
    osqp = rec[f"{MAX_FORCE}/osqp"]
    assert osqp["first_order"] and not rec[f"{MAX_FORCE}/highspy"]["first_order"]
    rows = column(table, "method") == f"{MAX_FORCE}/osqp"
    assert osqp["n_certified"] == int(column(table, "certified")[rows].sum())
    assert sum(osqp["statuses"].values()) == osqp["problems"] == int(rows.sum())
    timing = {t["method"]: t for t in load_comparison([out]).timings()}[f"{MAX_FORCE}/osqp"]
    assert (
        timing["first_order"]
        and timing["n_not_certified"] == int(rows.sum()) - osqp["n_certified"] - timing["n_singular"]
    )


def test_workers_and_dask_give_the_same_answers(methods_run, tmp_path):
    spec, out, table = methods_run
    run_study(spec, tmp_path / "w", workers=2, executor="process", progress=False)
    tables = [pq.read_table(tmp_path / "w" / "samples.parquet")]
    distributed = pytest.importorskip("dask.distributed", reason="dask.distributed (test extra) is not installed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as c:
        run_study(spec, tmp_path / "d", executor="dask", scheduler=c.scheduler_address, progress=False)
    tables.append(pq.read_table(tmp_path / "d" / "samples.parquet"))
    for other in tables:
        assert other.column_names == table.column_names
        for name in table.column_names:
            x, y = column(table, name), column(other, name)
            if x.dtype.kind == "f":
                np.testing.assert_allclose(y, x, rtol=1e-12, atol=1e-12, err_msg=name)
            else:
                assert np.array_equal(x, y), name


def test_compare_command_writes_the_comparison(methods_run, tmp_path, capsys, monkeypatch):
    spec, out, _ = methods_run
    dest = tmp_path / "cmp"
    status, stdout, err = run(capsys, "study", "compare", str(out), "-o", str(dest))
    assert status == 0, err
    assert "first-order method" in stdout and "max_force_tip_torques/osqp" in stdout
    with open(dest / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    n = len(spec.study_methods())
    assert tuple(rows[0])[: len(PAIR_COLUMNS)] == PAIR_COLUMNS and "mean_activation_FPL_a" in rows[0]
    assert len(rows) == 2 * 5 * n * (n - 1) // 2
    lp = [
        r for r in rows if r["method_a"] == f"{MAX_FORCE}/batched-simplex" and r["method_b"] == f"{MAX_FORCE}/highspy"
    ]
    assert len(lp) == 10 and all(float(r["objective_max_rel_diff"]) <= 1e-6 for r in lp)
    assert all(int(r["n_both_certified"]) <= min(int(r["n_certified_a"]), int(r["n_certified_b"])) for r in rows)
    qp_lp = [r for r in rows if r["problem_a"] != r["problem_b"]]
    assert all(r["objective_max_rel_diff"] == "nan" for r in qp_lp)  # different quantities: not compared
    with open(dest / "methods.csv") as fh:
        assert [r["method"] for r in csv.DictReader(fh)] == [m.label for m in spec.study_methods()]
    assert {"differences.png", "differences.svg", "activation_patterns_sim1.png"} <= {
        p.name for p in (dest / "figures").iterdir()
    }
    for p in (dest / "figures").glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from matplotlib.figure import Figure

    from thumbopt.report import style

    tiny = style.render(Figure(figsize=(0.1, 0.1)))
    monkeypatch.setattr(style, "render", lambda fig, svg=True: tiny)  # the rest checks files, not pixels
    assert run(capsys, "study", "compare", str(out), "-o", str(dest))[0] == 0  # an earlier comparison: rewritten
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    status, _, err = run(capsys, "study", "compare", str(out), "-o", str(foreign))
    assert status == 2 and "[-o]" in err and len(err.strip().splitlines()) == 1


def test_compare_accepts_directories_of_the_same_samples_only(methods_run, tmp_path, capsys):
    spec, out, table = methods_run
    one = re.sub(r"(?s)\[\[methods\]\].*?(?=\[factors\])", "", methods_text())
    one = one.replace("postures =", f'problem = "{REPO}/problems/{MAX_FORCE}.toml"\nsolver = "highspy"\npostures =')
    single = load_study(write(tmp_path, one, "single.toml"))
    assert single.sampling_fingerprint() == spec.sampling_fingerprint() and single.fingerprint() != spec.fingerprint()
    run_study(single, tmp_path / "b", progress=False)
    cmp = load_comparison([out, tmp_path / "b"])
    twin = f"{MAX_FORCE}/highspy@b"
    assert twin in cmp.labels and len(cmp.labels) == len(spec.study_methods()) + 1
    d = cmp.differences(f"{MAX_FORCE}/highspy", twin)
    assert d["force_rel"].size == int(
        column(table, "certified")[column(table, "method") == f"{MAX_FORCE}/highspy"].sum()
    )
    np.testing.assert_allclose(d["objective_rel"], 0.0, atol=1e-12)
    other = load_study(write(tmp_path, methods_text(**{"seed = 20130101": "seed = 7"}), "seed7.toml"))
    run_study(other, tmp_path / "c", progress=False)
    with pytest.raises(ResultsError, match="are not the same draws") as exc:
        load_comparison([out, tmp_path / "c"])
    assert str(tmp_path / "c") in str(exc.value) and str(out) in str(exc.value)
    status, _, err = run(capsys, "study", "compare", str(out), str(tmp_path / "c"), "-o", str(tmp_path / "x"))
    assert status == 2 and "not the same draws" in err and not (tmp_path / "x").exists()


def test_the_report_has_a_solution_methods_section(methods_run, monkeypatch):
    from matplotlib.figure import Figure

    from thumbopt.report import build_report, style

    tiny = style.render(Figure(figsize=(0.1, 0.1)))  # figures are built, but not rendered at full size
    monkeypatch.setattr(style, "render", lambda fig, svg=True: tiny)

    _, out, _ = methods_run
    rep = build_report(out, strict=True)
    section = next(s for s in rep.sections if s.id == "methods")
    captions = [getattr(b, "caption", "") for b in section.blocks]
    assert any(c.startswith("Methods: speed and certification") for c in captions)
    assert {"methods_differences", "methods_activations_sim1"} <= set(rep.figures)
    overview = next(s for s in rep.sections if s.id == "overview")
    rows = next(b for b in overview.blocks if hasattr(b, "rows")).rows
    n = len(load_study(REPO / "studies" / "methods.toml").study_methods())
    assert (
        "methods",
        f"{n} on the same samples (section “Solution methods”); the sections before it are about "
        f"`{MAX_FORCE}/batched-simplex`",
    ) in rows


# ----------------------------------------------------------------------------- refused before any work
METHOD = '[[methods]]\nproblem = "{problem}"\nsolver = "{solver}"\n'


def spec_with(methods: str, top: str = "") -> str:
    text = re.sub(r"(?s)\[\[methods\]\].*?(?=\[factors\])", methods + "\n", methods_text())
    return text.replace("postures =", top + "postures =") if top else text


def m(problem: str = MAX_FORCE, solver: str = "highspy", extra: str = "") -> str:
    return METHOD.format(problem=f"{REPO}/problems/{problem}.toml", solver=solver) + extra


BAD = [
    (
        "unknown solver",
        m() + m(solver="nonesuch"),
        "",
        "methods[1].solver",
        "unknown or unavailable solver backend 'nonesuch'",
    ),
    (
        "LP engine on a QP",
        m() + m("min_stress_squared", "batched-simplex"),
        "",
        "methods[1].solver",
        "backend 'batched-simplex' cannot solve 'min_stress_squared' (QP)",
    ),
    ("problem and methods", m(), f'problem = "{REPO}/problems/{MAX_FORCE}.toml"\n', "problem", "not both"),
    ("same label twice", m() + m(), "", "methods[1]", "two methods are labelled"),
    ("unknown key", m(extra="tolerance = 1e-9\n"), "", "methods[0].tolerance", "unknown key 'tolerance'"),
    ("missing problem", '[[methods]]\nsolver = "highspy"\n', "", "methods[0]", "missing or empty problem"),
    ("missing problem file", m("nonesuch"), "", "methods[0].problem", "problem spec not found"),
    ("option of a bad type", m(extra="options = { presolve = [1] }\n"), "", "methods[0].options", "option 'presolve'"),
    (
        "option the backend does not take",
        m(extra="options = { nonesuch = 1 }\n"),
        "",
        "methods[0].options",
        "does not take these options",
    ),
    ("not an array of tables", "", 'methods = "max_force"\n', "methods", "expected an array of tables"),
]


@pytest.mark.parametrize("name,methods,top,key,fragment", BAD, ids=[b[0] for b in BAD])
def test_bad_methods_are_refused_before_any_work(tmp_path, capsys, name, methods, top, key, fragment):
    path = write(tmp_path, spec_with(methods, top))
    with pytest.raises(SpecError) as exc:
        run_study(load_study(path), tmp_path / "out", progress=False)
    msg = str(exc.value)
    assert f"[{key}]" in msg and fragment in msg and str(path) in msg, msg
    assert not (tmp_path / "out").exists()
    status, _, err = run(capsys, "study", "run", str(path), "-o", str(tmp_path / "out"), "--quiet")
    assert status == 2 and len(err.strip().splitlines()) == 1 and fragment in err
    assert not (tmp_path / "out").exists()


def test_a_bad_method_names_its_line(tmp_path):
    path = write(tmp_path, spec_with(m() + m(solver="nonesuch")))
    text = path.read_text().splitlines()
    with pytest.raises(SpecError) as exc:
        run_study(load_study(path), tmp_path / "out", progress=False)
    assert text[exc.value.line - 1] == 'solver = "nonesuch"'


def test_solver_override_is_for_one_method_specs(tmp_path):
    with pytest.raises(SpecError, match=r"\[--solver\]"):
        load_study(write(tmp_path, methods_text())).with_overrides(solver="highspy")


@pytest.mark.parametrize(
    "target,fragment",
    [
        ('{ fraction_of_max = 1.5, reference = "REF" }', "fraction_of_max must be a number in (0, 1]"),
        ('{ fraction_of_max = 0.0, reference = "REF" }', "fraction_of_max must be a number in (0, 1]"),
        ('{ fraction_of_max = 0.5, reference = "task.toml" }', "leads back"),
    ],
)
def test_bad_targets_are_refused_before_any_work(tmp_path, capsys, target, fragment):
    task = (REPO / "problems" / "min_stress_squared.toml").read_text()
    task = re.sub(
        r"(?m)^target_N = .*$", "target_N = " + target.replace("REF", f"{REPO}/problems/{MAX_FORCE}.toml"), task
    )
    (tmp_path / "task.toml").write_text(task)
    path = write(tmp_path, spec_with(m() + METHOD.format(problem=tmp_path / "task.toml", solver="clarabel")))
    with pytest.raises(SpecError) as exc:
        load_study(path)
    assert "task.toml" in str(exc.value) and "[targets.target_N]" in str(exc.value) and fragment in str(exc.value)
    status, _, err = run(capsys, "study", "run", str(path), "-o", str(tmp_path / "out"), "--quiet")
    assert status == 2 and len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()
    status, _, err = run(capsys, "solve", str(tmp_path / "task.toml"), "--posture", "lateral", "--direction", "palmar")
    assert status == 2 and fragment in err


# ----------------------------------------------------------------------------- fingerprints
def test_the_fingerprint_covers_every_method_and_the_sampling_fingerprint_none(tmp_path):
    base = load_study(write(tmp_path, methods_text(), "a.toml"))
    variants = {
        "solver": methods_text(**{'solver = "clarabel"\n\n[[methods]]': 'solver = "cvxpy:CLARABEL"\n\n[[methods]]'}),
        "options": methods_text(**{'solver = "highspy"\n': 'solver = "highspy"\noptions = { presolve = true }\n'}),
        "a method fewer": re.sub(
            r'\[\[methods\]\]\nproblem = "[^"]*min_max_activation.toml"\nsolver = "batched-simplex"\n',
            "",
            methods_text(),
        ),
    }
    for name, text in variants.items():
        assert text != methods_text(), name
        other = load_study(write(tmp_path, text, "b.toml"))
        assert other.fingerprint() != base.fingerprint(), name
        assert other.sampling_fingerprint() == base.sampling_fingerprint(), name
    assert (
        load_study(write(tmp_path, methods_text(samples=11), "c.toml")).sampling_fingerprint()
        != base.sampling_fingerprint()
    )


def test_the_fingerprint_covers_the_text_of_a_referenced_problem(tmp_path):
    for name in (MAX_FORCE, "min_stress_squared"):
        (tmp_path / f"{name}.toml").write_text((REPO / "problems" / f"{name}.toml").read_text())
    text = f'[[methods]]\nproblem = "{tmp_path}/min_stress_squared.toml"\nsolver = "clarabel"\n'
    spec = load_study(write(tmp_path, spec_with(text), "s.toml"))
    before = spec.fingerprint()
    ref = tmp_path / f"{MAX_FORCE}.toml"
    ref.write_text(ref.read_text().replace("off_axis = 0.17", "off_axis = 0.2"))
    assert spec.fingerprint() != before


def test_resume_refuses_a_changed_method(methods_run, tmp_path):
    import shutil

    spec, out, _ = methods_run
    shutil.copytree(out, tmp_path / "r")
    changed = load_study(write(tmp_path, methods_text(**{'solver = "osqp"': 'solver = "cvxpy:OSQP"'})))
    with pytest.raises(ResultsError, match="made by a different run") as exc:
        run_study(changed, tmp_path / "r", resume=True, progress=False)
    assert "methods: removed max_force_tip_torques/osqp; added max_force_tip_torques/cvxpy:OSQP" in str(exc.value)


# ----------------------------------------------------------------------------- every shipped problem
def _backend_for(problem: Path) -> str:
    from thumbopt.problems import compile_problem

    c = compile_problem(
        load_spec(problem),
        ("force_x", "force_y", "force_z", "torque_z"),
        ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP"),
    )
    return {"LP": "batched-simplex", "QP": "batched-qp"}[c.kind]


@pytest.mark.parametrize("kinematics", ["experimental", "orthogonal"])
def test_every_shipped_problem_runs_in_a_study(tmp_path, kinematics):
    problems = sorted((REPO / "problems").glob("*.toml"))
    runs_here = [p for p in problems if kinematics == "experimental" or p.stem != "max_force"]  # torque.z: 4-DOF only
    methods = "".join(METHOD.format(problem=p, solver=_backend_for(p)) for p in runs_here)
    text = spec_with(methods).replace('kinematics = ["experimental"]', f'kinematics = ["{kinematics}"]')
    spec = load_study(write(tmp_path, text))
    run_study(spec, tmp_path / "out", progress=False)
    table = pq.read_table(tmp_path / "out" / "samples.parquet")
    for p in runs_here:
        rows = column(table, "problem") == p.stem
        assert rows.sum() == 2 * 5 * SAMPLES, p.stem
        solvable = rows & (column(table, "status") != "singular")
        assert column(table, "certified")[solvable].mean() >= 0.95, p.stem
    if kinematics == "orthogonal":
        # max_force.toml limits torque.z, which the orthogonal thumb (torques x and y) does not output
        bad = write(
            tmp_path,
            spec_with(METHOD.format(problem=REPO / "problems" / "max_force.toml", solver="highspy")).replace(
                'kinematics = ["experimental"]', 'kinematics = ["orthogonal"]'
            ),
            "bad.toml",
        )
        with pytest.raises(SpecError, match="torque"):
            run_study(load_study(bad), tmp_path / "bad", progress=False)
        assert not (tmp_path / "bad").exists()
