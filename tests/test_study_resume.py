"""Resume that tells the truth: the results fingerprint, verified tasks, a full disk, a refused or
failed run that leaves nothing, the directory lock, stale temporary files, and workers that die
with a SIGKILLed parent (then the resumed study equals an uninterrupted one)."""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import warnings
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from test_study import REPO, same_table
from thumbopt.cli import main
from thumbopt.errors import ResultsError
from thumbopt.study import execute as execute_mod
from thumbopt.study import load_study, run_study
from thumbopt.study import store as store_mod
from thumbopt.study.run import ResultsWarning
from thumbopt.study.store import ResultsStore, task_name

SOLVER = "highspy"
TASK = "sim1_experimental_model_imaging_lateral"  # the first task of the spec below


def write_spec(path: Path, samples: int = 20, seed: int = 20130101) -> Path:
    """studies/quick.toml with 4 cells (experimental kinematics only): 8 tasks."""
    text = (
        (REPO / "studies" / "quick.toml").read_text().replace('problem = "../problems/', f'problem = "{REPO}/problems/')
    )
    text = text.replace("samples = 300", f"samples = {samples}").replace("seed = 20130101", f"seed = {seed}")
    text = text.replace('kinematics = ["experimental", "orthogonal"]', 'kinematics = ["experimental"]')
    path.write_text(text)
    return path


def spec_of(tmp: Path, **kw):
    return load_study(write_spec(tmp / "spec.toml", **kw)).with_overrides(solver=SOLVER)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted run: (spec, its results directory)."""
    tmp = tmp_path_factory.mktemp("reference")
    spec = spec_of(tmp)
    run_study(spec, tmp / "out", progress=False)
    return spec, tmp / "out"


def copy_of(reference, tmp_path) -> Path:
    shutil.copytree(reference[1], tmp_path / "r")
    return tmp_path / "r"


def listing(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def resume(spec, out: Path) -> list[str]:
    """Resume ``spec`` into ``out``; the ResultsWarning messages (why tasks were re-run)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_study(spec, out, resume=True, progress=False)
    return [str(w.message) for w in caught if issubclass(w.category, ResultsWarning)]


# ---------------------------------------------------------------------- the fingerprint
def test_resume_with_another_solver_is_refused_and_changes_nothing(reference, tmp_path):
    spec, _ = reference
    out = copy_of(reference, tmp_path)
    before = listing(out)
    with pytest.raises(
        ResultsError,
        match=r"progress.json \[--resume\]: the results here were made by a different "
        r'run \(solver "highspy" -> "batched-simplex"\)',
    ):
        run_study(spec.with_overrides(solver="batched-simplex"), out, resume=True, progress=False)
    assert listing(out) == before


def test_resume_with_another_seed_is_refused(reference, tmp_path):
    out = copy_of(reference, tmp_path)
    (tmp_path / "other").mkdir()
    with pytest.raises(ResultsError, match=r"different run \(seed 20130101 -> 7\)"):
        run_study(spec_of(tmp_path / "other", seed=7), out, resume=True, progress=False)


def test_the_fingerprint_covers_the_problem_text_the_model_and_the_solver(reference, tmp_path):
    spec, _ = reference
    base = ResultsStore(tmp_path / "x", spec)
    other_solver = ResultsStore(tmp_path / "x", spec.with_overrides(solver="batched-simplex"))
    assert base.fingerprint != other_solver.fingerprint
    assert base.samples_fingerprint == other_solver.samples_fingerprint  # the same draws: report --compare
    problem = tmp_path / "p.toml"
    problem.write_text(Path(spec.problem).read_text().replace("torque_limit_Nm = 0.05", "torque_limit_Nm = 0.06"))
    from dataclasses import replace

    assert ResultsStore(tmp_path / "x", replace(spec, problem=str(problem))).fingerprint != base.fingerprint
    model = tmp_path / "m.toml"
    from thumbopt.model.default_model import default_model_path

    model.write_bytes(default_model_path().read_bytes() + b"\n# one more line\n")
    assert ResultsStore(tmp_path / "x", replace(spec, model=str(model))).fingerprint != base.fingerprint
    assert base.inputs["thumbopt"] and "holzbaur2005_thumb.toml" in base.inputs["data"]


def test_the_fingerprint_covers_referenced_problem_specs(tmp_path):
    for name in ("min_activation_squared.toml", "max_force_tip_torques.toml"):
        shutil.copy(REPO / "problems" / name, tmp_path / name)
    spec_file = write_spec(tmp_path / "spec.toml")
    spec_file.write_text(
        spec_file.read_text().replace(
            f"{REPO}/problems/max_force_tip_torques.toml", str(tmp_path / "min_activation_squared.toml")
        )
    )
    spec = load_study(spec_file)
    a = ResultsStore(tmp_path / "x", spec)
    assert set(a.inputs["problem_files"]) == {
        str(tmp_path / "min_activation_squared.toml"),
        str(tmp_path / "max_force_tip_torques.toml"),
    }
    ref = tmp_path / "max_force_tip_torques.toml"
    ref.write_text(ref.read_text() + "\n# changed\n")
    assert ResultsStore(tmp_path / "x", spec).fingerprint != a.fingerprint


def test_a_task_of_another_run_in_the_directory_is_refused(reference, tmp_path):
    spec, _ = reference
    out = copy_of(reference, tmp_path)
    rec = out / "tasks" / f"{TASK}.json"
    rec.write_text(json.dumps(dict(json.loads(rec.read_text()), results_fingerprint="0123456789abcdef")))
    with pytest.raises(ResultsError, match=rf"{TASK}.json \[--resume\]: task {TASK} was made by a different run"):
        run_study(spec, out, resume=True, progress=False)


def test_the_manifest_names_the_solver_that_solved_the_tasks(reference):
    m = json.loads((reference[1] / "manifest.json").read_text())
    assert m["solver"]["name"] == SOLVER and m["solver"]["solved_by"] == [SOLVER]
    assert m["results_fingerprint"] == json.loads((reference[1] / "progress.json").read_text())["results_fingerprint"]
    assert (
        pq.read_schema(reference[1] / "samples.parquet").metadata[store_mod.FINGERPRINT_KEY].decode()
        == m["results_fingerprint"]
    )


# ---------------------------------------------------------------------- corrupt and partial tasks
def _truncate(p: Path) -> None:
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _flip_a_byte(p: Path) -> None:
    b = bytearray(p.read_bytes())
    b[len(b) // 2] ^= 0xFF
    p.write_bytes(bytes(b))


def _fewer_rows(p: Path) -> None:
    # a readable table with fewer rows, its record updated to match: only the row count is wrong
    t = pq.read_table(p)
    pq.write_table(t.slice(0, 10).replace_schema_metadata(t.schema.metadata), p)
    rec = p.with_suffix(".json")
    rec.write_text(json.dumps(dict(json.loads(rec.read_text()), rows=10, parquet_sha256=store_mod._file_sha256(p))))


DAMAGE = {
    "truncated-table": (lambda t: _truncate(t / f"{TASK}.parquet"), "differs from what was stored (sha256"),
    "changed-table": (lambda t: _flip_a_byte(t / f"{TASK}.parquet"), "differs from what was stored (sha256"),
    "table-without-record": (lambda t: (t / f"{TASK}.json").unlink(), "has no record"),
    "record-without-table": (lambda t: (t / f"{TASK}.parquet").unlink(), "has no table"),
    "record-not-json": (lambda t: (t / f"{TASK}.json").write_text("{"), "is not valid JSON"),
    "record-of-old-thumbopt": (lambda t: (t / f"{TASK}.json").write_text("{}"), "not a task record"),
    "fewer-rows": (
        lambda t: _fewer_rows(t / f"{TASK}.parquet"),
        "has 10 rows, not a whole number of 100 (samples x directions)",
    ),
    "files-missing": (
        lambda t: [(t / f"{TASK}.{e}").unlink() for e in ("json", "parquet")],
        "progress.json lists it as finished but its files are missing",
    ),
}


@pytest.mark.parametrize("damage", list(DAMAGE))
def test_a_damaged_task_is_run_again_saying_why(reference, tmp_path, monkeypatch, damage):
    spec, ref_out = reference
    out = copy_of(reference, tmp_path)
    spoil, why = DAMAGE[damage]
    spoil(out / "tasks")
    calls = []
    real = execute_mod.run_task
    monkeypatch.setattr(execute_mod, "run_task", lambda s, c, p: calls.append(task_name(c, p)) or real(s, c, p))
    notes = resume(spec, out)
    assert calls == [TASK]  # only the damaged task
    assert len(notes) == 1 and notes[0].startswith(f"re-running task {TASK}: ") and why in notes[0], notes
    assert json.loads((out / "manifest.json").read_text())["executor"]["rerun_on_resume"] == notes
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(ref_out / "samples.parquet"))


def test_progress_json_that_is_not_json_is_refused_in_one_line(reference, tmp_path, capsys):
    out = copy_of(reference, tmp_path)
    (out / "progress.json").write_text('{"format": ')
    before = listing(out)
    code = main(
        [
            "study",
            "run",
            str(write_spec(tmp_path / "s.toml")),
            "-o",
            str(out),
            "--resume",
            "--solver",
            SOLVER,
            "--quiet",
            "--no-report",
        ]
    )
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert f"{out}/progress.json [--resume]: cannot read progress.json (not valid JSON)" in err
    assert listing(out) == before


def test_resume_into_a_directory_of_other_files_is_refused_and_keeps_them(tmp_path):
    spec = spec_of(tmp_path)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "summary.csv").write_text("my,own\n1,2\n")
    with pytest.raises(ResultsError, match=r"mine \[--resume\]: not a thumbopt results directory"):
        run_study(spec, mine, resume=True, progress=False)
    assert listing(mine) == {"summary.csv": b"my,own\n1,2\n"}
    (tmp_path / "empty").mkdir()
    run_study(spec, tmp_path / "empty", resume=True, progress=False)  # an empty directory is a fresh start
    assert (tmp_path / "empty" / "manifest.json").is_file()


# ---------------------------------------------------------------------- a full disk
def test_a_full_disk_keeps_every_finished_task_and_resume_continues(reference, tmp_path, capsys, monkeypatch):
    spec, ref_out = reference
    real = store_mod.atomic_write_table
    calls = []

    def full_on_the_third(path, table, check=None, **options):
        calls.append(path)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(path, table, check, **options)

    monkeypatch.setattr(store_mod, "atomic_write_table", full_on_the_third)
    spec_file = write_spec(tmp_path / "s.toml")
    out = tmp_path / "out"
    argv = ["study", "run", str(spec_file), "-o", str(out), "--solver", SOLVER, "--quiet", "--no-report"]
    code = main(argv)
    err = capsys.readouterr().err
    third = calls[2]
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(
        f"thumbopt: error: {third}: cannot store task {third.stem}: no space left on the device; "
        f"the 2 tasks finished before it are kept in {out}"
    )
    assert "continue with --resume" in err
    assert len(json.loads((out / "progress.json").read_text())["done"]) == 2
    assert not [p for p in out.rglob("*.tmp")]
    monkeypatch.setattr(store_mod, "atomic_write_table", real)
    assert main(argv + ["--resume"]) == 0, capsys.readouterr().err
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(ref_out / "samples.parquet"))


def test_a_full_disk_at_the_end_keeps_the_tasks(reference, tmp_path, monkeypatch):
    spec, ref_out = reference
    out = copy_of(reference, tmp_path)
    (out / "samples.parquet").unlink()
    real = store_mod.atomic_write

    def full(path, write, check=None):  # (samples.parquet is written through atomic_write, while the tasks run)
        if Path(path).name == "samples.parquet":
            raise OSError(errno.EFBIG, os.strerror(errno.EFBIG), str(path))
        return real(path, write, check)

    monkeypatch.setattr(store_mod, "atomic_write", full)
    with pytest.raises(
        ResultsError,
        match=r"samples.parquet \[--resume\]: cannot write the study's outputs: file too "
        r"large for the file system; every task is stored",
    ):
        run_study(spec, out, resume=True, progress=False)
    monkeypatch.setattr(store_mod, "atomic_write", real)
    assert not resume(spec, out)
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(ref_out / "samples.parquet"))


# ---------------------------------------------------------------------- refused and failed runs leave nothing
def test_a_run_that_fails_before_its_first_task_leaves_nothing(tmp_path, monkeypatch):
    spec = spec_of(tmp_path)

    def broken(spec_, cell, posture):
        raise RuntimeError("a bug in the first task")

    monkeypatch.setattr(execute_mod, "run_task", broken)
    with pytest.raises(RuntimeError, match="a bug"):
        run_study(spec, tmp_path / "a" / "out", progress=False)
    assert not (tmp_path / "a").exists()  # the directory and the parent it created are gone
    (tmp_path / "empty").mkdir()
    with pytest.raises(RuntimeError, match="a bug"):
        run_study(spec, tmp_path / "empty", progress=False)
    assert list((tmp_path / "empty").iterdir()) == []  # a directory the user made stays, empty


def test_a_stub_without_finished_tasks_does_not_block_a_new_run(tmp_path):
    # what an older thumbopt left after a refused run: progress.json, an empty tasks/
    spec = spec_of(tmp_path)
    out = tmp_path / "out"
    (out / "tasks").mkdir(parents=True)
    (out / "progress.json").write_text(json.dumps({"format": store_mod.FORMAT, "done": []}))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run_study(spec, out, progress=False)
    assert any("lists no finished task" in str(w.message) for w in caught)
    assert (out / "manifest.json").is_file()


def test_a_second_run_into_a_directory_in_use_is_refused(tmp_path):
    spec = spec_of(tmp_path)
    first = ResultsStore(tmp_path / "out", spec)
    first.open(first.check(False))  # holds the lock, as a running study does
    try:
        with pytest.raises(ResultsError, match=r"out \[-o\]: another thumbopt run is writing into this directory now"):
            run_study(spec, tmp_path / "out", progress=False)
        assert (tmp_path / "out" / "progress.json").is_file()  # the first run's file is untouched
    finally:
        first.rollback()
    assert not (tmp_path / "out").exists()


def test_resume_removes_stale_temporary_files_of_the_store_only(reference, tmp_path):
    spec, _ = reference
    out = copy_of(reference, tmp_path)
    stale = [
        out / ".progress.json.abcd1234.tmp",
        out / "tasks" / f".{TASK}.parquet.x_y_z_12.tmp",
        out / "tasks" / f".{TASK}.arrow.q1w2e3r4.tmp",  # (a table on its way from a worker to its parent)
    ]
    keep = [out / ".notes.abcd1234.tmp", out / "tasks" / ".other.parquet.abcd1234.tmp"]
    for p in stale + keep:
        p.write_text("partial")
    assert not resume(spec, out)
    assert not any(p.exists() for p in stale) and all(p.exists() for p in keep)


# ---------------------------------------------------------------------- SIGKILL: workers die, resume completes
def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except (OSError, IndexError):
                continue
            if int(fields[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (a dead child nobody reaped yet)."""
    try:
        return (Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]) != "Z"
    except OSError:
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads worker processes from /proc (Linux)")
@pytest.mark.parametrize("how", ["pdeathsig", "parent-poll"])
def test_sigkill_leaves_no_workers_and_resume_equals_an_uninterrupted_run(reference, tmp_path, how):
    _, ref_out = reference
    spec_file = write_spec(tmp_path / "s.toml")
    out = tmp_path / "out"
    # parent-poll: prctl made a no-op (option 0), so only the portable fallback thread can end the workers
    pre = "import thumbopt.study.execute as e; e._PR_SET_PDEATHSIG = 0; " if how == "parent-poll" else ""
    # each task 0.15 s longer (in the forked workers too), so that the parent is killed with tasks to go
    # (the 8 tasks of 20 samples take a few ms each, less than finding the first record and the workers)
    slow = (
        "import time, thumbopt.study.execute as e; _run = e.run_task; "
        "e.run_task = lambda *a, **k: (time.sleep(0.15), _run(*a, **k))[1]; "
    )
    code = pre + slow + "import sys; from thumbopt.cli import main; sys.exit(main(sys.argv[1:]))"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            code,
            "study",
            "run",
            str(spec_file),
            "-o",
            str(out),
            "--workers",
            "2",
            "--solver",
            SOLVER,
            "--quiet",
            "--no-report",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list(out.glob("tasks/*.json")):
            time.sleep(0.02)
        workers = _children(proc.pid)
        assert len(workers) == 2 and list(out.glob("tasks/*.json")), "the study did not start its workers"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    deadline = time.monotonic() + 5
    while any(_alive(w) for w in workers) and time.monotonic() < deadline:
        time.sleep(0.05)
    left = [w for w in workers if _alive(w)]
    for w in left:
        os.kill(w, signal.SIGKILL)
    assert not left, "workers outlived their SIGKILLed parent"
    stored = len(list(out.glob("tasks/*.json")))  # progress.json is written after a task's record: it may lag
    assert 1 <= stored < 8
    assert (
        main(["study", "run", str(spec_file), "-o", str(out), "--resume", "--solver", SOLVER, "--quiet", "--no-report"])
        == 0
    )
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(ref_out / "samples.parquet"))
    assert not list(out.rglob("*.tmp"))
    # (tables the killed run's workers were handing over: removed by the next run, in one process too)
    assert not list(store_mod.HANDOVER_RAM_DIR.glob(f"{store_mod.HANDOVER_PREFIX}{proc.pid}.*"))


def test_fresh_results_are_verified_and_readable(reference):
    spec, out = reference
    store = ResultsStore(out, spec)
    plan = store.check(True)
    assert plan.todo == [] and len(plan.done) == 8 and plan.notes == []
    assert isinstance(pq.read_table(out / "tasks" / f"{TASK}.parquet"), pa.Table)


def test_ctrl_c_says_what_was_kept(tmp_path, capsys, monkeypatch):
    spec_file = write_spec(tmp_path / "s.toml")
    real = execute_mod.run_task
    calls = []

    def interrupted_at(n):
        def run(spec_, cell, posture):
            calls.append(1)
            if len(calls) == n:
                raise KeyboardInterrupt
            return real(spec_, cell, posture)

        return run

    argv = ["study", "run", str(spec_file), "-o", str(tmp_path / "out"), "--solver", SOLVER, "--quiet", "--no-report"]
    monkeypatch.setattr(execute_mod, "run_task", interrupted_at(1))
    assert main(argv) == 130
    assert capsys.readouterr().err == "thumbopt: interrupted before the first task finished; nothing was kept\n"
    assert not (tmp_path / "out").exists()
    calls.clear()
    monkeypatch.setattr(execute_mod, "run_task", interrupted_at(3))
    assert main(argv) == 130
    assert capsys.readouterr().err == (
        f"thumbopt: interrupted; 2 finished tasks are kept in {tmp_path / 'out'}: continue with --resume\n"
    )


# ---------------------------------------------------------------------- tasks stored by the workers
def csv_cells(path: Path) -> list[list[str]]:
    """A CSV's cells with numbers rounded to 9 significant digits (tables compared across runs)."""
    import csv

    def cell(x: str) -> str:
        try:
            return f"{float(x):.9g}"
        except ValueError:
            return x

    return [[cell(x) for x in row] for row in csv.reader(path.open())]


def test_worker_written_tasks_verify_on_resume(reference, tmp_path, monkeypatch):
    spec, ref_out = reference

    def parent_writes(*a, **k):
        raise AssertionError("the parent wrote a task's files")

    monkeypatch.setattr(ResultsStore, "store_task", parent_writes)  # (the workers write through TaskFiles)
    ram = tmp_path / "ram"  # (standing in for /dev/shm, inherited by the forked workers)
    ram.mkdir()
    monkeypatch.setattr(store_mod, "HANDOVER_RAM_DIR", ram)
    monkeypatch.setattr(store_mod, "HANDOVER_RAM_RESERVE_BYTES", 0)
    received = []
    receive = store_mod.HandedTask.receive
    monkeypatch.setattr(store_mod.HandedTask, "receive", lambda self: received.append(self.table_file) or receive(self))
    out = tmp_path / "out"
    run_study(spec, out, workers=2, progress=False)
    assert len(received) == 8 and all(Path(f).parent == ram for f in received)
    assert not list(out.rglob("*.tmp")) and not list(ram.iterdir())  # (the tables the workers handed over are gone)
    plan = ResultsStore(out, spec).check(True)
    assert plan.todo == [] and len(plan.done) == 8 and plan.notes == []
    assert len(json.loads((out / "progress.json").read_text())["done"]) == 8
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(ref_out / "samples.parquet"))
    for name in ("summary.csv", "table3.csv"):
        assert csv_cells(out / name) == csv_cells(ref_out / name)


def _killed_while_writing(what: str):
    """Patch the store's writers in this (child) process so that it SIGKILLs itself at ``what``."""

    def die() -> None:
        os.kill(os.getpid(), signal.SIGKILL)

    real_text = store_mod.atomic_write_text

    def half_table(path, table, check=None, **options):
        def write(tmp):
            pq.write_table(table, tmp)
            os.truncate(tmp, os.path.getsize(tmp) // 2)
            die()

        store_mod.atomic_write(path, write, check)

    def record(path, text, check=None):
        if what == "before the record":
            die()
        if what == "in the record":

            def write(tmp):
                Path(tmp).write_text(text[: len(text) // 2])
                die()

            store_mod.atomic_write(path, write, check)
        return real_text(path, text, check)

    if what == "in the table":
        store_mod.atomic_write_table = half_table
    store_mod.atomic_write_text = record


@pytest.mark.skipif("fork" not in __import__("multiprocessing").get_all_start_methods(), reason="forks a writer")
@pytest.mark.parametrize("what", ["in the table", "before the record", "in the record"])
def test_a_worker_killed_while_writing_leaves_no_task_that_verifies(reference, tmp_path, what):
    import multiprocessing as mp

    spec, _ = reference
    out = copy_of(reference, tmp_path)
    store = ResultsStore(out, spec)
    cell, posture = spec.tasks()[0]
    for p in store.task_paths(cell, posture):
        p.unlink()
    res = execute_mod.run_task(spec, cell, posture)

    def child() -> None:
        _killed_while_writing(what)
        store.files.write(res)
        os._exit(0)  # (not reached: the writer kills the process)

    proc = mp.get_context("fork").Process(target=child)
    proc.start()
    proc.join(60)
    assert proc.exitcode == -signal.SIGKILL
    assert list(out.rglob(f"*{task_name(cell, posture)}*")), "the writer was killed before it wrote anything"
    plan = ResultsStore(out, spec).check(True)
    assert plan.todo == [(cell, posture)] and task_name(cell, posture) not in plan.done
    notes = resume(spec, out)  # the run says why the task runs again
    assert notes == plan.notes and len(notes) == 1 and task_name(cell, posture) in notes[0]
    assert ResultsStore(out, spec).check(True).todo == [] and not list(out.rglob("*.tmp"))


def test_samples_written_while_the_tasks_run_equal_the_whole_table_written_at_the_end(reference, tmp_path):
    spec, ref_out = reference
    out = copy_of(reference, tmp_path)
    (out / "samples.parquet").unlink()
    ResultsStore(out, spec).assemble(wait=True)  # (no writer started: the whole table at the end)
    a, b = pq.read_table(ref_out / "samples.parquet"), pq.read_table(out / "samples.parquet")
    assert same_table(a, b) and a.schema == b.schema
    assert (
        a.schema.metadata
        == b.schema.metadata
        == {store_mod.FINGERPRINT_KEY: ResultsStore(out, spec).fingerprint.encode()}
    )
    assert pq.ParquetFile(ref_out / "samples.parquet").metadata.num_row_groups == 8  # one per task


def test_the_samples_writer_gives_up_on_tables_of_other_columns(tmp_path):
    w = store_mod._SamplesWriter(tmp_path / "samples.parquet", "f")
    w.put(pa.table({"a": [1.0], "b": [2.0]}))
    w.put(pa.table({"a": [1.0], "c": [2.0]}))
    assert w.close() is False and not list(tmp_path.iterdir())
    w = store_mod._SamplesWriter(tmp_path / "samples.parquet", "f")
    w.put(pa.table({"a": [1.0], "b": [2.0]}))
    w.put(pa.table({"b": [4.0], "a": [3.0]}))  # the same columns in another order
    assert w.close() is True
    assert pq.read_table(tmp_path / "samples.parquet").to_pydict() == {"a": [1.0, 3.0], "b": [2.0, 4.0]}
    w = store_mod._SamplesWriter(tmp_path / "x.parquet", "f")
    w.put(pa.table({"a": [1.0]}))
    assert w.close(abort=True) is False and sorted(p.name for p in tmp_path.iterdir()) == ["samples.parquet"]


def test_a_worker_whose_parent_is_gone_starts_no_task(monkeypatch):
    ran = []

    class Exited(Exception):
        pass

    def exit_(code):
        raise Exited(code)

    monkeypatch.setattr(execute_mod, "run_task", lambda *a: ran.append(a) or "result")
    monkeypatch.setattr(execute_mod.os, "_exit", exit_)
    monkeypatch.setattr(execute_mod, "_PARENT_PID", os.getppid())  # (this process's parent: still there)
    assert execute_mod._run_then(lambda r: r + " stored", "spec", "cell", "lateral") == "result stored"
    monkeypatch.setattr(execute_mod, "_PARENT_PID", os.getppid() + 100_000)  # (a parent this process no longer has)
    with pytest.raises(Exited):
        execute_mod._run_then(lambda r: r, "spec", "cell", "opposition")
    assert ran == [("spec", "cell", "lateral")]
    monkeypatch.setattr(execute_mod, "_PARENT_PID", None)  # (not a worker: no check)
    assert execute_mod._run_then(lambda r: r, "spec", "cell", "opposition") == "result"
