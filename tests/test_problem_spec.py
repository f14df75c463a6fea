"""Spec language: parsing, the allow-list, clear errors naming file and key, DCP/DPP refusal."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from thumbopt.errors import SpecError
from thumbopt.problems import compile_problem, load_spec, spec_from_mapping
from thumbopt.problems.synthetic import MUSCLES, OUTPUTS

REPO = Path(__file__).resolve().parents[1]
SHIPPED = sorted((REPO / "problems").glob("*.toml"))


def write(tmp_path: Path, body: str, name: str = "task.toml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(body))
    return p


BASE = """\
sense = "maximize"
objective = "dot(force, direction)"

[parameters]
off_axis = 0.17

[constraints]
{constraint}
"""


def compile_text(tmp_path, constraint: str = 'ok = "abs(torque.z) <= 0.05"', objective=None, sense=None):
    body = BASE.format(constraint=constraint)
    if objective is not None:
        body = body.replace('objective = "dot(force, direction)"', f'objective = "{objective}"')
    if sense is not None:
        body = body.replace('sense = "maximize"', f'sense = "{sense}"')
    path = write(tmp_path, body)
    return path, compile_problem(load_spec(path), OUTPUTS, MUSCLES)


def test_shipped_specs_parse_and_are_dpp():
    names = {p.stem for p in SHIPPED}
    assert {
        "max_force",
        "max_force_free_torque",
        "min_stress_squared",
        "min_activation_squared",
        "min_max_activation",
    } <= names
    for path in SHIPPED:
        compiled = compile_problem(load_spec(path), OUTPUTS, MUSCLES)
        assert compiled.cvx.problem.is_dpp(), path
        assert "C" in compiled.cvx.parameters


def test_expression_tree_is_structural(tmp_path):
    a = load_spec(write(tmp_path, BASE.format(constraint='c = "abs(torque.z)<=0.05"'), "a.toml"))
    b = load_spec(write(tmp_path, BASE.format(constraint='c = "abs( torque.z ) <= 0.05"'), "b.toml"))
    assert a.constraints == b.constraints
    c = load_spec(write(tmp_path, BASE.format(constraint='c = "abs(torque.z) <= 0.06"'), "c.toml"))
    assert a.constraints != c.constraints


def test_no_eval(tmp_path):
    path = write(tmp_path, BASE.format(constraint="c = \"__import__('os').system('true') <= 1\""))
    with pytest.raises(SpecError) as e:
        load_spec(path)
    assert "unknown function `__import__`" in str(e.value) or "only plain function names" in str(e.value)
    assert str(path) in str(e.value)


@pytest.mark.parametrize(
    "constraint, fragment",
    [
        ('c = "abs(torq.z) <= 0.05"', "unknown name `torq`"),
        ('c = "abss(torque.z) <= 0.05"', "unknown function `abss`"),
        ('c = "torque.z ** 2 <= 0.05"', "sum_squares"),
        ('c = "abs(torque.z) < 0.05"', "comparison"),
        ('c = "abs(torque.z)"', "is not a constraint"),
        ('c = "abs(torque.z) <= (0.05"', "syntax error"),
        ('c = "dot(force) <= 1"', "dot takes 2 argument"),
        ('c = "force.x <= off_axis.y"', "only quantities have components"),
        ('c = "force.x <= 1 / force.y"', "divisor"),
    ],
)
def test_parse_errors_name_file_key_line_and_accepted(tmp_path, constraint, fragment):
    path = write(tmp_path, BASE.format(constraint=constraint))
    with pytest.raises(SpecError) as e:
        load_spec(path)
    msg = str(e.value)
    assert fragment in msg
    assert e.value.file == str(path) and e.value.key == "constraints.c"
    assert e.value.line == 8  # the line of `c = ...` in the file
    assert f"{path}:8 [constraints.c]" in msg


def test_unknown_name_lists_what_is_accepted(tmp_path):
    path = write(tmp_path, BASE.format(constraint='c = "abs(torq.z) <= 0.05"'))
    with pytest.raises(SpecError) as e:
        load_spec(path)
    for name in ("force", "torque", "activation", "muscle_force", "stress", "direction", "perp1", "off_axis"):
        assert name in e.value.accepted
    path = write(tmp_path, BASE.format(constraint='c = "abss(torque.z) <= 0.05"'))
    with pytest.raises(SpecError) as e:
        load_spec(path)
    for fn in ("dot", "abs", "sum", "sum_squares", "norm2", "max", "min"):
        assert fn in e.value.accepted


def test_unknown_component_is_found_at_compile_with_accepted_names(tmp_path):
    with pytest.raises(SpecError) as e:
        compile_text(tmp_path, 'c = "abs(torque.y) <= 0.05"')
    assert e.value.key == "constraints.c" and "torque has no component 'y'" in str(e.value)
    assert e.value.accepted == "z"
    with pytest.raises(SpecError) as e:
        compile_text(tmp_path, 'c = "activation.XYZ <= 0.5"')
    assert "FPL" in e.value.accepted


def test_shape_mismatch(tmp_path):
    with pytest.raises(SpecError) as e:
        compile_text(tmp_path, 'c = "dot(force, activation) <= 1"')
    assert "lengths" in str(e.value) and e.value.key == "constraints.c"


@pytest.mark.parametrize(
    "constraint, fragments",
    [
        ('c = "0.05 <= abs(torque.z)"', ["`0.05 <= abs(torque.z)` is not DCP", "right side is convex"]),
        ('c = "dot(force, force) <= 1"', ["`dot(force, force)`", "both of which depend on the activations"]),
        # (CVXPY itself turned this one into a quadratic form and failed inside, an internal error)
        (
            'c = "dot(stress * 2.5, stress) <= 1"',
            ["`dot(stress * 2.5, stress)`", "both of which depend on the activations"],
        ),
        ('c = "abs(abs(force.x) - 1) <= 2"', ["abs is convex and needs an affine argument", "`abs(force.x) - 1`"]),
        ('c = "max(force.x, min(force.y, 1)) <= 3"', ["max is convex and needs convex arguments", "concave"]),
        ('c = "abs(torque.z) == 0.05"', ["an equality needs affine sides"]),
        ('c = "direction.x * abs(force.x) <= 3"', ["sign is not known"]),
    ],
)
def test_non_dcp_is_refused_quoting_the_expression(tmp_path, constraint, fragments):
    with pytest.raises(SpecError) as e:
        compile_text(tmp_path, constraint)
    msg = str(e.value)
    for f in fragments:
        assert f in msg, msg
    assert e.value.key == "constraints.c" and e.value.line == 8


def test_wrong_sense_for_objective(tmp_path):
    with pytest.raises(SpecError) as e:
        compile_text(tmp_path, objective="sum_squares(activation)")
    assert "maximize needs a concave objective" in str(e.value) and e.value.key == "objective"
    assert e.value.line == 2


def test_non_dpp_is_refused(tmp_path):
    body = BASE.format(constraint='c = "dot(force, direction) == target_N * dot(direction, perp1)"')
    body += "\n[targets]\ntarget_N = 3.0\n"
    path = write(tmp_path, body)
    with pytest.raises(SpecError) as e:
        compile_problem(load_spec(path), OUTPUTS, MUSCLES)
    assert "not DPP" in str(e.value) and e.value.key == "constraints.c"


def test_top_level_and_table_errors(tmp_path):
    path = write(tmp_path, 'sense = "maximise"\nobjective = "force.x"\n')
    with pytest.raises(SpecError) as e:
        load_spec(path)
    assert e.value.key == "sense" and "maximize" in e.value.accepted and e.value.line == 1
    path = write(tmp_path, 'sense = "maximize"\nobjective = "force.x"\nconstraint = {}\n')
    with pytest.raises(SpecError) as e:
        load_spec(path)
    assert e.value.key == "constraint" and "constraints" in e.value.accepted
    path = write(tmp_path, 'sense = "maximize"\nobjective = "force.x"\n[parameters]\nforce = 1.0\n')
    with pytest.raises(SpecError) as e:
        load_spec(path)
    assert "already taken" in str(e.value) and e.value.key == "parameters.force"
    path = write(tmp_path, 'sense = "maximize"\nobjective = "force.x" +\n')
    with pytest.raises(SpecError) as e:
        load_spec(path)
    assert "not valid TOML" in str(e.value) and e.value.line == 2
    with pytest.raises(SpecError) as e:
        load_spec(tmp_path / "missing.toml")
    assert "cannot read" in str(e.value)


def test_with_parameters_changes_the_problem():
    spec = load_spec(REPO / "problems" / "max_force.toml")
    wider = spec.with_parameters(off_axis=0.3)
    assert wider != spec and wider.parameter("off_axis") == 0.3
    with pytest.raises(SpecError) as e:
        spec.with_parameters(off_axs=0.3)
    assert "off_axis" in e.value.accepted


def test_chained_comparison_splits(tmp_path):
    spec = spec_from_mapping(
        {"sense": "maximize", "objective": "force.x", "constraints": {"band": "0.1 <= activation.FPL <= 0.5"}}
    )
    assert [k for k, _ in spec.constraints] == ["band", "band"]
    assert [n.value for _, n in spec.constraints] == ["<=", "<="]


def test_a_cached_spec_is_read_again_when_its_file_or_a_reference_changes(tmp_path):
    from thumbopt.problems import load_spec_cached

    ref = write(tmp_path, BASE.format(constraint='ok = "abs(torque.z) <= 0.05"'), "ref.toml")
    task = write(
        tmp_path,
        """\
        sense = "minimize"
        objective = "sum_squares(activation)"

        [targets]
        target_N = { fraction_of_max = 0.5, reference = "ref.toml" }

        [constraints]
        reach = "dot(force, direction) >= target_N"
        """,
    )
    first = load_spec_cached(task)
    assert load_spec_cached(task) is first  # unchanged: not read again
    ref.write_text(ref.read_text().replace("0.05", "0.07"))  # the reference's content changes
    second = load_spec_cached(task)
    assert (
        second is not first and second.targets[0][1].reference.constraints != first.targets[0][1].reference.constraints
    )
    assert load_spec_cached(task) is second
    task.write_text(task.read_text().replace("0.5", "0.25"))  # the file itself changes
    third = load_spec_cached(task)
    assert third.targets[0][1].fraction == 0.25 and load_spec_cached(task) is third
    task.write_text("sense = ")  # now broken: the error load_spec gives, not the old spec
    with pytest.raises(SpecError):
        load_spec_cached(task)
    task.unlink()
    with pytest.raises(SpecError):
        load_spec_cached(task)
