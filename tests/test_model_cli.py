"""``thumbopt model ...`` on the command line (the forms later checks depend on)."""

import csv
import io
import subprocess
import sys

import pytest

from thumbopt.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_show(capsys):
    code, out, _ = run(capsys, "model", "show")
    assert code == 0
    for word in ("CMC1a", "cmc_flexion", "-15 .. 45", "FPL", "MPthumb", "201.0", "force_x, force_y, force_z, torque_z"):
        assert word in out


def test_moment_arms_csv(capsys):
    code, out, _ = run(
        capsys,
        "model",
        "moment-arms",
        "--coords",
        "cmc_flexion=20,cmc_abduction=-25,mp_flexion=-45,ip_flexion=-10",
        "--format",
        "csv",
    )
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert list(rows[0]) == ["muscle", "coordinate", "moment_arm_mm"]
    assert len(rows) == 9 * 4
    fpl_ip = next(r for r in rows if r["muscle"] == "FPL" and r["coordinate"] == "ip_flexion")
    assert float(fpl_ip["moment_arm_mm"]) == pytest.approx(-8.66, abs=0.01)


def test_endpoint_forces_csv(capsys):
    code, out, _ = run(capsys, "model", "endpoint-forces", "--posture", "lateral", "--format", "csv")
    assert code == 0
    rows = list(csv.DictReader(io.StringIO(out)))
    assert list(rows[0]) == ["muscle", "palmar_N_per_N", "ulnar_N_per_N", "proximal_N_per_N"]
    assert [r["muscle"] for r in rows] == ["APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP"]
    code, out3, _ = run(capsys, "model", "endpoint-forces", "--posture", "lateral", "--map", "3x3", "--format", "csv")
    assert out3 != out  # FPL and EPL cross the IP joint: the maps differ for them


def test_bad_input_prints_one_line_and_exits_2(capsys):
    code, out, err = run(capsys, "model", "moment-arms", "--coords", "cmc_flexion=20,bogus=1")
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "bogus" in err and "cmc_abduction" in err
    code, _, err = run(capsys, "model", "show", "--model", "nowhere.toml")
    assert code == 2 and "nowhere.toml" in err and "file not found" in err


def test_import_osim_to_toml(capsys, tmp_path, reference_dir):
    src = reference_dir / "model" / "Hand_Wrist_Model_for_development.osim"
    out_file = tmp_path / "arms.toml"
    code, out, _ = run(capsys, "model", "import", str(src), "-o", str(out_file))
    assert code == 0 and out_file.exists() and "ADPo" in out
    code, out, _ = run(
        capsys, "model", "moment-arms", "--model", str(out_file), "--posture", "lateral", "--format", "csv"
    )
    assert code == 0
    code, out2, _ = run(capsys, "model", "moment-arms", "--model", str(src), "--posture", "lateral", "--format", "csv")
    assert out == out2  # exact on purpose: equal specs (TOML floats round-trip), same machine, same text


def test_console_script_entry_point():
    r = subprocess.run([sys.executable, "-m", "thumbopt", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("thumbopt ")
