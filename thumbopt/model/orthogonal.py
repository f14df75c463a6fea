"""The "orthogonal and intersecting" thumb of Valero-Cuevas et al. (2003): five hinge DOFs.

Chain (trapezium fixed): CMC flexion-extension then CMC abduction-adduction (axes orthogonal and
intersecting at the CMC), the metacarpal (length ``L_mc``), MP flexion-extension then MP
abduction-adduction (orthogonal, intersecting at the MP), the proximal phalanx (``L_pp``), IP
flexion-extension, the distal phalanx (``L_dp``, joint groove to tip). In the reference posture
(all angles zero) the bones lie on one line and all flexion axes are parallel, as are all
abduction axes (VC2003 Fig. 3). The rotation order within a joint (flexion, then abduction) is
not stated by VC2003; this is the choice (docs/assumptions.md A6).

Frames: at zero posture the thumb points along -z (z proximal), flexion moves the tip toward +x
(palmar) and abduction toward -y (radial, away from the index finger, as in the Holzbaur
model: its cmc_abduction column of the tip Jacobian points radially at both seed postures). So
the flexion axes are -y and the abduction axes -x, and the tip frame (built as DESIGN.md says)
coincides with the distal phalanx frame.

Coordinates are anatomical (flexion +, abduction +). The selected Jacobian keeps the three
force rows and the tip torques about y and z; the torque about x is assumed zero:
``output_names`` = force_x, force_y, force_z, torque_y, torque_z. Why these two (VC2003 says
only "two thumb-tip torques"): without abduction the three flexion joints move the tip only in
(v_x, v_z, w_y), so w_y must be kept for J_s to be invertible (with w_x and w_z instead, J_s is
singular at the key posture); of the other two, the axial torque w_z is kept as in the seed's
4-DOF model (docs/model.md "Orthogonal model").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.errors import InputError
from thumbopt.model import literature
from thumbopt.model.spatial import axis_angle
from thumbopt.model.spec import THUMB_MUSCLES

COORDINATES = ("cmc_flexion", "cmc_abduction", "mp_flexion", "mp_abduction", "ip_flexion")
ANATOMICAL_DOFS = ("CMC_flexion", "CMC_abduction", "MP_flexion", "MP_abduction", "IP_flexion")
FLEXION_AXIS = np.array([0.0, -1.0, 0.0])
ABDUCTION_AXIS = np.array([-1.0, 0.0, 0.0])
DISTAL = np.array([0.0, 0.0, -1.0])
#: Posture names of VC2003 (key = lateral pinch).
POSTURE_NAMES = {"lateral": "key", "key": "key", "opposition": "opposition"}


def bone_lengths_m() -> tuple[np.ndarray, np.ndarray]:
    """(mean, sd) of (metacarpal, proximal phalanx, distal phalanx) lengths in m (VC2003 Table 1)."""
    names = ("metacarpal", "proximal_phalanx", "distal_phalanx")
    vals = [literature.kinematic_parameter("bone_length", n) for n in names]
    return np.array([v[0] for v in vals]) * 0.01, np.array([v[1] for v in vals]) * 0.01


def posture_deg(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(mean, sd) joint angles in degrees of a VC2003 posture, in :data:`COORDINATES` order."""
    try:
        lit = POSTURE_NAMES[name]
    except KeyError:
        raise InputError(f"unknown posture {name!r}", key="posture", accepted=sorted(POSTURE_NAMES)) from None
    vals = [literature.kinematic_parameter("joint_angle", d, lit) for d in ANATOMICAL_DOFS]
    return np.array([v[0] for v in vals]), np.array([v[1] for v in vals])


@dataclass(frozen=True)
class OrthogonalThumbModel:
    """Five-DOF orthogonal and intersecting thumb; all arrays batched over a leading N axis.

    Parameters
    ----------
    bone_lengths : (3,) m, default the VC2003 means (metacarpal, proximal, distal phalanx).
    muscles : column order of moment arms and C (default the nine thumb muscles).
    """

    bone_lengths: tuple[float, float, float] | None = None
    muscles: tuple[str, ...] = THUMB_MUSCLES
    singular_condition: float = 1e8

    name = "orthogonal and intersecting (Valero-Cuevas et al. 2003)"
    coordinate_names = COORDINATES
    anatomical_dofs = ANATOMICAL_DOFS
    torque_components = ("y", "z")
    n_q = 5

    @property
    def muscle_names(self) -> tuple[str, ...]:
        return self.muscles

    @property
    def output_names(self) -> tuple[str, ...]:
        return ("force_x", "force_y", "force_z", "torque_y", "torque_z")

    @property
    def anatomical_sign(self) -> np.ndarray:
        return np.ones(5)

    def posture(self, name: str) -> np.ndarray:
        """(5,) rad: the VC2003 mean posture (``lateral``/``key`` or ``opposition``)."""
        return np.radians(posture_deg(name)[0])

    def _lengths(self, bone_lengths: np.ndarray | None, N: int) -> np.ndarray:
        if bone_lengths is None:
            bl = np.asarray(self.bone_lengths if self.bone_lengths is not None else bone_lengths_m()[0], dtype=float)
        else:
            bl = np.asarray(bone_lengths, dtype=float)
        return np.broadcast_to(bl, (N, 3))

    def frames(self, q: np.ndarray, bone_lengths: np.ndarray | None = None):
        """Joint axes (N, 5, 3), joint centres (N, 5, 3), tip (N, 3), tip rotation (N, 3, 3)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.shape[1] != 5:
            raise InputError(f"q must have shape (N, 5), got {q.shape}", key="q")
        N = q.shape[0]
        L = self._lengths(bone_lengths, N)
        R = np.broadcast_to(np.eye(3), (N, 3, 3))
        p = np.zeros((N, 3))
        axes = np.zeros((N, 5, 3))
        centres = np.zeros((N, 5, 3))
        plan = [(0, FLEXION_AXIS, None), (1, ABDUCTION_AXIS, 0), (2, FLEXION_AXIS, None), (3, ABDUCTION_AXIS, 1),
                (4, FLEXION_AXIS, 2)]
        for j, ax, bone_after in plan:
            axes[:, j] = R @ ax
            centres[:, j] = p
            R = R @ axis_angle(ax, q[:, j])
            if bone_after is not None:
                p = p + L[:, bone_after, None] * (R @ DISTAL)
        return axes, centres, p, R

    def tip_jacobian(self, q: np.ndarray, bone_lengths: np.ndarray | None = None) -> np.ndarray:
        """(N, 6, 5): (v; w) of the tip per unit q in the tip frame (= the distal phalanx frame)."""
        axes, centres, tip, R = self.frames(q, bone_lengths)
        Jv = np.cross(axes, tip[:, None, :] - centres)  # (N, 5, 3)
        Rt = np.swapaxes(R, -1, -2)
        return np.concatenate([Rt @ np.swapaxes(Jv, -1, -2), Rt @ np.swapaxes(axes, -1, -2)], axis=1)

    def selected_jacobian(self, q: np.ndarray, bone_lengths: np.ndarray | None = None) -> np.ndarray:
        """(N, 5, 5): rows v_x, v_y, v_z, w_y, w_z."""
        return self.tip_jacobian(q, bone_lengths)[:, [0, 1, 2, 4, 5], :]

    def literature_moment_arms(self, posture: str) -> tuple[np.ndarray, np.ndarray]:
        """(mean, sd) (5, n_muscles) in m from Smutz 1998 (anatomical signs)."""
        table = literature.smutz_moment_arms(posture)
        mean = np.zeros((5, len(self.muscles)))
        sd = np.zeros_like(mean)
        for i, d in enumerate(ANATOMICAL_DOFS):
            for k, m in enumerate(self.muscles):
                e = table.get((d, m))
                if e is not None:
                    mean[i, k], sd[i, k] = e.mean_mm * 1e-3, e.sd_mm * 1e-3
        return mean, sd

    def c_matrix(self, q: np.ndarray, *, moment_arms: np.ndarray, max_force_N: np.ndarray,
                 bone_lengths: np.ndarray | None = None) -> np.ndarray:
        """(N, 5, n_muscles) = (J_s^T)^-1 R diag(F_max); NaN where J_s is near singular.

        ``moment_arms`` (N, 5, n_muscles) m, anatomical signs; ``max_force_N`` (n_muscles,) or
        (N, n_muscles). There is no path geometry here: moment arms are always given.
        """
        from thumbopt.model.thumb import ThumbModel

        q = np.atleast_2d(np.asarray(q, dtype=float))
        N = q.shape[0]
        R = np.broadcast_to(np.asarray(moment_arms, dtype=float), (N, 5, len(self.muscles)))
        F = np.broadcast_to(np.asarray(max_force_N, dtype=float), (N, len(self.muscles)))
        Js = self.selected_jacobian(q, bone_lengths)
        inv, cond = ThumbModel._inverse_and_condition(np.swapaxes(Js, -1, -2))
        out = np.full((N, 5, len(self.muscles)), np.nan)
        good = cond < self.singular_condition
        out[good] = inv[good] @ (R[good] * F[good, None, :])
        return out

    def jacobian_condition(self, q: np.ndarray, bone_lengths: np.ndarray | None = None) -> np.ndarray:
        from thumbopt.model.thumb import ThumbModel

        return ThumbModel._inverse_and_condition(self.selected_jacobian(q, bone_lengths))[1]


def hood_moment_arms(R: np.ndarray, muscles: tuple[str, ...], ip_row: int) -> np.ndarray:
    """R (N, n_q, n_muscles) with the extensor hood's IP moment arms added (thumb.extensor_hood)."""
    from thumbopt.model.thumb import extensor_hood

    return extensor_hood(R, muscles, ip_row)
