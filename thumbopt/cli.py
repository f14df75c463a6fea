"""The ``thumbopt`` command line: a thin layer over library calls.

Each command group lives in its own module under :mod:`thumbopt.commands` and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a handler taking the parsed
arguments. A handler returns an exit status (0 on success). Bad input raises
:class:`thumbopt.errors.InputError`: the CLI prints one line and exits with status 2
(``--debug`` shows the traceback instead).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from thumbopt import __version__
from thumbopt.errors import InputError, SolverError

#: Command modules, in the order their commands appear in ``thumbopt --help``.
COMMAND_MODULES: tuple[str, ...] = (
    "thumbopt.commands.model",
    "thumbopt.commands.bench",
    "thumbopt.commands.solve",
    "thumbopt.commands.study",
    "thumbopt.commands.report",
    "thumbopt.commands.pathfit",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="thumbopt",
        description="Thumb-tip force from the nine thumb muscles, posed as convex optimization.",
    )
    parser.add_argument("--version", action="version", version=f"thumbopt {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser




def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        status = args.func(args)
    except (InputError, SolverError) as exc:
        if args.debug:
            raise
        print(f"thumbopt: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("thumbopt: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. `thumbopt model show | head`
        return 0
    return int(status or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
