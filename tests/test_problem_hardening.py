"""Bad problem specs get one line and exit 2, in ``thumbopt solve``, ``compare`` and a study alike.

Table-driven: spec text -> the key and a fragment of the one-line message, through
``thumbopt.cli.main`` in-process. Then generated garbage (random expression strings and trees,
random TOML values) fed to the spec reader: it loads or raises SpecError, never anything else.
"""

from __future__ import annotations

import math
import string
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from support.fake_model import run_cli as run
from thumbopt.errors import SpecError
from thumbopt.problems import compile_problem, load_spec, spec_from_mapping
from thumbopt.problems.expr import MAX_DEPTH, MAX_EXPRESSION_CHARS, MAX_NODES
from thumbopt.problems.functions import FUNCTIONS
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS

REPO = Path(__file__).resolve().parents[1]

HEAD = 'sense = "maximize"\n'


def spec_text(
    objective='"dot(force, direction)"',
    constraint='"abs(torque.z) <= 0.05"',
    parameters="off_axis = 0.17",
    targets="",
    bounds="",
    top="",
):
    text = HEAD + top + f"objective = {objective}\n\n[parameters]\n{parameters}\n\n[constraints]\nc = {constraint}\n"
    if targets:
        text += f"\n[targets]\n{targets}\n"
    if bounds:
        text += f"\n[bounds]\n{bounds}\n"
    return text


def q(expr: str) -> str:
    return '"' + expr + '"'


MAXIMIZE_REF = spec_text()  # a valid maximizing spec to be referenced
CASES = [
    # expressions too long or too deep, literals too large
    (
        "sum_30000",
        spec_text(objective=q(" + ".join(["force.x"] * 30_000))),
        "objective",
        f"(accepted: expressions of at most {MAX_EXPRESSION_CHARS} characters)",
    ),
    (
        "abs_150",
        spec_text(constraint=q("abs(" * 150 + "force.x" + ")" * 150 + " <= 1")),
        "constraints.c",
        f"levels deep (accepted: depth at most {MAX_DEPTH})",
    ),
    ("minus_100000", spec_text(objective=q("-" * 100_000 + "force.x")), "objective", "characters"),
    ("minus_5000", spec_text(objective=q("-" * 5_000 + "force.x")), "objective", "nests"),
    (
        "nodes_2500",
        spec_text(objective=q("force.x + sum([" + ",".join(["1"] * 2_500) + "])")),
        "objective",
        f"(accepted: at most {MAX_NODES})",
    ),
    (
        "int_400_digits",
        spec_text(constraint=q("force.x <= " + "1" * 400)),
        "constraints.c",
        "has 400 characters (accepted: numbers of at most 64 characters)",
    ),
    ("float_overflow", spec_text(constraint=q("force.x <= 1e400")), "constraints.c", "is not a finite float"),
    ("product_overflow", spec_text(constraint=q("force.x <= 1e300 * 1e300")), "constraints.c", "not a finite number"),
    ("division_by_zero", spec_text(constraint=q("force.x / 0 <= 1")), "constraints.c", "division by zero"),
    ("nul_character", spec_text(constraint='"force.x <= 1\\u0000"'), "constraints.c", "force.x <= 1\\x00"),
    ("newline_in_expression", spec_text(constraint='"force.x <=\\n 1"'), "constraints.c", "force.x <=\\n 1"),
    # fraction targets
    (
        "fraction_zero",
        spec_text(targets='t = { fraction_of_max = 0, reference = "ref.toml" }'),
        "targets.t",
        "fraction_of_max must be a number in (0, 1], got 0",
    ),
    (
        "fraction_above_one",
        spec_text(targets='t = { fraction_of_max = 1.5, reference = "ref.toml" }'),
        "targets.t",
        "(accepted: 0 < fraction_of_max <= 1)",
    ),
    (
        "fraction_negative",
        spec_text(targets='t = { fraction_of_max = -0.5, reference = "ref.toml" }'),
        "targets.t",
        "got -0.5",
    ),
    (
        "fraction_string",
        spec_text(targets='t = { fraction_of_max = "half", reference = "ref.toml" }'),
        "targets.t",
        "got a string 'half'",
    ),
    (
        "fraction_nan",
        spec_text(targets='t = { fraction_of_max = nan, reference = "ref.toml" }'),
        "targets.t",
        "got nan",
    ),
    (
        "reference_missing",
        spec_text(targets='t = { fraction_of_max = 0.5, reference = "nope.toml" }'),
        "targets.t",
        "is not a file",
    ),
    (
        "reference_number",
        spec_text(targets="t = { fraction_of_max = 0.5, reference = 3 }"),
        "targets.t",
        "reference must be a path",
    ),
    (
        "self_reference",
        spec_text(targets='t = { fraction_of_max = 0.5, reference = "task.toml" }'),
        "targets.t",
        "task.toml -> ",
    ),
    # activation bounds
    (
        "activation_min_negative",
        spec_text(bounds="activation_min = -1"),
        "bounds.activation_min",
        "(accepted: 0 <= activation_min < activation_max <= 1)",
    ),
    ("activation_max_above_one", spec_text(bounds="activation_max = 2"), "bounds.activation_max", "[0, 2]"),
    (
        "activation_max_inf",
        spec_text(bounds="activation_max = inf"),
        "bounds.activation_max",
        "must be a finite number, got inf",
    ),
    (
        "activation_equal",
        spec_text(bounds="activation_min = 0.5\nactivation_max = 0.5"),
        "bounds.activation_min",
        "min < max",
    ),
    ("activation_min_string", spec_text(bounds='activation_min = "0"'), "bounds.activation_min", "got a string"),
    # parameters and targets of the wrong type
    (
        "parameter_string",
        spec_text(parameters='off_axis = "0.17"'),
        "parameters.off_axis",
        "a parameter must be a number or a list of numbers, got a string '0.17'",
    ),
    ("parameter_list_of_strings", spec_text(parameters='off_axis = ["a", "b"]'), "parameters.off_axis", "got a list"),
    ("parameter_table", spec_text(parameters="off_axis = { a = 1 }"), "parameters.off_axis", "got a table"),
    ("parameter_nan", spec_text(parameters="off_axis = nan"), "parameters.off_axis", "got nan"),
    ("parameter_inf_in_list", spec_text(parameters="off_axis = [1.0, inf]"), "parameters.off_axis", "got a list"),
    ("parameter_bool", spec_text(parameters="off_axis = true"), "parameters.off_axis", "got a boolean"),
    ("parameter_huge_int", spec_text(parameters="off_axis = " + "9" * 400), "parameters.off_axis", "a finite number"),
    (
        "parameter_named_like_a_function",
        spec_text(parameters="abs = 1.0"),
        "parameters.abs",
        "is a function of the task language",
    ),
    ("target_string", spec_text(targets='t = "20"'), "targets.t", "a target is a number or a table, got a string"),
    ("target_list", spec_text(targets="t = [1, 2]"), "targets.t", "got a list"),
    ("target_nan", spec_text(targets="t = nan"), "targets.t", "a target must be a finite number"),
    (
        "number_for_parameters_table",
        HEAD + 'objective = "force.x"\nparameters = 5\n',
        "parameters",
        "parameters must be a table, got 5",
    ),
    (
        "string_for_constraints_table",
        HEAD + 'objective = "force.x"\nconstraints = "force.x <= 1"\n',
        "constraints",
        "constraints must be a table",
    ),
    ("number_for_bounds_table", HEAD + 'objective = "force.x"\nbounds = 1\n', "bounds", "bounds must be a table"),
    ("number_for_objective", HEAD + "objective = 5\n", "objective", "expected an expression in a string, got int 5"),
    ("number_for_sense", 'sense = 3\nobjective = "force.x"\n', "sense", "unknown sense 3"),
]


@pytest.mark.parametrize("name, text, key, fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_spec_is_one_line_exit_2(name, text, key, fragment, tmp_path, fake_model, capsys):
    (tmp_path / "ref.toml").write_text(MAXIMIZE_REF)
    path = tmp_path / "task.toml"
    path.write_text(text)
    status, out, err = run(
        capsys, "solve", str(path), "--posture", "lateral", "--direction", "palmar", "--solver", "highspy"
    )
    assert status == 2, (out, err)
    assert err.count("\n") == 1 and err.startswith(f"thumbopt: error: {path}"), err
    assert f"[{key}]" in err and fragment in err, err
    assert out == ""


def test_reference_cycle_names_the_cycle(tmp_path, fake_model, capsys):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(spec_text(targets='t = { fraction_of_max = 0.5, reference = "b.toml" }'))
    b.write_text(spec_text(targets='t = { fraction_of_max = 0.5, reference = "a.toml" }'))
    status, _, err = run(capsys, "solve", str(a), "--posture", "lateral", "--direction", "palmar")
    assert status == 2 and err.count("\n") == 1
    assert f"{a} -> {b} -> {a}" in err and "[targets.t]" in err
    # a reference that itself uses a fraction target (no cycle) is refused as well
    c = tmp_path / "c.toml"
    c.write_text(spec_text(targets='t = { fraction_of_max = 0.5, reference = "a.toml" }'))
    a.write_text(spec_text(targets='t = { fraction_of_max = 0.5, reference = "ref.toml" }'))
    (tmp_path / "ref.toml").write_text(MAXIMIZE_REF)
    status, _, err = run(capsys, "solve", str(c), "--posture", "lateral", "--direction", "palmar")
    assert status == 2 and "may not itself use a fraction target" in err


def test_compare_refuses_the_same_way(tmp_path, fake_model, capsys):
    path = tmp_path / "task.toml"
    path.write_text(spec_text(bounds="activation_min = -1"))
    status, out, err = run(
        capsys,
        "compare",
        "max_force",
        str(path),
        "--posture",
        "lateral",
        "--direction",
        "palmar",
        "--solver",
        "highspy",
    )
    assert status == 2 and err.count("\n") == 1 and "[bounds.activation_min]" in err and out == ""


def test_a_study_refuses_before_any_work(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(spec_text(parameters='off_axis = "0.17"'))
    study = (
        (REPO / "studies" / "quick.toml")
        .read_text()
        .replace('problem = "../problems/max_force_tip_torques.toml"', f'problem = "{bad}"')
    )
    (tmp_path / "study.toml").write_text(study)
    out = tmp_path / "out"
    status, _, err = run(capsys, "study", "run", str(tmp_path / "study.toml"), "-o", str(out), "--quiet")
    assert status == 2 and err.count("\n") == 1 and "[parameters.off_axis]" in err
    assert not out.exists()  # nothing written


def test_limits_themselves_are_accepted(tmp_path, fake_model, capsys):
    """At the limits the spec loads, compiles and solves (no RecursionError below them)."""
    deep = "abs(" * (MAX_DEPTH - 1) + "force.x" + ")" * (MAX_DEPTH - 1) + " <= 1"  # + the comparison: 100
    long_sum = "+".join(["force.x"] * MAX_DEPTH)  # depth 99
    many = "force.y * sum([" + ",".join(["0"] * (MAX_NODES - 10)) + "]) <= 1"
    path = tmp_path / "limits.toml"
    path.write_text(
        f'sense = "maximize"\nobjective = "{long_sum}"\n[constraints]\ndeep = "{deep}"\n'
        f'many = "{many}"\nc = "abs(torque.z) <= 0.05"\n'
    )
    status, out, err = run(
        capsys,
        "solve",
        str(path),
        "--posture",
        "lateral",
        "--direction",
        "palmar",
        "--solver",
        "highspy",
        "--format",
        "json",
    )
    assert status == 0, err
    assert '"certified": true' in out


# -- generated garbage --------------------------------------------------------------------------
NAMES = [
    "force",
    "torque",
    "activation",
    "muscle_force",
    "stress",
    "direction",
    "perp1",
    "perp2",
    "off_axis",
    "t",
    "force.x",
    "torque.z",
    "activation.FPL",
    "stress.APL",
    "torque.q",
    "nope",
    "__import__",
    "lambda",
]
ATOMS = NAMES + ["0", "1", "-2.5", "1e308", "1e-320", "nan", "[1, 2, 3]", "[]", "[1, [2]]", "()", "'s'", "True"]
OPS = [" + ", " - ", " * ", " / ", " ** ", " <= ", " >= ", " == ", " < ", " and ", ", ", ".", "@"]


@st.composite
def expressions(draw, depth=0):
    """Random expression text: mostly well-formed trees of the language, with some garbage."""
    kind = draw(st.integers(0, 5 if depth < 4 else 1))
    if kind == 0:
        return draw(st.sampled_from(ATOMS))
    if kind == 1:
        return draw(st.text(alphabet=string.printable, max_size=12))
    if kind in (2, 3):
        fn = draw(st.sampled_from([*FUNCTIONS, "abss", "print"]))
        args = draw(st.lists(expressions(depth + 1), min_size=0, max_size=3))
        return f"{fn}({', '.join(args)})"
    left, right = draw(expressions(depth + 1)), draw(expressions(depth + 1))
    wrap = draw(st.booleans())
    text = f"{left}{draw(st.sampled_from(OPS))}{right}"
    return f"({text})" if wrap else text


toml_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=10)
    | expressions(),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=6), inner, max_size=3),
    max_leaves=6,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    objective=expressions(),
    constraint=expressions(),
    param=toml_values,
    target=toml_values,
    bound=toml_values,
    sense=st.sampled_from(["maximize", "minimize", "other"]),
)
def test_garbage_loads_or_raises_spec_error(objective, constraint, param, target, bound, sense):
    mapping = {
        "sense": sense,
        "objective": objective,
        "parameters": {"off_axis": param},
        "targets": {"t": target},
        "constraints": {"c": constraint},
        "bounds": {"activation_max": bound},
    }
    for m in (mapping, {k: v for k, v in mapping.items() if k not in ("targets", "bounds")}):
        try:
            spec = spec_from_mapping(m, base_dir=REPO / "problems")
        except SpecError as exc:
            assert str(exc) and "\n" not in str(exc)
            continue
        try:  # what loads also compiles or is refused with a SpecError
            compile_problem(spec, OUTPUTS, MUSCLES)
        except SpecError as exc:
            assert str(exc) and "\n" not in str(exc)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(text=st.text(max_size=300))
def test_garbage_files_raise_spec_error(text, tmp_path_factory):
    path = tmp_path_factory.mktemp("garbage") / "spec.toml"
    path.write_text(text, encoding="utf-8")
    try:
        load_spec(path)
    except SpecError:
        pass


def test_finite_numbers_only():
    from thumbopt.problems.spec import finite_number

    assert finite_number(1) == 1.0 and finite_number(-2.5) == -2.5
    for bad in (True, math.nan, math.inf, 10**400, "1", None, [1]):
        assert finite_number(bad) is None
