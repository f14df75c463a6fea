"""Command-line arguments checked when they are parsed, shared by every command.

- :class:`ArgumentParser`: argparse whose errors are one line (``thumbopt bench lp: argument
  --repeat: must be at least 1, got 0 (see `thumbopt bench lp --help`)``) raised as
  :class:`UsageError` (exit status 2), never a usage block and a second line.
- ``type=`` helpers: :func:`integer` (a range), :func:`seed`, :func:`angles_deg` (``NAME=DEG,...``:
  finite, at most a full turn, each name once), :func:`cell`. (No command takes a plain float
  option today; a new one should check finiteness the way :func:`angles_deg` does.) Each raises :class:`argparse.ArgumentTypeError` with what is accepted,
  which argparse reports as ``argument --option: ...``.

Limits of counts (``--n``, ``--samples``, ...) are stated in each option's help: they bound the
memory a run needs (every sample of a task is held at once), not its correctness.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

from thumbopt.errors import InputError

# The limits of seeds, workers and study samples are shared with the spec readers (and say why).
from thumbopt.limits import MAX_SEED, MAX_STUDY_SAMPLES, MAX_WORKERS  # noqa: F401

#: Largest accepted angle magnitude in degrees (a joint angle beyond a full turn is not a posture).
MAX_ANGLE_DEG = 360.0


class UsageError(InputError):
    """A command line that argparse refused (unknown option, bad value, missing argument)."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with one-line errors raised as :class:`UsageError` (``model moment-arms: argument
    --coords: ...``, the command named without the program); sub-parsers inherit the class."""

    def error(self, message: str):  # argparse calls this and expects it not to return
        message = " ".join(message.split())
        where = self.prog.removeprefix("thumbopt").strip()
        raise UsageError(f"{where + ': ' if where else ''}{message} (see `{self.prog} --help`)")


def integer(lo: int, hi: int | None = None, *, why: str = "") -> Callable[[str], int]:
    """argparse type: an integer in ``[lo, hi]`` (``hi`` None: no upper limit)."""
    span = f"{lo}..{hi}" if hi is not None else f">= {lo}"

    def parse(text: str) -> int:
        try:
            v = int(text.strip(), 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {text!r} (accepted: {span})") from None
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(
                f"{v} is above the limit of {hi}" + (f" ({why})" if why else "") + f" (accepted: {span})"
            )
        if v < lo:
            raise argparse.ArgumentTypeError(f"{v} is below {lo} (accepted: {span})")
        return v

    parse.__name__ = "integer"
    return parse


seed = integer(0, MAX_SEED)


def cell(text: str) -> int | str:
    """argparse type: ``all`` or a cell number (the seed's Table 3 numbering, from 1)."""
    if text.strip() == "all":
        return "all"
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a cell number: {text!r} (accepted: a number >= 1, or all)") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"{v} is not a cell number (accepted: a number >= 1, or all)")
    return v


def angles_deg(text: str) -> dict[str, float]:
    """argparse type: ``'a=1,b=-2.5'`` -> ``{'a': 1.0, 'b': -2.5}`` (degrees).

    Each item is ``NAME=DEGREES``; names are given once; values are finite with magnitude at most
    :data:`MAX_ANGLE_DEG`. Which names exist and their ranges are the model's to check.
    """
    accepted = f"NAME=DEGREES,... each name once, |degrees| <= {MAX_ANGLE_DEG:g}"
    out: dict[str, float] = {}
    items = [i.strip() for i in text.split(",")]
    if not any(items):
        raise argparse.ArgumentTypeError(f"no angles given (accepted: {accepted})")
    for item in items:
        if not item:
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise argparse.ArgumentTypeError(f"expected NAME=DEGREES, got {item!r} (accepted: {accepted})")
        if name in out:
            raise argparse.ArgumentTypeError(f"{name!r} is given twice (accepted: {accepted})")
        try:
            v = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {value.strip()!r} for {name!r}") from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name}={value.strip()} is not a finite angle (accepted: {accepted})")
        if abs(v) > MAX_ANGLE_DEG:
            raise argparse.ArgumentTypeError(f"{name}={v:g} deg is beyond a full turn (accepted: {accepted})")
        out[name] = v
    return out


angles_deg.__name__ = "angles"
