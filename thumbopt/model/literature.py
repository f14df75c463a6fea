"""Literature data shipped with the package (``thumbopt/data/*.csv``), each row with its source.

- :func:`smutz_moment_arms`: Smutz et al. 1998 moment arms (mm; flexion +, abduction +) by
  anatomical DOF, muscle and posture (``key`` = lateral pinch, ``opposition``), as quoted by
  Valero-Cuevas et al. 2003. ``ADD`` (the whole adductor pollicis) is mapped to both ``ADPt`` and
  ``ADPo``: Smutz measured one line of action; the two heads keep separate force generators
  (PCSA) but share its moment arms (docs/assumptions.md A2).
- :func:`muscle_parameters`: PCSA (cm^2, mean and SD) and the imaging-based maximal forces.
- :func:`max_forces`: the ``imaging`` and ``cadaveric`` maximal isometric force sets.
- :func:`pearlman_endpoint_forces`, :func:`subject_forces`, :func:`kinematic_parameters`.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import TypedDict

import numpy as np

from thumbopt.errors import InputError

#: Specific tensions (N/cm^2).
SPECIFIC_TENSION_IMAGING = 50.8  # seed section 2.2 (Mogk et al. 2011)
SPECIFIC_TENSION_CADAVERIC = 35.4  # Brand et al. 1981, via the seed and Valero-Cuevas 2003
MAX_FORCE_SETS = ("imaging", "cadaveric")
#: Literature posture names of the two pinch postures.
LITERATURE_POSTURE = {"lateral": "key", "key": "key", "opposition": "opposition"}
#: Muscles of the literature table that stand for a model muscle.
LITERATURE_ALIAS = {"ADPt": "ADD", "ADPo": "ADD"}


def _read(name: str) -> list[dict[str, str]]:
    text = resources.files("thumbopt.data").joinpath(name).read_text(encoding="utf-8")
    lines = [ln for ln in text.splitlines() if not ln.startswith("#")]
    return list(csv.DictReader(io.StringIO("\n".join(lines))))


@dataclass(frozen=True)
class MomentArmEntry:
    dof: str
    muscle: str
    mean_mm: float
    sd_mm: float
    source: str
    confidence: str


@cache
def _smutz_rows() -> tuple[dict[str, str], ...]:
    return tuple(_read("smutz_1998_moment_arms.csv"))


def smutz_moment_arms(posture: str) -> dict[tuple[str, str], MomentArmEntry]:
    """{(anatomical_dof, model_muscle): entry} for ``posture`` ('lateral'/'key' or 'opposition')."""
    try:
        lit = LITERATURE_POSTURE[posture]
    except KeyError:
        raise InputError(f"unknown posture {posture!r}", key="posture", accepted=sorted(LITERATURE_POSTURE)) from None
    out = {}
    for r in _smutz_rows():
        entry_muscles = [r["muscle"]] + [m for m, alias in LITERATURE_ALIAS.items() if alias == r["muscle"]]
        for m in entry_muscles:
            out[(r["dof"], m)] = MomentArmEntry(
                r["dof"], m, float(r[f"{lit}_mean_mm"]), float(r[f"{lit}_sd_mm"]), r["source"], r["confidence"]
            )
    return out


@dataclass(frozen=True)
class MuscleParameters:
    muscle: str
    pcsa_mean_cm2: float
    pcsa_sd_cm2: float
    imaging_max_force_N: float
    pcsa_source: str
    imaging_source: str


@cache
def muscle_parameters() -> dict[str, MuscleParameters]:
    out = {}
    for r in _read("muscle_parameters.csv"):
        out[r["muscle"]] = MuscleParameters(
            r["muscle"],
            float(r["pcsa_mean_cm2"]),
            float(r["pcsa_sd_cm2"]),
            float(r["imaging_max_force_N"]),
            r["pcsa_source"],
            r["imaging_source"],
        )
    return out


def pcsa_cm2(muscles: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(mean, sd) PCSA in cm^2 for ``muscles``."""
    mp = muscle_parameters()
    missing = [m for m in muscles if m not in mp]
    if missing:
        raise InputError(f"no PCSA for muscles {missing}", key="muscle", accepted=sorted(mp))
    return np.array([mp[m].pcsa_mean_cm2 for m in muscles]), np.array([mp[m].pcsa_sd_cm2 for m in muscles])


def max_forces(which: str, muscles: tuple[str, ...]) -> np.ndarray:
    """Maximal isometric forces (N) of ``muscles`` for the ``imaging`` or ``cadaveric`` set.

    imaging: extrinsic muscles from MoBL-ARMS 4.1, intrinsic PCSA x 50.8 N/cm^2 (the seed);
    cadaveric: every muscle PCSA x 35.4 N/cm^2 (Brand 1981; the seed and Valero-Cuevas 2003).
    """
    if which not in MAX_FORCE_SETS:
        raise InputError(f"unknown maximal force set {which!r}", key="max_forces", accepted=MAX_FORCE_SETS)
    mp = muscle_parameters()
    pcsa, _ = pcsa_cm2(muscles)
    if which == "cadaveric":
        return pcsa * SPECIFIC_TENSION_CADAVERIC
    return np.array([mp[m].imaging_max_force_N for m in muscles])


@cache
def pearlman_endpoint_forces() -> tuple[dict[str, str], ...]:
    """Rows of Pearlman et al. 2004 Table 1 (see the CSV header for units and frame)."""
    return tuple(_read("pearlman_2004_endpoint_forces.csv"))


class PearlmanEntry(TypedDict):
    """One row of Pearlman et al. 2004 Table 1, as read from the CSV (see its header)."""

    FMAX_N: float  # the tendon load FMAX the forces are given at
    force_N: np.ndarray  # (3,) tip force at FMAX: +palmar, +ulnar, +proximal
    magnitude_mean_N: float
    magnitude_sd_N: float
    dorsal_view_sd_deg: float
    radial_view_sd_deg: float


def pearlman(muscle: str, posture: str) -> PearlmanEntry:
    lit = LITERATURE_POSTURE.get(posture, posture)
    for r in pearlman_endpoint_forces():
        if r["muscle"] == muscle and r["posture"] == lit:
            return {
                "FMAX_N": float(r["FMAX_applied_N"]),
                "force_N": np.array([float(r["F_palmar_N"]), float(r["F_ulnar_N"]), float(r["F_proximal_N"])]),
                "magnitude_mean_N": float(r["Fmag_mean_N"]),
                "magnitude_sd_N": float(r["Fmag_sd_N"]),
                "dorsal_view_sd_deg": float(r["dorsal_view_dir_sd_deg"]),
                "radial_view_sd_deg": float(r["radial_view_dir_sd_deg"]),
            }
    raise InputError(f"no Pearlman 2004 entry for {muscle} in posture {posture}", key="muscle")


@cache
def subject_forces() -> tuple[dict[str, str], ...]:
    """Valero-Cuevas 2003 Table 3: subject maximal forces per posture and direction."""
    return tuple(_read("valero_cuevas_2003_subject_forces.csv"))


@cache
def kinematic_parameters() -> tuple[dict[str, str], ...]:
    """Valero-Cuevas 2003 Table 1 kinematic parameters (joint angles, bone lengths, hood angles)."""
    return tuple(_read("valero_cuevas_2003_kinematic_params.csv"))


def kinematic_parameter(group: str, parameter: str, posture: str = "both") -> tuple[float, float]:
    for r in kinematic_parameters():
        if r["group"] == group and r["parameter"] == parameter and r["posture"] in (posture, "both"):
            return float(r["mean"]), float(r["sd"] or 0.0)
    raise InputError(f"no kinematic parameter {group}/{parameter}/{posture}", key="parameter")
