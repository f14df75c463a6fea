"""The ``thumbopt`` command line: a thin layer over library calls.

Each command group lives in its own module under :mod:`thumbopt.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a handler taking the parsed
arguments. A handler returns an exit status (0 on success).

Errors, always one line on stderr (``--debug`` shows the traceback instead):

- bad input (:class:`thumbopt.errors.InputError`, raised where the input is read or checked, and
  argparse's own errors through :class:`thumbopt.commands._args.ArgumentParser`) and a solver
  asked for what it cannot do: ``thumbopt: error: ...``, exit status 2;
- an OSError the handler did not turn into an InputError (a full disk, a read-only file system
  while writing): ``thumbopt: error: <path>: <what happened>``, exit status 2;
- anything else is a bug in thumbopt: ``thumbopt: internal error: <type>: <message> (run with
  --debug for the traceback)``, exit status 1.
"""

from __future__ import annotations

import argparse
import gc
import importlib
import sys
import warnings

from thumbopt import __version__
from thumbopt.commands._args import ArgumentParser
from thumbopt.errors import InputError, SolverError

#: Each command and the module that registers it, in the order they appear in ``thumbopt --help``.
COMMANDS: dict[str, str] = {
    "model": "thumbopt.commands.model",
    "bench": "thumbopt.commands.bench",
    "solve": "thumbopt.commands.solve",
    "compare": "thumbopt.commands.solve",
    "study": "thumbopt.commands.study",
    "sensitivity": "thumbopt.commands.sensitivity",
    "report": "thumbopt.commands.report",
    "pathfit": "thumbopt.commands.pathfit",
    "forceset": "thumbopt.commands.forceset",
}
#: Command modules, in the order their commands appear in ``thumbopt --help``.
COMMAND_MODULES: tuple[str, ...] = tuple(dict.fromkeys(COMMANDS.values()))


def command_of(argv: list[str]) -> str | None:
    """The command an argument list names (its first word that is not an option; the program's own
    options take no value), or None."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The program's parser: every command's, or only ``command``'s when it is one of
    :data:`COMMANDS` (what a command line naming it parses the same way: its help, its errors;
    the other commands' modules are not imported, 0.08 s for ``thumbopt report``)."""
    parser = ArgumentParser(
        prog="thumbopt",
        description="Thumb-tip force from the nine thumb muscles, posed as convex optimization.",
    )
    parser.add_argument("--version", action="version", version=f"thumbopt {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in (COMMANDS[command],) if command in COMMANDS else COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def _one_line(text: object) -> str:
    return " ".join(str(text).split())


def os_error_line(exc: OSError) -> str:
    """``<path>: <what happened>`` for an OSError (``results/x.parquet: no space left on the device``)."""
    from thumbopt.files import os_error_words

    paths = [p for p in (exc.filename, exc.filename2) if p is not None]
    where = " -> ".join(str(p) for p in paths)
    return _one_line(f"{where}: {os_error_words(exc)}" if where else os_error_words(exc))


def _warning_line(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings (a near-singular posture, ...) as one line: ``thumbopt: warning: ...``."""
    print(f"thumbopt: warning: {_one_line(message)}", file=sys.stderr if file is None else file)


def program() -> int:
    """The ``thumbopt`` program (the console script and ``python -m thumbopt``): :func:`main` on
    ``sys.argv``, then :func:`prepare_exit`; returns the exit status."""
    code = main()
    prepare_exit()
    return code


def prepare_exit() -> None:
    """Ready the process to exit (the last call of the program, nothing is written after it).

    The standard streams are flushed and every object alive is frozen out of the garbage collector
    (``gc.freeze``), so the interpreter's teardown does not traverse them: after a study the process
    holds about 150,000 tracked objects (numba's type system, the loaded kernels, pyarrow, the
    model), and the collections of the teardown took 0.2-0.25 s of the 0.25-0.3 s the process
    needed to exit (measured; 0.05 s with the freeze). The teardown itself still runs: atexit
    handlers, module clean-up, objects freed by their reference counts, the streams flushed again.
    Only reference cycles alive at this point are not collected (their memory goes back with the
    process); every file thumbopt writes is closed by then (written through
    :func:`thumbopt.files.atomic_write`, closed before its rename), which the tests check on the
    program's outputs.
    """
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError, AttributeError):
            pass
    gc.freeze()


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    with warnings.catch_warnings():
        warnings.showwarning = _warning_line
        return _run(argv)


def _run(argv: list[str]) -> int:
    debug = "--debug" in argv  # until the command line is parsed
    try:
        args = build_parser(command_of(argv)).parse_args(argv)
        debug = args.debug
        return int(args.func(args) or 0)
    except SystemExit as exc:  # --help, --version
        return exc.code if isinstance(exc.code, int) else 0
    except (InputError, SolverError) as exc:
        if debug:
            raise
        print(f"thumbopt: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("thumbopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `thumbopt model show | head`
        return 0
    except OSError as exc:
        if debug:
            raise
        print(f"thumbopt: error: {os_error_line(exc)}", file=sys.stderr)
        return 2
    except Exception as exc:
        if debug:
            raise
        print(
            f"thumbopt: internal error: {type(exc).__name__}: {_one_line(exc)} (run with --debug for the traceback)",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(program())
