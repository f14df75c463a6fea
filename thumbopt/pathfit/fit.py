"""The path fit of the seed's section 2.1: each intrinsic muscle's joint-crossing segment fitted so
the model reproduces Pearlman et al.'s (2004) cadaveric tip force in both seed postures.

For one muscle, d = (origin point, insertion point), 6 numbers: the last point on the origin
body and the first point on the insertion body, each in mm in an anatomical frame of its body
(:mod:`thumbopt.pathfit.regions`). The cost is the seed's eq. (1),

    sum over lateral, opposition of || F_pearlman - F_model(d) ||^2,

with F_model the seed's eq. (2) at Pearlman's applied load (FMAX): the tip force (tip frame) of
the muscle's moment arms through the 3x3 Jacobian over CMC flexion, CMC abduction and MCP flexion
(the IP joint rigid: no intrinsic muscle crosses it). Moment arms are the partial-velocity
``-dL/dq`` of the segment, computed with the model's own kinematic chain
(:meth:`thumbopt.model.kinematics.Chain.point_jacobian`); the test suite checks them against
:meth:`ThumbModel.endpoint_forces` of the written model.

Bones are not cut: every segment of the path (the fitted segment and the connecting segments
below) must clear every bone proxy (:mod:`thumbopt.pathfit.proxies`) in both postures. This is a
penalty residual ``k * max(0, margin - clearance)^2`` (k = 1e4 N/mm^2) per segment, proxy and
posture: exactly zero when the segment keeps ``margin`` (0.1 mm) from the proxy, and with a
continuous derivative (the solver converges along the constraint instead of zig-zagging). A
violation of 1 um costs 0.01 N, of 10 um 1 N, so the solution stays far inside the margin; it is
then verified with margin 0 (:attr:`MuscleFit.clears_bone`).

Connecting points: where the origin (insertion) body has a proxy, the path starts (ends) at the
point of that proxy's surface nearest the fitted point, on the same body; the adductor heads start
at an anchor on the capitate or third metacarpal (:data:`thumbopt.pathfit.regions.ANCHORS`: no
mesh of those bones is available). A segment within one body (or between bodies fixed to each
other) has constant length, so it does not change the moment arms (the seed: "additional points
... did not influence the moment arm calculation"; tested).

Solver: :func:`scipy.optimize.least_squares` (trust-region reflective) with the box bounds and a
forward-difference Jacobian (one batched evaluation); it stops when an iteration changes the
predicted endpoint force (and the penalty) by at most ``force_change_tol_N`` (1e-6 N, the seed's
criterion), or at its own tolerances. Several starts: the box centre and a scrambled Sobol sequence in the box (fixed seed);
the best feasible solution is kept, and the spread of the equally good solutions is reported.
"""

from __future__ import annotations

import inspect
import warnings
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import qmc

from thumbopt.errors import SpecError
from thumbopt.model import literature
from thumbopt.model.spec import INTRINSIC, Body, ModelSpec, Vec3, vec3
from thumbopt.model.thumb import ThumbModel
from thumbopt.pathfit.proxies import (
    CapsuleProxy,
    ProxySet,
    closest_point_on_capsule,
    load_proxies,
    segment_segment_distance,
)
from thumbopt.pathfit.regions import AnatomicalFrame, MuscleSetup, anatomical_frame, setup

POSTURES = ("lateral", "opposition")
#: scipy >= 1.16 lets least_squares stop from a callback (the seed's force-change criterion).
_HAS_CALLBACK = "callback" in inspect.signature(least_squares).parameters
_EPS_SQRT = float(np.sqrt(np.finfo(float).eps))


@dataclass(frozen=True)
class FitOptions:
    """Settings of the fit (defaults are the ones used for the embedded model)."""

    n_starts: int = 16
    seed: int = 0
    force_change_tol_N: float = 1e-6
    clearance_margin_m: float = 1e-4
    penalty_N_per_mm2: float = 1e4  # penalty residual = this x (mm inside the margin)^2
    max_nfev: int = 3000
    equivalent_tol_N: float = 1e-3  # starts within this of the best residual count as equally good


@dataclass(frozen=True)
class StartResult:
    """One start of one muscle's fit."""

    x0_mm: tuple[float, ...]
    x_mm: tuple[float, ...]
    residual_N: float  # sqrt of the force part of the cost
    clearance_m: float  # smallest clearance over segments, proxies and postures
    nfev: int
    stop: str


@dataclass(frozen=True)
class MuscleFit:
    """The fitted path of one muscle. Arrays are (2, 3): rows lateral, opposition; columns
    palmar, ulnar, proximal (tip frame), in N at Pearlman's applied load."""

    muscle: str
    setup: MuscleSetup
    origin_frame: AnatomicalFrame
    insertion_frame: AnatomicalFrame
    x_mm: tuple[float, ...]  # origin (palmar, radial, distal), insertion (palmar, radial, distal)
    origin_m: tuple[float, float, float]  # fitted points in their body frames
    insertion_m: tuple[float, float, float]
    origin_attachment_m: tuple[float, float, float] | None
    insertion_attachment_m: tuple[float, float, float] | None
    fmax_N: float
    fitted_force_N: np.ndarray = field(compare=False)
    target_force_N: np.ndarray = field(compare=False)
    clearance_m: np.ndarray = field(compare=False)  # (2,) smallest clearance per posture
    moment_arm_m: np.ndarray = field(compare=False)  # (2, n_q) -dL/dq, model coordinates
    starts: tuple[StartResult, ...] = ()
    spread: dict = field(default_factory=dict, compare=False)
    options: FitOptions = FitOptions()
    clearance_by_bone_m: dict = field(default_factory=dict, compare=False)  # {posture: {bone: smallest clearance}}

    @property
    def residual_N(self) -> float:
        return float(np.linalg.norm(self.fitted_force_N - self.target_force_N))

    @property
    def clears_bone(self) -> bool:
        return bool(np.all(self.clearance_m >= 0.0))

    def points(self) -> list[tuple[str, tuple[float, float, float], str]]:
        """The path as (body, location_m, name) from origin to insertion."""
        s = self.setup
        out = []
        if self.origin_attachment_m is not None:
            out.append((s.origin.body, self.origin_attachment_m, f"{self.muscle}-origin-attachment"))
        out.append((s.origin.body, self.origin_m, f"{self.muscle}-origin-fitted"))
        out.append((s.insertion.body, self.insertion_m, f"{self.muscle}-insertion-fitted"))
        if self.insertion_attachment_m is not None:
            out.append((s.insertion.body, self.insertion_attachment_m, f"{self.muscle}-insertion-attachment"))
        return out


# ============================================================================ model preparation
def with_fit_bodies(spec: ModelSpec, proxies: ProxySet | None = None) -> ModelSpec:
    """``spec`` plus the fixed bodies of the proxy file (e.g. thirdmc) that it lacks."""
    proxies = proxies or load_proxies()
    have = {b.name for b in spec.bodies} | {spec.base_body}
    added = []
    for fb in proxies.fixed_bodies:
        if fb.name in have:
            continue
        if fb.parent not in have:
            raise SpecError(
                f"fixed body {fb.name!r} needs parent body {fb.parent!r}, which the model lacks",
                file=proxies.file,
                key=f"fixed_body {fb.name!r}",
                accepted=sorted(have),
            )
        added.append(
            Body(
                name=fb.name,
                parent=fb.parent,
                parent_offset_rotation=fb.parent_offset_rotation,
                parent_offset_m=fb.parent_offset_m,
                source=fb.source,
            )
        )
        have.add(fb.name)
    return replace(spec, bodies=spec.bodies + tuple(added)) if added else spec


def targets(muscle: str) -> tuple[np.ndarray, float]:
    """Pearlman's mean tip force (2, 3) N (lateral = his key posture, opposition) and FMAX (N)."""
    refs = [literature.pearlman(muscle, p) for p in POSTURES]
    return np.stack([r["force_N"] for r in refs]), refs[0]["FMAX_N"]


# ============================================================================ the evaluator
class SegmentModel:
    """Tip force of straight segments between two bodies at the two seed postures, batched.

    Points are in their bodies' frames (m), shape (3,) or (K, 3) for K candidate segments:
    ``forces_per_N(a, b)`` -> (2, 3) or (K, 2, 3) tip force per newton (the seed's eq. 2, 3x3 map,
    rows lateral, opposition); ``moment_arms(a, b)`` -> (2, n_q) or (K, 2, n_q) -dL/dq (m);
    ``clearance(segments)`` -> (K, 2, S, P) distance to each bone proxy minus its radius (m).
    """

    def __init__(self, spec: ModelSpec, origin_body: str, insertion_body: str, proxies: ProxySet) -> None:
        model = ThumbModel(spec, muscles=(), extensor_hood=False)
        self.model = model
        self.chain = model.chain
        Q = np.stack([model.posture(p) for p in POSTURES])
        self.q = Q
        self.pose = model.chain.pose(Q)
        J = model.tip_jacobian(Q, self.pose)
        ip = model.ip_index
        self.keep = [j for j in range(model.n_q) if j != ip]
        J3 = J[:, :3, self.keep]
        self.JTinv = np.linalg.inv(np.swapaxes(J3, -1, -2))
        self.bodies = (origin_body, insertion_body)
        for b in self.bodies:
            if b != spec.base_body:
                spec.body(b)  # ModelFormatError naming the body if missing
        self.proxies = tuple(p for p in proxies.proxies if p.body in self.pose.R)
        # proxies in the base frame at each posture: (2, P, 3)
        if self.proxies:
            self.cap_a = np.stack([self.to_base(p.body, np.asarray(p.axis_start_m)) for p in self.proxies], axis=1)
            self.cap_b = np.stack([self.to_base(p.body, np.asarray(p.axis_end_m)) for p in self.proxies], axis=1)
            self.cap_r = np.array([p.radius_m for p in self.proxies])
        else:
            self.cap_a = self.cap_b = np.zeros((2, 0, 3))
            self.cap_r = np.zeros(0)

    def to_base(self, body: str, x: np.ndarray) -> np.ndarray:
        """Base-frame positions of body-fixed points: x (3,) -> (2, 3); x (K, 3) -> (K, 2, 3)."""
        x = np.asarray(x, dtype=float)
        return np.einsum("nij,...j->...ni", self.pose.R[body], x) + self.pose.p[body]

    def _moment_arms(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        ba, bb = self.bodies
        xa, xb = self.to_base(ba, a), self.to_base(bb, b)  # (K, 2, 3)
        Ja = np.swapaxes(self.chain.point_jacobian(self.pose, ba, np.swapaxes(xa, 0, 1)), 0, 1)  # (K, 2, n_q, 3)
        Jb = np.swapaxes(self.chain.point_jacobian(self.pose, bb, np.swapaxes(xb, 0, 1)), 0, 1)
        d = xb - xa
        u = d / np.linalg.norm(d, axis=-1, keepdims=True)
        return -np.einsum("kni,knji->knj", u, Jb - Ja)

    def moment_arms(self, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
        a, b = np.atleast_2d(a_m), np.atleast_2d(b_m)
        r = self._moment_arms(a, b)
        return r[0] if np.ndim(a_m) == 1 else r

    def forces_per_N(self, a_m: np.ndarray, b_m: np.ndarray) -> np.ndarray:
        a, b = np.atleast_2d(a_m), np.atleast_2d(b_m)
        r = self._moment_arms(a, b)
        F = np.einsum("nij,knj->kni", self.JTinv, r[..., self.keep])
        return F[0] if np.ndim(a_m) == 1 else F

    def clearance(self, segments: list[tuple[str, np.ndarray, str, np.ndarray, str | None]]) -> np.ndarray:
        """(K, 2, S, P) distance from each segment to each proxy minus its radius (m).

        ``segments``: (body1, x1 (K, 3), body2, x2 (K, 3), skip_bone); a segment is not checked
        against the proxy of bone ``skip_bone`` (a connecting segment against the bone it attaches
        to: it starts on that proxy's surface and runs along its outward normal, so it cannot
        enter it).
        """
        P = len(self.proxies)
        K = np.atleast_2d(segments[0][1]).shape[0]
        out = np.full((K, 2, len(segments), P), np.inf)
        for s, (b1, x1, b2, x2, skip) in enumerate(segments):
            p1 = self.to_base(b1, np.broadcast_to(x1, (K, 3)))
            p2 = self.to_base(b2, np.broadcast_to(x2, (K, 3)))
            d = segment_segment_distance(p1[:, :, None, :], p2[:, :, None, :], self.cap_a[None], self.cap_b[None])
            out[:, :, s, :] = d - self.cap_r
            for k, pr in enumerate(self.proxies):
                if pr.bone == skip:
                    out[:, :, s, k] = np.inf
        return out


# ============================================================================ one muscle
class _Problem:
    """Residuals of one muscle's fit as a function of x (6,) mm (or a batch X (K, 6))."""

    def __init__(
        self,
        spec: ModelSpec,
        muscle: str,
        msetup: MuscleSetup,
        proxies: ProxySet,
        options: FitOptions,
        target_N: np.ndarray | None = None,
        fmax_N: float | None = None,
    ) -> None:
        self.muscle = muscle
        self.setup = msetup
        self.options = options
        self.fo = anatomical_frame(spec, msetup.origin.body)
        self.fi = anatomical_frame(spec, msetup.insertion.body)
        self.seg = SegmentModel(spec, msetup.origin.body, msetup.insertion.body, proxies)
        if target_N is None or fmax_N is None:
            t, f = targets(muscle)
            target_N = t if target_N is None else target_N
            fmax_N = f if fmax_N is None else fmax_N
        self.target = np.asarray(target_N, dtype=float)
        self.fmax = float(fmax_N)
        self.lower = np.array(msetup.origin.lower_mm + msetup.insertion.lower_mm, dtype=float)
        self.upper = np.array(msetup.origin.upper_mm + msetup.insertion.upper_mm, dtype=float)
        if not np.all(self.upper > self.lower):
            raise SpecError(f"empty box for {muscle}", key=f"setup {muscle!r}", accepted="lower < upper")
        self.origin_proxy = None if msetup.origin_anchor is not None else self._proxy_on(msetup.origin.body)
        self.insertion_proxy = self._proxy_on(msetup.insertion.body)
        self.anchor = None
        if msetup.origin_anchor is not None:
            if msetup.origin_anchor.body != msetup.origin.body:
                raise SpecError(
                    f"{muscle}: the anchor must be on the origin body {msetup.origin.body!r}", key=f"setup {muscle!r}"
                )
            self.anchor = msetup.origin_anchor.location_m(proxies)

    def _proxy_on(self, body: str) -> CapsuleProxy | None:
        on = [p for p in self.seg.proxies if p.body == body]
        if len(on) > 1:
            raise SpecError(f"more than one bone proxy on body {body!r}", key=f"proxy {body!r}")
        return on[0] if on else None

    def points(self, X: np.ndarray):
        """(a, b, ca, cb) body-frame points (K, 3) (or (3,) for x (6,)); ca/cb None without a connection."""
        X = np.asarray(X, dtype=float)
        a = self.fo.to_body(X[..., :3])
        b = self.fi.to_body(X[..., 3:])
        ca = cb = None
        if self.anchor is not None:
            ca = np.broadcast_to(self.anchor, a.shape).copy()
        elif self.origin_proxy is not None:
            p = self.origin_proxy
            ca = closest_point_on_capsule(a, np.asarray(p.axis_start_m), np.asarray(p.axis_end_m), p.radius_m)
        if self.insertion_proxy is not None:
            p = self.insertion_proxy
            cb = closest_point_on_capsule(b, np.asarray(p.axis_start_m), np.asarray(p.axis_end_m), p.radius_m)
        return a, b, ca, cb

    def segments(self, a, b, ca, cb) -> list[tuple[str, np.ndarray, str, np.ndarray, str | None]]:
        bo, bi = self.setup.origin.body, self.setup.insertion.body
        segs: list[tuple[str, np.ndarray, str, np.ndarray, str | None]] = [(bo, a, bi, b, None)]
        if ca is not None:
            segs.append((bo, ca, bo, a, None if self.origin_proxy is None else self.origin_proxy.bone))
        if cb is not None:
            segs.append((bi, b, bi, cb, None if self.insertion_proxy is None else self.insertion_proxy.bone))
        return segs

    def force(self, x: np.ndarray) -> np.ndarray:
        """(2, 3) N at Pearlman's load for x (6,); (K, 2, 3) for X (K, 6)."""
        a, b, _, _ = self.points(x)
        return self.seg.forces_per_N(a, b) * self.fmax

    def clearance(self, x: np.ndarray) -> np.ndarray:
        """(2, S, P) m for x (6,)."""
        a, b, ca, cb = self.points(np.atleast_2d(x))
        return self.seg.clearance(self.segments(a, b, ca, cb))[0]

    def residuals_batch(self, X: np.ndarray) -> np.ndarray:
        """(K, 6 + 2 S P): force errors (N) then bone penalties (N)."""
        a, b, ca, cb = self.points(X)
        F = self.seg.forces_per_N(a, b) * self.fmax
        c = self.seg.clearance(self.segments(a, b, ca, cb))
        v_mm = 1e3 * np.maximum(0.0, self.options.clearance_margin_m - c)
        pen = self.options.penalty_N_per_mm2 * v_mm * v_mm
        K = X.shape[0]
        return np.concatenate([(F - self.target).reshape(K, -1), pen.reshape(K, -1)], axis=1)

    def residuals(self, x: np.ndarray) -> np.ndarray:
        return self.residuals_batch(np.asarray(x, dtype=float)[None])[0]

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        """Forward differences (as scipy's '2-point', steps kept inside the bounds), in one batch."""
        x = np.asarray(x, dtype=float)
        h = _EPS_SQRT * np.maximum(1.0, np.abs(x))
        h = np.where(x + h > self.upper, -h, h)
        X = np.vstack([x, x + np.diag(h)])
        R = self.residuals_batch(X)
        return ((R[1:] - R[0]) / h[:, None]).T

    def solve(self, x0: np.ndarray) -> tuple[np.ndarray, StartResult]:
        tol = self.options.force_change_tol_N
        last: dict = {}

        def stop_when_force_settles(intermediate_result):
            f = np.asarray(intermediate_result.fun)
            prev = last.get("f")
            last["f"] = f.copy()
            if prev is not None and float(np.max(np.abs(f - prev))) <= tol:
                raise StopIteration

        x0 = np.clip(np.asarray(x0, dtype=float), self.lower, self.upper)
        opts: dict[str, Any] = {"ftol": 1e-15, "xtol": 1e-15, "gtol": 1e-15}
        opts.update({"callback": stop_when_force_settles} if _HAS_CALLBACK else {"ftol": 1e-12, "xtol": 1e-12})
        if not _HAS_CALLBACK:
            warnings.warn(
                "scipy < 1.16: least_squares has no callback, so the fit stops at ftol/xtol 1e-12 "
                "instead of the seed's force-change criterion",
                RuntimeWarning,
                stacklevel=2,
            )
        res = least_squares(
            self.residuals,
            x0,
            bounds=(self.lower, self.upper),
            method="trf",
            jac=self.jacobian,
            **opts,
            x_scale=1.0,
            max_nfev=self.options.max_nfev,
        )
        stop = {
            -2: "force change <= tol",
            -1: "improper input",
            0: "max_nfev",
            1: "gtol",
            2: "ftol",
            3: "xtol",
            4: "ftol and xtol",
        }.get(res.status, str(res.status))
        x = res.x
        F = self.force(x)
        c = self.clearance(x)
        return x, StartResult(
            tuple(float(v) for v in x0),
            tuple(float(v) for v in x),
            float(np.linalg.norm(F - self.target)),
            float(np.min(c)),
            int(res.nfev),
            stop,
        )

    def starts(self) -> np.ndarray:
        n = max(1, self.options.n_starts)
        centre = 0.5 * (self.lower + self.upper)
        if n == 1:
            return centre[None]
        m = int(np.ceil(np.log2(n - 1))) if n > 2 else 0
        u = qmc.Sobol(d=6, scramble=True, seed=self.options.seed).random_base2(m)[: n - 1]
        return np.vstack([centre, self.lower + u * (self.upper - self.lower)])


def fit_muscle(
    spec: ModelSpec,
    muscle: str,
    *,
    proxies: ProxySet | None = None,
    options: FitOptions | None = None,
    msetup: MuscleSetup | None = None,
    starts_mm: np.ndarray | None = None,
    target_N: np.ndarray | None = None,
    fmax_N: float | None = None,
) -> MuscleFit:
    """Fit one muscle's joint-crossing segment (see the module docstring).

    ``starts_mm`` (k, 6) overrides the starts; ``target_N`` (2, 3) and ``fmax_N`` override
    Pearlman's targets (used by the tests to recover a known path).
    """
    proxies = proxies or load_proxies()
    options = options or FitOptions()
    msetup = msetup or setup(muscle)
    spec = with_fit_bodies(spec, proxies)
    prob = _Problem(spec, muscle, msetup, proxies, options, target_N, fmax_N)
    X0 = prob.starts() if starts_mm is None else np.atleast_2d(np.asarray(starts_mm, dtype=float))
    results = [prob.solve(x0) for x0 in X0]
    feasible = [k for k, (_, r) in enumerate(results) if r.clearance_m >= 0.0]
    pool = feasible or list(range(len(results)))
    best = min(pool, key=lambda k: (results[k][1].residual_N, k))
    x = results[best][0]
    spread = _spread(prob, results, best, options)
    return _muscle_fit(prob, x, tuple(r for _, r in results), spread, options)


def muscle_fit_at(
    spec: ModelSpec,
    muscle: str,
    x_mm,
    *,
    proxies: ProxySet | None = None,
    options: FitOptions | None = None,
    msetup: MuscleSetup | None = None,
    starts: tuple[StartResult, ...] = (),
    spread: dict | None = None,
) -> MuscleFit:
    """The :class:`MuscleFit` at given parameters ``x_mm`` (6,), without optimizing: what the fit
    produces from its solution (used to rebuild a fitted model from its record)."""
    proxies = proxies or load_proxies()
    options = options or FitOptions()
    msetup = msetup or setup(muscle)
    spec = with_fit_bodies(spec, proxies)
    prob = _Problem(spec, muscle, msetup, proxies, options)
    return _muscle_fit(prob, np.asarray(x_mm, dtype=float), tuple(starts), dict(spread or {}), options)


def _muscle_fit(
    prob: _Problem, x: np.ndarray, starts: tuple[StartResult, ...], spread: dict, options: FitOptions
) -> MuscleFit:
    a, b, ca, cb = prob.points(x)
    c = prob.clearance(x)

    def tup(v: np.ndarray | None) -> Vec3 | None:
        return None if v is None else vec3(v)

    return MuscleFit(
        muscle=prob.muscle,
        setup=prob.setup,
        origin_frame=prob.fo,
        insertion_frame=prob.fi,
        x_mm=tuple(float(v) for v in x),
        origin_m=vec3(a),
        insertion_m=vec3(b),
        origin_attachment_m=tup(ca),
        insertion_attachment_m=tup(cb),
        fmax_N=prob.fmax,
        fitted_force_N=prob.force(x),
        target_force_N=prob.target,
        clearance_m=c.reshape(2, -1).min(axis=1),
        moment_arm_m=prob.seg.moment_arms(a, b),
        starts=starts,
        spread=spread,
        options=options,
        clearance_by_bone_m={
            p: {pr.bone: float(c[i, :, k].min()) for k, pr in enumerate(prob.seg.proxies)}
            for i, p in enumerate(POSTURES)
        },
    )


def _spread(prob: _Problem, results, best: int, options: FitOptions) -> dict:
    """Spread of the starts that reached the best residual (within ``equivalent_tol_N``) and cleared bone."""
    rb = results[best][1].residual_N
    ok_best = results[best][1].clearance_m >= 0.0
    same = [
        k
        for k, (_, r) in enumerate(results)
        if (r.clearance_m >= 0.0 or not ok_best) and r.residual_N <= rb + options.equivalent_tol_N
    ]
    xb = results[best][0]
    ab, bb, _, _ = prob.points(xb)
    Rb = prob.seg.moment_arms(ab, bb)
    d_o, d_i, d_r = [], [], []
    for k in same:
        a, b, _, _ = prob.points(results[k][0])
        d_o.append(float(np.linalg.norm(a - ab)))
        d_i.append(float(np.linalg.norm(b - bb)))
        d_r.append(float(np.max(np.abs(prob.seg.moment_arms(a, b) - Rb))))
    res = np.array([r.residual_N for _, r in results])
    return {
        "n_starts": len(results),
        "n_feasible": int(sum(r.clearance_m >= 0.0 for _, r in results)),
        "n_equivalent": len(same),
        "origin_spread_mm": 1e3 * max(d_o),
        "insertion_spread_mm": 1e3 * max(d_i),
        "moment_arm_spread_mm": 1e3 * max(d_r),
        "residual_min_N": float(res.min()),
        "residual_median_N": float(np.median(res)),
        "residual_max_N": float(res.max()),
    }


# ============================================================================ all five
def fit_all(
    spec: ModelSpec,
    muscles: tuple[str, ...] = INTRINSIC,
    *,
    proxies: ProxySet | None = None,
    options: FitOptions | None = None,
) -> dict[str, MuscleFit]:
    proxies = proxies or load_proxies()
    return {m: fit_muscle(spec, m, proxies=proxies, options=options) for m in muscles}
