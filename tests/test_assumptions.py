from pathlib import Path

from thumbopt.assumptions import ASSUMPTIONS, assumption_ids


def test_every_assumption_is_documented():
    text = (Path(__file__).resolve().parents[1] / "docs" / "assumptions.md").read_text()
    for i in assumption_ids():
        assert f"| {i} |" in text, f"{i} is missing from docs/assumptions.md"
    assert len(set(assumption_ids())) == len(ASSUMPTIONS)
