"""The thumb model: moment arms, tip frame, Jacobians, endpoint forces and the C matrix.

:class:`ThumbModel` wraps a :class:`~thumbopt.model.spec.ModelSpec` (an imported ``.osim`` or a
thumbopt TOML model) and computes, batched over N postures ``q`` of shape (N, n_q) in radians
and model coordinates:

- ``moment_arms(q)``: (N, n_q, n_muscles) in m, ``r = -dL/dq`` (a positive moment arm means
  tension drives q positive); muscles without a path use the Smutz 1998 table converted to model
  coordinates through each coordinate's anatomical sign;
- ``tip_jacobian(q)``: (N, 6, n_q), rows (v_x, v_y, v_z, w_x, w_y, w_z) of the tip point in the
  tip frame (+x palmar, +y ulnar, +z proximal);
- ``selected_jacobian(q)``: (N, n_q, n_q), the square J_s: the three force rows and, for 4 DOF,
  the axial torque row w_z;
- ``c_matrix(q)``: (N, n_out, n_muscles) = (J_s^T)^-1 R diag(F_max), the tip wrench per unit
  activation (force in N, torque in N m), the seed's eq. (4);
- ``endpoint_forces(q, map=...)``: (N, 3, n_muscles) tip force per newton of tension, the
  seed's eq. (2) (3x3 map with the IP joint rigid for muscles that do not cross it).
"""

from __future__ import annotations

import math
import os
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from thumbopt import _jit
from thumbopt.errors import InputError, ModelFormatError, NearSingularWarning
from thumbopt.model import _sample_kernel, literature, spatial
from thumbopt.model.constants import (  # noqa: F401  (kernel-free names, offered here as before)
    DIRECTION_ALIASES,
    DIRECTION_NAMES,
    DIRECTIONS,
    POSTURE_SOURCE,
    POSTURES_ANATOMICAL_DEG,
    resolve_direction,
)
from thumbopt.model.kinematics import Chain, Pose
from thumbopt.model.paths import MusclePath, PathSet
from thumbopt.model.spec import THUMB_MUSCLES, ModelSpec

#: Batches at least this large evaluate muscle paths in threads (THUMBOPT_THREADS, default: cores).
PARALLEL_MIN_SAMPLES = 512


def _threads() -> int:
    try:
        return max(1, int(os.environ.get("THUMBOPT_THREADS", "0")) or (os.cpu_count() or 1))
    except ValueError:
        return os.cpu_count() or 1


#: Extensor hood (Valero-Cuevas et al. 2003 section 1d angles): fraction of APB and ADPo tension
#: that reaches the IP joint as EPL (extensor) tension. APB bifurcates at theta (medial) and
#: beta (lateral); force balance gives the medial slip T sin(beta)/sin(theta+beta), projected on
#: the EPL at gamma. ADPo projects on the EPL at alpha. docs/model.md "Extensor hood".
HOOD_ANGLES_DEG = {"alpha": 35.0, "gamma": 30.0, "theta": 15.0, "beta": 25.0}


#: A muscle that takes another's hood share: ADD, the whole adductor, joins the hood by its oblique head.
HOOD_ALIAS = {"ADD": "ADPo"}


def _pose_rows(pose: Pose, a: int, b: int) -> tuple[Pose, int, int]:
    """(the pose of samples a:b, a, b): views of its stacked arrays."""
    assert pose.R_all is not None and pose.p_all is not None
    sub = Pose(
        {k: v[a:b] for k, v in pose.R.items()},
        {k: v[a:b] for k, v in pose.p.items()},
        pose.axis[a:b],
        pose.centre[a:b],
        pose.R_all[a:b],
        pose.p_all[a:b],
    )
    return sub, a, b


def hood_fractions(angles_deg: dict[str, float] = HOOD_ANGLES_DEG) -> dict[str, float]:
    a, g, t, b = (math.radians(angles_deg[k]) for k in ("alpha", "gamma", "theta", "beta"))
    return {"APB": math.sin(b) * math.cos(g) / math.sin(t + b), "ADPo": math.cos(a)}


def extensor_hood(R: np.ndarray, muscles: tuple[str, ...], ip_row: int | None, *, copy: bool = True) -> np.ndarray:
    """Copy of moment arms R (N, n_q, n_muscles) with the hood's IP moment arms added (R itself,
    changed in place, with ``copy=False``).

    The hood transmits a fixed fraction of APB and ADPo (and ADD, as its oblique head) tension
    to the EPL at the IP joint, so each gets ``fraction * r_IP(EPL)`` (EPL's IP moment arm, an
    extension moment arm) on row ``ip_row``. Unchanged without an IP row or an EPL.
    """
    if ip_row is None or "EPL" not in muscles:
        return R
    if copy:
        R = np.array(R, copy=True)
    epl = muscles.index("EPL")
    fractions = hood_fractions()
    for k, m in enumerate(muscles):
        frac = fractions.get(HOOD_ALIAS.get(m, m))
        if frac is not None:
            R[:, ip_row, k] += frac * R[:, ip_row, epl]
    return R


@dataclass(frozen=True)
class ThumbModel:
    """A thumb model ready to compute. Construct with :func:`thumbopt.model.load_model`.

    Parameters
    ----------
    spec : the model data.
    muscles : muscle names and order of the columns of moment arms and C (default: the nine
        thumb muscles present in the spec, in the order of :data:`THUMB_MUSCLES`).
    extensor_hood : add the extensor-hood IP moment arms of APB and ADPo (default True).
    singular_condition : J_s condition number above which a posture is flagged near singular.
    """

    spec: ModelSpec
    muscles: tuple[str, ...] | None = None
    extensor_hood: bool = True
    singular_condition: float = 1e8
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [m.name for m in self.spec.muscles]
        if self.muscles is None:
            chosen = tuple(m for m in THUMB_MUSCLES if m in names)
        else:
            chosen = tuple(self.muscles)
            missing = [m for m in chosen if m not in names]
            if missing:
                raise InputError(f"model has no muscles {missing}", key="muscles", accepted=names)
        object.__setattr__(self, "muscles", chosen)

    # ------------------------------------------------------------------ names
    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def muscle_names(self) -> tuple[str, ...]:
        """The muscles of the columns (the ``muscles`` field, always chosen by ``__post_init__``)."""
        assert self.muscles is not None
        return self.muscles

    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return self.spec.coordinate_names

    @property
    def n_q(self) -> int:
        return len(self.spec.coordinates)

    @property
    def output_names(self) -> tuple[str, ...]:
        return ("force_x", "force_y", "force_z") + tuple(f"torque_{c}" for c in self.torque_components)

    @property
    def torque_components(self) -> tuple[str, ...]:
        """Tip torque components kept in J_s: the axial torque z for 4 DOF."""
        if self.n_q == 3:
            return ()
        if self.n_q == 4:
            return ("z",)
        if self.n_q == 5:
            return ("y", "z")  # as the orthogonal model (thumbopt.model.orthogonal)
        raise ModelFormatError(f"a thumb model needs 3 to 5 coordinates, this one has {self.n_q}", key="coordinate")

    @property
    def max_force_N(self) -> np.ndarray:
        """(n_muscles,) maximal isometric forces stored in the model."""
        by = {m.name: m for m in self.spec.muscles}
        return np.array([by[m].max_isometric_force_N for m in self.muscle_names])

    @property
    def pcsa_cm2(self) -> np.ndarray:
        """(n_muscles,) literature PCSA (cm^2), for muscle stress."""
        return literature.pcsa_cm2(self.muscle_names)[0]

    # ------------------------------------------------------------------ compiled parts
    @cached_property
    def chain(self) -> Chain:
        return Chain(self.spec)

    @cached_property
    def paths(self) -> dict[str, MusclePath]:
        by = {m.name: m for m in self.spec.muscles}
        return {m: MusclePath(by[m], self.chain, self.spec) for m in self.muscle_names if by[m].has_path}

    @cached_property
    def anatomical_sign(self) -> np.ndarray:
        return np.array([c.anatomical_sign for c in self.spec.coordinates], dtype=float)

    @cached_property
    def _dof_index(self) -> dict[str, int]:
        return {c.anatomical_dof: i for i, c in enumerate(self.spec.coordinates)}

    @cached_property
    def ip_index(self) -> int | None:
        return self._dof_index.get("IP_flexion")

    @cached_property
    def tip_frame(self) -> np.ndarray:
        """(3, 3) columns x, y, z of the tip frame expressed in the tip body's frame.

        z = unit(IP joint centre - tip point); x = the tip's velocity under anatomical IP
        flexion, made perpendicular to z; y = z x x (points ulnar, toward the index finger).
        """
        spec = self.spec
        tip_body = spec.body(spec.tip_body)
        if tip_body.joint is None or self.ip_index is None:
            raise ModelFormatError("the tip body must be moved by the IP flexion joint", key="model.tip_body")
        Rbm = np.array(tip_body.child_offset_rotation)
        centre = np.array(tip_body.child_offset_m)  # joint centre in the tip body frame
        axis_b = Rbm @ np.asarray(tip_body.joint.axis, dtype=float)  # IP axis in the tip body frame
        axis_b = axis_b / np.linalg.norm(axis_b) * np.sign(tip_body.joint.slope)
        tip = np.asarray(spec.tip_location_m, dtype=float)
        z = spatial.unit(centre - tip)
        v = np.cross(self.anatomical_sign[self.ip_index] * axis_b, tip - centre)
        x = spatial.unit(v - np.dot(v, z) * z)
        y = np.cross(z, x)
        return np.stack([x, y, z], axis=1)

    # ------------------------------------------------------------------ postures
    def posture(self, name: str) -> np.ndarray:
        """(n_q,) radians: a seed Table 1 posture (``lateral`` or ``opposition``) in model coordinates."""
        if name not in POSTURES_ANATOMICAL_DEG:
            raise InputError(f"unknown posture {name!r}", key="posture", accepted=list(POSTURES_ANATOMICAL_DEG))
        anat = POSTURES_ANATOMICAL_DEG[name]
        q = np.zeros(self.n_q)
        for i, c in enumerate(self.spec.coordinates):
            q[i] = math.radians(anat.get(c.anatomical_dof, 0.0)) * c.anatomical_sign
        return q

    def nearest_posture(self, q: np.ndarray) -> np.ndarray:
        """(N,) names of the Table 1 posture nearest to each row of q (anatomical angle distance)."""
        q = np.atleast_2d(q)
        names = list(POSTURES_ANATOMICAL_DEG)
        d = np.stack([np.linalg.norm(q - self.posture(n), axis=1) for n in names], axis=1)
        return np.array(names)[np.argmin(d, axis=1)]

    def coords_from_degrees(self, values_deg: dict[str, float]) -> np.ndarray:
        """(n_q,) radians from ``{coordinate: degrees}``; unknown names are an InputError."""
        unknown = [k for k in values_deg if k not in self.coordinate_names]
        if unknown:
            raise InputError(f"unknown coordinates {unknown}", key="--coords", accepted=self.coordinate_names)
        missing = [c for c in self.coordinate_names if c not in values_deg]
        if missing:
            raise InputError(f"missing coordinates {missing}", key="--coords", accepted=self.coordinate_names)
        return np.array([math.radians(values_deg[c]) for c in self.coordinate_names])

    # ------------------------------------------------------------------ kinematics
    def _q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != self.n_q:
            raise InputError(f"q must have shape (N, {self.n_q}), got {q.shape}", key="q")
        return q

    def pose(self, q: np.ndarray) -> Pose:
        return self.chain.pose(self._q(q))

    def tip_position(self, q: np.ndarray, pose: Pose | None = None) -> np.ndarray:
        """(N, 3) tip point in the base frame (m)."""
        pose = pose or self.pose(q)
        b = self.spec.tip_body
        return np.einsum("nij,j->ni", pose.R[b], np.asarray(self.spec.tip_location_m)) + pose.p[b]

    def tip_rotation(self, pose: Pose) -> np.ndarray:
        """(N, 3, 3) tip frame in the base frame."""
        return pose.R[self.spec.tip_body] @ self.tip_frame

    def tip_jacobian(self, q: np.ndarray, pose: Pose | None = None) -> np.ndarray:
        """(N, 6, n_q): (v; w) of the tip per unit q, expressed in the tip frame."""
        q = self._q(q)
        pose = pose or self.chain.pose(q)
        if pose.R_all is None or pose.p_all is None:
            pose = self.chain.pose(q)
        assert pose.R_all is not None and pose.p_all is not None
        J = np.empty((q.shape[0], 6, self.n_q))
        _jit.first_call(
            "the model's kinematics",
            _sample_kernel.tip_jacobian,
            pose.R_all,
            pose.p_all,
            np.ascontiguousarray(pose.axis),
            np.ascontiguousarray(pose.centre),
            self.chain.body_index[self.spec.tip_body],
            np.asarray(self.spec.tip_location_m, dtype=float),
            np.ascontiguousarray(self.tip_frame),
            self._tip_mask,
            J,
        )
        return J

    @cached_property
    def _tip_mask(self) -> np.ndarray:
        """(n_q,) 1.0 for the joints between the base and the tip body, else 0.0."""
        mask = np.zeros(self.n_q)
        mask[list(self.chain.ancestors[self.spec.tip_body])] = 1.0
        return mask

    def _selected_rows(self) -> list[int]:
        return [0, 1, 2] + [3 + "xyz".index(c) for c in self.torque_components]

    def selected_jacobian(self, q: np.ndarray, pose: Pose | None = None) -> np.ndarray:
        """(N, n_out, n_q) square J_s: force rows, then the kept torque rows."""
        return self.tip_jacobian(q, pose)[:, self._selected_rows(), :]

    def jacobian_condition(self, q: np.ndarray) -> np.ndarray:
        """(N,) 1-norm condition number of J_s^T (inf where singular)."""
        Js = self.selected_jacobian(q)
        return _wrench(Js, np.zeros(Js.shape[:2] + (0,)), math.inf)[2]

    # ------------------------------------------------------------------ moment arms
    def path_lengths(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """{muscle: (N,) path length in m} for muscles with a path."""
        q = self._q(q)
        pose = self.chain.pose(q)
        return {m: p.evaluate(pose, q).length_m for m, p in self.paths.items()}

    @cached_property
    def _path_set(self) -> PathSet | None:
        """Every muscle path of the model, evaluated in one compiled call (None without paths)."""
        return PathSet(tuple(self.paths.values())) if self.paths else None

    def geometric_moment_arms(self, q: np.ndarray, pose: Pose | None = None) -> np.ndarray:
        """(N, n_q, n_muscles) -dL/dq of the paths (m); NaN columns for muscles without a path.

        All paths in one compiled call (:class:`thumbopt.model.paths.PathSet`); batches of at
        least :data:`PARALLEL_MIN_SAMPLES` postures are split over THUMBOPT_THREADS threads
        (default: the cores; the compiled code releases the GIL; study workers run with 1)."""
        q = self._q(q)
        pose = pose or self.chain.pose(q)
        N = q.shape[0]
        R = np.full((N, self.n_q, len(self.muscle_names)), np.nan)
        paths = self._path_set
        if paths is None:
            return R
        cols = [k for k, m in enumerate(self.muscle_names) if m in self.paths]
        threads = _threads() if N >= PARALLEL_MIN_SAMPLES else 1
        if threads > 1:
            cuts = np.linspace(0, N, threads + 1).astype(int)
            parts = [_pose_rows(pose, a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
            with ThreadPoolExecutor(max_workers=threads) as pool:
                rs = list(pool.map(lambda ab: paths.evaluate(ab[0], q[ab[1] : ab[2]])[1], parts))
            r = np.concatenate(rs, axis=0)
        else:
            r = paths.evaluate(pose, q)[1]
        R[:, :, cols] = np.swapaxes(r, 1, 2)
        return R

    def literature_moment_arms(self, posture: str) -> tuple[np.ndarray, np.ndarray]:
        """(mean, sd) of shape (n_q, n_muscles) in m, model coordinates, from Smutz 1998.

        Entries the table does not have are zero (e.g. OPP and APL do not cross the MP joint).
        """
        table = literature.smutz_moment_arms(posture)
        mean = np.zeros((self.n_q, len(self.muscle_names)))
        sd = np.zeros_like(mean)
        for i, c in enumerate(self.spec.coordinates):
            for k, m in enumerate(self.muscle_names):
                e = table.get((c.anatomical_dof, m))
                if e is not None:
                    mean[i, k] = c.anatomical_sign * e.mean_mm * 1e-3
                    sd[i, k] = e.sd_mm * 1e-3
        return mean, sd

    def moment_arms(
        self,
        q: np.ndarray,
        posture: str | np.ndarray | None = None,
        extensor_hood: bool | None = None,
        pose: Pose | None = None,
    ) -> np.ndarray:
        """(N, n_q, n_muscles) moment arms in m, model coordinates, as used in C.

        Muscles with a path: -dL/dq. Muscles without one: the Smutz 1998 table for ``posture``
        (a name, or (N,) names; default: the Table 1 posture nearest to each q). The extensor
        hood adds APB and ADPo moment arms at the IP joint (see :func:`hood_fractions`).
        """
        q = self._q(q)
        R = self.geometric_moment_arms(q, pose)
        tabled = [k for k, m in enumerate(self.muscle_names) if m not in self.paths]
        if tabled:
            names = np.broadcast_to(np.asarray(self.nearest_posture(q) if posture is None else posture), (q.shape[0],))
            for name in np.unique(names):
                mean, _ = self.literature_moment_arms(str(name))
                rows = names == name
                R[np.ix_(rows, np.arange(self.n_q), np.asarray(tabled))] = mean[:, tabled][None]
        hood = self.extensor_hood if extensor_hood is None else extensor_hood
        return self.add_extensor_hood(R) if hood else R

    def add_extensor_hood(self, R: np.ndarray) -> np.ndarray:
        """Copy of R (N, n_q, n_muscles) with the hood's IP moment arms added (:func:`extensor_hood`)."""
        return extensor_hood(R, self.muscle_names, self.ip_index)

    def crosses(self, muscle: str) -> np.ndarray:
        """(n_q,) bool: which coordinates ``muscle`` crosses (from its path bodies, or its table)."""
        by = {m.name: m for m in self.spec.muscles}
        mu = by[muscle]
        out = np.zeros(self.n_q, dtype=bool)
        if mu.has_path:
            bodies = {p.body for p in mu.points}
            anc = [set(self.chain.ancestors[b]) for b in bodies]
            for j in range(self.n_q):
                out[j] = any(j in a for a in anc) and any(j not in a for a in anc)
            return out
        table = literature.smutz_moment_arms("lateral")
        for i, c in enumerate(self.spec.coordinates):
            out[i] = (c.anatomical_dof, muscle) in table
        return out

    # ------------------------------------------------------------------ forces
    def _solve(self, Js: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(J_s^T)^-1 tau for each sample, NaN where J_s is near singular (with a warning)."""
        out, bad = wrench_matrix(Js, tau, self.singular_condition)
        if bad.any():
            warnings.warn(
                f"{int(bad.sum())} of {bad.size} postures have a near-singular tip Jacobian "
                f"(condition > {self.singular_condition:g}); their outputs are NaN",
                NearSingularWarning,
                stacklevel=3,
            )
        return out

    def c_matrix(
        self,
        q: np.ndarray,
        *,
        moment_arms: np.ndarray | None = None,
        max_force_N: np.ndarray | None = None,
        posture: str | np.ndarray | None = None,
    ) -> np.ndarray:
        """(N, n_out, n_muscles) = (J_s^T)^-1 R diag(F_max): tip wrench per unit activation.

        ``moment_arms`` (N, n_q, n_muscles) in m overrides the model's (e.g. sampled literature
        values); ``max_force_N`` (n_muscles,) or (N, n_muscles) overrides the stored forces.
        Rows follow :attr:`output_names`. Near-singular postures give NaN (and a warning).
        """
        q = self._q(q)
        N = q.shape[0]
        pose = self.chain.pose(q)
        if moment_arms is None:
            R = self.moment_arms(q, posture, pose=pose)
        else:
            R = np.broadcast_to(np.asarray(moment_arms, dtype=float), (N, self.n_q, len(self.muscle_names)))
        F = self.max_force_N if max_force_N is None else np.asarray(max_force_N, dtype=float)
        F = np.broadcast_to(F, (N, len(self.muscle_names)))
        Js = self.selected_jacobian(q, pose)
        return self._solve(Js, R * F[:, None, :])

    def endpoint_forces(
        self, q: np.ndarray, *, map: str = "auto", posture: str | np.ndarray | None = None
    ) -> np.ndarray:
        """(N, 3, n_muscles) tip force (tip frame) per newton of muscle tension, the seed's eq. (2).

        ``map``: ``4x4`` (the square J_s of the LP, for every muscle; the force part of C per
        newton); ``3x3`` (IP joint held rigid: J over the non-IP coordinates, for every muscle);
        ``auto`` (3x3 for muscles that do not cross the IP joint, as in a cadaver with the thumb
        glued to the sensor; 4x4 for those that do). No extensor hood: the cadaveric set-up loads
        one tendon at a time.
        """
        if map not in ("auto", "3x3", "4x4"):
            raise InputError(f"unknown map {map!r}", key="--map", accepted="auto, 3x3, 4x4")
        q = self._q(q)
        N = q.shape[0]
        pose = self.chain.pose(q)
        R = self.moment_arms(q, posture, extensor_hood=False, pose=pose)
        J = self.tip_jacobian(q, pose)
        out = np.full((N, 3, len(self.muscle_names)), np.nan)
        Js = J[:, self._selected_rows(), :]
        full = self._solve(Js, R)[:, :3, :]
        if map == "4x4":
            return full
        ip = self.ip_index
        keep = [j for j in range(self.n_q) if j != ip]
        J3 = J[:, :3, keep]
        rigid = self._solve(J3, R[:, keep, :])
        if map == "3x3":
            return rigid
        for k, m in enumerate(self.muscle_names):
            crosses_ip = ip is not None and bool(self.crosses(m)[ip])
            out[:, :, k] = full[:, :, k] if crosses_ip else rigid[:, :, k]
        return out


def _wrench(Js: np.ndarray, tau: np.ndarray, singular_condition: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(C, singular, condition) of :func:`thumbopt.model._sample_kernel.wrench` for Js (N, n, n)
    and tau (N, n, m) (broadcast to it)."""
    Js = np.ascontiguousarray(Js, dtype=float)
    N, n = Js.shape[0], Js.shape[1]
    tau = np.asarray(tau, dtype=float)
    tau = np.ascontiguousarray(np.broadcast_to(tau, (N, n, tau.shape[-1])))
    C = np.empty(tau.shape)
    singular = np.empty(N, dtype=np.bool_)
    condition = np.empty(N)
    _jit.first_call(
        "the wrench matrix", _sample_kernel.wrench, Js, tau, float(singular_condition), C, singular, condition
    )
    return C, singular, condition


def wrench_matrix(Js: np.ndarray, tau: np.ndarray, singular_condition: float = 1e8) -> tuple[np.ndarray, np.ndarray]:
    """``((J_s^T)^-1 tau, singular)`` batched: tau (N, n, m) joint torques per unit of each column
    (e.g. R diag(F_max)); rows of near-singular J_s (1-norm condition number of J_s^T,
    ``||J_s^T||_1 ||J_s^-T||_1``, not below the threshold, or J_s singular) are NaN and flagged
    in ``singular`` (N,). No warning: callers report the flags. Compiled, one LU with partial
    pivoting per sample (:func:`thumbopt.model._sample_kernel.wrench`)."""
    C, singular, _ = _wrench(Js, tau, singular_condition)
    return C, singular


# ====================================================================== anatomical signs
#: Muscles whose action defines the anatomical direction of each DOF (Smutz 1998 signs):
#: FPL flexes the CMC, MP and IP joints; APL abducts the CMC joint.
SIGN_REFERENCE = {
    "CMC_flexion": "FPL",
    "MP_flexion": "FPL",
    "IP_flexion": "FPL",
    "CMC_abduction": "APL",
    "MP_abduction": "APB",
}


def infer_anatomical_signs(spec: ModelSpec) -> dict[str, int]:
    """+1/-1 per coordinate: does a positive coordinate flex (abduct)? From the path geometry.

    The reference muscle of each DOF (:data:`SIGN_REFERENCE`) has a positive anatomical moment
    arm in Smutz 1998; the sign of its geometric moment arm at the neutral posture gives the
    coordinate's sign. Raises ModelFormatError when the muscle is missing or its moment arm is
    under 0.5 mm (then give ``anatomical_signs`` explicitly).
    """
    signs = {c.name: 1 for c in spec.coordinates}
    # temporary spec with +1 signs so geometric moment arms can be computed
    model = ThumbModel(spec, muscles=tuple(m.name for m in spec.muscles if m.has_path), extensor_hood=False)
    q0 = np.zeros((1, len(spec.coordinates)))
    for c in spec.coordinates:
        ref = SIGN_REFERENCE.get(c.anatomical_dof)
        if ref is None or ref not in model.paths:
            raise ModelFormatError(
                f"cannot infer the anatomical sign of {c.name!r}: reference muscle {ref!r} has no path",
                key=f"coordinate {c.name!r}",
                accepted="give anatomical_signs explicitly",
            )
        pose = model.chain.pose(q0)
        r = model.paths[ref].evaluate(pose, q0).moment_arm_m[0, model.chain.coordinate_index(c.name)]
        if abs(r) < 5e-4:
            raise ModelFormatError(
                f"cannot infer the anatomical sign of {c.name!r}: {ref} moment arm {r * 1e3:.2f} mm is too small",
                key=f"coordinate {c.name!r}",
                accepted="give anatomical_signs explicitly",
            )
        signs[c.name] = 1 if r > 0 else -1
    return signs
