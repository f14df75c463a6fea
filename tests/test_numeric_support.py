"""The tolerant comparison the cross-machine tests use (tests/support/numeric.py) does catch changes."""

from dataclasses import dataclass

import numpy as np

from support.numeric import mismatches, split_numbers, text_mismatch


@dataclass(frozen=True)
class Point:
    name: str
    location_m: tuple[float, ...]


def test_numbers_in_text_are_parsed_apart_from_words_hashes_and_names():
    words, nums = split_numbers(
        "residual 0.7874 N (lateral < 1e-09); sha256 6914ceb1b4db of holzbaur2005; (-2.502, 8.7) mm."
    )
    assert nums == ["0.7874", "1e-09", "-2.502", "8.7"]
    assert "sha256 6914ceb1b4db of holzbaur2005" in "".join(words)


def test_a_printed_number_may_move_one_unit_in_its_last_digit_and_no_more():
    assert text_mismatch("residual 0.7874 N", "residual 0.7873 N") is None  # a rounding boundary
    assert text_mismatch("clearance 0.001 mm", "clearance 0.0009999 mm") is None
    assert text_mismatch("residual 0.7874 N", "residual 0.7872 N") is not None
    assert text_mismatch("16 starts", "17 starts") is not None  # integers are counts: exact
    assert text_mismatch("residual 0.7874 N", "residual 0.7874 kN") is not None
    assert text_mismatch("sha256 6914ceb1b4db", "sha256 6914ceb1b4dc") is not None


def test_trees_agree_to_relative_1e_12_and_report_where_they_do_not():
    a = Point("APB", (0.0052058487981, -0.000173682652737, 0.0))
    assert mismatches(a, Point("APB", (0.0052058487981 * (1 + 3e-16), -0.000173682652737, 1e-17))) == []
    found = mismatches(a, Point("APB", (0.0052058487981 * (1 + 1e-9), -0.000173682652737, 0.0)), "p")
    assert len(found) == 1 and found[0].startswith("p.location_m[0]")
    assert mismatches(a, Point("APC", a.location_m)) != []
    assert mismatches({"x": np.array([1.0, np.nan])}, {"x": np.array([1.0 + 1e-15, np.nan])}) == []
    assert mismatches({"x": np.array([1.0, 2.0])}, {"x": np.array([1.0, 2.0 + 1e-9])}) != []
