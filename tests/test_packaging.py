"""Shipped specs by name from a checkout and from a built wheel; the package list; layer imports."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

from thumbopt.errors import InputError
from thumbopt.specs import resolve_spec, shipped_dir, shipped_names
from thumbopt.study import load_study

REPO = Path(__file__).resolve().parents[1]


def test_a_name_a_name_with_toml_and_a_path_resolve_to_the_same_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # not the repository: names must not depend on the working directory
    for kind, name in (("study", "wohlman2013"), ("problem", "max_force")):
        shipped = resolve_spec(name, kind)
        assert shipped.is_file() and shipped.parent == shipped_dir(kind)
        assert resolve_spec(f"{name}.toml", kind) == shipped
        assert resolve_spec(str(shipped), kind) == Path(str(shipped))
    # studies/ holds study and sensitivity specs; each is listed (and resolved) for its own kind
    studies, sensitivity = set(shipped_names("study")), set(shipped_names("sensitivity"))
    assert studies | sensitivity == {p.stem for p in (REPO / "studies").glob("*.toml")}
    assert not studies & sensitivity and "sobol" in sensitivity and "wohlman2013" in studies
    with pytest.raises(InputError, match="no such study spec: sobol"):
        resolve_spec("sobol", "study")
    assert resolve_spec("sobol", "sensitivity").name == "sobol.toml"
    assert set(shipped_names("problem")) == {p.stem for p in (REPO / "problems").glob("*.toml")}
    # a file in the working directory wins over the shipped spec of the same name
    (tmp_path / "quick.toml").write_text("# mine\n")
    assert resolve_spec("quick.toml", "study") == Path("quick.toml")


def test_an_unknown_name_is_one_line_that_lists_the_shipped_names(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError) as e:
        resolve_spec("wohlman2031", "study", key="SPEC")
    msg = str(e.value)
    assert "\n" not in msg and "[SPEC]" in msg and "no such study spec: wohlman2031" in msg
    assert all(n in msg for n in ("wohlman2013", "quick", "valero_cuevas2003"))
    with pytest.raises(InputError, match="no such file: elsewhere/quick.toml"):
        resolve_spec("elsewhere/quick.toml", "study")  # a path is never swapped for a shipped name


def test_a_shipped_study_resolves_its_problem_beside_it(tmp_path, monkeypatch):
    from thumbopt.sensitivity import load_sensitivity

    monkeypatch.chdir(tmp_path)
    for name in shipped_names("study"):
        path = resolve_spec(name, "study")
        if "study" in tomllib.loads(path.read_text()):  # a sensitivity spec: it names a study beside it
            spec = load_sensitivity(path).study
            assert Path(spec.path).parent == shipped_dir("study"), name
        else:
            spec = load_study(path)
        assert Path(spec.problem).parent == shipped_dir("problem"), name


def test_every_package_directory_is_in_the_package_list():
    listed = set(tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "thumbopt").rglob("__init__.py")}
    assert found <= listed, f"add to [tool.setuptools] packages in pyproject.toml: {sorted(found - listed)}"


def test_no_study_module_imports_the_benchmarks():
    # the study layer and the studies beside it (sensitivity) use thumbopt.machine, as bench does
    for path in [*(REPO / "thumbopt" / "study").glob("*.py"), *(REPO / "thumbopt" / "sensitivity").glob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            names = (
                [a.name for a in node.names]
                if isinstance(node, ast.Import)
                else [node.module or ""]
                if isinstance(node, ast.ImportFrom)
                else []
            )
            assert not any(n.startswith("thumbopt.bench") for n in names), path


def test_the_wheel_built_from_the_sdist_carries_the_specs_once(tmp_path):
    pytest.importorskip("setuptools", minversion="77", reason="setuptools >= 77 (test extra) builds the wheel")
    src = tmp_path / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(REPO / name, src / name)
    for d in ("thumbopt", "problems", "studies"):
        shutil.copytree(REPO / d, src / d, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    build = "import sys; from setuptools import build_meta as b; print(getattr(b, sys.argv[1])(sys.argv[2]))"

    def backend(hook, where, out):
        r = subprocess.run([sys.executable, "-c", build, hook, str(out)], cwd=where, capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-2000:]
        return out / r.stdout.strip().splitlines()[-1]

    sdist = backend("build_sdist", src, tmp_path / "dist")
    with tarfile.open(sdist) as tf:
        tf.extractall(tmp_path / "unpacked", **({"filter": "data"} if hasattr(tarfile, "data_filter") else {}))
    root = next((tmp_path / "unpacked").iterdir())
    wheel = backend("build_wheel", root, tmp_path / "wheel")
    files = set(zipfile.ZipFile(wheel).namelist())
    for d in ("problems", "studies"):
        for p in (REPO / d).glob("*.toml"):
            assert f"thumbopt/specs/{d}/{p.name}" in files
    assert "thumbopt/data/holzbaur2005_thumb.toml" in files and "thumbopt/specs/__init__.py" in files
    assert not any(f.startswith(("problems/", "studies/", "tests/")) for f in files)  # nothing at the top level


@pytest.mark.parametrize(
    "argv",
    [
        ["study", "run", "wohlman2031", "-o", "out"],
        ["bench", "study", "--spec", "wohlman2031"],
        ["bench", "problems", "--problem", "wohlman2031"],
        ["solve", "wohlman2031", "--posture", "lateral", "--direction", "palmar"],
    ],
)
def test_the_commands_resolve_names_with_the_one_resolver(argv, tmp_path, monkeypatch, capsys):
    from thumbopt.cli import main

    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "wohlman2031" in err[0] and ("max_force" in err[0] or "wohlman2013" in err[0])
    assert not (tmp_path / "out").exists()
