"""Model endpoint forces against Pearlman et al. (2004) cadaveric data.

For each muscle and posture: the model's tip force at Pearlman's applied load (``FMAX``), the
3-D angle between it and Pearlman's mean vector, and the angles in Pearlman's two view planes
(dorsal view: ulnar-proximal plane; radial view: palmar-proximal plane) beside his direction
SDs in those planes, and the magnitude error against his mean and SD.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from thumbopt.model import literature


@dataclass(frozen=True)
class EndpointComparison:
    muscle: str
    posture: str
    map: str
    model_force_N: np.ndarray  # (3,) palmar, ulnar, proximal at Pearlman's FMAX
    target_force_N: np.ndarray  # (3,)
    target_magnitude_sd_N: float
    angle_deg: float  # 3-D angle between the vectors
    radial_view_deg: float  # signed angle difference in the palmar-proximal plane
    radial_view_sd_deg: float
    dorsal_view_deg: float  # signed angle difference in the ulnar-proximal plane
    dorsal_view_sd_deg: float

    @property
    def magnitude_error_pct(self) -> float:
        t = float(np.linalg.norm(self.target_force_N))
        return 100.0 * (float(np.linalg.norm(self.model_force_N)) - t) / t

    @property
    def within_sd(self) -> bool:
        """Both view-plane angles within Pearlman's SD and the magnitude within 1 SD."""
        mag = abs(float(np.linalg.norm(self.model_force_N)) - float(np.linalg.norm(self.target_force_N)))
        return (
            abs(self.radial_view_deg) <= self.radial_view_sd_deg
            and abs(self.dorsal_view_deg) <= self.dorsal_view_sd_deg
            and mag <= self.target_magnitude_sd_N
        )


def _wrap180(a: float) -> float:
    return (a + 180.0) % 360.0 - 180.0


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def compare(muscle: str, posture: str, model_force_per_N: np.ndarray, map: str) -> EndpointComparison:
    """Compare a model tip force per newton (3,) with Pearlman's entry for muscle and posture."""
    ref = literature.pearlman(muscle, posture)
    F = np.asarray(model_force_per_N, dtype=float) * ref["FMAX_N"]
    T = ref["force_N"]
    radial = _wrap180(math.degrees(math.atan2(F[0], F[2]) - math.atan2(T[0], T[2])))
    dorsal = _wrap180(math.degrees(math.atan2(F[1], F[2]) - math.atan2(T[1], T[2])))
    return EndpointComparison(
        muscle,
        posture,
        map,
        F,
        T,
        ref["magnitude_sd_N"],
        angle_between(F, T),
        radial,
        ref["radial_view_sd_deg"],
        dorsal,
        ref["dorsal_view_sd_deg"],
    )


def compare_model(model, muscles: tuple[str, ...], map: str = "auto") -> list[EndpointComparison]:
    """:func:`compare` for ``muscles`` of a ThumbModel at the seed's two postures."""
    out = []
    for posture in ("lateral", "opposition"):
        F = model.endpoint_forces(model.posture(posture)[None], map=map, posture=posture)[0]
        for m in muscles:
            k = model.muscle_names.index(m)
            used = (
                map
                if map != "auto"
                else ("4x4" if model.ip_index is not None and model.crosses(m)[model.ip_index] else "3x3")
            )
            out.append(compare(m, posture, F[:, k], used))
    return out
