"""``thumbopt solve`` / ``thumbopt compare`` / ``thumbopt bench problems`` end to end.

Most run on a small fake model with the model's API (``posture``, ``c_matrix``, names,
``max_force_N``, ``pcsa_cm2``), so they do not depend on the embedded model's numbers;
``test_embedded_model`` runs every shipped spec on the embedded model.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from support.fake_model import run_cli as run
from thumbopt import cli
from thumbopt.commands import solve as solve_cmd
from thumbopt.problems.synthetic import MUSCLES

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
KEYS = {
    "solver",
    "status",
    "objective",
    "activations",
    "force_N",
    "torque_Nm",
    "primal_residual",
    "dual_residual",
    "gap",
    "seconds",
}


def test_solve_json_all_solvers(fake_model, capsys):
    status, out, err = run(
        capsys,
        "solve",
        str(PROBLEMS / "max_force.toml"),
        "--posture",
        "lateral",
        "--direction",
        "ulnar",
        "--solver",
        "all",
        "--format",
        "json",
    )
    assert status == 0
    rows = json.loads(out)
    solvers = [r["solver"] for r in rows]
    assert {"cvxpy:CLARABEL", "cvxpy:HIGHS", "highspy", "clarabel"} <= set(solvers)
    for r in rows:
        assert KEYS <= set(r)
        assert set(r["activations"]) == set(MUSCLES) and len(r["force_N"]) == 3
        assert r["direction"] == "medial" and r["torque_names"] == ["torque_z"]
    exact = [r for r in rows if r["solver"] in ("highspy", "clarabel", "cvxpy:CLARABEL")]
    assert all(r["certified"] for r in exact)
    objs = [r["objective"] for r in exact]
    np.testing.assert_allclose(objs, objs[0], rtol=1e-6)
    # force along medial (+y) is the objective
    np.testing.assert_allclose(exact[0]["force_N"][1], exact[0]["objective"], rtol=1e-9)
    assert "OSQP on an LP" in err


def test_solve_table_and_qp_skips_lp_only_solvers(fake_model, capsys):
    status, out, err = run(
        capsys, "solve", "min_stress_squared", "--posture", "opposition", "--direction", "distal", "--solver", "all"
    )
    assert status == 0
    assert "min_stress_squared" in out and "certified" in out
    assert "clarabel" in out and "\nhighspy" not in out
    assert "highspy: highspy here solves LPs only" in err


def test_compare_side_by_side(fake_model, capsys):
    status, out, _ = run(
        capsys,
        "compare",
        "max_force",
        "min_stress_squared",
        "min_max_activation",
        "--posture",
        "lateral",
        "--direction",
        "palmar",
        "--solver",
        "clarabel",
    )
    assert status == 0
    assert "a.FPL" in out and "max_force" in out and "min_stress_squared" in out
    status, out, _ = run(
        capsys,
        "compare",
        "max_force",
        "min_stress_squared",
        "--posture",
        "lateral",
        "--direction",
        "palmar",
        "--format",
        "json",
    )
    rows = json.loads(out)
    assert [r["problem"] for r in rows] == ["max_force", "min_stress_squared"]
    # the QP's force along palmar is half the LP's maximum (its target)
    np.testing.assert_allclose(rows[1]["force_N"][0], 0.5 * rows[0]["objective"], rtol=1e-6)


def test_bad_input_is_one_line_exit_2(fake_model, capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('sense = "maximize"\nobjective = "dot(force, direction)"\n[constraints]\nc = "abs(tork.z) <= 1"\n')
    status, out, err = run(capsys, "solve", str(bad), "--posture", "lateral", "--direction", "palmar")
    assert status == 2 and err.count("\n") == 1
    assert f"{bad}:4 [constraints.c]: unknown name `tork`" in err
    status, _, err = run(capsys, "solve", "no_such_problem", "--posture", "lateral", "--direction", "palmar")
    assert status == 2 and "no such problem spec" in err and "max_force" in err
    status, _, err = run(
        capsys, "solve", "min_stress_squared", "--posture", "lateral", "--direction", "palmar", "--solver", "highspy"
    )
    assert status == 2 and "LPs only" in err


def test_bench_problems_runs(capsys):
    status, out, _ = run(capsys, "bench", "problems", "--samples", "5", "--rounds", "1")
    assert status == 0 and "ratio rebuild / compiled" in out


def test_embedded_model(capsys):
    for stem in (
        "max_force",
        "max_force_free_torque",
        "min_stress_squared",
        "min_activation_squared",
        "min_max_activation",
    ):
        for posture in ("lateral", "opposition"):
            status, out, err = run(
                capsys,
                "solve",
                stem,
                "--posture",
                posture,
                "--direction",
                "palmar",
                "--solver",
                "clarabel",
                "--format",
                "json",
            )
            assert status == 0, err
            (row,) = json.loads(out)
            assert row["status"] == "optimal" and row["certified"], (stem, posture, row)


def test_building_the_parser_does_not_import_the_solver_stack():
    """Any command (``thumbopt model show``, ``--help``) builds every parser: it must not pay for CVXPY."""
    import subprocess
    import sys

    code = (
        "import sys; from thumbopt.cli import build_parser; build_parser(); "
        "print(sorted(m for m in ('cvxpy', 'thumbopt.problems', 'thumbopt.solvers') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_the_solver_default_in_help_is_the_problem_layers():
    from thumbopt.problems import DEFAULT_SOLVER

    assert solve_cmd._DEFAULT_SOLVER_HELP == DEFAULT_SOLVER
    args = cli.build_parser().parse_args(["solve", "max_force", "--posture", "lateral", "--direction", "palmar"])
    assert args.solver is None  # resolved by the handler, so the parser needs no solver import
    solve_cmd._default_solver(args)
    assert args.solver == DEFAULT_SOLVER


def test_a_command_line_builds_only_its_commands_parser():
    """``thumbopt report DIR`` registers (and imports) the report command alone; its help is the
    same as from the whole parser; no command, or an unknown one, builds every parser."""
    whole = cli.build_parser()
    sub = next(a for a in whole._actions if isinstance(a, argparse._SubParsersAction))
    assert set(cli.COMMANDS) == set(sub.choices)  # every command is mapped to the module that registers it
    for command in cli.COMMANDS:
        one = cli.build_parser(command)
        (one_sub,) = [a for a in one._actions if isinstance(a, argparse._SubParsersAction)]
        assert command in one_sub.choices
        assert one_sub.choices[command].format_help() == sub.choices[command].format_help()
    assert cli.command_of(["--debug", "report", "DIR", "-o", "OUT"]) == "report"
    assert cli.command_of(["--help"]) is None
    only = next(a for a in cli.build_parser("report")._actions if isinstance(a, argparse._SubParsersAction))
    assert set(only.choices) == {"report"}
    for argv in ([], ["--bogus"], ["reprt"]):
        parser = cli.build_parser(cli.command_of(argv))
        (every,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        assert set(every.choices) == set(cli.COMMANDS)
    code = (
        "import sys; from thumbopt.cli import build_parser; build_parser('report'); "
        "print(sorted(m for m in sys.modules if m.startswith('thumbopt.commands.') and m != 'thumbopt.commands._args'))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['thumbopt.commands.report']"
