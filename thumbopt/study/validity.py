"""Which Monte Carlo samples a summary averages: all certified ones, or Valero-Cuevas 2003's valid runs.

VC2003 (section 2, as DATA.md section 1b quotes it) counted a run as valid "if it gave non-zero
force in all 5 directions and if the palmar, dorsal, lateral and medial forces, each normalised
by the distal force, fell within the experimental range"; 1620 (simulation 1) and 2250
(simulation 2) of 5000 runs per posture were valid. A run is one parameter sample solved in all
five directions, so validity belongs to a sample, not to one LP.

VC2003 do not state the threshold of "non-zero" nor what "the experimental range" of a
normalized force is, and their subjects' individual forces are not available (only the means
and SDs of their Table 3). thumbopt's reading (docs/assumptions.md S10, with the sensitivity of
the results to both numbers in docs/study.md):

- non-zero: the certified maximal force exceeds ``nonzero_N`` (default 0.01 N, far above the LP
  certificate's tolerance and far below any measured force);
- experimental range of F_d / F_distal: interval arithmetic on each force's mean +- ``range_sd``
  SDs (default 1, the range VC2003 drew every model parameter from):
  [max(0, m_d - k s_d) / (m_distal + k s_distal), (m_d + k s_d) / (m_distal - k s_distal)]
  (no upper limit where m_distal - k s_distal <= 0).

A sample whose LP is not certified in one of the five directions is not valid (its force is
unknown). Everything here is a pure function of arrays, so a report can recompute it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

#: The four directions normalized by the distal force.
NORMALIZED = ("palmar", "dorsal", "lateral", "medial")
ALL_FIVE = NORMALIZED + ("distal",)


class SampleFilter(Protocol):
    """Decides which samples of one (cell, posture) a summary averages."""

    @property
    def name(self) -> str:
        """The filter's name in a study spec (``validity``)."""
        ...

    def valid(self, forces: dict[str, np.ndarray], certified: dict[str, np.ndarray], posture: str) -> np.ndarray:
        """(N,) bool from per-direction maximal forces (N,) N and their certification (N,) bool."""
        ...

    def label(self) -> str:
        """A short name of the samples it keeps (``sample_set`` in summary.csv)."""
        ...

    def describe(self) -> str:
        """One line naming the samples it keeps and how (the terminal and the manifest)."""
        ...


@dataclass(frozen=True)
class CertifiedSamples:
    """Every sample whose LP answer is certified (per direction): no further filter."""

    name: str = "none"

    def valid(self, forces: dict[str, np.ndarray], certified: dict[str, np.ndarray], posture: str) -> np.ndarray:
        return np.ones(len(next(iter(forces.values()))), dtype=bool)

    def label(self) -> str:
        return "certified"

    def describe(self) -> str:
        return "certified samples"


@dataclass(frozen=True)
class ValeroCuevas2003Validity:
    """VC2003's valid runs (see the module docstring for the reading of the unstated numbers).

    human : {(posture, direction): (mean, sd)} N, the subjects' forces (VC2003 Table 3).
    range_sd : k of the experimental range mean +- k SD.
    nonzero_N : a force counts as non-zero above this (N).
    """

    human: dict[tuple[str, str], tuple[float, float]]
    range_sd: float = 1.0
    nonzero_N: float = 0.01
    name: str = "valero_cuevas_2003"

    def ratio_range(self, posture: str, direction: str) -> tuple[float, float]:
        """(lo, hi) of F_direction / F_distal accepted at ``posture`` (hi may be inf)."""
        k = self.range_sd
        mean, sd = self.human[(posture, direction)]
        mean_distal, sd_distal = self.human[(posture, "distal")]
        lo = max(0.0, mean - k * sd) / (mean_distal + k * sd_distal)
        hi = (mean + k * sd) / (mean_distal - k * sd_distal) if mean_distal - k * sd_distal > 0 else float("inf")
        return lo, hi

    def valid(self, forces: dict[str, np.ndarray], certified: dict[str, np.ndarray], posture: str) -> np.ndarray:
        ok = np.ones(len(forces["distal"]), dtype=bool)
        for d in ALL_FIVE:
            ok &= certified[d] & (np.nan_to_num(forces[d], nan=0.0) > self.nonzero_N)
        distal = np.where(ok, forces["distal"], 1.0)
        for d in NORMALIZED:
            lo, hi = self.ratio_range(posture, d)
            r = np.where(ok, forces[d], 0.0) / distal
            ok &= (r >= lo) & (r <= hi)
        return ok

    def label(self) -> str:
        return f"valid:{self.name}:range_sd={self.range_sd:g}:nonzero_N={self.nonzero_N:g}"

    def describe(self) -> str:
        return (
            f"valid samples (Valero-Cuevas 2003: all five forces > {self.nonzero_N:g} N, palmar, dorsal, lateral "
            f"and medial / distal within the subjects' mean +- {self.range_sd:g} SD ranges)"
        )


def sample_filter(
    name: str, *, human: dict[tuple[str, str], tuple[float, float]], range_sd: float = 1.0, nonzero_N: float = 0.01
) -> SampleFilter:
    """The filter called ``name`` (``none`` or ``valero_cuevas_2003``; the spec validates the name)."""
    if name == "valero_cuevas_2003":
        return ValeroCuevas2003Validity(human=human, range_sd=range_sd, nonzero_N=nonzero_N)
    return CertifiedSamples()


def filter_of_spec(analysis: dict | object, human: dict[tuple[str, str], tuple[float, float]]) -> SampleFilter:
    """The filter a study's ``[analysis]`` options name: an
    :class:`~thumbopt.study.spec.AnalysisOptions` or its dict (a manifest's ``spec.analysis``;
    absent keys take the defaults, so results written before the option existed read as ``none``)."""
    get = analysis.get if isinstance(analysis, dict) else lambda k, d: getattr(analysis, k, d)
    return sample_filter(
        str(get("validity", "none")),
        human=human,
        range_sd=float(get("validity_range_sd", 1.0)),
        nonzero_N=float(get("validity_nonzero_N", 0.01)),
    )
