"""Comparing derived numbers with a stated tolerance, never bit for bit.

numpy and OpenBLAS pick SIMD kernels per CPU (AVX-512, AVX2, ...), so a number derived by a chain
of float operations differs between machines in its last bits. A shipped file (the embedded model,
the bone proxies) was derived on one machine; a test that derives it again on another must
compare numbers, not bits or text.

- Floats: ``|a - b| <= RTOL * max(|a|, |b|) + ATOL``. float64 carries 16 significant digits and
  the derivations here (rigid transforms, an eigenvector, the path fit's points from its recorded
  solution) lose at most two of them: measured between this machine's AVX-512 kernels and
  OpenBLAS Haswell/Sandybridge with numpy's AVX-512 loops off, the largest difference on the
  model's numbers is 1.4e-17 absolute, 3e-16 relative. RTOL = 1e-12 leaves four orders of margin
  and is still far below any real change (the model files' inputs carry 4-7 significant digits).
  ATOL = 1e-14 (in the quantity's SI unit) covers results near zero, whose noise is absolute.
- Text with numbers in it (``source`` strings): the words must be equal; each number is parsed
  and compared, allowing one unit in its last printed digit (a value within float noise of a
  rounding boundary prints one digit apart on two machines). Integers (no point, no exponent:
  counts, years, seeds) must be equal.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping

import numpy as np

RTOL = 1e-12
ATOL = 1e-14

#: A number standing alone (not part of a word, a hash or a file name).
_NUMBER = re.compile(r"(?<![\w.])[-+]?(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?(?!\w|\.\d)")


def floats_close(a: float, b: float, *, rtol: float = RTOL, atol: float = ATOL) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= rtol * max(abs(a), abs(b)) + atol


def _last_digit(token: str) -> float:
    """The value of one unit in the last printed digit of ``token`` ("0.7874" -> 1e-4)."""
    mantissa, _, exponent = token.lower().partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    return 10.0 ** (int(exponent or 0) - decimals)


def _is_integer(token: str) -> bool:
    return "." not in token and "e" not in token.lower()


def split_numbers(text: str) -> tuple[list[str], list[str]]:
    """(the text between the numbers, the numbers as printed)."""
    return _NUMBER.split(text), _NUMBER.findall(text)


def text_mismatch(a: str, b: str, *, rtol: float = RTOL) -> str | None:
    """Why texts ``a`` and ``b`` differ beyond their printed precision, or None."""
    words_a, nums_a = split_numbers(a)
    words_b, nums_b = split_numbers(b)
    if words_a != words_b or len(nums_a) != len(nums_b):
        return f"the words differ:\n  {a!r}\n  {b!r}"
    for x, y in zip(nums_a, nums_b, strict=True):
        if _is_integer(x) and _is_integer(y):
            if int(x) != int(y):
                return f"integer {x} != {y}"
            continue
        fx, fy = float(x), float(y)
        unit = max(_last_digit(x), _last_digit(y))
        if abs(fx - fy) > unit * (1 + 1e-9) + rtol * max(abs(fx), abs(fy)):
            return f"{x} and {y} differ by more than one unit in the last printed digit"
    return None


def mismatches(a, b, path: str = "", *, rtol: float = RTOL, atol: float = ATOL, limit: int = 10) -> list[str]:
    """Where two trees (dataclasses, tuples, lists, dicts, arrays, numbers, strings) differ beyond
    the tolerances above; an empty list when they agree."""
    out: list[str] = []

    def walk(x, y, where: str) -> None:
        if len(out) >= limit:
            return
        if dataclasses.is_dataclass(x) and not isinstance(x, type):
            if type(x) is not type(y):
                out.append(f"{where}: {type(x).__name__} != {type(y).__name__}")
                return
            for f in dataclasses.fields(x):
                walk(getattr(x, f.name), getattr(y, f.name), f"{where}.{f.name}")
        elif isinstance(x, Mapping):
            if not isinstance(y, Mapping) or list(x) != list(y):
                out.append(f"{where}: keys {list(x)} != {list(y) if isinstance(y, Mapping) else y!r}")
                return
            for k in x:
                walk(x[k], y[k], f"{where}[{k!r}]")
        elif isinstance(x, (tuple, list)):
            if not isinstance(y, (tuple, list)) or type(x) is not type(y) or len(x) != len(y):
                out.append(f"{where}: {x!r:.80} != {y!r:.80}")
                return
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                walk(u, v, f"{where}[{i}]")
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            u, v = np.asarray(x), np.asarray(y)
            if u.shape != v.shape or u.dtype.kind != v.dtype.kind:
                out.append(f"{where}: array {u.shape} {u.dtype} != {v.shape} {v.dtype}")
            elif u.dtype.kind == "f":
                with np.errstate(invalid="ignore"):
                    ok = (u == v) | (np.abs(u - v) <= rtol * np.maximum(np.abs(u), np.abs(v)) + atol)
                ok |= np.isnan(u) & np.isnan(v)
                if not ok.all():
                    out.append(f"{where}: arrays differ by up to {np.nanmax(np.abs(u - v)):.3g}")
            elif not np.array_equal(u, v):
                out.append(f"{where}: arrays differ")
        elif isinstance(x, bool) or isinstance(y, bool) or x is None or y is None:
            if x != y or type(x) is not type(y):
                out.append(f"{where}: {x!r} != {y!r}")
        elif isinstance(x, float) or isinstance(y, float):
            if (
                not isinstance(y, (int, float))
                or not isinstance(x, (int, float))
                or not floats_close(float(x), float(y), rtol=rtol, atol=atol)
            ):
                out.append(f"{where}: {x!r} != {y!r}")
        elif isinstance(x, str):
            why = text_mismatch(x, y, rtol=rtol) if isinstance(y, str) else f"{y!r} is not text"
            if why:
                out.append(f"{where}: {why}")
        elif x != y:
            out.append(f"{where}: {x!r:.80} != {y!r:.80}")

    walk(a, b, path or "value")
    return out


def assert_same_numbers(a, b, *, rtol: float = RTOL, atol: float = ATOL, what: str = "") -> None:
    """Assert that :func:`mismatches` finds nothing (the message lists the first ten)."""
    found = mismatches(a, b, what, rtol=rtol, atol=atol)
    assert not found, "\n".join(found)
