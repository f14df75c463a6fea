"""Reading input files and choosing output paths, with one-line errors for every way they fail.

Every reader of a user's file (model TOML and .osim, problem, study, path-fit and proxy specs)
goes through :func:`read_text` / :func:`load_toml` (a directory it reads, such as a study's
results, through :func:`input_dir`), and every command that writes a file or a results
directory checks it first with :func:`output_file` / :func:`output_dir` (``parents=True``: the
missing parents are created later, as ``mkdir -p``). What each one refuses, always as an
:class:`~thumbopt.errors.InputError` (or the subclass the caller names) that says which file and
what is accepted:

- a path that does not exist, is a directory where a file is expected (or a file where a
  directory is expected), cannot be read or written (permissions, a read-only file system), is a
  symlink loop, or whose name is too long for the file system;
- a file larger than :data:`MAX_INPUT_BYTES`, a binary file (a NUL byte), text that is not UTF-8;
- TOML that does not parse (with its line);
- an output that would replace one of the run's own inputs.

Outputs are written with :func:`atomic_write_bytes` / :func:`atomic_write_text` (a temporary file
beside the target, optionally checked, then renamed into place: a crash or a failed check never
leaves a half-written or unloadable file under the real name).
"""

from __future__ import annotations

import errno
import os
import re
import stat
import tempfile
import tomllib
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from thumbopt.errors import InputError

#: Largest input file read (bytes). Model files are about 100 kB; specs a few kB.
MAX_INPUT_BYTES = 64 * 2**20

_ERRNO_WORDS = {
    errno.ENOENT: "file not found",
    errno.EISDIR: "a directory, not a file",
    errno.ENOTDIR: "a part of the path is not a directory",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ELOOP: "a symlink loop",
    errno.ENAMETOOLONG: "a name too long for the file system",
    errno.EROFS: "a read-only file system",
    errno.ENOSPC: "no space left on the device",
    errno.EFBIG: "file too large for the file system",
    errno.EDQUOT: "disk quota exceeded",
}


def os_error_words(exc: OSError) -> str:
    """A short phrase for an OSError (``"permission denied"``), without the path."""
    return _ERRNO_WORDS.get(exc.errno or -1) or (exc.strerror or type(exc).__name__).lower()


def _error(cls: type[InputError], message: str, path: str | os.PathLike, key: str | None, accepted=None) -> InputError:
    return cls(message, file=str(path), key=key, accepted=accepted)


def read_bytes(
    path: str | os.PathLike,
    *,
    what: str,
    error: type[InputError] = InputError,
    key: str | None = None,
    max_bytes: int = MAX_INPUT_BYTES,
) -> bytes:
    """The bytes of the input file ``path`` (a ``what``, e.g. ``"model file"``).

    Raises ``error`` naming the file (and ``key``, e.g. the option it came from) when the file
    cannot be read as a regular file of at most ``max_bytes``.
    """
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        raise _error(error, f"cannot read the {what}: {os_error_words(exc)}", p, key) from None
    except ValueError as exc:  # embedded NUL in the path
        raise _error(error, f"cannot read the {what}: invalid path ({exc})", repr(str(path)), key) from None
    if p.is_dir():
        raise _error(error, f"the {what} is a directory, not a file", p, key)
    if st.st_size > max_bytes:
        raise _error(error, f"the {what} is {st.st_size} bytes, larger than the limit of {max_bytes}", p, key)
    try:
        with open(p, "rb") as fh:
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise _error(error, f"cannot read the {what}: {os_error_words(exc)}", p, key) from None
    if len(data) > max_bytes:
        raise _error(error, f"the {what} is larger than the limit of {max_bytes} bytes", p, key)
    return data


def read_text(
    path: str | os.PathLike,
    *,
    what: str,
    error: type[InputError] = InputError,
    key: str | None = None,
    max_bytes: int = MAX_INPUT_BYTES,
) -> str:
    """The UTF-8 text of the input file ``path``; binary or non-UTF-8 content is refused."""
    data = read_bytes(path, what=what, error=error, key=key, max_bytes=max_bytes)
    if b"\x00" in data:
        raise _error(error, f"the {what} is a binary file, not text", path, key, accepted="UTF-8 text")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise error(
            f"the {what} is not UTF-8 text (byte {exc.start}, line {line})",
            file=str(path),
            key=key,
            line=line,
            accepted="UTF-8 text",
        ) from None
    return text.removeprefix("\ufeff")


def toml_type_name(v: Any) -> str:
    """What a TOML value is, for a message ("a string", "a table", ...; other types by name)."""
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a table",
    }.get(type(v), type(v).__name__)


def load_toml(
    path: str | os.PathLike, *, what: str, error: type[InputError] = InputError, key: str | None = None
) -> tuple[dict[str, Any], str]:
    """``(mapping, text)`` of the TOML file ``path``; a parse error names its line."""
    text = read_text(path, what=what, error=error, key=key)
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        m = re.search(r"line (\d+)", str(exc))
        raise error(
            f"the {what} is not valid TOML: {exc}", file=str(path), key=key, line=int(m.group(1)) if m else None
        ) from None
    except RecursionError:
        raise error(f"the {what} nests tables or arrays too deeply", file=str(path), key=key) from None


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.resolve() == b.resolve() or (a.exists() and b.exists() and os.path.samefile(a, b))
    except (OSError, RuntimeError):
        return False


def _check_name(
    p: Path, parent: Path, what: str, key: str | None, error: type[InputError], shown: Path | None = None
) -> None:
    try:
        max_name = os.pathconf(parent, "PC_NAME_MAX")
    except (OSError, ValueError):
        max_name = 255
    if len(os.fsencode(p.name)) > max_name:
        raise _error(error, f"cannot write the {what}: the name is longer than {max_name} bytes", shown or p, key)


def _check_parent(p: Path, what: str, key: str | None, error: type[InputError], shown: Path | None = None) -> None:
    """``p``'s directory exists and is writable, and ``p``'s name fits; errors name ``shown`` (default ``p``)."""
    parent = p.parent if str(p.parent) else Path(".")
    shown = shown or p
    try:
        if not parent.exists():
            raise _error(error, f"cannot write the {what}: its directory {parent} does not exist", shown, key)
        if not parent.is_dir():
            raise _error(error, f"cannot write the {what}: {parent} is not a directory", shown, key)
    except OSError as exc:
        raise _error(error, f"cannot write the {what} in its directory: {os_error_words(exc)}", shown, key) from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise _error(error, f"cannot write the {what}: its directory {parent} is not writable", shown, key)
    _check_name(p, parent, what, key, error, shown)


def output_file(
    path: str | os.PathLike,
    *,
    what: str,
    key: str | None = None,
    overwrite: bool = True,
    inputs: Iterable[str | os.PathLike] = (),
    error: type[InputError] = InputError,
    force_option: str | None = None,
) -> Path:
    """Check that the file ``path`` can be written (its directory exists and is writable, it is not
    a directory, not one of ``inputs``; with ``overwrite=False`` it must not exist yet, and the
    error names ``force_option``, the option that allows replacing it, when given).

    Nothing is written here; write with :func:`atomic_write_bytes` or :func:`atomic_write_text`.
    """
    p = Path(path)
    for src in inputs:
        if _same_file(p, Path(src)):
            raise _error(error, f"the {what} would replace the input file {src}; choose another output path", p, key)
    try:
        if p.is_symlink() and not p.exists():
            raise _error(error, f"cannot write the {what}: it is a dangling symlink or a symlink loop", p, key)
        if p.is_dir():
            raise _error(error, f"cannot write the {what}: it is a directory", p, key)
        if p.exists() and not overwrite:
            how = (
                f"give {force_option} to replace it, or choose another path"
                if force_option
                else "remove it or choose another path"
            )
            raise _error(error, f"the {what} already exists; it is not replaced ({how})", p, key)
    except OSError as exc:
        raise _error(error, f"cannot write the {what}: {os_error_words(exc)}", p, key) from None
    _check_parent(p, what, key, error)
    return p


def output_dir(
    path: str | os.PathLike,
    *,
    what: str,
    key: str | None = None,
    error: type[InputError] = InputError,
    parents: bool = False,
) -> Path:
    """Check that the directory ``path`` exists as a writable directory or can be created: its
    parent exists and is writable, or with ``parents=True`` (``mkdir -p``) its nearest existing
    ancestor is a writable directory and no missing name is too long. Nothing is created here."""
    p = Path(path)
    try:
        if p.is_symlink() and not p.exists():
            raise _error(error, f"cannot use the {what}: it is a dangling symlink or a symlink loop", p, key)
        if p.exists():
            if not p.is_dir():
                raise _error(error, f"the {what} is a file, not a directory", p, key)
            if not os.access(p, os.W_OK | os.X_OK):
                raise _error(error, f"the {what} is not writable", p, key)
            return p
        if parents:
            missing, ancestor = [p], p.parent
            while not ancestor.exists() and ancestor != ancestor.parent:
                if ancestor.is_symlink():
                    raise _error(
                        error, f"cannot use the {what}: {ancestor} is a dangling symlink or a symlink loop", p, key
                    )
                missing.append(ancestor)
                ancestor = ancestor.parent
            for m in missing:
                _check_name(m, ancestor, what, key, error, shown=p)
            _check_parent(missing[-1], what, key, error, shown=p)
            return p
    except OSError as exc:
        raise _error(error, f"cannot use the {what}: {os_error_words(exc)}", p, key) from None
    _check_parent(p, what, key, error)
    return p


def input_dir(
    path: str | os.PathLike, *, what: str, key: str | None = None, error: type[InputError] = InputError
) -> Path:
    """Check that ``path`` is an existing, readable directory (a ``what``, e.g. ``"results
    directory"``); raises ``error`` naming it when it is missing, a file, a symlink loop or
    unreadable, or its name is too long."""
    p = Path(path)
    try:
        st = p.stat()
    except OSError as exc:
        words = "no such directory" if exc.errno == errno.ENOENT else os_error_words(exc)
        raise _error(error, f"cannot read the {what}: {words}", p, key) from None
    except ValueError as exc:  # embedded NUL in the path
        raise _error(error, f"cannot read the {what}: invalid path ({exc})", repr(str(path)), key) from None
    if not stat.S_ISDIR(st.st_mode):
        raise _error(error, f"the {what} is a file, not a directory", p, key)
    if not os.access(p, os.R_OK | os.X_OK):
        raise _error(error, f"cannot read the {what}: permission denied", p, key)
    return p


# ============================================================================ atomic writes
def _file_mode() -> int:
    """0o666 minus the process umask (mkstemp makes 0o600 files)."""
    um = os.umask(0)
    os.umask(um)
    return 0o666 & ~um


def atomic_write(
    path: str | os.PathLike, write: Callable[[str], None], check: Callable[[str], None] | None = None
) -> None:
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then ``check(tmp_path)`` if
    given (it raises to refuse the file), then rename it into place. On any failure the temporary
    file is removed and ``path`` is left as it was."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name[:200]}.", suffix=".tmp")
        os.close(fd)
    except OSError as exc:
        raise _with_path(exc, path) from None
    try:
        write(tmp)
        if check is not None:
            check(tmp)
        os.chmod(tmp, _file_mode())
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, BrokenPipeError):
            raise _with_path(exc, path) from None
        raise


def _with_path(exc: OSError, path: Path) -> OSError:
    """``exc`` naming the file being written (a full disk's ENOSPC from write or fsync names none)."""
    if exc.filename is None or str(exc.filename).endswith(".tmp"):
        return type(exc)(exc.errno, exc.strerror or os_error_words(exc), str(path))
    return exc


def atomic_write_bytes(path: str | os.PathLike, data: bytes, check: Callable[[str], None] | None = None) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_write`), synced to disk."""

    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())

    atomic_write(path, write, check)


def atomic_write_text(path: str | os.PathLike, text: str, check: Callable[[str], None] | None = None) -> None:
    """UTF-8 ``text`` to ``path`` atomically (see :func:`atomic_write`)."""
    atomic_write_bytes(path, text.encode("utf-8"), check)
