"""A case of the table-driven bad-input tests: a command line and the files it needs -> a
fragment of the one-line error message."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Case:
    id: str
    argv: tuple[str, ...]
    fragment: str
    files: dict[str, Callable[[], str | bytes]] = field(default_factory=dict)
    #: more to prepare in tmp_path before the command: ``setup(tmp)`` or ``setup(tmp, monkeypatch)``
    setup: Callable | None = None
