"""Monte Carlo sampling of one (cell, posture): joint angles, moment arms, maximal forces, bone
lengths, and the C matrices they give. All parameters of a sample vary together.

Random numbers come from one stream per (cell, posture):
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
  comes from Smutz. The extensor hood is added after sampling.
- Maximal forces: PCSA = mean + SD x draw, redrawn until positive; cadaveric F = PCSA x 35.4;
  imaging: intrinsic PCSA x 50.8, extrinsic the MoBL value times PCSA/mean PCSA.
- Bone lengths (orthogonal only): mean + SD x draw, redrawn until positive.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from thumbopt.model import literature
from thumbopt.model.conditioning import jacobian_condition
from thumbopt.model.orthogonal import ANATOMICAL_DOFS, OrthogonalThumbModel, bone_lengths_m, hood_moment_arms, posture_deg
from thumbopt.model.thumb import POSTURES_ANATOMICAL_DEG, ThumbModel, extensor_hood, wrench_matrix
from thumbopt.study.spec import POSTURES, Cell, StudySpec

MAX_REDRAWS = 200
ANAT_INDEX = {d: i for i, d in enumerate(ANATOMICAL_DOFS)}
EXTRINSIC = ("APL", "EPB", "EPL", "FPL")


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


def task_seed(spec: StudySpec, cell: Cell, posture: str) -> np.random.SeedSequence:
    return np.random.SeedSequence(spec.seed, spawn_key=(cell.simulation, POSTURES.index(posture)))


def _draw(rng: np.random.Generator, shape, distribution: str) -> np.ndarray:
    if distribution == "uniform":
        return rng.uniform(-1.0, 1.0, size=shape)
    return rng.standard_normal(size=shape)


def _truncated(rng, mean, sd, lo, hi, N, distribution, truncation) -> tuple[np.ndarray, int]:
    """mean + sd * draw (N, k) kept in [lo, hi]; returns the values and the redraw count."""
    z = _draw(rng, (N, len(mean)), distribution)
    x = mean + sd * z
    redrawn = 0
    if truncation == "clip":
        return np.clip(x, lo, hi), 0
    for _ in range(MAX_REDRAWS):
        bad = (x < lo) | (x > hi)
        if not bad.any():
            break
        n = int(bad.sum())
        redrawn += n
        x[bad] = (np.broadcast_to(mean, x.shape)[bad] + np.broadcast_to(sd, x.shape)[bad] * _draw(rng, n, distribution))
    else:  # a mean outside its range: give up and clip (reported)
        x = np.clip(x, lo, hi)
    return x, redrawn


def _positive(rng, mean, sd, N, distribution) -> np.ndarray:
    x, _ = _truncated(rng, mean, sd, np.full(len(mean), 1e-9), np.full(len(mean), np.inf), N, distribution, "resample")
    return x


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


def sample_task(spec: StudySpec, cell: Cell, posture: str, model: ThumbModel) -> TaskSamples:
    """Draw N samples of (cell, posture) and compute their C matrices (see the module docstring)."""
    rng = np.random.Generator(np.random.PCG64(task_seed(spec, cell, posture)))
    N = spec.samples
    dist, trunc = spec.distribution, spec.truncation
    muscles = spec.muscles
    nm = len(muscles)
    vary = set(spec.vary)
    notes: dict = {}

    # ---------------------------------------------------------------- joint angles
    sd_anat = joint_angle_sd_deg(posture) * (1.0 if "joint_angles" in vary else 0.0)
    ranges_h = _holzbaur_ranges_anatomical(model)
    h_dofs = [c.anatomical_dof for c in model.spec.coordinates]
    sign_h = model.anatomical_sign
    h_mean = np.array([POSTURES_ANATOMICAL_DEG[posture][d] for d in h_dofs])
    h_sd = np.array([sd_anat[ANAT_INDEX[d]] for d in h_dofs])
    if cell.kinematics == "experimental":
        lo = np.array([ranges_h[d][0] for d in h_dofs])
        hi = np.array([ranges_h[d][1] for d in h_dofs])
        anat, redrawn = _truncated(rng, h_mean, h_sd, lo, hi, N, dist, trunc)
        q = np.radians(anat) * sign_h
        q_h = q
        coords = model.coordinate_names
        dofs = tuple(h_dofs)
        notes["joint_angle_mean_anatomical_deg"] = dict(zip(h_dofs, anat.mean(axis=0).round(3).tolist()))
    else:
        o_mean, _ = posture_deg(posture)
        lo = np.array([ranges_h.get(d, (-np.inf, np.inf))[0] for d in ANATOMICAL_DOFS])
        hi = np.array([ranges_h.get(d, (-np.inf, np.inf))[1] for d in ANATOMICAL_DOFS])
        anat, redrawn = _truncated(rng, o_mean, sd_anat, lo, hi, N, dist, trunc)
        q = np.radians(anat)
        coords = ("cmc_flexion", "cmc_abduction", "mp_flexion", "mp_abduction", "ip_flexion")
        dofs = ANATOMICAL_DOFS
        notes["joint_angle_mean_anatomical_deg"] = dict(zip(ANATOMICAL_DOFS, anat.mean(axis=0).round(3).tolist()))
        q_h = None
        if cell.moment_arms == "model":
            z = (anat - o_mean) / np.where(sd_anat > 0, sd_anat, 1.0)  # the same draws, on the Holzbaur posture
            h_anat = np.clip(h_mean + h_sd * z[:, [ANAT_INDEX[d] for d in h_dofs]],
                             [ranges_h[d][0] for d in h_dofs], [ranges_h[d][1] for d in h_dofs])
            q_h = np.radians(h_anat) * sign_h
    notes["joint_angle_redraws"] = int(redrawn)
    notes["joint_angle_truncation"] = trunc

    # ---------------------------------------------------------------- moment arms (anatomical, 5 DOFs)
    z_r = _draw(rng, (N, 5, nm), dist) * (1.0 if "moment_arms" in vary else 0.0)
    lit_mean, lit_sd = smutz_table(posture, muscles)
    if cell.moment_arms == "literature":
        R5 = lit_mean[None] + lit_sd[None] * z_r
    else:
        model_h = model if model.muscle_names == muscles else ThumbModel(model.spec, muscles=muscles)
        Rh = model_h.moment_arms(q_h, posture=posture, extensor_hood=False) * sign_h[None, :, None]  # anatomical
        R5 = lit_mean[None] + lit_sd[None] * z_r  # MP abduction (absent in Holzbaur) stays literature
        for j, d in enumerate(h_dofs):
            R5[:, ANAT_INDEX[d]] = Rh[:, j] + lit_sd[None, ANAT_INDEX[d]] * z_r[:, ANAT_INDEX[d]]
        tabled = [m for m in muscles if m not in model_h.paths]
        notes["model_moment_arms_from_table"] = tabled

    # ---------------------------------------------------------------- PCSA and maximal forces
    pcsa_mean, pcsa_sd = literature.pcsa_cm2(muscles)
    pcsa = _positive(rng, pcsa_mean, pcsa_sd * (1.0 if "max_forces" in vary else 0.0), N, dist)
    if cell.max_forces == "cadaveric":
        F = pcsa * literature.SPECIFIC_TENSION_CADAVERIC
    else:
        F = pcsa * literature.SPECIFIC_TENSION_IMAGING
        mp = literature.muscle_parameters()
        for k, m in enumerate(muscles):
            if m in EXTRINSIC:
                F[:, k] = mp[m].imaging_max_force_N * pcsa[:, k] / pcsa_mean[k]

    # ---------------------------------------------------------------- kinematics and C
    if cell.kinematics == "experimental":
        R = np.stack([R5[:, ANAT_INDEX[d]] for d in h_dofs], axis=1) * sign_h[None, :, None]
        R = extensor_hood(R, muscles, model.ip_index)
        Js = model.selected_jacobian(q)
        out_names = model.output_names
        bones = None
    else:
        bl_mean, bl_sd = bone_lengths_m()
        bones = _positive(rng, bl_mean, bl_sd * (1.0 if "bone_lengths" in vary else 0.0), N, dist)
        R = hood_moment_arms(R5, muscles, ip_row=4, variant=spec.orthogonal.hood)
        orth = OrthogonalThumbModel(muscles=muscles, **spec.orthogonal.model_options())
        Js = orth.selected_jacobian(q, bones)
        out_names = orth.output_names
        notes["bone_length_mean_m"] = bones.mean(axis=0).round(5).tolist()
    C, singular = wrench_matrix(Js, R * F[:, None, :])
    notes["singular_postures"] = int(singular.sum())
    cond = jacobian_condition(Js)
    notes["jacobian_condition_median"] = float(f"{np.median(cond):.4g}")
    notes["jacobian_condition_max"] = float(f"{np.max(cond):.4g}")
    return TaskSamples(cell, posture, tuple(coords), tuple(out_names), muscles, q, q_h, R, F, pcsa, bones, C, singular,
                       tuple(dofs), anat, notes, cond)

