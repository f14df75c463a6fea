"""The README's quick start is exactly two commands, and .ci/run runs the second one."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def quick_start_commands():
    text = (REPO / "README.md").read_text()
    block = re.search(r"## Quick start.*?```sh\n(.*?)```", text, re.S).group(1)
    return [ln.strip() for ln in block.splitlines() if ln.strip() and not ln.strip().startswith("#")]


def test_two_commands_and_ci_runs_the_test_one():
    cmds = quick_start_commands()
    assert len(cmds) == 2
    assert "thumbopt study run studies/wohlman2013.toml -o results/wohlman2013" in cmds[0]
    assert "pytest" in cmds[1] and "'.[test]'" in cmds[1]
    ci = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines() if ln.strip() and not ln.startswith("#")]
    assert cmds[1] in ci


def test_main_job_spec_exists():
    assert (REPO / "studies" / "wohlman2013.toml").exists()
