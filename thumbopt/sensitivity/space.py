"""The parameter space of a design: every varied scalar, its group, and the map from the unit
cube to the study's standard variates.

A :class:`Parameter` is one standard variate of :class:`~thumbopt.study.sampling.BaseVariates`
with a non-zero SD (one joint angle, one moment arm of one muscle about one DOF, one PCSA, one
extensor-hood fraction, one bone length); a fixed variate (SD 0, or a moment-arm row that does
not enter C) stays at 0 (its mean). Groupings (the spec's ``grouping``):

- ``parameter``: every scalar its own group;
- ``muscle``: joint angles per DOF (``joint_angle_<DOF>``), moment arms per muscle
  (``moment_arms_<muscle>``, over the DOFs), maximal forces per muscle (``max_force_<muscle>``),
  the hood fraction per muscle (``extensor_hood_<muscle>``), bone lengths per bone;
- ``kind``: ``joint_angles``, ``moment_arms``, ``max_forces``, ``extensor_hood``, ``bone_lengths``.

The design's unit values u in (0, 1) become standard variates z by the inverse CDF of the
variate's distribution in the study (:func:`standard_quantile`): truncation by resampling is,
in distribution, the distribution truncated to the range, so a truncated normal maps
``u -> ndtri(Phi(a) + u (Phi(b) - Phi(a)))`` (a, b the standardized bounds) and a uniform "mean
+- 1 SD" maps linearly onto its part of [-1, 1]; with ``truncation = "clip"`` the untruncated
quantile is taken and the mapping to parameters clips, as the study's sampler does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from thumbopt.errors import SpecError
from thumbopt.model.orthogonal import ANATOMICAL_DOFS
from thumbopt.study.sampling import POSITIVE_FLOOR, BaseVariates, TaskDistributions

KINDS = ("joint_angles", "moment_arms", "max_forces", "extensor_hood", "bone_lengths")
#: Group-name prefix of each kind under the ``muscle`` grouping.
MEMBER_PREFIX = {
    "joint_angles": "joint_angle",
    "moment_arms": "moment_arms",
    "max_forces": "max_force",
    "extensor_hood": "extensor_hood",
    "bone_lengths": "bone_length",
}
BONES = ("metacarpal", "proximal_phalanx", "distal_phalanx")
#: Unit values are kept in [U_EPS, 1 - U_EPS] (a Sobol' point or a Morris level may be exactly 0).
U_EPS = 1e-12


@dataclass(frozen=True)
class Parameter:
    """One varied standard variate.

    name : e.g. ``moment_arm_MP_flexion_FPL``; kind : one of :data:`KINDS`; member : the DOF,
    muscle or bone of its ``muscle`` group; block, index : where it sits in BaseVariates
    (``getattr(v, block)[:, *index]``); distribution : ``normal`` | ``uniform`` (on [-1, 1]);
    lo, hi : standardized bounds (``(bound - mean) / sd``, +-inf for none); truncation :
    ``resample`` | ``clip``.
    """

    name: str
    kind: str
    member: str
    block: str
    index: tuple[int, ...]
    distribution: str
    lo: float = -np.inf
    hi: float = np.inf
    truncation: str = "resample"

    def group(self, grouping: str) -> str:
        if grouping == "parameter":
            return self.name
        if grouping == "kind":
            return self.kind
        return f"{MEMBER_PREFIX.get(self.kind, self.kind)}_{self.member}"


@dataclass(frozen=True)
class ParameterSpace:
    """The varied parameters of one design and their grouping."""

    parameters: tuple[Parameter, ...]
    grouping: str

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def groups(self) -> tuple[str, ...]:
        """(P,) the group of each parameter."""
        return tuple(p.group(self.grouping) for p in self.parameters)

    @property
    def group_names(self) -> tuple[str, ...]:
        """(D,) the groups in order of first appearance (SALib's order)."""
        return tuple(dict.fromkeys(self.groups))

    def group_kinds(self) -> dict[str, str]:
        return {p.group(self.grouping): p.kind for p in self.parameters}

    def salib_problem(self) -> dict:
        """The SALib problem: every parameter on [0, 1] (mapped by :meth:`to_variates`), grouped."""
        if not self.parameters:
            raise SpecError("nothing varies: every parameter of this design has SD 0", key="sampling.vary")
        return {
            "num_vars": len(self.parameters),
            "names": list(self.names),
            "bounds": [[0.0, 1.0]] * len(self.parameters),
            "groups": list(self.groups),
        }

    def standard(self, unit: np.ndarray) -> np.ndarray:
        """(n, P) standard variates z of the design's unit values ``unit`` (n, P)."""
        unit = np.asarray(unit, dtype=float)
        if unit.ndim != 2 or unit.shape[1] != len(self.parameters):
            raise ValueError(f"unit values must have shape (n, {len(self.parameters)}), got {unit.shape}")
        return (
            np.stack(
                [
                    standard_quantile(unit[:, j], p.distribution, p.lo, p.hi, p.truncation)
                    for j, p in enumerate(self.parameters)
                ],
                axis=1,
            )
            if self.parameters
            else unit
        )

    def to_variates(self, unit: np.ndarray, nominal: BaseVariates) -> BaseVariates:
        """``nominal`` (every variate at its mean) with the design's parameters set from ``unit`` (n, P)."""
        z = self.standard(unit)
        blocks = {
            b: np.array(v, dtype=float)
            for b in ("joint_angles", "moment_arms", "pcsa", "bone_lengths", "extensor_hood")
            if (v := getattr(nominal, b)) is not None
        }
        for j, p in enumerate(self.parameters):
            where: tuple[slice | int, ...] = (slice(None), *p.index)
            blocks[p.block][where] = z[:, j]  # (a parameter's block is one the nominal variates have)
        return BaseVariates(
            blocks["joint_angles"],
            blocks["moment_arms"],
            blocks["pcsa"],
            blocks.get("bone_lengths"),
            blocks.get("extensor_hood"),
        )


def standard_quantile(
    u: np.ndarray, distribution: str, lo: float = -np.inf, hi: float = np.inf, truncation: str = "resample"
) -> np.ndarray:
    """The quantile at u (n,) of a standard variate (``normal``, or ``uniform`` on [-1, 1]),
    truncated to [lo, hi] with ``truncation = "resample"`` (with ``"clip"`` the untruncated one)."""
    u = np.clip(np.asarray(u, dtype=float), U_EPS, 1.0 - U_EPS)
    if truncation == "clip":
        lo, hi = -np.inf, np.inf
    if distribution == "uniform":
        a, b = max(-1.0, lo), min(1.0, hi)
        if not a < b:
            raise SpecError(f"a uniform variate's range [{lo}, {hi}] misses [-1, 1]", key="sampling")
        return a + u * (b - a)
    if lo > 0:  # both bounds in the upper tail: mirror, for accuracy
        return -standard_quantile(1.0 - u, distribution, -hi, -lo, truncation)
    pa, pb = ndtr(lo), ndtr(hi)
    if not pb > pa:
        raise SpecError(f"a normal variate truncated to [{lo}, {hi}] has no probability", key="sampling")
    return np.clip(ndtri(pa + u * (pb - pa)), lo, hi)


def _bounds(mean, sd, lo, hi) -> tuple[float, float]:
    with np.errstate(divide="ignore", invalid="ignore"):
        return float((lo - mean) / sd), float((hi - mean) / sd)


def thumb_space(dists: TaskDistributions, grouping: str) -> ParameterSpace:
    """The varied parameters of one (cell, posture) (see the module docstring)."""
    out: list[Parameter] = []
    dist, trunc = dists.distribution, dists.truncation
    for j, dof in enumerate(dists.angle_dofs):
        sd = dists.angle_sd_deg[j]
        if sd > 0:
            a, b = _bounds(dists.angle_mean_deg[j], sd, dists.angle_lo_deg[j], dists.angle_hi_deg[j])
            out.append(Parameter(f"angle_{dof}", "joint_angles", dof, "joint_angles", (j,), dist, a, b, trunc))
    if dists.moment_arm_scale > 0:
        for k, m in enumerate(dists.muscles):
            for i in dists.moment_arm_rows:
                if dists.moment_arm_sd_m[i, k] > 0:
                    out.append(
                        Parameter(f"moment_arm_{ANATOMICAL_DOFS[i]}_{m}", "moment_arms", m, "moment_arms", (i, k), dist)
                    )
    for k, m in enumerate(dists.muscles):
        sd = dists.pcsa_sd_cm2[k]
        if sd > 0:
            a, b = _bounds(dists.pcsa_mean_cm2[k], sd, POSITIVE_FLOOR, np.inf)
            out.append(Parameter(f"max_force_{m}", "max_forces", m, "pcsa", (k,), dist, a, b))
    if dists.hood_nominal is not None and dists.hood_half_width > 0 and "EPL" in dists.muscles:
        for k, m in enumerate(dists.muscles):
            if dists.hood_nominal[k] > 0:
                out.append(Parameter(f"hood_{m}", "extensor_hood", m, "extensor_hood", (k,), "uniform"))
    if dists.bone_mean_m is not None and dists.bone_sd_m is not None:  # (given together)
        for i, bone in enumerate(BONES):
            sd = dists.bone_sd_m[i]
            if sd > 0:
                a, b = _bounds(dists.bone_mean_m[i], sd, POSITIVE_FLOOR, np.inf)
                out.append(Parameter(f"bone_{bone}", "bone_lengths", bone, "bone_lengths", (i,), dist, a, b))
    return ParameterSpace(tuple(out), grouping)
