"""The pieces of a study task's table and files: status words as codes, label columns from their
buffers, per-sample columns shared over the blocks, the file read back as it was kept, the
directions batch of a task."""

from __future__ import annotations

import hashlib
import json
import os
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from support.directions import joined_directions
from test_study import same_table
from test_study_resume import spec_of
from thumbopt.study import execute as execute_mod
from thumbopt.study import store as store_mod
from thumbopt.study.store import (
    HandedTask,
    StoredTask,
    TaskFiles,
    _runs,
    _strings,
    task_name,
    task_table,
    word_codes,
)


@pytest.mark.parametrize(
    "values",
    [
        ["optimal"] * 5,
        ["optimal", "infeasible", "optimal", "failed", "infeasible"],
        ["singular", "optimal", "optimal"],  # (the first word is not the most common one)
        ["b"],
        [],
    ],
)
def test_word_codes_give_back_every_row_and_the_sorted_distinct_words(values):
    for given in (values, np.array(values, dtype="<U16"), np.array(values, dtype=object)):
        words, codes = word_codes(given)
        assert words == sorted(set(values)) and codes.dtype == np.int32 and codes.shape == (len(values),)
        assert [words[c] for c in codes] == list(values)
        assert _strings(given).equals(pa.array(list(values), type=pa.string()))


def test_runs_of_words_are_the_words_repeated():
    words, counts = ["palmar", "", "distal", "palmar"], [3, 2, 0, 4]
    expected = [w for w, c in zip(words, counts, strict=True) for _ in range(c)]
    assert _runs(words, counts).equals(pa.array(expected, type=pa.string()))
    assert _runs(["x"], [0]).equals(pa.array([], type=pa.string()))


@pytest.fixture(scope="module")
def one_task(tmp_path_factory):
    spec = spec_of(tmp_path_factory.mktemp("spec"))
    cell, posture = spec.tasks()[0]
    return spec, execute_mod.run_task(spec, cell, posture)


def test_the_task_table_has_every_block_of_samples(one_task):
    spec, res = one_task
    table = task_table(res)
    N, D, M = spec.samples, len(spec.directions), len(res.methods)
    assert table.num_rows == N * D * M
    assert table.column("direction").to_pylist() == [d for _m in range(M) for d in spec.directions for _ in range(N)]
    assert table.column("method").to_pylist() == [m.label for m in res.methods for _ in range(N * D)]
    assert table.column("status").to_pylist() == list(np.concatenate([m.status for m in res.methods]))
    np.testing.assert_array_equal(table.column("sample").to_numpy(), np.tile(np.arange(N), D * M))
    name = f"max_force_{res.samples.muscle_names[0]}_N"
    np.testing.assert_array_equal(table.column(name).to_numpy(), np.tile(res.samples.max_force_N[:, 0], D * M))


def test_a_task_file_reads_back_as_the_table_kept_and_its_checksum_is_of_its_bytes(one_task, tmp_path):
    spec, res = one_task
    stored = TaskFiles(tmp_path / "tasks", "fp").write(res)
    name = task_name(res.cell, res.posture)
    path = tmp_path / "tasks" / f"{name}.parquet"
    back = pq.read_table(path)
    assert back.schema.equals(stored.table.schema, check_metadata=True)  # (types and the fingerprint)
    assert same_table(back, stored.table) and same_table(back, task_table(res))
    record = json.loads((tmp_path / "tasks" / f"{name}.json").read_text())
    assert record["parquet_sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
    assert record["rows"] == back.num_rows
    assert record["methods"][res.primary]["statuses"] == {
        str(k): int(v) for k, v in zip(*np.unique(res.method(res.primary).status, return_counts=True), strict=True)
    }


@pytest.fixture
def ram_dir(tmp_path, monkeypatch):
    """A directory standing in for the RAM file system of hand-over files."""
    d = tmp_path / "shm"
    d.mkdir()
    monkeypatch.setattr(store_mod, "HANDOVER_RAM_DIR", d)
    monkeypatch.setattr(store_mod, "HANDOVER_RAM_RESERVE_BYTES", 0)
    return d


@pytest.mark.parametrize("where", ["ram", "ram without room", "no ram file system"])
def test_a_handed_task_reaches_the_parent_as_the_stored_table_and_leaves_no_file(
    one_task, tmp_path, ram_dir, monkeypatch, where
):
    spec, res = one_task
    if where == "ram without room":
        monkeypatch.setattr(store_mod, "HANDOVER_RAM_RESERVE_BYTES", 1 << 62)
    elif where == "no ram file system":
        monkeypatch.setattr(store_mod, "HANDOVER_RAM_DIR", tmp_path / "none")
    files = TaskFiles(tmp_path / "tasks", "fp")
    handed = files.write_and_hand_over(res)
    assert isinstance(handed, HandedTask)
    name = Path(handed.table_file).name
    if where == "ram":  # named after the study's process (which made the writer), which removes it
        assert Path(handed.table_file).parent == ram_dir and store_mod._HANDOVER.match(name)
        assert int(store_mod._HANDOVER.match(name).group("pid")) == files.owner_pid == os.getpid()
    else:
        assert Path(handed.table_file).parent == tmp_path / "tasks" and store_mod._TMP.match(
            name
        )  # (resume removes it)
    received = pickle.loads(pickle.dumps(handed)).receive()  # (as the process executor sends it)
    assert not Path(handed.table_file).exists() and not any(ram_dir.iterdir())
    assert isinstance(received, StoredTask) and received.record == handed.record
    assert Path(handed.task_file) == tmp_path / "tasks" / f"{task_name(res.cell, res.posture)}.parquet"
    back = pq.read_table(handed.task_file)
    assert received.table.schema.equals(back.schema, check_metadata=True) and same_table(received.table, back)


def test_stale_handover_files_of_processes_that_are_gone_are_removed(ram_dir):
    import subprocess
    import sys

    gone = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    dead, alive = int(gone.stdout), os.getpid()
    names = [f"thumbopt-handover.{pid}.sim1_x_lateral.abcd1234.arrow" for pid in (dead, alive)]
    other = "thumbopt-handover.notapid.x.arrow"  # (not one of ours: never touched)
    for n in [*names, other]:
        (ram_dir / n).write_bytes(b"x")
    assert store_mod.remove_stale_handover_files() == [names[0]]
    assert sorted(f.name for f in ram_dir.iterdir()) == sorted([names[1], other])
    assert store_mod.remove_stale_handover_files(alive) == [names[1]]  # (a process's own, after its workers)
    assert [f.name for f in ram_dir.iterdir()] == [other]


def test_a_handed_task_whose_ipc_file_is_gone_is_read_from_its_task_file(one_task, tmp_path, ram_dir):
    spec, res = one_task
    handed = TaskFiles(tmp_path / "tasks", "fp").write_and_hand_over(res)
    Path(handed.table_file).unlink()
    received = handed.receive()
    assert same_table(received.table, pq.read_table(handed.task_file))


def test_the_table_goes_in_the_pickle_when_the_ipc_file_cannot_be_written(one_task, tmp_path, monkeypatch):
    spec, res = one_task

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(store_mod.pa, "OSFile", full_disk)
    got = TaskFiles(tmp_path / "tasks", "fp").write_and_hand_over(res)
    assert isinstance(got, StoredTask) and same_table(got.table, task_table(res))
    assert sorted(f.name for f in (tmp_path / "tasks").iterdir()) == sorted(
        f"{task_name(res.cell, res.posture)}.{ext}" for ext in ("json", "parquet")
    )  # (no temporary file left)


@pytest.mark.parametrize("singular", [False, True])
def test_the_directions_batch_is_each_direction_built_and_joined(one_task, singular):
    spec, res = one_task
    samples = res.samples
    if singular:
        mask = np.zeros(samples.C.shape[0], dtype=bool)
        mask[::3] = True
        samples = replace(samples, singular=mask, C=np.where(mask[:, None, None], np.nan, samples.C))
    C = np.where(~samples.singular[:, None, None], samples.C, 0.0)
    expected = joined_directions(samples, spec.directions, C)
    got = execute_mod.directions_batch(samples, spec.directions)
    for field in ("C", "max_force_N", "pcsa_cm2", "direction", "perp1", "perp2"):
        np.testing.assert_array_equal(getattr(got, field), getattr(expected, field), err_msg=field)
    assert (got.output_names, got.muscle_names, got.direction_name) == (
        expected.output_names,
        expected.muscle_names,
        expected.direction_name,
    )
    one = execute_mod.directions_batch(samples, spec.directions[:1])
    assert one.direction_name == spec.directions[0] and one.N == samples.C.shape[0]
