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

Coordinates are anatomical (flexion +, abduction +). The selected Jacobian J_s keeps the three
force rows and two tip torques (``torque_components``, default x and y: the torques about the
distal phalanx's palmar and ulnar axes; the axial torque about z is assumed zero):
``output_names`` = force_x, force_y, force_z, torque_x, torque_y (docs/assumptions.md A6, which
says why; docs/model.md "The orthogonal model"). ``("y", "z")``, the earlier choice, is an option.

The choices VC2003 leave unstated are options of the model, so they can be compared
(``thumbopt.study.vc2003_choices``): the torque pair, the rotation order within the CMC and the
MP joint (``cmc_order``, ``mp_order``: flexion first, the default, or abduction first) and the
side to which abduction moves the tip (``abduction_moves_tip``: radial, the default, A11, or
ulnar). :func:`hood_moment_arms` has the extensor-mechanism variants.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt import _jit
from thumbopt.errors import InputError
from thumbopt.model import _sample_kernel, literature
from thumbopt.model.conditioning import jacobian_condition
from thumbopt.model.constants import (
    ABDUCTION_SIDES,
    ANATOMICAL_DOFS,
    COORDINATES,
    HOOD_VARIANTS,
    JOINT_ORDERS,
    TORQUE_PAIRS,
)
from thumbopt.model.spatial import axis_angle, cross_matrices
from thumbopt.model.spec import THUMB_MUSCLES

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
    singular_condition : 1-norm condition number of J_s^T above which a posture is near singular.
    torque_components : the two tip torques J_s keeps, one of :data:`TORQUE_PAIRS` (default
        ``("x", "y")``, A6; ``("y", "z")`` was the earlier choice).
    cmc_order, mp_order : rotation order within the joint, one of :data:`JOINT_ORDERS`.
    abduction_moves_tip : ``"radial"`` (A11) or ``"ulnar"``: the tip's motion under positive
        abduction at the zero posture.
    """

    bone_lengths: tuple[float, float, float] | None = None
    muscles: tuple[str, ...] = THUMB_MUSCLES
    singular_condition: float = 1e8
    torque_components: tuple[str, str] = ("x", "y")
    cmc_order: str = "flexion_first"
    mp_order: str = "flexion_first"
    abduction_moves_tip: str = "radial"

    name = "orthogonal and intersecting (Valero-Cuevas et al. 2003)"
    coordinate_names = COORDINATES
    anatomical_dofs = ANATOMICAL_DOFS
    n_q = 5

    def __post_init__(self) -> None:
        pair = tuple(self.torque_components)
        if pair not in TORQUE_PAIRS:
            raise InputError(
                f"unknown tip torque pair {self.torque_components!r}",
                key="torque_components",
                accepted=["".join(t) for t in TORQUE_PAIRS],
            )
        object.__setattr__(self, "torque_components", pair)
        for key, value, accepted in (
            ("cmc_order", self.cmc_order, JOINT_ORDERS),
            ("mp_order", self.mp_order, JOINT_ORDERS),
            ("abduction_moves_tip", self.abduction_moves_tip, ABDUCTION_SIDES),
        ):
            if value not in accepted:
                raise InputError(f"unknown {key} {value!r}", key=key, accepted=accepted)

    @property
    def muscle_names(self) -> tuple[str, ...]:
        return self.muscles

    @property
    def output_names(self) -> tuple[str, ...]:
        return ("force_x", "force_y", "force_z") + tuple(f"torque_{c}" for c in self.torque_components)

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

    def _plan(self) -> list[tuple[int, np.ndarray, int | None]]:
        """(coordinate index, axis in the proximal body's frame, bone that follows or None), proximal first."""
        abd = ABDUCTION_AXIS if self.abduction_moves_tip == "radial" else -ABDUCTION_AXIS
        plan: list[tuple[int, np.ndarray, int | None]] = []
        for (flex, ab), order, bone in (((0, 1), self.cmc_order, 0), ((2, 3), self.mp_order, 1)):
            first, second = (
                ((flex, FLEXION_AXIS), (ab, abd)) if order == "flexion_first" else ((ab, abd), (flex, FLEXION_AXIS))
            )
            plan += [(first[0], first[1], None), (second[0], second[1], bone)]
        return plan + [(4, FLEXION_AXIS, 2)]

    def frames(self, q: np.ndarray, bone_lengths: np.ndarray | None = None):
        """Joint axes (N, 5, 3), joint centres (N, 5, 3), tip (N, 3), tip rotation (N, 3, 3).

        Axes and centres are indexed by coordinate (:data:`COORDINATES`), whatever the rotation order.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.shape[1] != 5:
            raise InputError(f"q must have shape (N, 5), got {q.shape}", key="q")
        N = q.shape[0]
        L = self._lengths(bone_lengths, N)
        R = np.broadcast_to(np.eye(3), (N, 3, 3))
        p = np.zeros((N, 3))
        axes = np.zeros((N, 5, 3))
        centres = np.zeros((N, 5, 3))
        for j, ax, bone_after in self._plan():
            axes[:, j] = R @ ax
            centres[:, j] = p
            R = R @ axis_angle(ax, q[:, j])
            if bone_after is not None:
                p = p + L[:, bone_after, None] * (R @ DISTAL)
        return axes, centres, p, R

    def tip_jacobian(self, q: np.ndarray, bone_lengths: np.ndarray | None = None) -> np.ndarray:
        """(N, 6, 5): (v; w) of the tip per unit q in the tip frame (= the distal phalanx frame).

        Column j is (axis_j x (tip - centre_j); axis_j) of :meth:`frames`, rotated into the tip
        frame; computed in one compiled loop over the samples
        (:func:`thumbopt.model._sample_kernel.orthogonal_jacobian`)."""
        q = np.ascontiguousarray(np.atleast_2d(np.asarray(q, dtype=float)))
        if q.shape[1] != 5:
            raise InputError(f"q must have shape (N, 5), got {q.shape}", key="q")
        N = q.shape[0]
        L = np.ascontiguousarray(self._lengths(bone_lengths, N))
        plan = self._plan()
        K, KK = zip(*(cross_matrices(ax) for _, ax, _ in plan), strict=True)
        J = np.empty((N, 6, 5))
        _jit.first_call(
            "the model's kinematics",
            _sample_kernel.orthogonal_jacobian,
            q,
            L,
            np.array([j for j, _, _ in plan], dtype=np.int64),
            np.array([ax / np.linalg.norm(ax) for _, ax, _ in plan], dtype=float),
            np.array([-1 if b is None else b for _, _, b in plan], dtype=np.int64),
            np.array(K),
            np.array(KK),
            DISTAL,
            J,
        )
        return J

    @property
    def selected_rows(self) -> list[int]:
        """Rows of :meth:`tip_jacobian` kept in J_s: v_x, v_y, v_z and the two torques' w rows."""
        return [0, 1, 2] + [3 + "xyz".index(c) for c in self.torque_components]

    def selected_jacobian(self, q: np.ndarray, bone_lengths: np.ndarray | None = None) -> np.ndarray:
        """(N, 5, 5): rows v_x, v_y, v_z and w of the two kept torques (default w_x, w_y)."""
        return self.tip_jacobian(q, bone_lengths)[:, self.selected_rows, :]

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

    def c_matrix(
        self, q: np.ndarray, *, moment_arms: np.ndarray, max_force_N: np.ndarray, bone_lengths: np.ndarray | None = None
    ) -> np.ndarray:
        """(N, 5, n_muscles) = (J_s^T)^-1 R diag(F_max); NaN where J_s is near singular.

        ``moment_arms`` (N, 5, n_muscles) m, anatomical signs; ``max_force_N`` (n_muscles,) or
        (N, n_muscles). There is no path geometry here: moment arms are always given.
        """
        from thumbopt.model.thumb import wrench_matrix

        q = np.atleast_2d(np.asarray(q, dtype=float))
        N = q.shape[0]
        R = np.broadcast_to(np.asarray(moment_arms, dtype=float), (N, 5, len(self.muscles)))
        F = np.broadcast_to(np.asarray(max_force_N, dtype=float), (N, len(self.muscles)))
        Js = self.selected_jacobian(q, bone_lengths)
        return wrench_matrix(Js, R * F[:, None, :], self.singular_condition)[0]

    def jacobian_condition(self, q: np.ndarray, bone_lengths: np.ndarray | None = None) -> np.ndarray:
        """(N,) unit-free condition number of J_s (:func:`thumbopt.model.conditioning.jacobian_condition`);
        the near-singular test of :meth:`c_matrix` is the 1-norm one against ``singular_condition``."""
        return jacobian_condition(self.selected_jacobian(q, bone_lengths))


def hood_moment_arms(R: np.ndarray, muscles: tuple[str, ...], ip_row: int, variant: str = "linear") -> np.ndarray:
    """R (N, n_q, n_muscles) with the extensor mechanism's IP moment arms of APB and ADPo (ADD) added.

    ``variant``: ``"linear"``, the default (A4, ``thumb.extensor_hood``: fractions 0.569 and
    0.819 of the EPL's IP moment arm); ``"none"``: APB and the adductor do not act at the IP
    joint; ``"full"``: all of their tension reaches the EPL (fraction 1, an upper bound).
    """
    from thumbopt.model.thumb import HOOD_ALIAS, extensor_hood, hood_fractions

    if variant not in HOOD_VARIANTS:
        raise InputError(f"unknown extensor hood variant {variant!r}", key="hood", accepted=HOOD_VARIANTS)
    if variant == "linear":
        return extensor_hood(R, muscles, ip_row)
    R = np.array(R, copy=True)
    if variant == "none" or "EPL" not in muscles:
        return R
    epl = muscles.index("EPL")
    hooded = set(hood_fractions())
    for k, m in enumerate(muscles):
        if HOOD_ALIAS.get(m, m) in hooded:
            R[:, ip_row, k] += R[:, ip_row, epl]
    return R
