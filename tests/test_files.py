"""thumbopt.files: every way of failing to read an input or write an output is one typed error."""

from __future__ import annotations

import os

import pytest

from thumbopt.errors import InputError, SpecError
from thumbopt.files import load_toml, output_dir, output_file, read_text


def _write(name: str, data: bytes):
    def make(d):
        (d / name).write_bytes(data)
        return d / name

    return make


def _msg(exc_info) -> str:
    text = str(exc_info.value)
    assert "\n" not in text
    return text


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        (lambda d: d / "missing.toml", "file not found"),
        (lambda d: d, "directory"),
        (_write("bin.toml", b"a = 1\x00\x01"), "binary"),
        (_write("latin.toml", 'name = "m\xfcller"'.encode("latin-1")), "not UTF-8"),
        (_write("bad.toml", b"a = \n"), "not valid TOML"),
        (_write("deep.toml", b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n"), "deeply"),
        (lambda d: d / ("x" * 300 + ".toml"), "too long"),
    ],
)
def test_unreadable_inputs_are_one_line_errors(tmp_path, make, fragment):
    path = make(tmp_path)
    with pytest.raises(SpecError) as info:
        load_toml(path, what="study spec", error=SpecError)
    assert fragment in _msg(info) and "study spec" in str(info.value)


def test_symlink_loop_is_refused(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    os.symlink(b, a)
    os.symlink(a, b)
    with pytest.raises(InputError) as info:
        read_text(a, what="model file")
    assert "symlink loop" in _msg(info)


def test_utf8_bom_is_accepted(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbfa = 1\n")
    assert load_toml(p, what="spec")[0] == {"a": 1}


def test_output_file_checks(tmp_path):
    src = tmp_path / "in.osim"
    src.write_text("<x/>")
    with pytest.raises(InputError, match="would replace the input"):
        output_file(src, what="model file", inputs=[src])
    with pytest.raises(InputError, match="does not exist"):
        output_file(tmp_path / "nowhere" / "x.toml", what="model file")
    with pytest.raises(InputError, match="is a directory"):
        output_file(tmp_path, what="model file")
    with pytest.raises(InputError, match="already exists"):
        output_file(src, what="model file", overwrite=False)
    assert output_file(tmp_path / "new.toml", what="model file") == tmp_path / "new.toml"


def test_output_dir_checks(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(InputError, match="is a file, not a directory"):
        output_dir(f, what="results directory")
    with pytest.raises(InputError, match="does not exist"):
        output_dir(tmp_path / "a" / "b", what="results directory")
    assert output_dir(tmp_path / "new", what="results directory") == tmp_path / "new"


@pytest.mark.skipif(os.geteuid() == 0, reason="root can write into read-only directories")
def test_read_only_directory_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(InputError, match="not writable"):
            output_file(ro / "x.toml", what="model file")
    finally:
        ro.chmod(0o700)


def test_atomic_write_keeps_the_old_file_when_the_check_refuses(tmp_path):
    from thumbopt.files import atomic_write_text

    target = tmp_path / "out.toml"
    target.write_text("old\n")

    def refuse(tmp):
        assert open(tmp).read() == "new\n"  # the check sees the new content before the rename
        raise InputError("refused", file=tmp)

    with pytest.raises(InputError, match="refused"):
        atomic_write_text(target, "new\n", check=refuse)
    assert target.read_text() == "old\n" and sorted(p.name for p in tmp_path.iterdir()) == ["out.toml"]
    atomic_write_text(target, "new\n", check=lambda tmp: None)
    assert target.read_text() == "new\n"


def test_atomic_write_errors_name_the_target(tmp_path, monkeypatch):
    import errno

    from thumbopt import files

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(files.os, "fsync", full)
    with pytest.raises(OSError) as info:
        files.atomic_write_bytes(tmp_path / "x.bin", b"data")
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(tmp_path / "x.bin")
    assert list(tmp_path.iterdir()) == []


def test_store_reexports_the_atomic_writers():
    from thumbopt import files
    from thumbopt.study import store

    assert store.atomic_write_bytes is files.atomic_write_bytes and store.atomic_write_text is files.atomic_write_text
