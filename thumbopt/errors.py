"""Typed exceptions of thumbopt.

Every error that a user can cause by bad input derives from :class:`InputError`. Each one says
what was wrong, where (file, key or element, line when known) and what is accepted. The command
line prints ``str(error)`` on one line and exits with status 2; ``--debug`` shows the traceback.
"""

from __future__ import annotations

from collections.abc import Iterable


class ThumboptError(Exception):
    """Base class of every exception raised on purpose by thumbopt."""


class InputError(ThumboptError, ValueError):
    """Bad input from the user: a file, a key, a value, an option.

    Parameters
    ----------
    message:
        What was wrong, in words.
    file:
        The file the input came from, if any.
    key:
        The key, element or option inside that file (``muscle.FPL.path[3]``, ``--direction``).
    line:
        Line number in the file, when known.
    accepted:
        What would have been accepted (names, a range, a type).
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | None = None,
        key: str | None = None,
        line: int | None = None,
        accepted: Iterable[object] | str | None = None,
    ) -> None:
        self.message = message
        self.file = None if file is None else str(file)
        self.key = key
        self.line = line
        if accepted is not None and not isinstance(accepted, str):
            accepted = ", ".join(str(a) for a in accepted)
        self.accepted = accepted
        super().__init__(self._format())

    def _format(self) -> str:
        where = []
        if self.file:
            where.append(self.file + (f":{self.line}" if self.line else ""))
        if self.key:
            where.append(f"[{self.key}]")
        text = (" ".join(where) + ": " if where else "") + self.message
        if self.accepted:
            text += f" (accepted: {self.accepted})"
        return text


class ModelFormatError(InputError):
    """A model file (.osim or thumbopt .toml) is malformed or names something missing."""


class UnsupportedElementError(ModelFormatError):
    """A model file uses an element the reader cannot evaluate (a wrap type, a function type)."""


class SpecError(InputError):
    """A problem, study or path-fit spec is malformed (parse error, unknown name, not DCP)."""


class SolverError(ThumboptError):
    """A solver backend was asked for something it cannot do (wrong problem class, not installed)."""


class ResultsError(InputError):
    """A results directory is missing files or is inconsistent with what is asked of it."""


class NearSingularWarning(UserWarning):
    """Issued when a tip Jacobian is near singular at some postures (they are flagged, not hidden)."""
