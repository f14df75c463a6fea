"""The study's process: huge-page advice off during a run (restored after), and the program's exit
(:func:`thumbopt.cli.prepare_exit`: the garbage collector frozen before the interpreter's teardown)
loses nothing: every output is complete, verifies on resume and equals an in-process run."""

from __future__ import annotations

import csv
import gc
import json
import math
import resource
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from test_study import same_table
from test_study_resume import SOLVER, reference, write_spec  # noqa: F401 - the fixture
from thumbopt import pages
from thumbopt.cli import prepare_exit
from thumbopt.study.columns import is_text, numbers, text_codes
from thumbopt.study.store import ResultsStore


def same_csv(a, b, rel: float = 1e-9) -> bool:
    """The two CSV files have the same cells: numbers within ``rel``, words equal."""
    rows_a, rows_b = (list(csv.reader(p.open())) for p in (a, b))
    if len(rows_a) != len(rows_b):
        return False
    for ra, rb in zip(rows_a, rows_b, strict=True):
        for x, y in zip(ra, rb, strict=True):
            try:
                fx, fy = float(x), float(y)
            except ValueError:
                if x != y:
                    return False
                continue
            if not (fx == fy or (math.isnan(fx) and math.isnan(fy)) or math.isclose(fx, fy, rel_tol=rel)):
                return False
    return True


def test_small_pages_switches_the_advice_off_and_restores_it():
    switch = pages._switch()
    if switch is None:
        pytest.skip("this numpy has no huge-page advice switch")
    before = switch(True)
    try:
        with pages.small_pages():
            assert switch(False) is False  # (reads the setting: it was off)
        assert switch(True) is True  # restored
    finally:
        switch(before)


def _faults_of_fresh_arrays(times: int, nbytes: int) -> int:
    """Minor page faults of making, filling and freeing an array of ``nbytes``, ``times`` times."""
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(times):
        a = np.empty(nbytes // 8)
        a.fill(1.0)
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before


def test_reuse_freed_memory_keeps_freed_arrays_for_the_next_ones():
    if pages._glibc() is None:
        pytest.skip("the C library is not glibc")
    pages_per_array = (16 << 20) // resource.getpagesize()
    before_pool = pa.default_memory_pool().backend_name
    with pages.small_pages():  # 4 KiB pages, so that faults count pages
        with pages.reuse_freed_memory() as kept:
            assert kept and pa.default_memory_pool().backend_name == "system"  # (pyarrow's buffers too)
            inside = _faults_of_fresh_arrays(4, 16 << 20)
        after = _faults_of_fresh_arrays(4, 16 << 20)  # glibc's defaults again: each array mapped afresh
    assert pa.default_memory_pool().backend_name == before_pool
    assert inside < 1.5 * pages_per_array  # the first array's pages only
    assert after > 3.5 * pages_per_array


def test_reuse_freed_memory_does_nothing_without_glibc(monkeypatch):
    monkeypatch.setattr(pages, "_glibc", lambda: None)
    pool = pa.default_memory_pool().backend_name
    with pages.reuse_freed_memory() as kept:
        assert kept is False and pa.default_memory_pool().backend_name == pool


def test_prepare_exit_freezes_the_collector():
    try:
        prepare_exit()
        assert gc.get_freeze_count() > 0
    finally:
        gc.unfreeze()


def test_the_program_exits_with_every_output_complete(reference, tmp_path):  # noqa: F811
    spec, ref_out = reference
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "thumbopt", "study", "run", str(write_spec(tmp_path / "s.toml")), "-o", str(out)]
        + ["--solver", SOLVER, "--quiet", "--no-report"],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.rstrip().endswith("manifest.json")  # stdout flushed to its last line
    assert same_table(pq.read_table(out / "samples.parquet"), pq.read_table(ref_out / "samples.parquet"))
    for name in ("summary.csv", "table3.csv", "methods_summary.csv"):
        assert same_csv(out / name, ref_out / name), name
    assert json.loads((out / "manifest.json").read_text())["outputs"]
    plan = ResultsStore(out, spec).check(True)  # every task verifies (sha256, rows, fingerprint)
    assert plan.todo == [] and plan.notes == []
    assert not list(out.rglob("*.tmp"))


def test_columns_read_from_the_buffers_equal_pyarrows_conversion():
    t = pa.concat_tables(
        [pa.table({"i": np.arange(7, dtype=np.int8), "b": np.arange(7) % 3 == 0, "f": np.linspace(0, 1, 7)})] * 3
    )
    with_nulls = pa.table({"f": pa.array([1.0, None, 3.0])})
    for tab in (t, t.slice(3, 11), t.slice(5, 1), with_nulls):
        for name in tab.column_names:
            got = numbers(tab, name)
            want = tab.column(name).to_numpy()
            assert got.dtype == want.dtype and np.array_equal(got, want, equal_nan=True), name


def test_text_codes_of_plain_and_dictionary_columns_agree():
    """A text column's codes and words, plain or dictionary-encoded (as the report reads them, with
    chunks of other dictionaries, words in another order and words no row has): the words in the
    order of their first row, and each row's word the same."""
    words = ["lateral", "opposition", "lateral", "key", "opposition", "lateral"]
    plain = pa.chunked_array([pa.array(words[:3]), pa.array(words[3:])])
    dictionary = pa.chunked_array(
        [
            pa.DictionaryArray.from_arrays(
                pa.array([1, 2, 1], pa.int32()), pa.array(["unused", "lateral", "opposition"])
            ),
            pa.DictionaryArray.from_arrays(pa.array([0, 1, 2], pa.int32()), pa.array(["key", "opposition", "lateral"])),
        ]
    )
    for col in (plain, dictionary, plain.combine_chunks(), dictionary.combine_chunks()):
        assert is_text(col)
        codes, values = text_codes(col)
        assert values == ["lateral", "opposition", "key"] and codes.dtype == np.int64
        assert [values[c] for c in codes] == words
    assert not is_text(pa.array([1, 2]))


def test_a_study_run_does_not_import_pandas(tmp_path):
    code = (
        "import sys; from thumbopt.cli import main; "
        f"code = main(['study', 'run', {str(write_spec(tmp_path / 's.toml', samples=10))!r}, '-o', "
        f"{str(tmp_path / 'out')!r}, '--solver', {SOLVER!r}, '--quiet', '--no-report']); "
        "print(code, 'pandas' in sys.modules)"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.stdout.split()[-2:] == ["0", "False"], proc.stderr
