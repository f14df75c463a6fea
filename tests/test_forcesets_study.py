"""The study option [forcesets]: spec validation, the stored per-sample summaries (equal to the
study's LPs where they should be), the map, the mean-parameter sets, resume, and the report
section without the option."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from thumbopt.cli import main
from thumbopt.errors import SpecError
from thumbopt.forcesets import FIXED_NAMES, SEED_DIRECTIONS, feasible_sets, lonlat_grid
from thumbopt.forcesets.study import ForceSetOptions
from thumbopt.study import load_study

REPO = Path(__file__).resolve().parents[1]


def tiny(tmp: Path, extra: str = "", samples: int = 16) -> Path:
    """quick.toml cut to sims 1 and 3 (both kinematics), highspy, with ``extra`` appended."""
    text = (
        (REPO / "studies" / "quick.toml").read_text().replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    )
    text = text.replace("samples = 300", f"samples = {samples}").replace(
        'solver = "batched-simplex"', 'solver = "highspy"'
    )
    text = re.sub(r"(?m)^moment_arms = \[.*\]", 'moment_arms = ["model"]', text)
    text = re.sub(r"(?m)^max_forces = \[.*\]", 'max_forces = ["imaging"]', text)
    p = tmp / "tiny.toml"
    p.write_text(text + extra)
    return p


def cols(path: Path, names=None) -> dict[str, np.ndarray]:
    t = pq.read_table(path, columns=names)
    return {k: t.column(k).to_numpy(zero_copy_only=False) for k in t.column_names}


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("fsstudy")
    out = tmp / "out"
    assert (
        main(
            [
                "study",
                "run",
                str(tiny(tmp, "\n[forcesets]\nmap_step_deg = 30\nmap_samples = 10\n")),
                "-o",
                str(out),
                "--quiet",
                "--no-report",
            ]
        )
        == 0
    )
    return out


@pytest.mark.parametrize(
    "table, key",
    [
        ("[forcesets]\nnope = 1\n", "forcesets.nope"),
        ("[forcesets]\ntorque_limit_Nm = -1\n", "forcesets.torque_limit_Nm"),
        ("[forcesets]\noff_axis = 'x'\n", "forcesets.off_axis"),
        ("[forcesets]\nmap_step_deg = 7\n", "forcesets.map_step_deg"),
        ("[forcesets]\nmap_samples = 0\n", "forcesets.map_samples"),
    ],
)
def test_bad_options_are_spec_errors(tmp_path, capsys, table, key):
    p = tiny(tmp_path, "\n" + table)
    with pytest.raises(SpecError, match=re.escape(key)):
        load_study(p)
    assert main(["study", "run", str(p), "-o", str(tmp_path / "o"), "--quiet"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_the_option_and_the_fingerprint(tmp_path):
    plain = load_study(tiny(tmp_path))
    assert plain.forcesets is None and "forcesets" not in plain.to_dict()
    on = plain.with_overrides(forcesets=True)
    assert on.forcesets == ForceSetOptions() and on.fingerprint() != plain.fingerprint()
    inf = load_study(tiny(tmp_path, "\n[forcesets]\ntorque_limit_Nm = inf\n"))
    assert inf.forcesets.torque_limit_Nm == np.inf and inf.to_dict()["forcesets"]["torque_limit_Nm"] == "inf"


def test_stored_summaries(study):
    spec = json.loads((study / "manifest.json").read_text())
    assert {"forcesets.parquet", "forcesets_map.parquet", "forcesets_sets.json"} <= set(spec["outputs"])
    m = spec["forcesets"]
    assert m["options"]["map_step_deg"] == 30 and m["counts"]["ok"] == 4 * 16
    f = cols(study / "forcesets.parquet")
    assert len(f["sample"]) == 4 * 16 and set(f["status"]) == {"ok"} and f["chebyshev_certified"].all()
    assert all(f"support_{n}_N" in f for n in FIXED_NAMES) and all(f"cone_max_{d}_N" in f for d in SEED_DIRECTIONS)
    assert (f["volume_N3"] > 0).all() and ((f["seed_hull_share"] > 0) & (f["seed_hull_share"] <= 1 + 1e-9)).all()
    # the set's maximum within the cone is the study's LP optimum, sample by sample
    s = cols(study / "samples.parquet", ["simulation", "posture", "direction", "sample", "force_N", "certified"])
    for d in SEED_DIRECTIONS:
        for sim in (1, 3):
            for p in ("lateral", "opposition"):
                sel = (s["simulation"] == sim) & (s["posture"] == p) & (s["direction"] == d) & s["certified"]
                fsel = (f["simulation"] == sim) & (f["posture"] == p)
                cone = f[f"cone_max_{d}_N"][fsel][s["sample"][sel]]
                lp = s["force_N"][sel]
                assert np.abs(cone - lp).max() <= 1e-6 * max(1.0, np.abs(lp).max())
                assert (
                    f[f"support_{dict(palmar='+x', dorsal='-x', medial='+y', lateral='-y', distal='-z')[d]}_N"][fsel]
                    >= f[f"cone_max_{d}_N"][fsel] - 1e-9
                ).all()
    assert (f["max_force_any_N"] >= f["support_-z_N"] - 1e-9).all()


def test_map_and_mean_sets(study):
    mp = cols(study / "forcesets_map.parquet")
    lon, lat = lonlat_grid(30)
    assert len(mp["lon_deg"]) == 4 * lon.size * lat.size and (mp["n_samples"] == 10).all()
    assert (mp["support_p05_N"] <= mp["support_p50_N"] + 1e-12).all() and (
        mp["cone_mean_N"] <= mp["support_mean_N"] + 1e-9
    ).all()
    sets = json.loads((study / "forcesets_sets.json").read_text())
    assert len(sets) == 4
    # the mean-parameter set is the sampling with nothing varied
    from dataclasses import replace

    from thumbopt.study.execute import cached_model
    from thumbopt.study.sampling import sample_task

    spec = load_study(Path(json.loads((study / "manifest.json").read_text())["spec"]["path"]))
    cell = spec.cells[0]
    s = sample_task(replace(spec, samples=1, vary=()), cell, "lateral", cached_model("default"))
    ref = feasible_sets(s.C, 0.05)[0]
    got = sets[f"{cell.key}_lateral"]
    assert got["volume_N3"] == pytest.approx(ref.volume_N3, rel=1e-9) and len(got["vertices_N"]) == len(ref.vertices_N)
    assert set(got["cone_max_seed_N"]) == set(SEED_DIRECTIONS)


def test_resume_rebuilds_missing_forceset_files(study, tmp_path):
    out = tmp_path / "copy"
    shutil.copytree(study, out)
    spec_path = json.loads((out / "manifest.json").read_text())["spec"]["path"]
    victim = next((out / "tasks" / "forcesets").glob("*_map.parquet"))
    victim.unlink()
    before = cols(out / "forcesets.parquet")["volume_N3"]
    assert main(["study", "run", spec_path, "-o", str(out), "--resume", "--quiet", "--no-report"]) == 0
    assert victim.exists()
    assert np.allclose(cols(out / "forcesets.parquet")["volume_N3"], before, rtol=1e-12)


def test_report_section_without_the_option(tmp_path):
    from thumbopt.report import build_report

    out = tmp_path / "plain"
    assert main(["study", "run", str(tiny(tmp_path, samples=10)), "-o", str(out), "--quiet", "--no-report"]) == 0
    assert not (out / "forcesets.parquet").exists()
    rep = build_report(out, strict=True)
    sec = next(s for s in rep.sections if s.id == "forcesets")
    assert "without the feasible-force-set option" in sec.blocks[0].text
