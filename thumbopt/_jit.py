"""numba for every compiled part of thumbopt: the cache directory, the decorators, the
first-compile notice, threads.

Every numba module of thumbopt (the LP kernel ``thumbopt.solvers.batched_simplex.kernel``, the
certificate loop in ``thumbopt.solvers.certificate``, the QP kernel
``thumbopt.solvers.batched_qp._kernel``, the feasible-set kernel ``thumbopt.forcesets._kernel``,
the model core's muscle-path and per-sample kernels ``thumbopt.model._path_kernel`` and
``thumbopt.model._sample_kernel``)
compiles through this module, so that all of them share one cache choice and one notice:

- **Cache.** Functions are compiled with ``cache=True``: the machine code is written once and
  loaded by every later process. numba puts it in ``__pycache__`` beside each module's source
  when that directory is writable. Where it is not (a read-only install), and the user has not
  set ``NUMBA_CACHE_DIR`` themselves, this module sets ``NUMBA_CACHE_DIR`` to
  :data:`USER_CACHE_DIR` (``$XDG_CACHE_HOME/thumbopt/numba``, default
  ``~/.cache/thumbopt/numba``) before numba compiles anything. It must therefore be imported
  before any compiled module is (each of them imports its decorators from here). A cached
  function of thumbopt is stale when any of its compiled modules or this one changed, not only
  its own file (:class:`KernelSourcesStamp`, :data:`KERNEL_SOURCES`).
- **Decorators.** :func:`njit` (numba's, with ``cache=True`` and ``_nrt`` where this numba has
  it); :data:`kernel_jit` and :data:`kernel_inline` with the LP kernel's options.
- **Notice.** :func:`first_call` runs the first call of a compiled function of this process; if
  that call compiles (a cache miss) and stderr is a terminal, one line says so on stderr
  (:func:`notice`). Nothing is printed when stderr is not a terminal or when the code comes from
  the cache.
- **Start-up.** numba's numpy support is imported without its import-time BLAS check, which
  imports ``scipy.linalg`` (0.2 s of every process that loads a kernel); the check is back in
  place for anything that uses BLAS (:func:`_load_numpy_support_without_blas_check`).
- **Threads.** :func:`max_threads`: the most threads a solve uses (``NUMBA_NUM_THREADS``, by
  default the number of cores); the drivers run compiled code on their own threads (it releases
  the GIL), not in numba's thread pool.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO, TypeVar


def notice(what: str) -> str:
    """The line printed (on a terminal) when ``what`` is compiled rather than loaded from the cache."""
    return f"thumbopt: compiling {what}, once (later runs load it from the cache)"


#: The notice of the LP kernel.
COMPILE_NOTICE = notice("the LP kernel")


def _user_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "thumbopt" / "numba"


#: Where compiled kernels go when the package directory is read-only (and NUMBA_CACHE_DIR is unset).
USER_CACHE_DIR = _user_cache_dir()


def _package_dir_writable() -> bool:
    """Whether numba can write its cache beside thumbopt's modules (tried as numba tries it: a
    temporary file in ``__pycache__``; permission bits alone say nothing for root or a read-only
    mount)."""
    import tempfile

    pycache = Path(__file__).resolve().parent / "__pycache__"
    try:
        pycache.mkdir(exist_ok=True)
        tempfile.TemporaryFile(dir=pycache).close()
    except OSError:
        return False
    return True


def _choose_cache_dir() -> str | None:
    """Set NUMBA_CACHE_DIR to the user cache directory where the package directory is read-only;
    returns the directory numba will use (None: numba's default, ``__pycache__`` beside each module)."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    if _package_dir_writable():
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(USER_CACHE_DIR)
    return str(USER_CACHE_DIR)


CACHE_DIR = _choose_cache_dir()

import numba  # noqa: E402  (after NUMBA_CACHE_DIR is settled)
from llvmlite import ir as llvm_ir  # noqa: E402
from numba.core import config as _numba_config  # noqa: E402
from numba.core import event as _numba_event  # noqa: E402
from numba.core import types  # noqa: E402
from numba.extending import intrinsic  # noqa: E402

# numba's config module sets its settings at import (from the environment): mypy does not see them.
if CACHE_DIR is not None and _numba_config.CACHE_DIR != CACHE_DIR:  # type: ignore[attr-defined]  # numba imported earlier
    _numba_config.CACHE_DIR = CACHE_DIR  # type: ignore[attr-defined]


def _load_numpy_support_without_blas_check() -> bool:
    """Import numba's numpy support (``numba.np.arraymath``) with its import-time BLAS check
    skipped; returns whether it was skipped.

    numba loads that module when it first compiles or loads a function in a process, and the
    module asks at import whether BLAS is available by importing ``scipy.linalg`` (0.22 s on the
    development machine: scipy.linalg's ``__init__`` and its array-API layer, which walks numpy's
    namespace). None of thumbopt's kernels calls BLAS. The check only picks how numba compiles
    ``np.vdot``-style inner products, and scipy is a dependency of thumbopt, so its answer is
    known ("available"). Anything that really uses BLAS or LAPACK still runs numba's own check
    (with its integer-width guard): that check is put back as soon as the module is loaded.

    This leans on numba internals (``numba.np.linalg.ensure_blas``, imported by name into
    ``numba.np.arraymath``): where they are not as expected, or the module was imported already,
    it does nothing and numba behaves as it always does."""
    if "numba.np.arraymath" in sys.modules:
        return False
    try:
        import numba.np.linalg as linalg
    except ImportError:  # pragma: no cover  (a numba without it: nothing to skip)
        return False
    check = getattr(linalg, "ensure_blas", None)
    if check is None or importlib.util.find_spec("scipy") is None:  # pragma: no cover
        return False
    linalg.ensure_blas = _blas_available
    try:
        import numba.np.arraymath as arraymath
    finally:
        linalg.ensure_blas = check
    if getattr(arraymath, "ensure_blas", None) is _blas_available:
        arraymath.ensure_blas = check
    return True


def _blas_available() -> None:
    """Stands in for numba's BLAS check while :func:`_load_numpy_support_without_blas_check` runs."""


#: Whether numba's numpy support was loaded without its import-time BLAS check (see above).
BLAS_CHECK_DEFERRED = _load_numpy_support_without_blas_check()

#: The sources of thumbopt's compiled code, relative to the package directory: every module with
#: compiled functions, and this one (decorators, options, intrinsics). A compiled function's
#: machine code depends on more than its own file (the kernel's intrinsics and options come from
#: here, the certificate verdicts take the kernel's status codes), so a cached function of
#: thumbopt is stale when any of these files changed, not only its own (:func:`kernel_sources_digest`).
#: ``tests/test_batched_simplex_kernel.py`` checks that the list names every module that
#: compiles through this one.
KERNEL_SOURCES = (
    "_jit.py",
    "forcesets/_kernel.py",
    "model/_path_kernel.py",
    "model/_sample_kernel.py",
    "solvers/batched_qp/_kernel.py",
    "solvers/batched_simplex/certify.py",
    "solvers/batched_simplex/kernel.py",
    "solvers/certificate.py",
)
PACKAGE_DIR = Path(__file__).resolve().parent


@functools.cache
def _file_digest(path: str, mtime_ns: int, size: int) -> bytes:
    """sha256 of a file's bytes (kept per mtime and size: a file changed meanwhile is read again)."""
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).digest()


def kernel_sources_digest() -> bytes:
    """sha256 over the contents of :data:`KERNEL_SOURCES` (a missing file counts as empty)."""
    h = hashlib.sha256()
    for rel in KERNEL_SOURCES:
        path = PACKAGE_DIR / rel
        h.update(rel.encode() + b"\0")
        try:
            st = os.stat(path)
        except OSError:
            continue
        h.update(_file_digest(str(path), st.st_mtime_ns, st.st_size))
    return h.digest()


def _in_package(py_file: str) -> bool:
    try:
        return Path(py_file).resolve().is_relative_to(PACKAGE_DIR)
    except (OSError, ValueError):
        return False


class KernelSourcesStamp:
    """The part of thumbopt's numba cache locators that differs from numba's own: they serve only
    functions of thumbopt's package, and their source stamp is numba's (the content hash of the
    function's file) together with :func:`kernel_sources_digest`, so that editing or updating any
    kernel source (a ``git pull`` into an editable install changes only some files) recompiles
    every thumbopt kernel once instead of loading stale machine code."""

    def get_source_stamp(self) -> Any:
        return (super().get_source_stamp(), kernel_sources_digest())  # type: ignore[misc]

    @classmethod
    def from_function(cls, py_func: Any, py_file: str) -> Any:
        if not _in_package(py_file):
            return None
        return super().from_function(py_func, py_file)  # type: ignore[misc]


def _install_cache_locators() -> bool:
    """Put a :class:`KernelSourcesStamp` version of each of numba's three source-file locators
    (a user-given ``NUMBA_CACHE_DIR``, ``__pycache__`` beside the module, the user-wide cache)
    in front of numba's list, in numba's order; returns whether it could (numba's internals as
    expected). Functions outside thumbopt get numba's own locators."""
    try:
        from numba.core import caching

        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]  # (the older name)
        bases = (caching.UserProvidedCacheLocator, caching.InTreeCacheLocator, caching.UserWideCacheLocator)
        classes = impl._locator_classes
    except (ImportError, AttributeError):  # pragma: no cover  (another numba: its own stamps)
        return False
    if any(isinstance(c, type) and issubclass(c, KernelSourcesStamp) for c in classes):
        return True
    ours = [type(f"Thumbopt{b.__name__}", (KernelSourcesStamp, b), {}) for b in bases]
    classes[:0] = ours
    return True


#: Whether thumbopt's functions are cached with :class:`KernelSourcesStamp` stamps.
KERNEL_STAMPS = _install_cache_locators()


def _no_refcount_option() -> dict[str, bool]:
    """``{"_nrt": False}`` where this numba accepts it (it compiles a function without reference
    counting: no incref/decref of every array argument on each call), else ``{}``."""
    from numba.core.cpu import CPUTargetOptions

    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


#: Floating-point liberties the kernel takes: fused multiply-adds (``contract``), reciprocal
#: multiplication (``arcp``), no signed zeros (``nsz``); about 13 % faster, and no change to the
#: certificates of the bench's LPs. Not ``nnan`` / ``ninf``: the kernel computes with infinite
#: bounds and ratios, and not ``reassoc`` (no gain). Scaling by a power of two still commutes
#: with every operation, so such a scaling still gives the very same pivots.
FASTMATH = frozenset({"contract", "arcp", "nsz"})

_NO_NRT = _no_refcount_option()


_F = TypeVar("_F", bound=Callable[..., Any])


def njit(*, nrt: bool = True, **options: Any) -> Callable[[_F], _F]:
    """numba's ``njit`` with ``cache=True`` (compiled once, loaded from the cache after); ``nrt=False``
    compiles without reference counting where this numba allows it (for functions that allocate
    nothing: no atomic increments and decrements of every array argument per call).

    Typed as keeping the function's signature: the callers call the compiled function as they
    would the Python one (none uses the dispatcher's own attributes)."""
    flags: dict[str, Any] = {"cache": True, **options, **({} if nrt else _NO_NRT)}
    return numba.njit(**flags)


_OPTIONS: dict[str, Any] = dict(nogil=True, error_model="numpy", fastmath=set(FASTMATH))
#: Decorator of the kernel's entry point: compiled once and cached, GIL released, no reference
#: counting (nothing in the kernel allocates). Without the last, the atomic reference-count
#: updates of the ~30 array arguments of one call cost about 0.4 us per LP, more than the
#: simplex itself on the seed LP.
kernel_jit = njit(nrt=False, **_OPTIONS)
#: Decorator of the per-LP function and of the two helpers of every iteration (the choice among
#: ties, the basis exchange): as :data:`kernel_jit`, and inlined into their caller by numba (no
#: call and no argument passing per LP or per iteration: about 10 % faster each). Inlining the
#: other helpers as well gained nothing measurable and made the cold compile half as long again.
kernel_inline = njit(nrt=False, inline="always", **_OPTIONS)


@intrinsic
def float_bits(typingctx, x):
    """The IEEE-754 bit pattern of a float64, as an int64 (compiled code only)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.IntType(64))

    return types.int64(types.float64), codegen


@intrinsic
def bits_float(typingctx, x):
    """The float64 whose IEEE-754 bit pattern is the int64 ``x`` (compiled code only)."""
    if x != types.int64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())

    return types.float64(types.int64), codegen


class _CompileNotice(_numba_event.Listener):
    """Prints ``notice(what)`` once, when the first compilation starts."""

    def __init__(self, stream: TextIO, what: str) -> None:
        self.stream = stream
        self.what = what
        self.printed = False

    def on_start(self, event: Any) -> None:
        if not self.printed:
            self.printed = True
            print(notice(self.what), file=self.stream, flush=True)

    def on_end(self, event: Any) -> None:
        pass


def _is_tty(stream: TextIO) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


_first_done: set[str] = set()


def first_call(what: str, fn: Callable[..., Any], *args: Any, stream: TextIO | None = None) -> Any:
    """``fn(*args)``; the first time ``what`` (``"the LP kernel"``) is called in this process,
    with the compile notice ``notice(what)``.

    The notice goes to ``stream`` (default ``sys.stderr``) only if it is a terminal and only if
    numba actually compiles (not when it loads the cached code).
    """
    if what in _first_done:
        return fn(*args)
    stream = sys.stderr if stream is None else stream
    try:
        if not _is_tty(stream):
            return fn(*args)
        with _numba_event.install_listener("numba:compile", _CompileNotice(stream, what)):
            return fn(*args)
    finally:
        _first_done.add(what)


def max_threads() -> int:
    """Threads numba can use in this process (``NUMBA_NUM_THREADS``, by default the core count)."""
    return int(_numba_config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]  # (set at import)
