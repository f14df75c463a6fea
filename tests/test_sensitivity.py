"""Global sensitivity: the Ishigami function through the pipeline, a linear function through Morris,
the grouping, the unit-cube mapping to the study's (truncated) distributions, the sampling split,
resume and executor invariance, the spec, the command and the report."""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from scipy import stats

from support.browser import assert_images_decoded, check_in_chromium
from thumbopt.cli import main
from thumbopt.errors import ResultsError, SpecError
from thumbopt.sensitivity import (
    DesignSettings,
    Evaluation,
    Evaluator,
    Ishigami,
    Parameter,
    ParameterSpace,
    Plan,
    ThumbEvaluator,
    ishigami_indices,
    load_sensitivity,
    run_design,
    run_sensitivity,
    standard_quantile,
    thumb_space,
)
from thumbopt.sensitivity import run as run_mod
from thumbopt.study.execute import cached_model
from thumbopt.study.sampling import (
    BaseVariates,
    _truncated_variates,
    draw_variates,
    sample_task,
    samples_from_variates,
    task_distributions,
    task_seed,
)

REPO = Path(__file__).resolve().parents[1]


def same_table(a, b) -> bool:
    """Equal columns (floats bitwise, NaN equal to NaN), same names and order. Exact on purpose: it
    compares runs on the same machine (worker counts, a resumed run), which compute the same bits."""
    if a.column_names != b.column_names or a.num_rows != b.num_rows:
        return False
    for name in a.column_names:
        x, y = (t.column(name).to_numpy(zero_copy_only=False) for t in (a, b))
        if not (np.array_equal(x, y, equal_nan=True) if x.dtype.kind == "f" else np.array_equal(x, y)):
            return False
    return True


def tiny_spec(tmp: Path, samples: int = 16, chunk: int = 8, extra: str = "", **design) -> Path:
    """studies/sobol.toml on a copy of wohlman2013.toml solved by highspy, with few base samples."""
    study = (REPO / "studies" / "wohlman2013.toml").read_text()
    study = study.replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    study = study.replace('solver = "batched-simplex"', 'solver = "highspy"')
    (tmp / "study.toml").write_text(study)
    text = (REPO / "studies" / "sobol.toml").read_text()
    text = text.replace('study = "wohlman2013.toml"', 'study = "study.toml"')
    for key, value in {"samples": samples, "chunk": chunk, "bootstrap": 50, **design}.items():
        text, n = re.subn(rf"(?m)^{key} = \S+", f"{key} = {json.dumps(value)}", text)
        assert n == 1, key
    p = tmp / "sens.toml"
    p.write_text(text + extra)
    return p


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """A tiny run of the shipped spec, in this process; the result and its directory."""
    tmp = tmp_path_factory.mktemp("sens")
    spec = load_sensitivity(tiny_spec(tmp))
    return spec, run_sensitivity(spec, tmp / "out"), tmp / "out"


# ------------------------------------------------------------------------------ analytic functions
def ishigami_plan(grouping="parameter", samples=1024, **kw) -> Plan:
    s = DesignSettings(samples=samples, chunk=samples // 4, bootstrap=300, grouping=grouping, seed=7, **kw)
    return Plan("ishigami", s, Ishigami(grouping), f"ishigami-{grouping}-{samples}-{kw}")


def read_csv(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_ishigami_through_the_pipeline(tmp_path):
    result = run_design(ishigami_plan(), tmp_path / "out")
    exact = ishigami_indices()
    rows = {r["parameter"]: r for r in read_csv(tmp_path / "out" / "sobol.csv")}
    assert set(rows) == {"x1", "x2", "x3"}
    for x, (s1, st) in exact.items():
        r = {k: float(v) for k, v in rows[x].items() if k not in ("posture", "direction", "parameter")}
        # the estimate is within 0.05 of the closed form and within 2 half-widths of its interval
        assert abs(r["S1"] - s1) <= max(0.05, 2 * r["S1_conf"]) and abs(r["S1"] - s1) <= 0.05, (x, r, s1)
        assert abs(r["ST"] - st) <= 0.05, (x, r, st)
        assert 0 < r["S1_conf"] < 0.15 and 0 < r["ST_conf"] < 0.15
    checks = result.final[0].checks
    assert checks["sum_S1_ok"] and checks["ST_ge_S1_ok"]
    conv = read_csv(tmp_path / "out" / "convergence.csv")
    assert sorted({int(r["samples"]) for r in conv}) == [256, 512, 1024]
    # x3 acts only through its interaction with x1: S1 near 0, ST near 0.24
    assert float(rows["x3"]["S1"]) < 0.05 < 0.15 < float(rows["x3"]["ST"])


def test_ishigami_groups_add_up(tmp_path):
    """Grouped {x1, x3}: its first-order index holds the x1-x3 interaction (S1 = ST = S1_1 + S_13)."""
    run_design(ishigami_plan("kind"), tmp_path / "out")
    rows = {
        r["parameter"]: {k: float(v) for k, v in r.items() if k in ("S1", "ST")}
        for r in read_csv(tmp_path / "out" / "sobol.csv")
    }
    exact = ishigami_indices()
    assert set(rows) == {"x13", "x2"}
    assert abs(rows["x13"]["S1"] - exact["x1"][1]) <= 0.05 and abs(rows["x13"]["ST"] - exact["x1"][1]) <= 0.05
    assert abs(rows["x2"]["S1"] - exact["x2"][0]) <= 0.05


@dataclass(frozen=True)
class Linear:
    """f = sum c_i z_i, z_i uniform on [-1, 1] (an Evaluator): Morris effects are known exactly."""

    c: tuple[float, ...] = (3.0, -1.0, 0.0)
    name = "linear"
    stream = 5
    contexts = ("here",)
    outputs = ("f",)
    value_label = "value"

    def space(self, context):
        return ParameterSpace(
            tuple(Parameter(f"z{i}", "z", f"z{i}", "x", (i,), "uniform") for i in range(len(self.c))), "parameter"
        )

    def describe(self):
        return {"kind": "linear", "c": list(self.c)}

    def evaluate(self, context, unit):
        f = self.space(context).standard(unit) @ np.array(self.c)
        return Evaluation({"f": f}, {"f": np.ones(f.size, bool)}, {"f": np.full(f.size, "optimal")})


def test_morris_elementary_effects_of_a_linear_function(tmp_path):
    assert isinstance(Linear(), Evaluator)
    s = DesignSettings(method="morris", trajectories=20, chunk=5, bootstrap=100, levels=4, seed=3)
    run_design(Plan("linear", s, Linear(), "lin"), tmp_path / "out")
    rows = {
        r["parameter"]: {k: float(v) for k, v in r.items() if k not in ("posture", "direction", "parameter")}
        for r in read_csv(tmp_path / "out" / "morris.csv")
    }
    # a step of levels / (2 (levels - 1)) = 2/3 in u moves z by 2 (L - 1) / L * 2/3 = 1: effect = c / (2/3)
    for i, c in enumerate(Linear().c):
        r = rows[f"z{i}"]
        assert r["mu_star"] == pytest.approx(1.5 * abs(c), abs=1e-9)
        assert r["mu"] == pytest.approx(1.5 * c, abs=1e-9) and r["sigma"] == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------------------------ mapping and groups
def test_standard_quantile_is_the_truncated_distribution():
    rng = np.random.default_rng(0)
    u = rng.uniform(size=40000)
    for a, b in ((-np.inf, np.inf), (-8.17, 0.0), (-1.97, 2.76), (0.5, 3.0), (-3.0, -1.2)):
        z = standard_quantile(u, "normal", a, b)
        assert z.min() >= a and z.max() <= b
        ref = stats.truncnorm(a, b)
        assert abs(z.mean() - ref.mean()) < 4 * ref.std() / math.sqrt(u.size)
        assert z.var() == pytest.approx(ref.var(), rel=0.03)
        # monotone in u (a quantile function)
        order = np.argsort(u)
        assert np.all(np.diff(z[order]) >= 0)
    zu = standard_quantile(u, "uniform", -0.4, 3.0)
    assert zu.min() >= -0.4 and zu.max() <= 1.0 and zu.mean() == pytest.approx(0.3, abs=0.01)
    assert standard_quantile(np.array([0.0, 1.0]), "normal").tolist() == pytest.approx([-7.034, 7.034], abs=1e-3)
    # clip truncation: the untruncated quantile (the mapping to parameters clips)
    assert standard_quantile(np.array([0.01]), "normal", 0.0, 1.0, "clip")[0] == pytest.approx(stats.norm.ppf(0.01))
    with pytest.raises(SpecError):
        standard_quantile(u[:3], "uniform", 2.0, 3.0)


@pytest.mark.parametrize("distribution", ["normal", "uniform"])
def test_mapping_matches_the_resampling_sampler(distribution):
    """KS test: unit values through the inverse CDF against the study's truncation by resampling,
    for a half-range (the lateral MP flexion, mean at its limit) and an asymmetric range."""
    rng = np.random.Generator(np.random.PCG64(1))
    mean, sd = np.array([45.0, 20.0]), np.array([10.4, 8.5])
    lo, hi = np.array([-10.0, -5.0]), np.array([45.0, 55.0])
    z_mc, redrawn = _truncated_variates(rng, mean, sd, lo, hi, 20000, distribution, "resample")
    assert redrawn > 0
    u = np.random.default_rng(2).uniform(size=20000)
    for j in range(2):
        a, b = (lo[j] - mean[j]) / sd[j], (hi[j] - mean[j]) / sd[j]
        z = standard_quantile(u, distribution, a, b)
        assert stats.ks_2samp(z, z_mc[:, j]).pvalue > 1e-3
        x = mean[j] + sd[j] * z
        assert x.min() >= lo[j] and x.max() <= hi[j]


def test_design_angles_match_the_study_samples(tmp_path):
    """End to end through the thumb mapping: unit rows to sampled joint angles (lateral posture,
    MP flexion mean on its limit) against the study's Monte Carlo samples (KS test, bounds)."""
    spec = load_sensitivity(tiny_spec(tmp_path))
    ev = ThumbEvaluator(spec)
    model = cached_model(spec.study.model)
    d = ev.distributions("lateral")
    space = thumb_space(d, "parameter")
    n = 3000
    unit = np.random.default_rng(4).uniform(size=(n, len(space.parameters)))
    s = samples_from_variates(d, space.to_variates(unit, BaseVariates.nominal(d, n)), model)
    mc = sample_task(replace(spec.study, samples=n), spec.cell, "lateral", model)
    for j, dof in enumerate(s.anatomical_dofs):
        a, b = s.angles_anatomical_deg[:, j], mc.angles_anatomical_deg[:, j]
        if np.ptp(b) == 0:  # CMC abduction: SD 0 at the key posture, not a parameter
            assert np.all(a == b[0]), dof
            continue
        assert stats.ks_2samp(a, b).pvalue > 1e-3, dof
        assert a.min() >= d.angle_lo_deg[j] and a.max() <= d.angle_hi_deg[j]
    assert abs(s.pcsa_cm2.mean(axis=0) - mc.pcsa_cm2.mean(axis=0)).max() < 0.1 * d.pcsa_mean_cm2.max()
    nothing = replace(spec.study, vary=("bone_lengths",))
    with pytest.raises(SpecError, match="nothing varies"):
        thumb_space(task_distributions(nothing, spec.cell, "lateral", model), "muscle").salib_problem()


def test_sample_task_is_the_draw_then_the_mapping(tmp_path):
    spec = load_sensitivity(tiny_spec(tmp_path)).study
    model = cached_model(spec.model)
    cell = spec.cells[0]
    spec = replace(spec, samples=50)
    a = sample_task(spec, cell, "lateral", model)
    dists = task_distributions(spec, cell, "lateral", model)
    v = draw_variates(dists, np.random.Generator(np.random.PCG64(task_seed(spec, cell, "lateral"))), 50)
    b = samples_from_variates(dists, v, model)
    np.testing.assert_allclose(b.C, a.C, rtol=1e-12, atol=0)
    np.testing.assert_allclose(b.q_rad, a.q_rad, rtol=1e-12)
    # every variate 0: every parameter at its mean
    n = samples_from_variates(dists, BaseVariates.nominal(dists, 3), model)
    np.testing.assert_allclose(n.angles_anatomical_deg[0], dists.angle_mean_deg)
    np.testing.assert_allclose(n.pcsa_cm2[0], dists.pcsa_mean_cm2)


def test_grouping_of_simulation_1(tmp_path):
    spec = load_sensitivity(tiny_spec(tmp_path))
    ev = ThumbEvaluator(spec)
    muscles = spec.study.muscles
    d = ev.distributions("lateral")
    by = {g: thumb_space(d, g) for g in ("parameter", "muscle", "kind")}
    assert by["parameter"].groups == by["parameter"].names
    # lateral: CMC abduction has SD 0 (VC2003 key posture), so it is not a parameter
    assert by["muscle"].group_names == (
        ("joint_angle_CMC_flexion", "joint_angle_MP_flexion", "joint_angle_IP_flexion")
        + tuple(f"moment_arms_{m}" for m in muscles)
        + tuple(f"max_force_{m}" for m in muscles)
        + ("extensor_hood_APB", "extensor_hood_ADPo")
    )
    assert by["kind"].group_names == ("joint_angles", "moment_arms", "max_forces", "extensor_hood")
    # every moment-arm parameter is a Holzbaur DOF with a Smutz SD; MP abduction is not a DOF here
    ma = [p for p in by["parameter"].parameters if p.kind == "moment_arms"]
    assert ma and all(d.moment_arm_sd_m[p.index] > 0 and "MP_abduction" not in p.name for p in ma)
    assert "joint_angle_CMC_abduction" in thumb_space(ev.distributions("opposition"), "muscle").group_names
    # no hood parameters without a half width; orthogonal kinematics adds bones and MP abduction
    assert "extensor_hood" not in thumb_space(replace(d, hood_half_width=0.0), "kind").group_names
    study = spec.study
    orth = replace(
        study, factors={"kinematics": ("orthogonal",), "moment_arms": ("literature",), "max_forces": ("cadaveric",)}
    )
    do = task_distributions(orth, orth.cells[0], "opposition", cached_model(study.model))
    so = thumb_space(do, "muscle")
    assert {"bone_length_metacarpal", "joint_angle_MP_abduction"} <= set(so.group_names)
    assert any(p.name.startswith("moment_arm_MP_abduction_") for p in so.parameters)


def test_each_parameter_moves_only_its_own_quantity(tmp_path):
    spec = load_sensitivity(tiny_spec(tmp_path))
    ev = ThumbEvaluator(spec)
    model = cached_model(spec.study.model)
    d = ev.distributions("lateral")
    space = thumb_space(d, "parameter")
    base = np.full((1, len(space.parameters)), 0.5)
    ref = samples_from_variates(d, space.to_variates(base, BaseVariates.nominal(d, 1)), model)
    muscles = spec.study.muscles
    for name, check in (
        ("max_force_FPL", lambda s: np.flatnonzero(s.max_force_N[0] != ref.max_force_N[0])),
        ("angle_IP_flexion", lambda s: np.flatnonzero(s.angles_anatomical_deg[0] != ref.angles_anatomical_deg[0])),
    ):
        u = base.copy()
        u[0, space.names.index(name)] = 0.9
        s = samples_from_variates(d, space.to_variates(u, BaseVariates.nominal(d, 1)), model)
        changed = check(s)
        assert changed.tolist() == ([muscles.index("FPL")] if name.startswith("max") else [3]), name
    # the hood: APB's IP moment arm moves by 0.569 x 0.2 x (z = 0.8) x EPL's IP moment arm
    u = base.copy()
    u[0, space.names.index("hood_APB")] = 0.9
    s = samples_from_variates(d, space.to_variates(u, BaseVariates.nominal(d, 1)), model)
    ip, apb, epl = model.ip_index, muscles.index("APB"), muscles.index("EPL")
    delta = s.moment_arms_m[0] - ref.moment_arms_m[0]
    assert np.count_nonzero(delta) == 1
    assert delta[ip, apb] == pytest.approx(d.hood_nominal[apb] * 0.2 * 0.8 * ref.moment_arms_m[0, ip, epl], rel=1e-9)
    assert d.hood_nominal[apb] == pytest.approx(0.569, abs=1e-3)


# ------------------------------------------------------------------------------ the thumb run
def test_thumb_run_outputs(reference):
    spec, result, out = reference
    for f in ("samples.parquet", "sobol.csv", "convergence.csv", "by_kind.csv", "manifest.json"):
        assert (out / f).is_file(), f
    rows = read_csv(out / "sobol.csv")
    assert tuple(rows[0]) == ("posture", "direction", "parameter", "S1", "S1_conf", "ST", "ST_conf")
    groups = {p: ThumbEvaluator(spec).space(p).group_names for p in spec.postures}
    assert len(rows) == sum(len(g) for g in groups.values()) * len(spec.directions)
    table = pq.read_table(out / "samples.parquet")
    assert table.num_rows == sum(16 * (len(g) + 2) for g in groups.values())
    for c in (
        "posture",
        "row",
        "block",
        "role",
        "palmar_force_N",
        "palmar_certified",
        "palmar_status",
        "palmar_primal_residual",
        "angle_MP_flexion_deg",
        "max_force_FPL_N",
        "hood_fraction_APB",
        "u_max_force_FPL",
        "moment_arm_ip_flexion_APB_mm",
    ):
        assert c in table.column_names, c
    m = json.loads((out / "manifest.json").read_text())
    assert m["fingerprint"] == spec.fingerprint() and m["method"] == "sobol"
    assert {a["id"] for a in m["assumptions"]} >= {"S11", "S12"}
    cert = m["certification"]
    assert all(v["blocks"] == 16 and v["kept"] + v["dropped"] == 16 for v in cert.values())
    # only certified rows: every kept row of the palmar output is certified in the table
    lat = table.filter(pc.equal(table["posture"], "lateral"))
    assert lat.column("palmar_certified").to_numpy().mean() > 0.9
    # the A and B rows map the design's unit values through the study's truncated ranges
    mp = lat.column("angle_MP_flexion_deg").to_numpy()
    assert mp.max() <= 45.0 + 1e-9


def test_identical_across_workers(reference, tmp_path):
    spec, _, out = reference
    run_sensitivity(spec, tmp_path / "w2", workers=2)
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(tmp_path / "w2" / "samples.parquet"))
    assert (out / "sobol.csv").read_text() == (tmp_path / "w2" / "sobol.csv").read_text()


def test_resume_after_interruption(reference, tmp_path, monkeypatch):
    spec, _, out = reference
    calls: list[str] = []
    real = run_mod.run_chunk

    def flaky(plan, chunk, context):
        calls.append(f"{chunk.key}_{context}")
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(plan, chunk, context)

    monkeypatch.setattr(run_mod, "run_chunk", flaky)
    with pytest.raises(KeyboardInterrupt):
        run_sensitivity(spec, tmp_path / "r")
    assert len(list((tmp_path / "r" / "tasks").glob("*.parquet"))) == 2
    with pytest.raises(ResultsError, match="--resume"):
        run_sensitivity(spec, tmp_path / "r")
    calls.clear()
    monkeypatch.setattr(run_mod, "run_chunk", lambda *a: (calls.append(f"{a[1].key}_{a[2]}"), real(*a))[1])
    run_sensitivity(spec, tmp_path / "r", resume=True)
    assert len(calls) == 2  # 4 chunks in all (2 postures x 2), 2 done before
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(tmp_path / "r" / "samples.parquet"))
    assert (out / "sobol.csv").read_text() == (tmp_path / "r" / "sobol.csv").read_text()
    other = spec.with_overrides(seed=5)
    with pytest.raises(ResultsError, match="different run"):
        run_sensitivity(other, tmp_path / "r", resume=True)


def test_another_seed_gives_another_design(reference, tmp_path):
    spec, _, out = reference
    a = run_mod.plan_of(spec).design("lateral")[1].unit
    b = run_mod.plan_of(spec.with_overrides(seed=9)).design("lateral")[1].unit
    assert a.shape == b.shape and not np.allclose(a, b)
    assert np.array_equal(a, run_mod.plan_of(spec).design("lateral")[1].unit)


def test_uncertified_rows_drop_whole_blocks():
    from thumbopt.sensitivity.analysis import kept_blocks, sobol_output

    groups = ("g1", "g2")
    rng = np.random.default_rng(0)
    y = rng.normal(size=64 * 4)
    cert = np.ones(y.size, bool)
    cert[5] = False  # block 1 (rows 4..7)
    assert kept_blocks(cert, 4).tolist() == [True, False] + [True] * 62
    s = DesignSettings(samples=64, bootstrap=20, max_dropped_fraction=0.05)
    r = sobol_output(groups, y, cert, s, n_blocks=64, seed=1, context="c", output="o")
    assert (r.n_blocks, r.n_kept, r.dropped) == (64, 63, 1)
    cert[::4] = False
    with pytest.raises(ResultsError, match="max_dropped_fraction"):
        sobol_output(groups, y, cert, s, n_blocks=64, seed=1, context="c", output="o")


# ------------------------------------------------------------------------------ spec and command
@pytest.mark.parametrize(
    "old,new,key",
    [
        ("simulation = 1", "simulation = 9", "simulation"),
        ('study = "study.toml"', 'study = "nope.toml"', "study"),
        ('method = "sobol"', 'method = "fast"', "design.method"),
        ("samples = 16", "samples = 100", "design.samples"),
        ('grouping = "muscle"', 'grouping = "organ"', "design.grouping"),
        ("half_width = 0.2", "half_width = 0.5", "extensor_hood.half_width"),
        ("chunk = 8", 'chunk = "8"', "design.chunk"),
    ],
)
def test_bad_specs_stop_before_any_work(tmp_path, old, new, key):
    p = tiny_spec(tmp_path)
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new))
    with pytest.raises(SpecError) as exc:
        load_sensitivity(p)
    assert exc.value.key == key and exc.value.line


def test_cli_run_and_bad_input(tmp_path, capsys):
    p = tiny_spec(tmp_path, samples=16, chunk=16)
    assert (
        main(
            [
                "sensitivity",
                "run",
                str(p),
                "-o",
                str(tmp_path / "o"),
                "--method",
                "morris",
                "--samples",
                "4",
                "--quiet",
                "--no-report",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "top groups by mu*" in out and (tmp_path / "o" / "morris.csv").is_file()
    assert main(["sensitivity", "run", str(p), "-o", str(tmp_path / "x"), "--samples", "12", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "power of 2" in err[0]
    assert main(["sensitivity", "report", str(tmp_path / "nowhere")]) == 2


# ------------------------------------------------------------------------------ report
WRITE_AND_LIST_IMPORTS = """
import json, sys
from thumbopt.report.sensitivity import write_sensitivity_report
path = write_sensitivity_report(sys.argv[1], strict=True)
bad = sorted(m for m in sys.modules if m.split('.')[0] in ('cvxpy', 'highspy', 'clarabel', 'osqp')
             or m.startswith(('thumbopt.solvers', 'thumbopt.problems')))
print(json.dumps({"path": str(path), "imported": bad}))
"""
SECTIONS = (
    "overview",
    "indices",
    "top",
    "kinds",
    "reading",
    "convergence",
    "checks",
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


@pytest.fixture(scope="module")
def report_dir(reference):
    _, _, out = reference
    proc = subprocess.run(
        [sys.executable, "-c", WRITE_AND_LIST_IMPORTS, str(out)], capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    rec = json.loads(proc.stdout.strip().splitlines()[-1])
    assert rec["imported"] == []  # reports never import solvers or problems
    return Path(rec["path"]).parent


def test_report_sections_figures_and_numbers(reference, report_dir):
    spec, result, _ = reference
    html_text = (report_dir / "report.html").read_text()
    ids = re.findall(r'<section id="([^"]+)"', html_text)
    assert tuple(ids) == SECTIONS
    assert "could not be made" not in html_text
    assert not re.search(r'(src|href)="(?!data:|#)', html_text)  # self-contained
    names = {p.stem for p in (report_dir / "figures").glob("*.png")}
    assert names == {f"{k}_{p}" for k in ("indices", "convergence") for p in spec.postures}
    # the top group named in the report is the stored one
    top = max(result.final[0].rows, key=lambda r: r["ST"])
    assert f"{top['parameter']} ({top['ST']:.2f} ± {top['ST_conf']:.2f}" in html_text
    md = (report_dir / "report.md").read_text()
    assert all((report_dir / link).is_file() for link in re.findall(r"\]\((figures/[^)]+)\)", md))


def test_report_renders_in_headless_chromium(report_dir, tmp_path):
    check = check_in_chromium(report_dir / "report.html", tmp_path)
    assert check["title"].startswith("Sensitivity report:")
    assert check["sections"] == len(SECTIONS) and check["resources"] == []
    assert_images_decoded(check, report_dir)
