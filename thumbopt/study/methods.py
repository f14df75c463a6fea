"""The solution methods of a study: which (problem, solver) pairs solve every sample.

A study spec names one method with the keys ``problem`` and ``solver``, or several with an array
of tables (docs/study.md, "Several methods in one study")::

    [[methods]]
    problem = "../problems/max_force_tip_torques.toml"
    solver = "batched-simplex"
    label = "LP, batched engine"        # optional; default "<problem name>/<solver>"
    options = { tol = 1e-9 }            # optional: keyword options of the backend

Every method solves the same samples (the study samples once per cell and posture). A problem
with a fraction target (``fraction_of_max`` of a reference spec) needs its reference solved on the
same samples first: the reference is solved by :func:`thumbopt.problems.reference_solver` (the
first of ``REFERENCE_SOLVERS`` that can, the batched LP engine where it is installed), once per
task, and handed to every problem that needs it. When the study lists that (problem, solver)
itself, the listed method is the reference; otherwise the reference is added as a method of role
``reference``, so its answers are stored like every other (:func:`method_plan`).

:func:`parse_methods` reads the spec's keys (types, files, labels), :func:`check_methods`
refuses, before any work, a solver that is unknown, options it does not take, and a solver that
cannot solve its problem (e.g. ``batched-simplex`` on a QP), naming the file, the key and what is
accepted. :func:`primary_method` is the method Table 3, the summaries and the factor effects are
about.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from thumbopt.errors import SolverError, SpecError

ROLES = ("method", "reference")
#: Solver names of first-order methods (matched against the upper-cased backend name): their
#: answers are often not certified at 1e-6; studies flag them and count their failures.
FIRST_ORDER_SOLVERS = ("OSQP", "SCS")
METHOD_KEYS = ("problem", "solver", "label", "options")
DEFAULT_SOLVER = "batched-simplex"
MAX_METHODS = 50
MAX_LABEL = 80


def is_first_order(solver: str) -> bool:
    """Is ``solver`` (a backend name) a first-order method (OSQP, SCS; directly or via CVXPY)?"""
    name = solver.upper()
    return any(s in name for s in FIRST_ORDER_SOLVERS)


@dataclass(frozen=True)
class Method:
    """One (problem, solver) pair of a study.

    label : unique within the study (``samples.parquet`` column ``method``).
    problem : the resolved path of the problem spec.
    solver : a registered backend name; options : its keyword options as sorted (key, value) pairs.
    role : ``method`` (listed in the spec) or ``reference`` (added to resolve fraction targets).
    """

    label: str
    problem: str
    solver: str
    options: tuple[tuple[str, Any], ...] = ()
    role: str = "method"
    #: where the spec names it, for messages: ``methods[i]``, ``""`` (the one-method keys) or
    #: ``--solver`` (its solver given on the command line)
    key: str = field(default="", compare=False)
    #: (key, line) pairs of its keys in the spec file, for messages
    lines: tuple[tuple[str, int], ...] = field(default=(), compare=False)

    def key_of(self, key: str) -> str:
        if self.key.startswith("--"):
            return self.key if key == "solver" else key
        return f"{self.key}.{key}" if self.key else key

    def line_of(self, key: str) -> int | None:
        return dict(self.lines).get(key)

    @property
    def options_dict(self) -> dict[str, Any]:
        return dict(self.options)

    @property
    def first_order(self) -> bool:
        return is_first_order(self.solver)

    def to_dict(self) -> dict[str, Any]:
        return {
            "label": self.label,
            "problem": self.problem,
            "solver": self.solver,
            "options": dict(self.options),
            "role": self.role,
        }


def default_label(problem_name: str, solver: str) -> str:
    return f"{problem_name}/{solver}"


def _table_lines(text: str, name: str) -> list[int]:
    """1-based line numbers of each ``[[name]]`` header in ``text``."""
    return [
        text.count("\n", 0, m.start()) + 1 for m in re.finditer(rf"^\s*\[\[\s*{re.escape(name)}\s*\]\]", text, re.M)
    ]


def _key_line(text: str, start: int | None, key: str) -> int | None:
    """Line of ``key = ...`` in the table that starts at line ``start`` (before the next header)."""
    if start is None:
        return None
    lines = text.splitlines()
    for i in range(start, len(lines)):
        line = lines[i].strip()
        if line.startswith("["):
            break
        if re.match(rf"{re.escape(key)}\s*=", line):
            return i + 1
    return start


def parse_methods(value: Any, *, file: str, text: str, base: Path, default_solver: str) -> tuple[Method, ...]:
    """The ``[[methods]]`` of a study spec (the raw TOML value), checked for types, files and labels.

    ``default_solver``: the spec's ``solver`` key (or :data:`DEFAULT_SOLVER`), for a method that
    names none. Raises SpecError naming ``methods[i].<key>`` and its line.
    """
    from thumbopt.problems import load_spec

    starts = _table_lines(text, "methods")

    def err(msg: str, i: int | None, key: str | None = None, accepted=None) -> SpecError:
        where = "methods" if i is None else f"methods[{i}]" + (f".{key}" if key else "")
        start = starts[i] if i is not None and i < len(starts) else None
        line = _key_line(text, start, key) if key else start
        return SpecError(msg, file=file, key=where, line=line, accepted=accepted)

    if not isinstance(value, list) or not value or not all(isinstance(v, dict) for v in value):
        raise err(
            "expected an array of tables ([[methods]] with problem and solver)",
            None,
            accepted='[[methods]] tables with problem = "...", solver = "..."',
        )
    if len(value) > MAX_METHODS:
        raise err(f"{len(value)} methods is above the limit of {MAX_METHODS}", None, accepted=f"1..{MAX_METHODS}")
    out: list[Method] = []
    for i, table in enumerate(value):
        for k in table:
            if k not in METHOD_KEYS:
                raise err(f"unknown key {k!r}", i, k, accepted=METHOD_KEYS)
        rel = table.get("problem")
        if not isinstance(rel, str) or not rel.strip():
            raise err(
                "missing or empty problem (the path of a problem spec, relative to the study spec)",
                i,
                "problem" if "problem" in table else None,
                accepted='a path such as "../problems/max_force.toml"',
            )
        path = Path(rel) if Path(rel).is_absolute() else (base / rel).resolve()
        if not path.is_file():
            raise err(f"problem spec not found: {rel} (resolved to {path})", i, "problem")
        problem = load_spec(path)  # a bad problem spec: SpecError naming its own file and key
        solver = table.get("solver", default_solver)
        if not isinstance(solver, str) or not solver.strip():
            raise err(f"expected a solver name, got {solver!r}", i, "solver")
        options = table.get("options", {})
        if not isinstance(options, dict):
            raise err(
                f"expected a table of backend options, got {type(options).__name__}",
                i,
                "options",
                accepted="options = { name = value, ... }",
            )
        for k, v in options.items():
            if not isinstance(v, (bool, int, float, str)):
                raise err(
                    f"option {k!r}: expected a number, a string or a boolean, got {type(v).__name__}", i, "options"
                )
        label = table.get("label", default_label(problem.name, solver))
        if not isinstance(label, str) or not label.strip() or not label.isprintable() or len(label) > MAX_LABEL:
            raise err(f"a label is one printable line of 1 to {MAX_LABEL} characters, got {label!r}", i, "label")
        if any(m.label == label for m in out):
            raise err(
                f"two methods are labelled {label!r}: give each a different label",
                i,
                "label" if "label" in table else None,
                accepted="unique labels",
            )
        start = starts[i] if i < len(starts) else None
        lines = tuple((k, ln) for k in METHOD_KEYS if (ln := _key_line(text, start, k)) is not None)
        out.append(
            Method(
                label=label,
                problem=str(path),
                solver=solver,
                options=tuple(sorted(options.items())),
                key=f"methods[{i}]",
                lines=lines,
            )
        )
    return tuple(out)


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlannedMethod:
    """A method as a task solves it: its compiled problem and, per fraction target, the label of
    the method whose answers are its reference."""

    method: Method
    compiled: Any  # thumbopt.problems.CompiledProblem
    references: tuple[tuple[str, str], ...] = ()  # (target name, reference method label)

    @property
    def label(self) -> str:
        return self.method.label

    @property
    def kind(self) -> str:
        return self.compiled.kind


@dataclass(frozen=True)
class MethodPlan:
    """Every method a task solves, in the order they are solved (references first), and the
    method Table 3 is about."""

    methods: tuple[PlannedMethod, ...]
    primary: str
    reference_solvers: dict[str, str] = field(default_factory=dict)  # reference problem name -> solver

    def __getitem__(self, label: str) -> PlannedMethod:
        for m in self.methods:
            if m.label == label:
                return m
        raise KeyError(label)

    @property
    def labels(self) -> tuple[str, ...]:
        """Labels in the order of the study: listed methods, then added references."""
        listed = [m.label for m in self.methods if m.method.role == "method"]
        return tuple(listed + [m.label for m in self.methods if m.method.role == "reference"])


def _problem_spec(path: str):
    from thumbopt.problems import load_spec_cached

    return load_spec_cached(path)  # (read again only when the file changed: every task asks)


def method_plan(
    methods: tuple[Method, ...], output_names: tuple[str, ...], muscle_names: tuple[str, ...]
) -> MethodPlan:
    """The methods of a task with these outputs and muscles, compiled, with the references their
    fraction targets need (listed ones reused, missing ones added with role ``reference``)."""
    from thumbopt.problems import FractionOfMax, compile_problem, reference_solver

    # (the targets are read from the specs as loaded: compile_problem's cache may return a problem
    # compiled from an equal spec built elsewhere, whose references name no file)
    specs = {m.label: _problem_spec(m.problem) for m in methods}
    compiled = {m.label: compile_problem(specs[m.label], output_names, muscle_names) for m in methods}
    all_methods = list(methods)
    refs: dict[str, tuple[tuple[str, str], ...]] = {}
    reference_solvers: dict[str, str] = {}
    for m in methods:
        links = []
        for name, target in specs[m.label].targets:
            if not isinstance(target, FractionOfMax):
                continue
            ref_c = compile_problem(target.reference, output_names, muscle_names)
            solver = reference_solver(ref_c)
            reference_solvers[target.reference.name] = solver
            match = next(
                (
                    x
                    for x in all_methods
                    if x.solver == solver and not x.options and compiled[x.label].spec == target.reference
                ),
                None,
            )
            if match is None:
                if not target.reference.file:
                    raise SpecError(
                        f"the reference {target.reference.name!r} of target {name!r} has no file",
                        file=m.problem,
                        key=f"targets.{name}",
                    )
                label = default_label(target.reference.name, solver)
                while any(x.label == label for x in all_methods):
                    label += " (reference)"
                match = Method(label=label, problem=str(target.reference.file), solver=solver, role="reference")
                all_methods.append(match)
                compiled[label] = ref_c
            links.append((name, match.label))
        refs[m.label] = tuple(links)
    planned = [PlannedMethod(x, compiled[x.label], refs.get(x.label, ())) for x in all_methods]
    order = [p for p in planned if not p.references] + [p for p in planned if p.references]
    return MethodPlan(tuple(order), primary_method(planned), reference_solvers)


def primary_method(planned) -> str:
    """The label of the method the summaries, Table 3 and factor effects are about: the first
    method (listed order, then added references) whose problem maximizes and has no targets (a
    maximal-force problem, as the seed's LP), else the first listed method."""
    for p in planned:
        spec = p.compiled.spec
        if spec.sense == "maximize" and not spec.targets:
            return p.label
    return planned[0].label


def check_methods(
    methods: tuple[Method, ...], shapes: list[tuple[tuple[str, ...], tuple[str, ...]]], *, file: str
) -> None:
    """Refuse, before any work, what cannot run: an unknown solver, options the backend does not
    take, a problem that does not compile for the study's outputs, a solver that cannot solve its
    problem, a reference no backend can solve. ``shapes``: the (output names, muscle names) of the
    study's cells. SpecError names the study ``file``, the method's key and line."""
    from thumbopt.problems import compile_problem, unsupported_reason
    from thumbopt.solvers import available_backends, get_backend

    for m in methods:

        def err(msg: str, key: str, accepted=None, m=m) -> SpecError:
            on_command_line = m.key.startswith("--") and key == "solver"
            return SpecError(
                msg, file=None if on_command_line else file, key=m.key_of(key), line=m.line_of(key), accepted=accepted
            )

        try:
            backend = get_backend(m.solver, **m.options_dict)
        except SolverError:
            raise err(
                f"unknown or unavailable solver backend {m.solver!r}", "solver", accepted=available_backends()
            ) from None
        except TypeError as exc:
            raise err(f"solver {m.solver!r} does not take these options: {exc}", "options") from None
        for outputs, muscles in shapes:
            compiled = compile_problem(_problem_spec(m.problem), outputs, muscles)
            reason = unsupported_reason(backend, compiled)
            if reason is not None:
                able = [name for name in available_backends() if _can_solve(name, compiled)]
                raise err(
                    f"backend {m.solver!r} cannot solve {compiled.spec.name!r} ({compiled.kind}): {reason}",
                    "solver",
                    accepted=able,
                )
    for outputs, muscles in shapes:
        try:
            method_plan(methods, outputs, muscles)
        except SolverError as exc:
            raise SpecError(str(exc), file=file, key="methods" if methods[0].key else "problem") from None


def _can_solve(name: str, compiled) -> bool:
    from thumbopt.problems import unsupported_reason

    try:
        return unsupported_reason(name, compiled) is None
    except SolverError:
        return False
