"""The orthogonal (VC2003) model's options, the unit-free J_s condition, the validity filter, the
new summary columns, the VC2003 specs and the enumeration of VC2003's unstated choices."""

import csv
import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from thumbopt.errors import InputError, SpecError
from thumbopt.model.conditioning import jacobian_condition
from thumbopt.model.orthogonal import OrthogonalThumbModel, bone_lengths_m, hood_moment_arms, posture_deg
from thumbopt.model.thumb import extensor_hood
from thumbopt.study import load_study, run_study
from thumbopt.study.analysis import SUMMARY_COLUMNS, human_forces, summarize
from thumbopt.study.validity import CertifiedSamples, ValeroCuevas2003Validity, filter_of_spec

REPO = Path(__file__).resolve().parents[1]
SOLVER = "highspy"
EIGHT = ("APL", "EPB", "EPL", "FPL", "APB", "ADD", "FPB", "OPP")


def vc2003_postures(posture: str, n: int = 2000, seed: int = 0):
    """VC2003's uniform (mean +- 1 SD) joint angles (rad) and bone lengths (m) of ``posture``."""
    rng = np.random.default_rng(seed)
    mean, sd = posture_deg(posture)
    q = np.radians(mean + sd * rng.uniform(-1, 1, (n, 5)))
    bm, bs = bone_lengths_m()
    return q, bm + bs * rng.uniform(-1, 1, (n, 3))


# ------------------------------------------------------------------ the torque pair
def test_torque_pair_option_selects_rows_and_names_outputs():
    q = OrthogonalThumbModel().posture("opposition")[None]
    full = OrthogonalThumbModel().tip_jacobian(q)
    for pair, rows in ((("x", "y"), [0, 1, 2, 3, 4]), (("y", "z"), [0, 1, 2, 4, 5]), (("x", "z"), [0, 1, 2, 3, 5])):
        o = OrthogonalThumbModel(torque_components=pair)
        assert o.output_names == ("force_x", "force_y", "force_z") + tuple(f"torque_{c}" for c in pair)
        assert np.array_equal(o.selected_jacobian(q), full[:, rows])
    assert OrthogonalThumbModel().torque_components == ("x", "y")  # A6
    with pytest.raises(InputError, match="torque pair"):
        OrthogonalThumbModel(torque_components=("z", "x"))
    with pytest.raises(InputError, match="cmc_order"):
        OrthogonalThumbModel(cmc_order="sideways")


@pytest.mark.parametrize("posture", ["lateral", "opposition"])
def test_x_y_torques_keep_js_well_conditioned_where_y_z_do_not(posture):
    q, bones = vc2003_postures(posture)
    xy = OrthogonalThumbModel(torque_components=("x", "y")).jacobian_condition(q, bones)
    yz = OrthogonalThumbModel(torque_components=("y", "z")).jacobian_condition(q, bones)
    assert xy.max() < 1e3
    assert yz.max() > 1e4  # the abduction block (v_y, w_z) is nearly singular at some samples
    if posture == "lateral":  # both abduction angles 0: (x, z) loses w_y and is singular
        assert np.all(OrthogonalThumbModel(torque_components=("x", "z")).jacobian_condition(q, bones) > 1e12)


def test_y_z_abduction_block_is_near_singular_at_the_key_posture():
    """At key (no abduction) J_s splits into a flexion block (v_x, v_z, w_y) and an abduction block:
    (v_y, w_x) with the x, y pair, (v_y, w_z) with y, z; the second has a determinant near 0."""
    q = OrthogonalThumbModel().posture("key")[None]
    J = OrthogonalThumbModel().tip_jacobian(q)[0]
    ab = [1, 3]  # cmc_abduction, mp_abduction columns
    det_xy = np.linalg.det(J[np.ix_([1, 3], ab)])
    det_yz = np.linalg.det(J[np.ix_([1, 5], ab)])
    assert abs(det_yz) < 0.1 * abs(det_xy)
    flexion = [0, 2, 4]
    assert np.allclose(J[np.ix_([1, 3, 5], flexion)], 0, atol=1e-12) and np.allclose(
        J[np.ix_([0, 2, 4], ab)], 0, atol=1e-12
    )


# ------------------------------------------------------------------ rotation order, abduction side
@pytest.mark.parametrize(
    "options", [{"cmc_order": "abduction_first"}, {"mp_order": "abduction_first"}, {"abduction_moves_tip": "ulnar"}]
)
def test_option_variants_keep_an_exact_jacobian(options):
    o = OrthogonalThumbModel(**options)
    Q = np.random.default_rng(2).uniform(-0.8, 0.8, size=(15, 5))
    J = o.tip_jacobian(Q)
    _, _, _, R = o.frames(Q)
    h = 1e-6
    for j in range(5):
        dq = np.zeros(5)
        dq[j] = h
        v = np.einsum("nji,nj->ni", R, (o.frames(Q + dq)[2] - o.frames(Q - dq)[2]) / (2 * h))
        assert np.abs(v - J[:, :3, j]).max() < 1e-9


def test_rotation_order():
    """Without abduction both orders give the same posture and flexion columns, but the abduction
    axis differs: flexion first tilts it with the joint's flexion, abduction first does not."""
    flex, abd = OrthogonalThumbModel(), OrthogonalThumbModel(cmc_order="abduction_first", mp_order="abduction_first")
    key = flex.posture("key")[None]
    assert np.allclose(flex.frames(key)[2], abd.frames(key)[2], atol=1e-12)
    Jf, Ja = flex.tip_jacobian(key)[0], abd.tip_jacobian(key)[0]
    assert np.allclose(Jf[:, [0, 2, 4]], Ja[:, [0, 2, 4]], atol=1e-12)
    assert not np.allclose(Jf[:, [1, 3]], Ja[:, [1, 3]], atol=1e-3)
    opp = flex.posture("opposition")[None]
    assert not np.allclose(flex.frames(opp)[2], abd.frames(opp)[2], atol=1e-4)


def test_abduction_side():
    z = np.zeros((1, 5))
    assert OrthogonalThumbModel().tip_jacobian(z)[0, 1, 1] < 0  # radial (A11): toward -y
    assert OrthogonalThumbModel(abduction_moves_tip="ulnar").tip_jacobian(z)[0, 1, 1] > 0


# ------------------------------------------------------------------ unit-free condition number
def test_condition_number_is_unit_free_and_detects_singularity():
    q, bones = vc2003_postures("opposition", n=50)
    Js = OrthogonalThumbModel().selected_jacobian(q, bones)
    in_cm = Js.copy()
    in_cm[:, :3] *= 100.0
    assert np.allclose(jacobian_condition(in_cm), jacobian_condition(Js), rtol=1e-9)
    assert not np.allclose(np.linalg.cond(in_cm, p=1), np.linalg.cond(Js, p=1), rtol=0.1)  # the ordinary one is not
    assert jacobian_condition(np.eye(5)[None] * [[1], [2], [3], [4], [5]])[0] == pytest.approx(1.0)
    singular = np.eye(5)[None].copy()
    singular[0, 4] = singular[0, 3]
    assert np.isinf(jacobian_condition(singular)[0]) or jacobian_condition(singular)[0] > 1e15


# ------------------------------------------------------------------ extensor mechanism variants
def test_hood_variants():
    muscles = EIGHT
    rng = np.random.default_rng(3)
    R = rng.normal(size=(4, 5, len(muscles))) * 0.01
    R[:, 4, muscles.index("APB")] = R[:, 4, muscles.index("ADD")] = 0.0
    assert np.array_equal(hood_moment_arms(R, muscles, 4, "none"), R)
    assert np.array_equal(hood_moment_arms(R, muscles, 4, "linear"), extensor_hood(R, muscles, 4))
    full = hood_moment_arms(R, muscles, 4, "full")
    epl = R[:, 4, muscles.index("EPL")]
    assert np.allclose(full[:, 4, muscles.index("APB")], epl) and np.allclose(full[:, 4, muscles.index("ADD")], epl)
    assert np.array_equal(
        np.delete(full, [muscles.index("APB"), muscles.index("ADD")], axis=2),
        np.delete(R, [muscles.index("APB"), muscles.index("ADD")], axis=2),
    )
    with pytest.raises(InputError, match="hood"):
        hood_moment_arms(R, muscles, 4, "floating_net")


# ------------------------------------------------------------------ the validity filter
HUMAN = human_forces()


def test_experimental_ratio_ranges():
    f = ValeroCuevas2003Validity(human=HUMAN)
    lo, hi = f.ratio_range("lateral", "medial")  # (21.3 -+ 7.8) / (65.0 +- 27.9)
    assert lo == pytest.approx(13.5 / 92.9) and hi == pytest.approx(29.1 / 37.1)
    wide = ValeroCuevas2003Validity(human=HUMAN, range_sd=2.0)
    lo2, hi2 = wide.ratio_range("opposition", "palmar")  # 47.8 - 2 x 27.2 < 0; 56.0 - 2 x 34.1 < 0
    assert lo2 == 0.0 and hi2 == float("inf")


def test_filter_on_constructed_samples():
    f = ValeroCuevas2003Validity(human=HUMAN)
    means = {d: HUMAN[("lateral", d)][0] for d in ("palmar", "dorsal", "distal", "medial", "lateral")}
    n = 5
    forces = {d: np.full(n, v) for d, v in means.items()}
    certified = {d: np.ones(n, dtype=bool) for d in forces}
    forces["medial"][1] = 0.0  # zero force in one direction
    forces["medial"][2] = 0.1 * means["medial"]  # medial / distal below the range
    certified["dorsal"][3] = False  # an uncertified LP: force unknown
    forces["distal"][4] = 10.0  # every ratio far above the range
    assert f.valid(forces, certified, "lateral").tolist() == [True, False, False, False, False]
    assert CertifiedSamples().valid(forces, certified, "lateral").all()
    # the non-zero threshold alone
    tiny = {d: np.full(1, 1e-3) for d in forces}
    ones = {d: np.ones(1, dtype=bool) for d in forces}
    assert not f.valid(tiny, ones, "lateral")[0]
    assert ValeroCuevas2003Validity(human=HUMAN, nonzero_N=1e-4, range_sd=50).valid(tiny, ones, "lateral")[0]


def _constructed_table(forces_by_sample: list[dict[str, float]], certified=True) -> pa.Table:
    rows = {
        k: []
        for k in (
            "simulation",
            "kinematics",
            "moment_arms",
            "max_forces",
            "posture",
            "direction",
            "sample",
            "force_N",
            "certified",
            "torque_x_Nm",
            "torque_y_Nm",
            "torque_z_Nm",
            "jacobian_condition",
        )
    }
    for d in ("palmar", "dorsal", "distal", "medial", "lateral"):
        for i, f in enumerate(forces_by_sample):
            for k, v in (
                ("simulation", 8),
                ("kinematics", "orthogonal"),
                ("moment_arms", "literature"),
                ("max_forces", "cadaveric"),
                ("posture", "lateral"),
                ("direction", d),
                ("sample", i),
                ("force_N", f[d]),
                ("certified", certified),
                ("torque_x_Nm", 0.03),
                ("torque_y_Nm", 0.04),
                ("torque_z_Nm", float("nan")),
                ("jacobian_condition", 10.0 + i),
            ):
                rows[k].append(v)
    return pa.table(rows)


def test_summaries_average_only_valid_samples():
    good = {d: HUMAN[("lateral", d)][0] for d in ("palmar", "dorsal", "distal", "medial", "lateral")}
    bad = dict(good, medial=0.5)
    table = _constructed_table([good, bad, good])
    kw = dict(
        directions=("palmar", "dorsal", "distal", "medial", "lateral"),
        postures=("lateral",),
        last_fraction=0.1,
        tolerance=0.02,
        published="valero_cuevas_2003",
    )
    plain = summarize(table, **kw)
    valid = summarize(table, **kw, sample_filter=ValeroCuevas2003Validity(human=HUMAN))
    medial = [r for r in valid.rows if r["direction"] == "medial"][0]
    assert medial["n_valid"] == 2 and medial["force_mean_N"] == pytest.approx(good["medial"])
    assert medial["sample_set"].startswith("valid:valero_cuevas_2003")
    assert [r for r in plain.rows if r["direction"] == "medial"][0]["force_mean_N"] == pytest.approx(
        (2 * good["medial"] + 0.5) / 3
    )
    assert all(r["n_valid"] == 3 and r["sample_set"] == "certified" for r in plain.rows)
    assert valid.table3[0]["n_valid"] == 2 and valid.table3[0]["n_samples"] == 3
    assert medial["tip_torque_magnitude_mean_Nm"] == pytest.approx(0.05)  # |(0.03, 0.04)|
    assert medial["jacobian_condition_median"] == pytest.approx(11.0) and medial["jacobian_condition_max"] == 12.0
    assert medial["published_mean_N"] == 6.2 and medial["published_sd_N"] == 2.4  # VC2003 Table 3 model, key medial
    # exp:model over the means: every valid mean equals the subjects' mean
    assert valid.headline["exp_model_mean"] == pytest.approx(1.0) and valid.headline["n_means"] == 5


def test_filter_of_spec_reads_manifest_dicts():
    assert isinstance(filter_of_spec({}, HUMAN), CertifiedSamples)  # results written before the option
    f = filter_of_spec({"validity": "valero_cuevas_2003", "validity_range_sd": 2.0, "validity_nonzero_N": 0.5}, HUMAN)
    assert isinstance(f, ValeroCuevas2003Validity) and f.range_sd == 2.0 and f.nonzero_N == 0.5


# ------------------------------------------------------------------ specs
def _spec_text(name: str, samples: int) -> str:
    text = (REPO / "studies" / name).read_text().replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    return text.replace("samples = 5000", f"samples = {samples}")


@pytest.mark.parametrize(
    "old,new,key",
    [
        ('torque_components = ["x", "y"]', 'torque_components = ["x", "w"]', "orthogonal.torque_components"),
        ('hood = "linear"', 'hood = "floating"', "orthogonal.hood"),
        ('validity = "valero_cuevas_2003"', 'validity = "strict"', "analysis.validity"),
        ("validity_range_sd = 1.0", "validity_range_sd = -1.0", "analysis.validity_range_sd"),
        ('"distal", "medial", "lateral"]', '"distal", "medial"]', "analysis.validity"),
    ],
)
def test_bad_orthogonal_and_analysis_keys(tmp_path, old, new, key):
    text = _spec_text("valero_cuevas2003.toml", 20)
    assert old in text
    p = tmp_path / "bad.toml"
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(SpecError) as exc:
        load_study(p)
    assert key in str(exc.value) and str(p) in str(exc.value)


def test_vc2003_specs():
    s1 = load_study(REPO / "studies" / "valero_cuevas2003.toml")
    s2 = load_study(REPO / "studies" / "valero_cuevas2003_sim2.toml")
    assert s1.analysis.validity == s2.analysis.validity == "valero_cuevas_2003"
    assert s1.orthogonal.torque_components == s2.orthogonal.torque_components == ("x", "y")
    assert Path(s2.problem).name == "max_force_free_torque.toml" and s2.published == "valero_cuevas_2003_sim2"
    for name in ("wohlman2013", "quick"):
        assert load_study(REPO / "studies" / f"{name}.toml").analysis.validity == "none"


@pytest.fixture(scope="module")
def vc2003_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("vc")
    p = tmp / "vc.toml"
    p.write_text(_spec_text("valero_cuevas2003.toml", 300))
    spec = load_study(p).with_overrides(solver=SOLVER)
    summary = run_study(spec, tmp / "out", progress=False)
    return spec, tmp / "out", summary


def test_vc2003_run_reports_its_valid_share(vc2003_run):
    spec, out, summary = vc2003_run
    with open(out / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == SUMMARY_COLUMNS
    for r in rows:
        assert 0 <= int(r["n_valid"]) <= int(r["n_certified"])
        assert r["sample_set"] == "valid:valero_cuevas_2003:range_sd=1:nonzero_N=0.01"
        assert float(r["tip_torque_magnitude_mean_Nm"]) <= 0.05 * np.sqrt(2) + 1e-6  # both torques limited
        assert 1.0 <= float(r["jacobian_condition_median"]) <= float(r["jacobian_condition_max"]) < 1e3
    m = json.loads((out / "manifest.json").read_text())
    shares = m["analysis"]["samples_averaged"]
    assert set(shares) == {"sim8_lateral", "sim8_opposition"}
    assert all(v["n_samples"] == 300 and 0 <= v["n_valid"] < 300 for v in shares.values())
    assert {a["id"] for a in m["assumptions"]} >= {"A6", "S10"}
    table = pq.read_table(out / "samples.parquet")
    assert "jacobian_condition" in table.column_names and "torque_x_Nm" in table.column_names
    assert np.isnan(table.column("torque_z_Nm").to_numpy()).all()  # x, y pair: no axial torque output


def test_report_recomputes_the_filtered_summary(vc2003_run):
    from thumbopt.report import load_results

    _, out, summary = vc2003_run
    res = load_results(out)
    assert res.inconsistencies == ()
    assert [r["n_valid"] for r in res.summary.rows] == [r["n_valid"] for r in summary.rows]


def test_cli_prints_valid_share_and_headline(tmp_path, capsys):
    from thumbopt.cli import main

    p = tmp_path / "s2.toml"
    p.write_text(_spec_text("valero_cuevas2003_sim2.toml", 40))
    code = main(["study", "run", str(p), "-o", str(tmp_path / "o"), "--solver", SOLVER, "--quiet", "--no-report"])
    out = capsys.readouterr().out
    assert code == 0
    assert "valid samples: sim8 lateral" in out and "VC2003 simulation 2: 1.96 +- 1.28" in out and "0.64 +- 0.28" in out


# ------------------------------------------------------------------ the enumeration
def test_enumeration_scores_configurations(tmp_path):
    from thumbopt.study.vc2003_choices import axis_summary, enumerate_choices

    s1, s2 = tmp_path / "s1.toml", tmp_path / "s2.toml"
    s1.write_text(_spec_text("valero_cuevas2003.toml", 30))
    s2.write_text(_spec_text("valero_cuevas2003_sim2.toml", 30))
    sim1, sim2 = (load_study(p).with_overrides(solver=SOLVER) for p in (s1, s2))
    rows = enumerate_choices(
        sim1,
        sim2,
        axes={"torque_components": (("x", "y"), ("y", "z")), "direction_constraint": ("box", "cone")},
        filters=(None, (1.0, 0.01)),
    )
    assert len(rows) == 2 * 2 * 2
    assert {(r["torque_components"], r["direction_constraint"]) for r in rows} == {
        (t, c) for t in ("xy", "yz") for c in ("box", "cone")
    }
    for r in rows:
        assert 0 <= r["sim1_within_1sd"] <= 10 and r["sim1_score"] >= 0
        assert r["sim1_valid_lateral"] <= 30 and r["sim2_valid_opposition"] <= 30
        if r["validity"] == "off":
            assert r["sim1_valid_lateral"] == 30 and np.isfinite(r["sim1_score"])
    off_box = {r["torque_components"]: r for r in rows if r["validity"] == "off" and r["direction_constraint"] == "box"}
    assert off_box["xy"]["jacobian_condition_max"] < 1e3 < off_box["yz"]["jacobian_condition_max"]
    assert {a["axis"] for a in axis_summary(rows)} >= {"torque_components", "direction_constraint"}


def test_enumeration_refuses_wrong_specs(tmp_path):
    from thumbopt.study.vc2003_choices import enumerate_choices

    s1 = tmp_path / "s1.toml"
    s1.write_text(_spec_text("valero_cuevas2003.toml", 20))
    sim1 = load_study(s1)
    with pytest.raises(SpecError, match="simulation 2"):
        enumerate_choices(sim1, sim1)
