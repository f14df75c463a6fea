"""Study layer: specs, sampling, an end-to-end run, executors, resume, summaries."""

import csv
import json
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from thumbopt.errors import ResultsError, SpecError
from thumbopt.model import load_model
from thumbopt.study import execute as execute_mod
from thumbopt.study import load_study, run_study
from thumbopt.study.analysis import SUMMARY_COLUMNS, TABLE3_COLUMNS, summarize
from thumbopt.study.sampling import sample_task
from thumbopt.study.spec import Cell

REPO = Path(__file__).resolve().parents[1]
SOLVER = "highspy"  # exact, registered everywhere; the batched engine has its own tests


def same_table(a, b) -> bool:
    """Bitwise-equal columns (NaN equal to NaN), same names and order. Exact on purpose: it compares
    runs on the same machine (executors, worker counts, a resumed run), which compute the same bits."""
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x = a.column(name).to_numpy(zero_copy_only=False)
        y = b.column(name).to_numpy(zero_copy_only=False)
        if x.dtype.kind == "f":
            if not np.array_equal(x, y, equal_nan=True):
                return False
        elif not np.array_equal(x, y):
            return False
    return True


def small_spec(tmp_path, samples=20, **replace_lines):
    text = (REPO / "studies" / "quick.toml").read_text()
    text = text.replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    text = text.replace("samples = 300", f"samples = {samples}")
    for old, new in replace_lines.items():
        assert old in text, old
        text = text.replace(old, new)
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return load_study(p).with_overrides(solver=SOLVER)


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("study")
    spec = small_spec(tmp)
    summary = run_study(spec, tmp / "out", progress=False)
    return spec, tmp / "out", summary


def test_shipped_specs_load():
    for name, cells, samples in (("wohlman2013", 8, 5000), ("quick", 8, 300), ("valero_cuevas2003", 1, 5000)):
        s = load_study(REPO / "studies" / f"{name}.toml")
        assert len(s.cells) == cells and s.samples == samples
        assert Path(s.problem).exists()
    s = load_study(REPO / "studies" / "wohlman2013.toml")
    assert sorted(c.simulation for c in s.cells) == list(range(1, 9))


def test_end_to_end_outputs(reference_run):
    spec, out, summary = reference_run
    for f in ("samples.parquet", "summary.csv", "table3.csv", "manifest.json"):
        assert (out / f).exists()
    table = pq.read_table(out / "samples.parquet")
    assert table.num_rows == 16 * 20 * 5
    for c in (
        "kinematics",
        "moment_arms",
        "max_forces",
        "posture",
        "direction",
        "force_N",
        "status",
        "primal_residual",
        "dual_residual",
        "gap",
        "activation_FPL",
    ):
        assert c in table.column_names
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == SUMMARY_COLUMNS and len(rows) == 8 * 2 * 5
    with open(out / "table3.csv") as fh:
        t3 = list(csv.DictReader(fh))
    assert tuple(t3[0]) == TABLE3_COLUMNS and len(t3) == 16
    assert [int(r["simulation"]) for r in t3[::2]] == list(range(1, 9))
    m = json.loads((out / "manifest.json").read_text())
    for k in ("spec", "versions", "seeds", "solver", "timings_s", "machine", "data_sources", "assumptions"):
        assert k in m
    assert {a["id"] for a in m["assumptions"]} >= {"A1", "S1", "S9"}
    # almost every LP of this family is certified optimal
    assert np.mean(table.column("certified").to_numpy()) > 0.99


def test_pathfit_data_is_stored_only_for_fitted_paths_and_never_fails_the_run(monkeypatch):
    """``pathfit.json`` (the report's path-fit figures of the study's model) where every intrinsic
    muscle has a fitted path; none where one has a moment-arm table; a failure to make it is the
    manifest's ``pathfit_figures_error``, not the run's."""
    from dataclasses import replace

    from thumbopt.model import load_spec
    from thumbopt.model.spec import INTRINSIC
    from thumbopt.pathfit import report as pathfit_report
    from thumbopt.study import run as run_mod

    spec = load_spec(None)
    data, why = run_mod._pathfit_data(spec)
    assert why == "" and data == pathfit_report.figure_data(spec)
    one_table = replace(
        spec,
        muscles=tuple(
            replace(m, points=(), wraps=(), moment_arm_table="smutz1998") if m.name == INTRINSIC[0] else m
            for m in spec.muscles
        ),
    )
    assert run_mod._pathfit_data(one_table) == (None, "")

    def broken(spec):
        raise RuntimeError("no figure data")

    monkeypatch.setattr(pathfit_report, "figure_data", broken)
    assert run_mod._pathfit_data(spec) == (None, "RuntimeError: no figure data")


def test_summary_is_recomputable_from_samples(reference_run):
    spec, out, summary = reference_run
    again = summarize(
        pq.read_table(out / "samples.parquet"),
        directions=spec.directions,
        postures=spec.postures,
        last_fraction=spec.last_fraction,
        tolerance=spec.tolerance,
    )
    assert json.dumps(again.table3) == json.dumps(summary.table3)  # NaN-safe equality; same samples, same machine


def test_table3_ratio_convention(reference_run):
    _, _, summary = reference_run
    row = summary.table3[0]
    ratios = [
        r["ratio"] for r in summary.rows if r["simulation"] == row["simulation"] and r["posture"] == row["posture"]
    ]
    assert row["mean_ratio"] == pytest.approx(np.mean(ratios))
    assert row["sd_ratio"] == pytest.approx(np.std(ratios, ddof=1))


@pytest.mark.parametrize("executor,workers", [("process", 2)])
def test_identical_samples_across_executors(reference_run, tmp_path, executor, workers):
    spec, out, _ = reference_run
    run_study(spec, tmp_path / "b", executor=executor, workers=workers, progress=False)
    assert same_table(pq.read_table(tmp_path / "b" / "samples.parquet"), pq.read_table(out / "samples.parquet"))


def test_identical_samples_on_a_dask_cluster(reference_run, tmp_path):
    distributed = pytest.importorskip("dask.distributed", reason="dask.distributed (test extra) is not installed")
    spec, out, _ = reference_run
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        run_study(spec, tmp_path / "d", executor="dask", scheduler=cluster.scheduler_address, progress=False)
    assert same_table(pq.read_table(tmp_path / "d" / "samples.parquet"), pq.read_table(out / "samples.parquet"))


def test_resume_after_interruption_loses_and_repeats_nothing(reference_run, tmp_path, monkeypatch):
    spec, out, _ = reference_run
    calls = []
    crash = {"at": 6}
    real = execute_mod.run_task

    def counting(spec_, cell, posture):
        calls.append((cell.key, posture))
        if len(calls) == crash["at"]:
            raise RuntimeError("simulated crash in the sixth task")
        return real(spec_, cell, posture)

    monkeypatch.setattr(execute_mod, "run_task", counting)
    with pytest.raises(RuntimeError, match="simulated crash"):
        run_study(spec, tmp_path / "r", progress=False)
    done = json.loads((tmp_path / "r" / "progress.json").read_text())["done"]
    assert len(done) == 5
    with pytest.raises(ResultsError, match="--resume"):
        run_study(spec, tmp_path / "r", progress=False)
    calls.clear()
    crash["at"] = -1
    run_study(spec, tmp_path / "r", resume=True, progress=False)
    assert len(calls) == 16 - 5 and not set(calls) & {tuple(d.rsplit("_", 1)) for d in done}
    assert same_table(pq.read_table(tmp_path / "r" / "samples.parquet"), pq.read_table(out / "samples.parquet"))


def test_resume_refuses_a_different_spec(reference_run, tmp_path):
    spec, out, _ = reference_run
    shutil.copytree(out, tmp_path / "x")
    with pytest.raises(ResultsError, match=r"different run \(samples 20 -> 21\)"):
        run_study(spec.with_overrides(samples=21), tmp_path / "x", resume=True, progress=False)


@pytest.mark.parametrize(
    "old,new,key",
    [
        ('moment_arms = ["model", "literature"]', 'moment_arms = ["model", "guessed"]', "factors.moment_arms"),
        ('postures = ["lateral", "opposition"]', 'postures = ["lateral", "tripod"]', "postures"),
        ('"distal", "medial"', '"distal", "upward"', "directions"),
        ("samples = 20", "samples = -5", "samples"),
        ('problem = "', 'problem = "missing/', "problem"),
        ("seed = 20130101", 'seed = 20130101\nmuscles = ["FPL", "XYZ"]', "muscles"),
    ],
)
def test_bad_specs_stop_before_any_work(tmp_path, old, new, key):
    text = (
        (REPO / "studies" / "quick.toml").read_text().replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    )
    text = text.replace("samples = 300", "samples = 20")
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(SpecError) as exc:
        load_study(p)
    msg = str(exc.value)
    assert str(p) in msg
    assert key in msg


def test_unknown_solver_fails_before_work(tmp_path):
    spec = small_spec(tmp_path).with_overrides(solver="nonesuch")

    with pytest.raises(SpecError, match=r"^\[--solver\]: unknown or unavailable solver backend 'nonesuch'"):
        run_study(spec, tmp_path / "o", progress=False)
    assert not (tmp_path / "o").exists()


def test_sampling_is_reproducible_and_streams_differ(tmp_path):
    spec = small_spec(tmp_path, samples=200)
    model = load_model()
    cell = Cell("experimental", "model", "imaging")
    a = sample_task(spec, cell, "lateral", model)
    b = sample_task(spec, cell, "lateral", model)
    assert np.array_equal(a.C, b.C) and np.array_equal(a.q_rad, b.q_rad)  # exact: same seed, same machine
    c = sample_task(spec, Cell("experimental", "model", "cadaveric"), "lateral", model)
    assert not np.array_equal(a.q_rad, c.q_rad)
    # joint angles respect the coordinate ranges
    lo = np.array([x.range_rad[0] for x in model.spec.coordinates])
    hi = np.array([x.range_rad[1] for x in model.spec.coordinates])
    assert (a.q_rad >= lo - 1e-12).all() and (a.q_rad <= hi + 1e-12).all()
    assert (a.max_force_N > 0).all() and (a.pcsa_cm2 > 0).all()


def test_truncation_by_resampling_versus_clipping(tmp_path):
    model = load_model()
    cell = Cell("experimental", "literature", "imaging")
    res = sample_task(small_spec(tmp_path, samples=2000), cell, "lateral", model)
    clip = sample_task(
        small_spec(tmp_path, samples=2000, **{'truncation = "resample"': 'truncation = "clip"'}), cell, "lateral", model
    )
    j = list(res.anatomical_dofs).index("MP_flexion")  # seed lateral: MP flexion 45 deg, the range limit
    assert res.angles_anatomical_deg[:, j].max() <= 45.0 + 1e-9
    assert np.mean(res.angles_anatomical_deg[:, j]) < 40.0  # resampling moves the mean off the limit
    at_limit = np.isclose(clip.angles_anatomical_deg[:, j], 45.0).mean()
    assert 0.4 < at_limit < 0.6  # clipping piles about half the samples on it
    assert res.notes["joint_angle_mean_anatomical_deg"]["MP_flexion"] == pytest.approx(
        np.mean(res.angles_anatomical_deg[:, j]), abs=1e-3
    )


def test_orthogonal_cells_sample_bone_lengths(tmp_path):
    spec = small_spec(tmp_path, samples=100)
    s = sample_task(spec, Cell("orthogonal", "literature", "cadaveric"), "opposition", load_model())
    assert s.C.shape == (100, 5, 9) and s.bone_lengths_m.shape == (100, 3) and (s.bone_lengths_m > 0).all()
    assert s.output_names[-2:] == ("torque_x", "torque_y")  # A6


def test_cli_study_run(tmp_path, capsys):
    from thumbopt.cli import main

    spec_path = tmp_path / "s.toml"
    text = (
        (REPO / "studies" / "quick.toml").read_text().replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    )
    spec_path.write_text(text)
    code = main(
        [
            "study",
            "run",
            str(spec_path),
            "-o",
            str(tmp_path / "o"),
            "--samples",
            "12",
            "--solver",
            SOLVER,
            "--quiet",
            "--no-report",
        ]
    )
    out = capsys.readouterr().out
    assert code == 0 and "Table 3 analog" in out and "experimental/orthogonal" in out and "1.22" in out
    code = main(
        ["study", "run", str(spec_path), "-o", str(tmp_path / "o"), "--samples", "12", "--solver", SOLVER, "--quiet"]
    )
    err = capsys.readouterr().err
    assert code == 2 and "--resume" in err


def test_the_progress_bar_counts_problems_not_only_lps(capsys):
    from thumbopt.study.run import _Progress

    bar = _Progress(30, True)  # a study with an LP and a QP method: 2 x samples x directions problems
    bar.update(15, "sim1 lateral")
    bar.close()
    err = capsys.readouterr().err
    assert "problems" in err and "LP" not in err
