"""Problem specs: a thumb task as sense, objective, constraints, parameters and targets.

A spec is written in TOML (``problems/*.toml``) or built in Python from the same mapping
(:func:`spec_from_mapping`); both go through one parser, so equal content gives equal
:class:`ProblemSpec` values. See ``docs/problems.md`` for the language.

TOML layout::

    name = "max_force"                 # optional, defaults to the file stem
    description = "..."                # optional, free text
    sense = "maximize"                 # or "minimize"
    objective = "dot(force, direction)"

    [parameters]                       # constants fixed when the problem is compiled
    off_axis = 0.17
    torque_limit_Nm = 0.05

    [targets]                          # per-sample scalars (cp.Parameters)
    target_N = 20.0                                              # a fixed value, or
    # target_N = { fraction_of_max = 0.5, reference = "max_force.toml" }

    [constraints]                      # one expression per key, in this order
    off_axis_1 = "abs(dot(force, perp1)) <= off_axis * dot(force, direction)"

    [bounds]                           # optional; activations are always bounded by these
    activation_min = 0.0
    activation_max = 1.0               # 0 <= activation_min < activation_max <= 1
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import threading
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from thumbopt.errors import SpecError
from thumbopt.problems.expr import QUANTITIES, Node, parse_expression, printable
from thumbopt.problems.functions import FUNCTIONS

SENSES = ("maximize", "minimize")
TOP_KEYS = ("name", "description", "sense", "objective", "parameters", "targets", "constraints", "bounds")
BOUND_KEYS = ("activation_min", "activation_max")
BOUNDS_ACCEPTED = "0 <= activation_min < activation_max <= 1"
TARGET_ACCEPTED = 'a finite number, or { fraction_of_max = 0 < f <= 1, reference = "spec.toml" }'
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


@dataclass(frozen=True)
class FixedTarget:
    """A target with one value for every sample (in the unit its name says, e.g. ``target_N``)."""

    value: float


@dataclass(frozen=True)
class FractionOfMax:
    """A target equal to ``fraction`` times the optimum of the maximizing spec ``reference``,
    solved on the same sample (same C, same direction) before the task itself."""

    fraction: float
    reference: ProblemSpec


Target = FixedTarget | FractionOfMax


@dataclass(frozen=True)
class ProblemSpec:
    """A parsed task.

    Attributes
    ----------
    name : short name (file stem by default).
    sense : ``"maximize"`` or ``"minimize"``.
    objective : expression tree (scalar).
    constraints : ``(key, tree)`` pairs in file order; a chained comparison gives two pairs with
        one key.
    parameters : ``(name, value)`` pairs; value a float or a tuple of floats.
    targets : ``(name, Target)`` pairs.
    activation_bounds : ``(lower, upper)`` on every activation; default ``(0, 1)``.
    description, file, lines : for people and messages; they take no part in equality.
    """

    name: str
    sense: str
    objective: Node
    constraints: tuple[tuple[str, Node], ...]
    parameters: tuple[tuple[str, Any], ...] = ()
    targets: tuple[tuple[str, Target], ...] = ()
    activation_bounds: tuple[float, float] = (0.0, 1.0)
    description: str = field(default="", compare=False)
    file: str | None = field(default=None, compare=False)
    lines: tuple[tuple[str, int], ...] = field(default=(), compare=False)

    def parameter(self, name: str) -> Any:
        return dict(self.parameters)[name]

    def line_of(self, key: str) -> int | None:
        """Line number of ``key`` (``"objective"``, ``"constraints.off_axis_1"``) in the file."""
        return dict(self.lines).get(key)

    def with_parameters(self, **values: Any) -> ProblemSpec:
        """The same spec with some parameter values replaced (unknown names are a SpecError)."""
        current = dict(self.parameters)
        for k, v in values.items():
            if k not in current:
                raise SpecError(
                    f"unknown parameter {k!r}", file=self.file, key=f"parameters.{k}", accepted=sorted(current)
                )
            current[k] = _parameter_value(v, file=self.file, key=f"parameters.{k}", line=None)
        return replace(self, parameters=tuple(current.items()))

    @property
    def target_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.targets)


#: Longest list parameter accepted.
MAX_LIST_LENGTH = 1_000


def _shown(v: Any) -> str:
    """A value for a message: its TOML type and a short repr."""
    text = repr(v)
    text = text if len(text) <= 60 else text[:57] + "..."
    kind = {str: "a string", list: "a list", tuple: "a list", dict: "a table", bool: "a boolean"}.get(type(v))
    if kind is None and isinstance(v, Mapping):
        kind = "a table"
    return f"{kind} {text}" if kind else text


def finite_number(v: Any) -> float | None:
    """``float(v)`` for an int or float that is a finite float64, else None (bools are not numbers)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    try:
        x = float(v)
    except OverflowError:  # an int beyond float64
        return None
    return x if math.isfinite(x) else None


def _parameter_value(v: Any, *, file, key, line) -> Any:
    accepted = "a finite number or a non-empty list of finite numbers"
    x = finite_number(v)
    if x is not None:
        return x
    if isinstance(v, (list, tuple)) and 0 < len(v) <= MAX_LIST_LENGTH:
        xs = [finite_number(e) for e in v]
        if all(e is not None for e in xs):
            return tuple(xs)
    if isinstance(v, (list, tuple)) and len(v) > MAX_LIST_LENGTH:
        raise SpecError(
            f"a list parameter has {len(v)} entries",
            file=file,
            key=key,
            line=line,
            accepted=f"lists of at most {MAX_LIST_LENGTH} numbers",
        )
    raise SpecError(
        f"a parameter must be a number or a list of numbers, got {_shown(v)}",
        file=file,
        key=key,
        line=line,
        accepted=accepted,
    )


def _key_lines(text: str) -> dict[str, int]:
    """Map ``section.key`` (or ``key`` at top level) to its line number in a TOML text."""
    out: dict[str, int] = {}
    section = ""
    for i, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        m = re.match(r"^\[\s*([A-Za-z0-9_.\"-]+)\s*\]", line)
        if m:
            section = m.group(1).strip('"')
            out.setdefault(section, i)
            continue
        m = re.match(r'^("?)([A-Za-z0-9_-]+)\1\s*=', line)
        if m:
            out.setdefault(f"{section}.{m.group(2)}" if section else m.group(2), i)
    return out


def load_spec(
    path: str | Path, parameters: Mapping[str, Any] | None = None, *, _chain: tuple[Path, ...] = ()
) -> ProblemSpec:
    """Read a problem spec from a TOML file, optionally replacing parameter values.

    Everything is checked here, before any work: unknown keys, value types, finite numbers,
    ``0 <= activation_min < activation_max <= 1``, ``0 < fraction_of_max <= 1``, the expressions'
    syntax and size limits, and the reference of a fraction target (which must exist, maximize,
    use no fraction target itself, and not lead back to this file).
    """
    from thumbopt.files import load_toml

    path = Path(path)
    mapping, text = load_toml(path, what="problem spec", error=SpecError)
    spec = spec_from_mapping(
        mapping,
        file=str(path),
        lines=_key_lines(text),
        default_name=path.stem,
        base_dir=path.parent,
        _chain=(*_chain, path),
    )
    if parameters:
        spec = spec.with_parameters(**parameters)
    return spec


#: Specs read by :func:`load_spec_cached`: (path as given, absolute path) -> (spec, the sha256 of
#: every file it was read from: its own and its fraction targets' references).
_LOADED: dict[tuple[str, str], tuple[ProblemSpec, tuple[tuple[str, bytes], ...]]] = {}
_LOADED_LOCK = threading.Lock()
_LOADED_MAX = 64


def _spec_files(spec: ProblemSpec) -> list[str]:
    """The files ``spec`` was read from: its own, then its references' (recursively)."""
    out = [spec.file] if spec.file else []
    for _name, target in spec.targets:
        if isinstance(target, FractionOfMax):
            out += [f for f in _spec_files(target.reference) if f not in out]
    return out


def _digests(files) -> tuple[tuple[str, bytes], ...] | None:
    """(file, sha256 of its bytes) for each file; None when one cannot be read."""
    try:
        return tuple((f, hashlib.sha256(Path(f).read_bytes()).digest()) for f in files)
    except OSError:
        return None


def load_spec_cached(path: str | Path) -> ProblemSpec:
    """:func:`load_spec` of ``path``, read once per process while its content stays the same: a
    later call returns the spec read before if that file and every problem file it references
    (fraction targets) still have the same sha256, and reads the file again otherwise (the
    study's tasks ask for their problem specs in every task). Raises what :func:`load_spec` raises."""
    key = (str(path), os.path.abspath(path))
    with _LOADED_LOCK:
        hit = _LOADED.get(key)
    if hit is not None and _digests(f for f, _d in hit[1]) == hit[1]:
        return hit[0]
    before = _digests([str(Path(path))])
    spec = load_spec(path)
    digests = _digests(_spec_files(spec))
    if digests is not None and before is not None and digests[:1] == before:  # (not changed while read)
        with _LOADED_LOCK:
            if len(_LOADED) >= _LOADED_MAX:
                _LOADED.pop(next(iter(_LOADED)))
            _LOADED[key] = (spec, digests)
    return spec


def spec_from_mapping(
    mapping: Mapping[str, Any],
    *,
    file: str | None = None,
    lines: Mapping[str, int] | None = None,
    default_name: str = "problem",
    base_dir: str | Path | None = None,
    _chain: tuple[Path, ...] = (),
) -> ProblemSpec:
    """Build a spec from a mapping with the TOML layout (the Python route to the same specs).

    In Python, a ``FractionOfMax`` target's ``reference`` may be a :class:`ProblemSpec` instead
    of a path. Every check of :func:`load_spec` applies.
    """
    lines = dict(lines or {})

    def err(message: str, key: str | None = None, accepted=None) -> SpecError:
        line = lines.get(key) if key else None
        return SpecError(
            printable(message, 400), file=file, key=printable(key, 80) if key else None, line=line, accepted=accepted
        )

    if not isinstance(mapping, Mapping):
        raise err(f"a problem spec is a table, got {type(mapping).__name__}")
    for k in mapping:
        if k not in TOP_KEYS:
            raise err(f"unknown key {k!r}", key=str(k), accepted=TOP_KEYS)
    for k in ("sense", "objective"):
        if k not in mapping:
            raise err(f"missing key {k!r}", key=k)
    name = mapping.get("name", default_name)
    if not isinstance(name, str) or not name:
        raise err("name must be a non-empty string", key="name")
    description = mapping.get("description", "")
    if not isinstance(description, str):
        raise err("description must be a string", key="description")
    sense = mapping["sense"]
    if not isinstance(sense, str) or sense not in SENSES:
        raise err(f"unknown sense {_shown(sense)}", key="sense", accepted=SENSES)

    def table(key: str) -> Mapping[str, Any]:
        t = mapping.get(key, {})
        if not isinstance(t, Mapping):
            raise err(f"{key} must be a table, got {_shown(t)}", key=key, accepted=f"a table [{key}]")
        return t

    names: dict[str, str] = {q: "quantity" for q in QUANTITIES}

    parameters: dict[str, Any] = {}
    for k, v in table("parameters").items():
        key = f"parameters.{k}"
        _check_name(k, names, err, key)
        parameters[k] = _parameter_value(v, file=file, key=key, line=lines.get(key))
        names[k] = "param"

    targets: dict[str, Target] = {}
    for k, v in table("targets").items():
        key = f"targets.{k}"
        _check_name(k, names, err, key)
        targets[k] = _target(v, err=err, key=key, base_dir=base_dir, chain=_chain)
        names[k] = "target"

    bounds = table("bounds")
    for k in bounds:
        if k not in BOUND_KEYS:
            raise err(f"unknown key {k!r}", key=f"bounds.{k}", accepted=BOUND_KEYS)
    lo = bounds.get("activation_min", 0.0)
    hi = bounds.get("activation_max", 1.0)
    for k, v in (("activation_min", lo), ("activation_max", hi)):
        if finite_number(v) is None:
            raise err(f"{k} must be a finite number, got {_shown(v)}", key=f"bounds.{k}", accepted=BOUNDS_ACCEPTED)
    lo, hi = float(lo), float(hi)
    if not 0.0 <= lo < hi <= 1.0:
        bad = "activation_min" if not 0.0 <= lo < min(hi, 1.0) else "activation_max"
        raise err(
            f"activation bounds [{lo:g}, {hi:g}] are not within [0, 1] with min < max",
            key=f"bounds.{bad}",
            accepted=BOUNDS_ACCEPTED,
        )

    obj_text = mapping["objective"]
    (objective,) = parse_expression(
        obj_text,
        names,
        constraint=False,
        file=file,
        key="objective",
        line=lines.get("objective"),
        parameters=parameters,
    )

    constraints: list[tuple[str, Node]] = []
    for k, v in table("constraints").items():
        key = printable(f"constraints.{k}", 80)
        for node in parse_expression(
            v, names, constraint=True, file=file, key=key, line=lines.get(key), parameters=parameters
        ):
            constraints.append((k, node))

    return ProblemSpec(
        name=name,
        sense=sense,
        objective=objective,
        constraints=tuple(constraints),
        parameters=tuple(parameters.items()),
        targets=tuple(targets.items()),
        activation_bounds=(lo, hi),
        description=description,
        file=file,
        lines=tuple(lines.items()),
    )


def _check_name(k: Any, names: Mapping[str, str], err, key: str) -> None:
    if not isinstance(k, str) or not _NAME_RE.match(k):
        raise err(f"{k!r} is not a valid name (letters, digits, underscore)", key=key)
    if k in names:
        raise err(f"name {k!r} is already taken by a {names[k]}", key=key)
    if k in FUNCTIONS:
        raise err(f"name {k!r} is a function of the task language", key=key, accepted="any other name")


def _fraction(frac: Any, err, key: str) -> float:
    f = finite_number(frac)
    if f is None or not 0.0 < f <= 1.0:
        raise err(
            f"fraction_of_max must be a number in (0, 1], got {_shown(frac)}",
            key=key,
            accepted="0 < fraction_of_max <= 1",
        )
    return f


def _target(v: Any, *, err, key: str, base_dir, chain: tuple[Path, ...]) -> Target:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        x = finite_number(v)
        if x is None:
            raise err(f"a target must be a finite number, got {v!r}", key=key, accepted=TARGET_ACCEPTED)
        return FixedTarget(x)
    if isinstance(v, FixedTarget):
        if finite_number(v.value) is None:
            raise err(f"a target must be a finite number, got {v.value!r}", key=key, accepted=TARGET_ACCEPTED)
        return v
    if isinstance(v, FractionOfMax):
        v = {"fraction_of_max": v.fraction, "reference": v.reference}
    if not isinstance(v, Mapping):
        raise err(f"a target is a number or a table, got {_shown(v)}", key=key, accepted=TARGET_ACCEPTED)
    allowed = ("fraction_of_max", "reference")
    for k in v:
        if k not in allowed:
            raise err(f"unknown key {k!r} in target", key=key, accepted=allowed)
    if "fraction_of_max" not in v or "reference" not in v:
        raise err("a fraction target needs both fraction_of_max and reference", key=key, accepted=TARGET_ACCEPTED)
    frac = _fraction(v["fraction_of_max"], err, key)
    ref = v["reference"]
    if isinstance(ref, ProblemSpec):
        ref_spec = ref
    elif isinstance(ref, (str, Path)) and str(ref):
        ref_path = Path(ref)
        if not ref_path.is_absolute() and base_dir is not None:
            ref_path = Path(base_dir) / ref_path
        here = [_resolved(p) for p in chain]
        if _resolved(ref_path) in here:
            start = here.index(_resolved(ref_path))
            cycle = " -> ".join(str(p) for p in (*chain[start:], ref_path))
            raise err(
                f"the reference leads back to a spec that needs it: {cycle}",
                key=key,
                accepted="a reference spec without fraction targets",
            )
        if len(chain) > 1:
            raise err(
                f"a reference spec may not itself use a fraction target ({chain[-1]} is the reference of {chain[-2]})",
                key=key,
                accepted="a fixed number in a reference spec",
            )
        if not ref_path.is_file():
            raise err(
                f"the reference {ref!r} is not a file (looked for {ref_path})",
                key=key,
                accepted="a path to a problem spec, relative to this file",
            )
        ref_spec = load_spec(ref_path, _chain=chain)
    else:
        raise err(f"reference must be a path to a spec file, got {_shown(ref)}", key=key, accepted=TARGET_ACCEPTED)
    if ref_spec.sense != "maximize":
        raise err(f"the reference {ref_spec.name!r} must maximize (it defines the maximum)", key=key)
    if any(isinstance(t, FractionOfMax) for _, t in ref_spec.targets):
        raise err(f"the reference {ref_spec.name!r} may not itself use a fraction target", key=key)
    return FractionOfMax(frac, ref_spec)


def _resolved(p: Path) -> Path:
    try:
        return p.resolve()
    except (OSError, RuntimeError):  # a symlink loop: compare as written
        return p
