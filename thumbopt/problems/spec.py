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
    activation_max = 1.0               # inf (a TOML float) lifts saturation
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Union

from thumbopt.errors import SpecError
from thumbopt.problems.expr import QUANTITIES, Node, parse_expression

SENSES = ("maximize", "minimize")
TOP_KEYS = ("name", "description", "sense", "objective", "parameters", "targets", "constraints", "bounds")
BOUND_KEYS = ("activation_min", "activation_max")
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


Target = Union[FixedTarget, FractionOfMax]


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
                raise SpecError(f"unknown parameter {k!r}", file=self.file, key=f"parameters.{k}", accepted=sorted(current))
            current[k] = _parameter_value(v, file=self.file, key=f"parameters.{k}", line=None)
        return replace(self, parameters=tuple(current.items()))

    @property
    def target_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.targets)


def _parameter_value(v: Any, *, file, key, line) -> Any:
    if isinstance(v, bool):
        raise SpecError(f"a parameter must be a number or a list of numbers, got {v!r}", file=file, key=key, line=line)
    if isinstance(v, (int, float)):
        if not math.isfinite(float(v)):
            raise SpecError(f"a parameter must be finite, got {v!r}", file=file, key=key, line=line)
        return float(v)
    if isinstance(v, (list, tuple)) and v and all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
        return tuple(float(x) for x in v)
    raise SpecError(f"a parameter must be a number or a list of numbers, got {v!r}", file=file, key=key, line=line)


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


def load_spec(path: str | Path, parameters: Mapping[str, Any] | None = None) -> ProblemSpec:
    """Read a problem spec from a TOML file, optionally replacing parameter values."""
    from thumbopt.files import load_toml

    path = Path(path)
    mapping, text = load_toml(path, what="problem spec", error=SpecError)
    spec = spec_from_mapping(mapping, file=str(path), lines=_key_lines(text), default_name=path.stem, base_dir=path.parent)
    if parameters:
        spec = spec.with_parameters(**parameters)
    return spec


def spec_from_mapping(
    mapping: Mapping[str, Any],
    *,
    file: str | None = None,
    lines: Mapping[str, int] | None = None,
    default_name: str = "problem",
    base_dir: str | Path | None = None,
    _depth: int = 0,
) -> ProblemSpec:
    """Build a spec from a mapping with the TOML layout (the Python route to the same specs).

    In Python, a ``FractionOfMax`` target's ``reference`` may be a :class:`ProblemSpec` instead
    of a path.
    """
    lines = dict(lines or {})

    def err(message: str, key: str | None = None, accepted=None) -> SpecError:
        return SpecError(message, file=file, key=key, line=lines.get(key) if key else None, accepted=accepted)

    if not isinstance(mapping, Mapping):
        raise err(f"a problem spec is a table, got {type(mapping).__name__}")
    for k in mapping:
        if k not in TOP_KEYS:
            raise err(f"unknown key {k!r}", key=k, accepted=TOP_KEYS)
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
    if sense not in SENSES:
        raise err(f"unknown sense {sense!r}", key="sense", accepted=SENSES)

    def table(key: str) -> Mapping[str, Any]:
        t = mapping.get(key, {})
        if not isinstance(t, Mapping):
            raise err(f"{key} must be a table", key=key)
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
        targets[k] = _target(v, err=err, key=key, base_dir=base_dir, depth=_depth)
        names[k] = "target"

    bounds = table("bounds")
    for k in bounds:
        if k not in BOUND_KEYS:
            raise err(f"unknown key {k!r}", key=f"bounds.{k}", accepted=BOUND_KEYS)
    lo = bounds.get("activation_min", 0.0)
    hi = bounds.get("activation_max", 1.0)
    for k, v in (("activation_min", lo), ("activation_max", hi)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise err(f"{k} must be a number (inf allowed), got {v!r}", key=f"bounds.{k}")
    lo, hi = float(lo), float(hi)
    if lo > hi:
        raise err(f"activation_min {lo} exceeds activation_max {hi}", key="bounds.activation_min")

    obj_text = mapping["objective"]
    (objective,) = parse_expression(obj_text, names, constraint=False, file=file, key="objective", line=lines.get("objective"))

    constraints: list[tuple[str, Node]] = []
    for k, v in table("constraints").items():
        key = f"constraints.{k}"
        for node in parse_expression(v, names, constraint=True, file=file, key=key, line=lines.get(key)):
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


def _check_name(k: str, names: Mapping[str, str], err, key: str) -> None:
    if not _NAME_RE.match(k):
        raise err(f"{k!r} is not a valid name (letters, digits, underscore)", key=key)
    if k in names:
        raise err(f"name {k!r} is already taken by a {names[k]}", key=key)


def _target(v: Any, *, err, key: str, base_dir, depth: int) -> Target:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        if not math.isfinite(float(v)):
            raise err(f"a target must be finite, got {v!r}", key=key)
        return FixedTarget(float(v))
    if isinstance(v, FixedTarget | FractionOfMax):
        return v
    if not isinstance(v, Mapping):
        raise err(f"a target is a number or a table {{ fraction_of_max = ..., reference = ... }}, got {v!r}", key=key)
    allowed = ("fraction_of_max", "reference")
    for k in v:
        if k not in allowed:
            raise err(f"unknown key {k!r} in target", key=key, accepted=allowed)
    if "fraction_of_max" not in v or "reference" not in v:
        raise err("a fraction target needs both fraction_of_max and reference", key=key)
    frac = v["fraction_of_max"]
    if isinstance(frac, bool) or not isinstance(frac, (int, float)) or not math.isfinite(frac):
        raise err(f"fraction_of_max must be a finite number, got {frac!r}", key=key)
    ref = v["reference"]
    if isinstance(ref, ProblemSpec):
        ref_spec = ref
    elif isinstance(ref, (str, Path)):
        if depth >= 2:
            raise err("references nest too deep (a reference may not itself need a reference)", key=key)
        ref_path = Path(ref)
        if not ref_path.is_absolute() and base_dir is not None:
            ref_path = Path(base_dir) / ref_path
        ref_spec = load_spec(ref_path)
    else:
        raise err(f"reference must be a path to a spec file, got {ref!r}", key=key)
    if ref_spec.sense != "maximize":
        raise err(f"the reference {ref_spec.name!r} must maximize (it defines the maximum)", key=key)
    if any(isinstance(t, FractionOfMax) for _, t in ref_spec.targets):
        raise err(f"the reference {ref_spec.name!r} may not itself use a fraction target", key=key)
    return FractionOfMax(float(frac), ref_spec)
