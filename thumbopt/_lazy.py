"""A package's names imported from their modules when first used (PEP 562), so that importing the
package (or one of its light modules) does not import its heavy ones.

>>> __getattr__, __dir__ = lazy_names(__name__, {"ThumbModel": "thumbopt.model.thumb"}, __all__)
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Iterable, Mapping
from typing import Any


def lazy_names(
    package: str, where: Mapping[str, str], public: Iterable[str]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """The module ``__getattr__`` and ``__dir__`` of ``package``: name ``n`` of ``where`` is
    ``getattr(import_module(where[n]), n)``, looked up once and then kept in the package;
    ``public``: the package's ``__all__``. Any other name raises AttributeError (so that ``from
    package import submodule`` goes on to import the submodule)."""
    names = sorted(set(public) | set(where))

    def __getattr__(name: str) -> Any:
        module = where.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names))

    return __getattr__, __dir__
