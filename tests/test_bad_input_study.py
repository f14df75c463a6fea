"""Bad input to the study commands, reports and path-fit outputs: one stderr line, exit status 2,
and nothing created or changed.

Each case is a command line and the files it needs (written into tmp_path: mutations of
studies/quick.toml, symlinks, directories) -> a fragment the one-line message must contain. Every
case runs in-process through ``thumbopt.cli.main``; the listing of tmp_path (names, file
contents, symlink targets) must be the same after the command as before it. At the end, a
hypothesis property feeds generated garbage to the study-spec reader.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from support.cases import Case
from support.garbage import VALUES, dump, mutate, mutations_of
from thumbopt.cli import main
from thumbopt.errors import SpecError
from thumbopt.limits import MAX_SEED, MAX_STUDY_SAMPLES
from thumbopt.study import load_study

REPO = Path(__file__).resolve().parents[1]
PROBLEM = str(REPO / "problems" / "max_force_tip_torques.toml")
QUICK = tomllib.loads((REPO / "studies" / "quick.toml").read_text(encoding="utf-8"))
LONG = "n" * 300
_DELETE = object()


def study(*edits: tuple[str, object]) -> Callable[[], str]:
    """studies/quick.toml (problem path made absolute) with ``(dotted.key, value)`` edits applied."""

    def make() -> str:
        d = mutate(QUICK, [])
        d["problem"] = PROBLEM
        for key, value in edits:
            *head, last = key.split(".")
            t = d
            for k in head:
                t = t[k]
            if value is _DELETE:
                del t[last]
            else:
                t[last] = value
        return dump(d)

    return make


def text(s: str | bytes) -> Callable[[], str | bytes]:
    return lambda: s


def results_dir(tmp: Path) -> None:
    """A directory that looks like thumbopt results (progress.json with the format tag)."""
    (tmp / "r").mkdir()
    (tmp / "r" / "progress.json").write_text('{"format": "thumbopt-study-2", "done": ["x"]}')
    (tmp / "r" / "tasks").mkdir()
    (tmp / "r" / "tasks" / "x.json").write_text("{}")


def mkdir(*names: str) -> Callable[[Path], None]:
    return lambda tmp: [(tmp / n).mkdir(parents=True) for n in names] and None


def loop(name: str) -> Callable[[Path], None]:
    return lambda tmp: (tmp / name).symlink_to(tmp / name)


def user_files(name: str) -> Callable[[Path], None]:
    """A directory of the user's own files (a summary.csv of theirs)."""

    def make(tmp: Path) -> None:
        (tmp / name).mkdir()
        (tmp / name / "summary.csv").write_text("my,own\n1,2\n")

    return make


def read_only(name: str) -> Callable[[Path, pytest.MonkeyPatch], None]:
    """``name`` (created) reads as not writable, whoever runs the tests (root writes anywhere)."""

    def make(tmp: Path, monkeypatch: pytest.MonkeyPatch) -> None:
        (tmp / name).mkdir()
        real = os.access

        def access(path, mode, *a, **k):
            if Path(path).resolve() == (tmp / name).resolve() and mode & os.W_OK:
                return False
            return real(path, mode, *a, **k)

        monkeypatch.setattr(os, "access", access)

    return make


def little_memory(tmp: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from thumbopt import limits

    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 2**30)


def run_case(id: str, fragment: str, *extra: str, spec=None, out: str = "{tmp}/out", setup=None) -> Case:
    """``thumbopt study run {tmp}/s.toml -o OUT --samples 10 --solver highspy ...``."""
    argv = ("study", "run", "{tmp}/s.toml", "-o", out, "--quiet", "--no-report", *extra)
    return Case(f"run-{id}", argv, fragment, {"s.toml": spec or study()}, setup)


def spec_case(id: str, fragment: str, *edits) -> Case:
    return run_case(f"spec-{id}", fragment, spec=study(*edits))


BAD_PROBLEM = 'name = "p"\nsense = "maximize"\nobjective = "dot(force, nowhere)"\n'

CASES = [
    # ------------------------------------------------------------------ the spec file itself
    Case(
        "spec-is-a-directory",
        ("study", "run", "{tmp}/studies", "-o", "{tmp}/out"),
        "the study spec is a directory, not a file",
        setup=mkdir("studies"),
    ),
    Case(
        "spec-missing", ("study", "run", "{tmp}/none.toml", "-o", "{tmp}/out"), "[SPEC]: no such file: {tmp}/none.toml"
    ),
    Case("spec-binary", ("study", "run", "{tmp}/s.toml", "-o", "{tmp}/out"), "binary file", {"s.toml": text(b"\0\1")}),
    Case(
        "spec-not-toml",
        ("study", "run", "{tmp}/s.toml", "-o", "{tmp}/out"),
        "not valid TOML",
        {"s.toml": text("samples = = 3\n")},
    ),
    # ------------------------------------------------------------------ the results directory
    run_case("out-is-a-file", "[-o]: the results directory is a file, not a directory", out="{tmp}/s.toml"),
    run_case(
        "out-under-a-file",
        "[-o]: cannot write the results directory: {tmp}/s.toml is not a directory",
        out="{tmp}/s.toml/sub/out",
    ),
    run_case(
        "out-symlink-loop",
        "[-o]: cannot use the results directory: it is a dangling symlink or a symlink loop",
        out="{tmp}/loop",
        setup=loop("loop"),
    ),
    run_case(
        "out-under-a-symlink-loop",
        "{tmp}/loop is a dangling symlink or a symlink loop",
        out="{tmp}/loop/out",
        setup=loop("loop"),
    ),
    run_case("out-name-too-long", "[-o]: cannot use the results directory: a name too long", out="{tmp}/" + LONG),
    run_case(
        "out-parent-name-too-long",
        "[-o]: cannot use the results directory: a name too long",
        out="{tmp}/" + LONG + "/out",
    ),
    run_case(
        "out-read-only-parent",
        "[-o]: cannot write the results directory: its directory {tmp}/ro is not writable",
        out="{tmp}/ro/out",
        setup=read_only("ro"),
    ),
    run_case("out-read-only", "[-o]: the results directory is not writable", out="{tmp}/ro", setup=read_only("ro")),
    run_case(
        "out-not-empty",
        "[-o]: the output directory exists and is not empty",
        out="{tmp}/mine",
        setup=user_files("mine"),
    ),
    run_case(
        "resume-not-results",
        "[--resume]: not a thumbopt results directory (it has no progress.json)",
        "--resume",
        out="{tmp}/mine",
        setup=user_files("mine"),
    ),
    run_case("out-holds-results", "already holds study results; use --resume", out="{tmp}/r", setup=results_dir),
    run_case(
        "resume-progress-not-json",
        "[--resume]: cannot read progress.json (not valid JSON)",
        "--resume",
        out="{tmp}/r",
        setup=lambda tmp: (results_dir(tmp), (tmp / "r" / "progress.json").write_text("{")),
    ),
    run_case(
        "resume-old-format",
        "format 'thumbopt-study-1' of another thumbopt version",
        "--resume",
        out="{tmp}/r",
        setup=lambda tmp: (
            results_dir(tmp),
            (tmp / "r" / "progress.json").write_text('{"format": "thumbopt-study-1"}'),
        ),
    ),
    run_case(
        "resume-progress-untagged",
        "progress.json has no thumbopt format tag",
        "--resume",
        out="{tmp}/r",
        setup=lambda tmp: (results_dir(tmp), (tmp / "r" / "progress.json").write_text('{"done": []}')),
    ),
    # ------------------------------------------------------------------ options
    run_case("workers-0", "argument --workers: 0 is below 1", "--workers", "0"),
    run_case(
        "samples-absurd", "argument --samples: 1000000000 is above the limit of 1000000", "--samples", "1000000000"
    ),
    run_case(
        "inprocess-with-workers",
        "[--executor]: --executor inprocess runs one task at a time",
        "--executor",
        "inprocess",
        "--workers",
        "2",
    ),
    run_case(
        "dask-with-workers",
        "[--workers]: with --executor dask the cluster's workers run the tasks",
        "--executor",
        "dask",
        "--workers",
        "2",
        "--scheduler",
        "tcp://127.0.0.1:1",
    ),
    run_case("scheduler-without-dask", "[--scheduler]: --scheduler names a dask scheduler", "--scheduler", "tcp://x:1"),
    run_case(
        "dask-without-scheduler", "[--scheduler]: --executor dask needs --scheduler ADDRESS", "--executor", "dask"
    ),
    run_case(
        "unknown-solver-option", "[--solver]: unknown or unavailable solver backend 'nonesuch'", "--solver", "nonesuch"
    ),
    run_case(
        "memory",
        "[--samples]: 1000000 samples per task need about",
        "--samples",
        "1000000",
        "--workers",
        "2",
        setup=little_memory,
    ),
    # ------------------------------------------------------------------ spec values: types
    spec_case("samples-string", "s.toml:6 [samples]: expected an integer, got a string", ("samples", "300")),
    spec_case("samples-list", "[samples]: expected an integer, got a list", ("samples", [300])),
    spec_case("samples-float", "[samples]: expected an integer, got a number", ("samples", 300.0)),
    spec_case("samples-bool", "[samples]: expected an integer, got a boolean", ("samples", True)),
    spec_case("samples-missing", "[samples]: missing key", ("samples", _DELETE)),
    spec_case("seed-string", "[seed]: expected an integer, got a string", ("seed", "1")),
    spec_case("name-number", "[name]: expected a string, got an integer", ("name", 3)),
    spec_case("name-empty", "[name]: the name must be one printable line", ("name", "")),
    spec_case("name-two-lines", "[name]: the name must be one printable line", ("name", "a\nb")),
    spec_case("model-number", "[model]: expected a string, got an integer", ("model", 5)),
    spec_case("solver-number", "[solver]: expected a string, got an integer", ("solver", 3)),
    spec_case("problem-list", "[problem]: expected a string, got a list", ("problem", ["a"])),
    spec_case("factors-number", "[factors]: expected a table, got an integer", ("factors", 3)),
    spec_case(
        "factor-string",
        "[factors.kinematics]: expected a non-empty list of levels, got a string",
        ("factors.kinematics", "experimental"),
    ),
    spec_case("factor-number-level", "[factors.kinematics]: unknown level 1", ("factors.kinematics", [1])),
    spec_case("factor-nested-level", "[factors.kinematics]: unknown level ['a']", ("factors.kinematics", [["a"]])),
    spec_case("sampling-list", "[sampling]: expected a table, got a list", ("sampling", [])),
    spec_case(
        "distribution-number",
        "[sampling.distribution]: expected a string, got an integer",
        ("sampling.distribution", 1),
    ),
    spec_case(
        "distribution-list",
        "[sampling.distribution]: expected a string, got a list",
        ("sampling.distribution", ["normal"]),
    ),
    spec_case("vary-string", "[sampling.vary]: expected a list, got a string", ("sampling.vary", "joint_angles")),
    spec_case("vary-nested", "[sampling.vary]: unknown parameter group ['x']", ("sampling.vary", [["x"]])),
    spec_case(
        "vary-twice",
        "[sampling.vary]: a parameter group is listed twice",
        ("sampling.vary", ["joint_angles", "joint_angles"]),
    ),
    spec_case("human-list", "[reference.human]: expected a string, got a list", ("reference.human", ["x"])),
    spec_case("reference-unknown-key", "[reference.humans]: unknown key 'humans'", ("reference.humans", "x")),
    spec_case("convergence-string", "[convergence]: expected a table, got a string", ("convergence", "tight")),
    spec_case("convergence-unknown-key", "[convergence.tol]: unknown key 'tol'", ("convergence.tol", 0.1)),
    spec_case("postures-string", "[postures]: expected a list, got a string", ("postures", "lateral")),
    spec_case("postures-number", "[postures]: expected names, got an integer 1", ("postures", [1])),
    spec_case("directions-empty", "[directions]: must not be empty", ("directions", [])),
    spec_case("muscles-twice", "[muscles]: 'FPL' listed twice", ("muscles", ["FPL", "FPL"])),
    spec_case("unknown-key", "[budget]: unknown key 'budget'", ("budget", 1)),
    spec_case(
        "orthogonal-pair-string",
        "[orthogonal.torque_components]: unknown tip torque pair 'xy'",
        ("orthogonal", {"torque_components": "xy"}),
    ),
    spec_case(
        "analysis-range-inf",
        "[analysis.validity_range_sd]: expected a finite number > 0, got inf",
        ("analysis", {"validity_range_sd": math.inf}),
    ),
    # ------------------------------------------------------------------ spec values: ranges
    spec_case(
        "samples-absurd",
        f"[samples]: 1000000000 samples is above the limit of {MAX_STUDY_SAMPLES} (memory",
        ("samples", 10**9),
    ),
    spec_case("samples-few", "[samples]: 5 samples is below 10", ("samples", 5)),
    spec_case("samples-negative", "[samples]: -3 samples is below 10", ("samples", -3)),
    spec_case("seed-negative", f"[seed]: seed -1 is outside 0..{MAX_SEED}", ("seed", -1)),
    spec_case("seed-huge", "[seed]: seed 1099511627776 is outside", ("seed", 2**40)),
    spec_case(
        "tolerance-inf",
        "[convergence.tolerance]: tolerance = inf is outside (0, 1]",
        ("convergence.tolerance", math.inf),
    ),
    spec_case(
        "tolerance-nan",
        "[convergence.tolerance]: tolerance = nan is outside (0, 1]",
        ("convergence.tolerance", math.nan),
    ),
    spec_case(
        "tolerance-zero", "[convergence.tolerance]: tolerance = 0 is outside (0, 1]", ("convergence.tolerance", 0)
    ),
    spec_case(
        "tolerance-negative", "[convergence.tolerance]: tolerance = -0.02 is outside", ("convergence.tolerance", -0.02)
    ),
    spec_case(
        "tolerance-string",
        "[convergence.tolerance]: expected a number, got a string",
        ("convergence.tolerance", "0.02"),
    ),
    spec_case(
        "last-fraction-one",
        "[convergence.last_fraction]: last_fraction = 1.0 is outside (0, 1)",
        ("convergence.last_fraction", 1.0),
    ),
    spec_case(
        "last-fraction-zero",
        "[convergence.last_fraction]: last_fraction = 0.0 is outside (0, 1)",
        ("convergence.last_fraction", 0.0),
    ),
    spec_case(
        "last-fraction-nan",
        "[convergence.last_fraction]: last_fraction = nan is outside",
        ("convergence.last_fraction", math.nan),
    ),
    spec_case(
        "last-fraction-list",
        "[convergence.last_fraction]: expected a number, got a list",
        ("convergence.last_fraction", [0.1]),
    ),
    # ------------------------------------------------------------------ what the spec names
    spec_case(
        "solver-unknown", "s.toml [solver]: unknown or unavailable solver backend 'nonesuch'", ("solver", "nonesuch")
    ),
    spec_case("solver-empty", "[solver]: the solver name is empty", ("solver", " ")),
    spec_case(
        "solver-cannot-solve",
        "s.toml [solver]: backend 'batched-simplex' cannot solve 'min_activation_squared'",
        ("problem", str(REPO / "problems" / "min_activation_squared.toml")),
        ("solver", "batched-simplex"),
    ),
    spec_case("problem-missing", "[problem]: problem spec not found: nowhere.toml", ("problem", "nowhere.toml")),
    spec_case("problem-is-a-directory", "[problem]: problem spec not found", ("problem", str(REPO / "problems"))),
    spec_case("model-missing", "[model]: model file not found: nowhere.osim", ("model", "nowhere.osim")),
    run_case(
        "problem-bad",
        "bad_problem.toml:3 [objective]: unknown name `nowhere`",
        spec=study(("problem", "bad_problem.toml")),
        setup=lambda tmp: (tmp / "bad_problem.toml").write_text(BAD_PROBLEM),
    ),
    # ------------------------------------------------------------------ thumbopt report DIR [-o OUT]
    Case("report-missing", ("report", "{tmp}/none"), "[DIR]: cannot read the results directory: no such directory"),
    Case("report-file", ("report", "{tmp}/f"), "[DIR]: the results directory is a file", {"f": text("x")}),
    Case(
        "report-loop",
        ("report", "{tmp}/loop"),
        "[DIR]: cannot read the results directory: a symlink loop",
        setup=loop("loop"),
    ),
    Case("report-long", ("report", "{tmp}/" + LONG), "[DIR]: cannot read the results directory: a name too long"),
    Case("report-not-results", ("report", "{tmp}/d"), "missing samples.parquet", setup=mkdir("d")),
    Case(
        "report-compare-missing",
        ("report", "{tmp}/d", "--compare", "{tmp}/none"),
        "[--compare]: cannot read the results directory to compare: no such directory",
        setup=mkdir("d"),
    ),
    Case(
        "report-out-file",
        ("report", "{tmp}/d", "-o", "{tmp}/f"),
        "[-o]: the report directory is a file",
        {"f": text("x")},
        mkdir("d"),
    ),
    Case(
        "report-out-loop",
        ("report", "{tmp}/d", "-o", "{tmp}/loop"),
        "[-o]: cannot use the report directory: it is a dangling symlink or a symlink loop",
        setup=lambda tmp: (mkdir("d")(tmp), loop("loop")(tmp)),
    ),
    Case(
        "report-out-under-file",
        ("report", "{tmp}/d", "-o", "{tmp}/f/rep"),
        "{tmp}/f is not a directory",
        {"f": text("x")},
        mkdir("d"),
    ),
    Case(
        "report-out-long",
        ("report", "{tmp}/d", "-o", "{tmp}/" + LONG),
        "[-o]: cannot use the report directory: a name too long",
        setup=mkdir("d"),
    ),
    Case(
        "report-out-read-only",
        ("report", "{tmp}/d", "-o", "{tmp}/ro/rep"),
        "[-o]: cannot write the report directory: its directory {tmp}/ro is not writable",
        setup=lambda tmp, mp: (mkdir("d")(tmp), read_only("ro")(tmp, mp)),
    ),
    Case(
        "report-out-foreign",
        ("report", "{tmp}/d", "-o", "{tmp}/mine"),
        "[-o]: the report directory is not empty and holds no thumbopt report",
        setup=lambda tmp: (mkdir("d")(tmp), user_files("mine")(tmp)),
    ),
    Case(
        "report-default-out-file",
        ("report", "{tmp}/d"),
        "[DIR]: the report directory is a file",
        setup=lambda tmp: (mkdir("d")(tmp), (tmp / "d" / "report").write_text("x")),
    ),
    # ------------------------------------------------------------------ thumbopt pathfit run / report / proxies
    Case(
        "pathfit-out-directory",
        ("pathfit", "run", "-o", "{tmp}/d.toml"),
        "[-o]: cannot write the fitted model: it is a directory",
        setup=mkdir("d.toml"),
    ),
    Case(
        "pathfit-out-missing-dir",
        ("pathfit", "run", "-o", "{tmp}/none/f.toml"),
        "[-o]: cannot write the fitted model: its directory {tmp}/none does not exist",
    ),
    Case(
        "pathfit-out-existing",
        ("pathfit", "run", "-o", "{tmp}/f.toml"),
        "[-o]: the fitted model already exists; it is not replaced (give --force",
        {"f.toml": text("my model\n")},
    ),
    Case(
        "pathfit-out-record-existing",
        ("pathfit", "run", "-o", "{tmp}/f.toml"),
        "[-o]: the fit record already exists",
        {"f.pathfit.json": text("{}")},
    ),
    Case("pathfit-out-not-toml", ("pathfit", "run", "-o", "{tmp}/f.json"), "[-o]: the fitted model must be a .toml"),
    Case(
        "pathfit-out-loop",
        ("pathfit", "run", "-o", "{tmp}/l.toml"),
        "dangling symlink or a symlink loop",
        setup=loop("l.toml"),
    ),
    Case(
        "pathfit-out-long",
        ("pathfit", "run", "-o", "{tmp}/" + LONG + ".toml"),
        "[-o]: cannot write the fitted model: a name too long",
    ),
    Case(
        "pathfit-out-read-only",
        ("pathfit", "run", "-o", "{tmp}/ro/f.toml"),
        "its directory {tmp}/ro is not writable",
        setup=read_only("ro"),
    ),
    Case(
        "pathfit-over-its-input",
        ("pathfit", "run", "--model", "{tmp}/m.toml", "-o", "{tmp}/m.toml", "--force"),
        "would replace the input file",
        {"m.toml": text("x")},
    ),
    Case(
        "pathfit-report-out-file",
        ("pathfit", "report", "-o", "{tmp}/f", "--no-figures", "--arms", "none"),
        "[-o]: the report directory is a file",
        {"f": text("x")},
    ),
    Case(
        "pathfit-report-out-foreign",
        ("pathfit", "report", "-o", "{tmp}/mine", "--no-figures", "--arms", "none"),
        "[-o]: the report directory is not empty and holds no pathfit report",
        setup=user_files("mine"),
    ),
    Case(
        "pathfit-proxies-existing",
        ("pathfit", "proxies", "{tmp}/g", "{tmp}/m.osim", "-o", "{tmp}/p.toml"),
        "[-o]: the bone proxy file already exists",
        {"p.toml": text("mine\n")},
    ),
]


def listing(root: Path) -> dict[str, str]:
    """Every path below ``root``: a file's sha256, a directory, a symlink's target."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for n in dirnames + filenames:
            p = Path(dirpath) / n
            rel = str(p.relative_to(root))
            if p.is_symlink():
                out[rel] = "-> " + os.readlink(p)
            elif p.is_dir():
                out[rel] = "dir"
            else:
                out[rel] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(tmp_path, capsys, monkeypatch, case):
    for name, make in case.files.items():
        data = make()
        (tmp_path / name).write_bytes(data if isinstance(data, bytes) else data.encode("utf-8"))
    if case.setup is not None:
        import inspect

        case.setup(*(tmp_path, monkeypatch)[: len(inspect.signature(case.setup).parameters)])
    before = listing(tmp_path)
    argv = [a.replace("{tmp}", str(tmp_path)) for a in case.argv]
    code = main(argv)
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2, err
    assert out == ""
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("thumbopt: error: ")
    assert case.fragment.replace("{tmp}", str(tmp_path)) in lines[0], lines[0]
    assert listing(tmp_path) == before  # nothing created, changed or removed


def test_the_memory_check_counts_tasks_at_once_and_workers(tmp_path, monkeypatch):
    from thumbopt import limits
    from thumbopt.errors import InputError
    from thumbopt.study.run import check_memory

    (tmp_path / "s.toml").write_text(study()())
    spec = load_study(tmp_path / "s.toml")  # 300 samples: 6 MB per task
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: 200 * 2**20)
    check_memory(spec, "inprocess", 1, 16)
    check_memory(spec, "process", 2, 16)  # 2 tasks and 2 forked workers: about 112 MB
    with pytest.raises(
        InputError,
        match=r"s.toml \[samples\]: 300 samples per task need about 223 MiB \(4 tasks "
        r"at once \(--workers 4\).*this machine has 200 MiB available",
    ):
        check_memory(spec, "process", 4, 16)
    check_memory(spec, "process", 4, 1)  # one task left: one worker busy
    check_memory(spec.with_overrides(samples=10**6), "dask", 1, 16)  # the cluster's memory, not ours
    monkeypatch.setattr(limits, "available_memory_bytes", lambda: None)  # unknown: no refusal
    check_memory(spec.with_overrides(samples=10**6), "process", 8, 16)


def test_spec_errors_name_the_line(tmp_path):
    text = (REPO / "studies" / "quick.toml").read_text(encoding="utf-8").replace("../problems/", f"{REPO}/problems/")
    for old, new, where in (
        ("samples = 300", 'samples = "300"', "s.toml:8 [samples]"),
        ("tolerance = 0.02 ", "tolerance = inf ", "s.toml:35 [convergence.tolerance]"),
        ('distribution = "normal"', "distribution = 1", "s.toml:19 [sampling.distribution]"),
    ):
        assert old in text
        (tmp_path / "s.toml").write_text(text.replace(old, new))
        with pytest.raises(SpecError, match=re.escape(where)):
            load_study(tmp_path / "s.toml")


def test_the_cases_are_right_when_corrected(tmp_path, capsys):
    # the valid spec of the cases runs, into a path like theirs (its missing parents are created)
    (tmp_path / "s.toml").write_text(study()())
    out = tmp_path / "a" / "b" / "out"
    code = main(
        [
            "study",
            "run",
            str(tmp_path / "s.toml"),
            "-o",
            str(out),
            "--samples",
            "10",
            "--solver",
            "highspy",
            "--quiet",
            "--no-report",
        ]
    )
    assert code == 0, capsys.readouterr().err
    assert (out / "summary.csv").is_file() and (out / "progress.json").is_file()


def test_a_refused_spec_leaves_nothing_and_the_corrected_command_runs(tmp_path, capsys):
    (tmp_path / "s.toml").write_text(study(("convergence.tolerance", math.inf))())
    argv = [
        "study",
        "run",
        str(tmp_path / "s.toml"),
        "-o",
        str(tmp_path / "out"),
        "--samples",
        "10",
        "--solver",
        "highspy",
        "--quiet",
        "--no-report",
    ]
    assert main(argv) == 2 and not (tmp_path / "out").exists()
    (tmp_path / "s.toml").write_text(study()())
    capsys.readouterr()
    assert main(argv) == 0, capsys.readouterr().err


# ---------------------------------------------------------------------- the one-muscle study
def test_a_one_muscle_study_says_why_its_means_converge(tmp_path, capsys):
    # FPL alone cannot push the tip along any direction with the off-axis and torque limits: every
    # force is 0 N, so the final mean is 0 and the relative criterion used to print "inf%".
    (tmp_path / "s.toml").write_text(
        study(
            ("muscles", ["FPL"]),
            ("postures", ["lateral"]),
            ("factors.kinematics", ["experimental"]),
            ("factors.moment_arms", ["model"]),
        )()
    )
    code = main(
        [
            "study",
            "run",
            str(tmp_path / "s.toml"),
            "-o",
            str(tmp_path / "out"),
            "--samples",
            "10",
            "--solver",
            "highspy",
            "--quiet",
            "--no-report",
        ]
    )
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "inf%" not in out and "nan%" not in out
    assert "all 10 means converged" in out
    assert "note: 10 of 10 means are the same in every certified sample (10 of them 0 N" in out
    import csv

    with open(tmp_path / "out" / "summary.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["force_mean_N"] for r in rows} == {"0.0"} and {r["convergence_error"] for r in rows} == {"0.0"}


def test_convergence_of_zero_and_of_no_samples():
    import numpy as np

    from thumbopt.study.analysis import convergence

    assert convergence(np.zeros(50), 0.1) == (0.0, 0.0, 0.0)
    assert convergence(np.full(50, 3.0), 0.1) == (3.0, 0.0, 0.0)
    last, err, dev = convergence(np.array([1.0, -1.0] * 25), 0.1)  # mean 0 from values that differ
    assert math.isnan(err) and math.isnan(dev)
    assert all(math.isnan(x) for x in convergence(np.array([]), 0.1))
    last, err, dev = convergence(np.array([1.0] * 45 + [2.0] * 5), 0.1)
    assert last == 2.0 and err == pytest.approx(0.9 / 1.1) and 0 < dev < err


# ---------------------------------------------------------------------- generated garbage for the spec reader
SETTINGS = settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
SHIPPED = {}
for _name in ("quick", "wohlman2013", "valero_cuevas2003"):
    _d = tomllib.loads((REPO / "studies" / f"{_name}.toml").read_text(encoding="utf-8"))
    _d["problem"] = PROBLEM
    SHIPPED[_name] = _d
SPECIAL = st.sampled_from([math.nan, math.inf, -math.inf, 10**18, -(10**18), 2**63 - 1, 1e300, 0, -1, 0.0, "", []])


def loads_or_spec_error(path: Path) -> bool:
    """True if ``path`` loads (and then its values are within the documented limits), False on a
    SpecError (one line); anything else fails the test."""
    try:
        s = load_study(path)
    except SpecError as exc:
        assert "\n" not in str(exc) and str(path) in str(exc)
        return False
    assert 10 <= s.samples <= MAX_STUDY_SAMPLES and 0 <= s.seed <= MAX_SEED
    assert 0 < s.last_fraction < 1 and 0 < s.tolerance <= 1
    assert s.postures and s.directions and s.cells and len(set(s.vary)) == len(s.vary)
    return True


def test_the_shipped_specs_load(tmp_path):
    for name, d in SHIPPED.items():
        (tmp_path / f"{name}.toml").write_text(dump(d))
        assert loads_or_spec_error(tmp_path / f"{name}.toml")


@pytest.mark.parametrize("name", list(SHIPPED))
@settings(SETTINGS)
@given(data=st.data())
def test_mutations_of_the_shipped_specs(tmp_path, name, data):
    d = SHIPPED[name]
    mutations = data.draw(mutations_of(d))
    special = data.draw(st.lists(st.tuples(st.sampled_from(sorted(d)), SPECIAL), max_size=2))
    doc = mutate(d, mutations)
    for key, value in special:
        doc[key] = value
    path = tmp_path / "s.toml"
    path.write_text(dump(doc))
    loads_or_spec_error(path)


@settings(SETTINGS)
@given(doc=st.dictionaries(st.sampled_from(sorted(QUICK) + ["x"]), VALUES, max_size=8))
def test_random_documents(tmp_path, doc):
    path = tmp_path / "s.toml"
    path.write_text(dump(doc))
    assert not loads_or_spec_error(path)  # without a problem spec on disk nothing can load


@settings(SETTINGS)
@given(data=st.binary(max_size=400))
def test_random_bytes(tmp_path, data):
    path = tmp_path / "s.toml"
    path.write_bytes(data)
    loads_or_spec_error(path)
