"""Monte Carlo sampling of one (cell, posture): joint angles, moment arms, maximal forces, bone
lengths, and the C matrices they give. All parameters of a sample vary together.

Sampling is two steps, so that the Monte Carlo study and the sensitivity designs
(:mod:`thumbopt.sensitivity`) share one mapping:

1. :func:`task_distributions` says how each parameter is distributed, as ``x = mean + sd * z``
   for a *standard variate* z (normal, or uniform on [-1, 1] for "mean +- 1 SD"), with the
   bounds that truncate it; :func:`draw_variates` draws the variates of N samples from the
   task's random stream (truncation by resampling happens here, in that stream);
2. :func:`samples_from_variates` maps variates to parameters and C matrices: a pure function of
   the variates (no random numbers).

:func:`sample_task` is the two in a row. Random numbers come from one stream per (cell, posture):
``SeedSequence(seed, spawn_key=(simulation, posture index))``, drawn in a fixed order (joint
angles, moment arms, PCSA, bone lengths) for all N samples at once, so a study's numbers depend
only on its spec, never on the executor, the worker count or the LP chunk size.

- Joint angles: the posture's mean plus SD times a standard draw (normal, or uniform over
  +-1 SD), SDs from Valero-Cuevas 2003 by anatomical DOF and posture. Experimental kinematics:
  the seed's Table 1 posture in Holzbaur coordinates; orthogonal: the VC2003 posture. Outside a
  coordinate's range a value is redrawn (``truncation = "resample"``) or clipped (``"clip"``).
- Moment arms: literature = Smutz 1998 mean + SD x draw; model = the muscle paths at the
  sampled Holzbaur posture + Smutz SD x draw (where Smutz has an entry). Orthogonal kinematics
  with model moment arms uses the Holzbaur paths at the Holzbaur posture with the same angle
  draws (clipped to its ranges), mapped by anatomical DOF; MP abduction, which Holzbaur lacks,
  comes from Smutz. The extensor hood is added after sampling (its fractions are fixed in
  studies; a sensitivity design may vary them, :attr:`BaseVariates.extensor_hood`).
- Maximal forces: PCSA = mean + SD x draw, redrawn until positive; cadaveric F = PCSA x 35.4;
  imaging: intrinsic PCSA x 50.8, extrinsic the MoBL value times PCSA/mean PCSA.
- Bone lengths (orthogonal only): mean + SD x draw, redrawn until positive.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from thumbopt import timing
from thumbopt.model import literature
from thumbopt.model.conditioning import jacobian_condition
from thumbopt.model.orthogonal import (
    ANATOMICAL_DOFS,
    OrthogonalThumbModel,
    bone_lengths_m,
    hood_moment_arms,
    posture_deg,
)
from thumbopt.model.thumb import (
    HOOD_ALIAS,
    POSTURES_ANATOMICAL_DEG,
    ThumbModel,
    extensor_hood,
    hood_fractions,
    wrench_matrix,
)
from thumbopt.study.spec import POSTURES, Cell, OrthogonalOptions, StudySpec

MAX_REDRAWS = 200
ANAT_INDEX = {d: i for i, d in enumerate(ANATOMICAL_DOFS)}
EXTRINSIC = ("APL", "EPB", "EPL", "FPL")
#: Lower bound of a PCSA or a bone length ("redrawn until positive").
POSITIVE_FLOOR = 1e-9
ORTHOGONAL_COORDINATES = ("cmc_flexion", "cmc_abduction", "mp_flexion", "mp_abduction", "ip_flexion")


@dataclass(frozen=True)
class TaskSamples:
    """The sampled parameters and C matrices of one (cell, posture); arrays over N samples.

    q_rad : (N, n_q) joint angles of the cell's kinematics (Holzbaur model coordinates, or the
        orthogonal model's anatomical angles).
    q_holzbaur_rad : (N, 4) Holzbaur posture behind model moment arms (None if unused).
    moment_arms_m : (N, n_q, n_m) as used in C (hood included), the kinematics' coordinates.
    max_force_N, pcsa_cm2 : (N, n_m).
    bone_lengths_m : (N, 3) (orthogonal) or None.
    C : (N, n_out, n_m); singular : (N,) bool (J_s near singular: C is NaN, not solved).
    angles_anatomical_deg : (N, n_q) the same joint angles in anatomical degrees (flexion +,
        abduction +), one column per entry of ``anatomical_dofs``.
    jacobian_condition : (N,) unit-free condition number of J_s (thumbopt.model.conditioning).
    """

    cell: Cell
    posture: str
    coordinate_names: tuple[str, ...]
    output_names: tuple[str, ...]
    muscle_names: tuple[str, ...]
    q_rad: np.ndarray
    q_holzbaur_rad: np.ndarray | None
    moment_arms_m: np.ndarray
    max_force_N: np.ndarray
    pcsa_cm2: np.ndarray
    bone_lengths_m: np.ndarray | None
    C: np.ndarray
    singular: np.ndarray
    anatomical_dofs: tuple[str, ...] = ()
    angles_anatomical_deg: np.ndarray | None = None
    notes: dict = field(default_factory=dict)
    jacobian_condition: np.ndarray | None = None


@dataclass(frozen=True)
class TaskDistributions:
    """How every sampled parameter of one (cell, posture) is distributed: ``x = mean + sd * z``.

    z is a standard variate (:attr:`distribution`: ``normal``, or ``uniform`` on [-1, 1]); a
    value outside [lo, hi] is redrawn (``truncation = "resample"``) or clipped (``"clip"``). An
    SD is 0 where its parameter group is not varied.

    angle_* : (n_q,) anatomical degrees, one per entry of :attr:`angle_dofs` (the kinematics'
        coordinates); lo/hi are the coordinate ranges (+-inf where there is none).
    holzbaur_angle_* : (4,) the Holzbaur posture behind model moment arms with orthogonal
        kinematics (None otherwise), in the Holzbaur coordinates' anatomical DOFs.
    moment_arm_mean_m, moment_arm_sd_m : (5, n_m) Smutz 1998, anatomical signs, rows
        :data:`ANATOMICAL_DOFS`; ``moment_arm_scale`` is 1 (varied) or 0.
    pcsa_mean_cm2, pcsa_sd_cm2 : (n_m,) truncated below at :data:`POSITIVE_FLOOR`.
    bone_mean_m, bone_sd_m : (3,) (orthogonal kinematics) or None.
    hood_nominal : (n_m,) the extensor-hood fractions (A4; 0 for muscles outside the hood);
        ``hood_half_width``: a varied fraction is uniform over nominal x (1 +- half width).
    orthogonal : the study's ``[orthogonal]`` options (model options and hood variant).
    """

    cell: Cell
    posture: str
    muscles: tuple[str, ...]
    distribution: str
    truncation: str
    coordinate_names: tuple[str, ...]
    angle_dofs: tuple[str, ...]
    angle_mean_deg: np.ndarray
    angle_sd_deg: np.ndarray
    angle_lo_deg: np.ndarray
    angle_hi_deg: np.ndarray
    moment_arm_scale: float
    moment_arm_mean_m: np.ndarray
    moment_arm_sd_m: np.ndarray
    pcsa_mean_cm2: np.ndarray
    pcsa_sd_cm2: np.ndarray
    bone_mean_m: np.ndarray | None
    bone_sd_m: np.ndarray | None
    holzbaur_dofs: tuple[str, ...]
    holzbaur_angle_mean_deg: np.ndarray | None = None
    holzbaur_angle_sd_deg: np.ndarray | None = None
    holzbaur_angle_lo_deg: np.ndarray | None = None
    holzbaur_angle_hi_deg: np.ndarray | None = None
    hood_nominal: np.ndarray | None = None
    hood_half_width: float = 0.0
    orthogonal: OrthogonalOptions = OrthogonalOptions()

    @property
    def moment_arm_rows(self) -> tuple[int, ...]:
        """Rows of the (5, n_m) moment-arm variates that enter C (the kinematics' DOFs)."""
        return tuple(ANAT_INDEX[d] for d in self.angle_dofs)


@dataclass(frozen=True)
class BaseVariates:
    """Standard variates of N samples (see :class:`TaskDistributions`).

    joint_angles : (N, n_q); moment_arms : (N, 5, n_m); pcsa : (N, n_m); bone_lengths : (N, 3)
    or None; extensor_hood : (N, n_m) uniform on [-1, 1], or None for the nominal fractions.
    joint_angle_redraws : how many joint-angle values were redrawn out of range.
    """

    joint_angles: np.ndarray
    moment_arms: np.ndarray
    pcsa: np.ndarray
    bone_lengths: np.ndarray | None
    extensor_hood: np.ndarray | None = None
    joint_angle_redraws: int = 0

    @property
    def N(self) -> int:
        return self.joint_angles.shape[0]

    @staticmethod
    def nominal(dists: TaskDistributions, N: int) -> BaseVariates:
        """Every variate 0 (every parameter at its mean), hood fractions nominal."""
        nm = len(dists.muscles)
        return BaseVariates(
            np.zeros((N, len(dists.angle_dofs))),
            np.zeros((N, 5, nm)),
            np.zeros((N, nm)),
            None if dists.bone_mean_m is None else np.zeros((N, 3)),
            None if dists.hood_nominal is None else np.zeros((N, nm)),
        )


def task_seed(spec: StudySpec, cell: Cell, posture: str) -> np.random.SeedSequence:
    return np.random.SeedSequence(spec.seed, spawn_key=(cell.simulation, POSTURES.index(posture)))


def _draw(rng: np.random.Generator, shape, distribution: str) -> np.ndarray:
    if distribution == "uniform":
        return rng.uniform(-1.0, 1.0, size=shape)
    return rng.standard_normal(size=shape)


def _truncated_variates(rng, mean, sd, lo, hi, N, distribution, truncation) -> tuple[np.ndarray, int]:
    """Standard variates z (N, k) such that mean + sd * z lies in [lo, hi] (redrawn unless
    ``truncation == "clip"``); returns z and the redraw count. A mean outside its range gives up
    after :data:`MAX_REDRAWS` rounds (the mapping then clips).

    Each round draws one value for every entry still out of range, in row-major order (the
    stream's order); only those entries are looked at again."""
    z = _draw(rng, (N, len(mean)), distribution)
    if truncation == "clip":
        return z, 0
    k = len(mean)
    mean, sd = np.broadcast_to(mean, (k,)), np.broadcast_to(sd, (k,))
    lo, hi = np.broadcast_to(lo, (k,)), np.broadcast_to(hi, (k,))
    x = mean + sd * z
    at = np.flatnonzero((x < lo) | (x > hi))
    redrawn = 0
    flat = z.reshape(-1)
    for _ in range(MAX_REDRAWS):
        if at.size == 0:
            break
        redrawn += at.size
        new = _draw(rng, at.size, distribution)
        flat[at] = new
        col = at % k
        xn = mean[col] + sd[col] * new
        at = at[(xn < lo[col]) | (xn > hi[col])]
    return z, redrawn


def _holzbaur_ranges_anatomical(model: ThumbModel) -> dict[str, tuple[float, float]]:
    out = {}
    for c in model.spec.coordinates:
        a, b = (np.degrees(c.range_rad[0]) * c.anatomical_sign, np.degrees(c.range_rad[1]) * c.anatomical_sign)
        out[c.anatomical_dof] = (min(a, b), max(a, b))
    return out


def joint_angle_sd_deg(posture: str) -> np.ndarray:
    """(5,) VC2003 joint angle SDs (deg) by anatomical DOF for ``posture``."""
    return posture_deg(posture)[1]


def smutz_table(posture: str, muscles: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """(mean, sd) (5, n_m) m, anatomical signs, rows :data:`ANATOMICAL_DOFS`."""
    table = literature.smutz_moment_arms(posture)
    mean = np.zeros((5, len(muscles)))
    sd = np.zeros_like(mean)
    for i, d in enumerate(ANATOMICAL_DOFS):
        for k, m in enumerate(muscles):
            e = table.get((d, m))
            if e is not None:
                mean[i, k], sd[i, k] = e.mean_mm * 1e-3, e.sd_mm * 1e-3
    return mean, sd


def task_distributions(
    spec: StudySpec, cell: Cell, posture: str, model: ThumbModel, *, hood_half_width: float = 0.0
) -> TaskDistributions:
    """The distributions of (cell, posture)'s parameters under ``spec`` (see the module docstring).

    ``hood_half_width`` > 0 makes the extensor-hood fractions parameters (sensitivity designs);
    only the linear hood (A4) has fractions to vary (not the orthogonal cells' ``none``/``full``).
    """
    muscles = spec.muscles
    vary = set(spec.vary)
    sd_anat = joint_angle_sd_deg(posture) * (1.0 if "joint_angles" in vary else 0.0)
    ranges_h = _holzbaur_ranges_anatomical(model)
    h_dofs = tuple(c.anatomical_dof for c in model.spec.coordinates)
    h_mean = np.array([POSTURES_ANATOMICAL_DEG[posture][d] for d in h_dofs])
    h_sd = np.array([sd_anat[ANAT_INDEX[d]] for d in h_dofs])
    h_lo = np.array([ranges_h[d][0] for d in h_dofs])
    h_hi = np.array([ranges_h[d][1] for d in h_dofs])
    lit_mean, lit_sd = smutz_table(posture, muscles)
    pcsa_mean, pcsa_sd = literature.pcsa_cm2(muscles)
    pcsa_sd = pcsa_sd * (1.0 if "max_forces" in vary else 0.0)
    common: dict[str, Any] = dict(
        cell=cell,
        posture=posture,
        muscles=muscles,
        distribution=spec.distribution,
        truncation=spec.truncation,
        moment_arm_scale=1.0 if "moment_arms" in vary else 0.0,
        moment_arm_mean_m=lit_mean,
        moment_arm_sd_m=lit_sd,
        pcsa_mean_cm2=pcsa_mean,
        pcsa_sd_cm2=pcsa_sd,
        holzbaur_dofs=h_dofs,
        hood_half_width=float(hood_half_width),
        orthogonal=spec.orthogonal,
    )
    if hood_half_width > 0 and (cell.kinematics == "experimental" or spec.orthogonal.hood == "linear"):
        fractions = hood_fractions()
        common["hood_nominal"] = np.array([fractions.get(HOOD_ALIAS.get(m, m), 0.0) for m in muscles])
    if cell.kinematics == "experimental":
        return TaskDistributions(
            coordinate_names=model.coordinate_names,
            angle_dofs=h_dofs,
            angle_mean_deg=h_mean,
            angle_sd_deg=h_sd,
            angle_lo_deg=h_lo,
            angle_hi_deg=h_hi,
            bone_mean_m=None,
            bone_sd_m=None,
            **common,
        )
    o_mean, _ = posture_deg(posture)
    bl_mean, bl_sd = bone_lengths_m()
    holzbaur: dict[str, Any] = {}
    if cell.moment_arms == "model":
        holzbaur = dict(
            holzbaur_angle_mean_deg=h_mean,
            holzbaur_angle_sd_deg=h_sd,
            holzbaur_angle_lo_deg=h_lo,
            holzbaur_angle_hi_deg=h_hi,
        )
    return TaskDistributions(
        coordinate_names=ORTHOGONAL_COORDINATES,
        angle_dofs=ANATOMICAL_DOFS,
        angle_mean_deg=o_mean,
        angle_sd_deg=sd_anat,
        angle_lo_deg=np.array([ranges_h.get(d, (-np.inf, np.inf))[0] for d in ANATOMICAL_DOFS]),
        angle_hi_deg=np.array([ranges_h.get(d, (-np.inf, np.inf))[1] for d in ANATOMICAL_DOFS]),
        bone_mean_m=bl_mean,
        bone_sd_m=bl_sd * (1.0 if "bone_lengths" in spec.vary else 0.0),
        **holzbaur,
        **common,
    )


def draw_variates(dists: TaskDistributions, rng: np.random.Generator, N: int) -> BaseVariates:
    """The standard variates of N samples from ``rng``, in the fixed order (joint angles, moment
    arms, PCSA, bone lengths); truncation by resampling draws from the same stream."""
    dist, trunc = dists.distribution, dists.truncation
    nm = len(dists.muscles)
    z_q, redrawn = _truncated_variates(
        rng, dists.angle_mean_deg, dists.angle_sd_deg, dists.angle_lo_deg, dists.angle_hi_deg, N, dist, trunc
    )
    z_r = _draw(rng, (N, 5, nm), dist)
    floor = np.full(nm, POSITIVE_FLOOR)
    z_p, _ = _truncated_variates(
        rng, dists.pcsa_mean_cm2, dists.pcsa_sd_cm2, floor, np.full(nm, np.inf), N, dist, "resample"
    )
    z_b = None
    if dists.bone_mean_m is not None:
        z_b, _ = _truncated_variates(
            rng, dists.bone_mean_m, dists.bone_sd_m, np.full(3, POSITIVE_FLOOR), np.full(3, np.inf), N, dist, "resample"
        )
    return BaseVariates(z_q, z_r, z_p, z_b, joint_angle_redraws=redrawn)


def _positive(mean, sd, z) -> np.ndarray:
    return np.clip(mean + sd * z, POSITIVE_FLOOR, np.inf)


def samples_from_variates(dists: TaskDistributions, v: BaseVariates, model: ThumbModel) -> TaskSamples:
    """Parameters and C matrices of the samples whose standard variates are ``v`` (pure)."""
    cell, posture, muscles = dists.cell, dists.posture, dists.muscles
    notes: dict = {}

    # ---------------------------------------------------------------- joint angles
    sign_h = model.anatomical_sign
    h_dofs = dists.holzbaur_dofs
    anat = np.clip(dists.angle_mean_deg + dists.angle_sd_deg * v.joint_angles, dists.angle_lo_deg, dists.angle_hi_deg)
    notes["joint_angle_mean_anatomical_deg"] = dict(
        zip(dists.angle_dofs, anat.mean(axis=0).round(3).tolist(), strict=True)
    )
    if cell.kinematics == "experimental":
        q = np.radians(anat) * sign_h
        q_h = q
    else:
        q = np.radians(anat)
        q_h = None
        if cell.moment_arms == "model":
            o_mean, sd_anat = dists.angle_mean_deg, dists.angle_sd_deg
            z = (anat - o_mean) / np.where(sd_anat > 0, sd_anat, 1.0)  # the same draws, on the Holzbaur posture
            h_anat = np.clip(
                dists.holzbaur_angle_mean_deg + dists.holzbaur_angle_sd_deg * z[:, [ANAT_INDEX[d] for d in h_dofs]],
                dists.holzbaur_angle_lo_deg,
                dists.holzbaur_angle_hi_deg,
            )
            q_h = np.radians(h_anat) * sign_h
    notes["joint_angle_redraws"] = int(v.joint_angle_redraws)
    notes["joint_angle_truncation"] = dists.truncation

    # ---------------------------------------------------------------- moment arms (anatomical, 5 DOFs)
    z_r = v.moment_arms if dists.moment_arm_scale == 1.0 else v.moment_arms * dists.moment_arm_scale
    lit_mean, lit_sd = dists.moment_arm_mean_m, dists.moment_arm_sd_m
    R5 = lit_sd[None] * z_r  # the SD x draw part; + the literature mean or the model's moment arm below
    pose = None
    if cell.moment_arms == "literature":
        R5 += lit_mean[None]
    else:
        model_h = model if model.muscle_names == muscles else ThumbModel(model.spec, muscles=muscles)
        with timing.phase("moment_arms"):
            pose = model_h.pose(q_h)
            Rh = model_h.moment_arms(q_h, posture=posture, extensor_hood=False, pose=pose)
            Rh *= sign_h[None, :, None]  # anatomical
        rows_h = {ANAT_INDEX[d]: j for j, d in enumerate(h_dofs)}
        for i in range(R5.shape[1]):  # MP abduction (absent in Holzbaur) stays literature
            R5[:, i] += Rh[:, rows_h[i]] if i in rows_h else lit_mean[None, i]
        notes["model_moment_arms_from_table"] = [m for m in muscles if m not in model_h.paths]

    # ---------------------------------------------------------------- PCSA and maximal forces
    pcsa = _positive(dists.pcsa_mean_cm2, dists.pcsa_sd_cm2, v.pcsa)
    pcsa_mean = dists.pcsa_mean_cm2
    if cell.max_forces == "cadaveric":
        F = pcsa * literature.SPECIFIC_TENSION_CADAVERIC
    else:
        F = pcsa * literature.SPECIFIC_TENSION_IMAGING
        mp = literature.muscle_parameters()
        for k, m in enumerate(muscles):
            if m in EXTRINSIC:
                F[:, k] = mp[m].imaging_max_force_N * pcsa[:, k] / pcsa_mean[k]

    # ---------------------------------------------------------------- kinematics and C
    c_start = timing.clock()
    if cell.kinematics == "experimental":
        R = R5[:, [ANAT_INDEX[d] for d in h_dofs]]
        R *= sign_h[None, :, None]
        ip_row = model.ip_index
        R = _with_hood(extensor_hood(R, muscles, ip_row, copy=False), dists, v, ip_row)
        Js = model.selected_jacobian(q, pose if cell.moment_arms == "model" and model_h is model else None)
        out_names = model.output_names
        bones = None
    else:
        bones = _positive(dists.bone_mean_m, dists.bone_sd_m, v.bone_lengths)
        R = _with_hood(hood_moment_arms(R5, muscles, ip_row=4, variant=dists.orthogonal.hood), dists, v, 4)
        orth = OrthogonalThumbModel(muscles=muscles, **dists.orthogonal.model_options())
        Js = orth.selected_jacobian(q, bones)
        out_names = orth.output_names
        notes["bone_length_mean_m"] = bones.mean(axis=0).round(5).tolist()
    C, singular = wrench_matrix(Js, R * F[:, None, :])
    notes["singular_postures"] = int(singular.sum())
    cond = jacobian_condition(Js)
    notes["jacobian_condition_median"] = float(f"{np.median(cond):.4g}")
    notes["jacobian_condition_max"] = float(f"{np.max(cond):.4g}")
    timing.add_since("c_matrix", c_start)
    return TaskSamples(
        cell,
        posture,
        tuple(dists.coordinate_names),
        tuple(out_names),
        muscles,
        q,
        q_h,
        R,
        F,
        pcsa,
        bones,
        C,
        singular,
        tuple(dists.angle_dofs),
        anat,
        notes,
        cond,
    )


def _with_hood(R: np.ndarray, dists: TaskDistributions, v: BaseVariates, ip_row: int | None) -> np.ndarray:
    """R (N, n_q, n_m) with the hood's IP moment arms added at nominal fractions, shifted by the
    varied fractions' departure ``nominal * half_width * z`` where a design varies them."""
    if v.extensor_hood is None or dists.hood_nominal is None or ip_row is None or "EPL" not in dists.muscles:
        return R
    epl = dists.muscles.index("EPL")
    R = np.array(R, copy=True)
    R[:, ip_row, :] += (dists.hood_nominal * dists.hood_half_width)[None] * v.extensor_hood * R[:, ip_row, epl, None]
    return R


def sample_task(spec: StudySpec, cell: Cell, posture: str, model: ThumbModel) -> TaskSamples:
    """Draw N samples of (cell, posture) and compute their C matrices (see the module docstring)."""
    rng = np.random.Generator(np.random.PCG64(task_seed(spec, cell, posture)))
    dists = task_distributions(spec, cell, posture, model)
    return samples_from_variates(dists, draw_variates(dists, rng, spec.samples), model)
