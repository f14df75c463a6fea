"""The shipped problem and study specs, found by name or by path, from a checkout or an install.

``problems/*.toml`` and ``studies/*.toml`` at the top of the repository are the one copy of the
shipped specs. A built wheel carries them as package data in ``thumbopt/specs/problems`` and
``thumbopt/specs/studies`` (``pyproject.toml`` maps the two directories there), so the layout is
the same in both places and a study's relative reference (``problem =
"../problems/max_force_tip_torques.toml"``) resolves the same way. A source checkout or an
editable install has no ``thumbopt/specs/problems``; the top-level directories are read instead.

:func:`resolve_spec` is the one resolver the command line uses (``thumbopt solve``, ``compare``,
``study run``, ``bench problems``, ``bench study``):

>>> resolve_spec("wohlman2013", "study").name
'wohlman2013.toml'
>>> resolve_spec("max_force.toml", "problem").name
'max_force.toml'
"""

from __future__ import annotations

from pathlib import Path

from thumbopt.errors import InputError

#: Kind of spec -> the directory that holds the shipped ones. Study and sensitivity specs share
#: ``studies/``; a sensitivity spec is the one that names the study it analyses (a top-level
#: ``study`` key).
KINDS = {"problem": "problems", "study": "studies", "sensitivity": "studies"}


def _of_kind(path: Path, kind: str) -> bool:
    if KINDS[kind] != "studies":
        return True
    import tomllib

    try:
        is_sensitivity = "study" in tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return kind == "study"  # listed where a user would look; reading it names the problem
    return is_sensitivity == (kind == "sensitivity")


def shipped_dir(kind: str) -> Path | None:
    """The directory of the shipped ``kind`` specs (a key of :data:`KINDS`), or None if there is none."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {kind!r}")
    here = Path(__file__).resolve().parent
    for d in (here / KINDS[kind], here.parents[1] / KINDS[kind]):  # installed package, then source tree
        if d.is_dir() and any(d.glob("*.toml")):
            return d
    return None


def shipped_names(kind: str) -> tuple[str, ...]:
    """Names of the shipped ``kind`` specs, sorted (``("max_force", ...)``)."""
    d = shipped_dir(kind)
    return tuple(sorted(p.stem for p in d.glob("*.toml") if _of_kind(p, kind))) if d else ()


def resolve_spec(spec: str | Path, kind: str, *, key: str | None = None) -> Path:
    """The file of a ``kind`` spec given as a path (used as it is when it exists), a shipped name
    (``wohlman2013``) or a shipped name with ``.toml``. Anything else is an InputError (under
    ``key``, the option or argument) that lists the shipped names."""
    p = Path(spec)
    if p.exists():
        return p
    d = shipped_dir(kind)
    if d is not None and p.parent == Path(".") and p.suffix in ("", ".toml"):
        shipped = d / f"{p.stem}.toml"
        if shipped.is_file() and _of_kind(shipped, kind):
            return shipped
    names = shipped_names(kind)
    what = "no such file" if p.parent != Path(".") else f"no such {kind} spec"
    raise InputError(
        f"{what}: {spec}", key=key, accepted=[*names, "a path to a .toml file"] if names else "a path to a .toml file"
    )
