"""What a thumb model must satisfy before anything is computed from it.

:func:`check_spec` is run by both readers (the thumbopt TOML model and the ``.osim`` importer)
on the :class:`~thumbopt.model.spec.ModelSpec` they built, before any kinematics, so a model that
would give NaN, a silently wrong answer or a traceback later is refused here with one
:class:`~thumbopt.errors.ModelFormatError` naming the file, the key (``muscle.FPL.point[3]``) and
what is accepted. The limits (docs/model.md "Limits of a model file"):

- every number finite; lengths (offsets, point locations, wrap sizes, the tip point) at most
  :data:`MAX_LENGTH_M` in magnitude (a hand is well under a metre: a larger value is a unit
  mistake, e.g. millimetres in a ``_m`` key);
- maximal isometric forces ``0 < F <= MAX_FORCE_N`` (1e5 N: the strongest human muscles are a few
  thousand newtons, so anything above is a unit mistake or garbage);
- coordinate ranges finite with lower < upper; 3 to 5 coordinates, each driving exactly one joint
  and naming a distinct anatomical DOF; joint axes at least :data:`MIN_AXIS_NORM` long, slopes
  non-zero;
- names of coordinates, bodies, wrap objects and muscles unique; parents, wrap bodies, point bodies
  and coordinates that exist; no body loops;
- wrap radii, lengths and semi-axes > 0;
- no two consecutive fixed path points at the same place on one rigid body (their segment has no
  direction); a muscle without a path names a known moment-arm table that has entries for it;
- at least one muscle, and at least one of the nine thumb muscles.

This module has one job (checking); it computes nothing and imports only the spec and the
literature tables.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import NoReturn

import numpy as np

from thumbopt.errors import ModelFormatError
from thumbopt.model import literature
from thumbopt.model.spec import THUMB_MUSCLES, ModelSpec, PathPoint

#: Largest accepted magnitude of any length in a model (m).
MAX_LENGTH_M = 10.0
#: Largest accepted maximal isometric force (N).
MAX_FORCE_N = 1e5
#: Shortest accepted joint or moving-point axis before normalization.
MIN_AXIS_NORM = 1e-6
#: Consecutive fixed path points on one rigid body closer than this (m) are coincident.
COINCIDENT_M = 1e-9
#: A joint angle may lie this far (rad) outside its coordinate's range and still count as in range:
#: model files store ranges to about 12 digits.
RANGE_TOLERANCE = 1e-9
#: Moment-arm tables a muscle without a path may name.
MOMENT_ARM_TABLES = ("smutz1998",)


class _Checker:
    def __init__(self, file: str | None, prefix: str) -> None:
        self.file = file
        self.prefix = prefix

    def fail(self, message: str, key: str, accepted: Iterable[str] | str | None = None) -> NoReturn:
        raise ModelFormatError(message, file=self.file, key=self.prefix + key, accepted=accepted)

    def finite(self, values, key: str, what: str = "value") -> np.ndarray:
        a = np.asarray(values, dtype=float)
        if not np.isfinite(a).all():
            bad = "NaN" if np.isnan(a).any() else "infinite"
            self.fail(f"{what} is {bad}: {_show(a)}", key, accepted="finite numbers")
        return a

    def length(self, values, key: str, what: str = "length") -> np.ndarray:
        a = self.finite(values, key, what)
        if (np.abs(a) > MAX_LENGTH_M).any():
            self.fail(
                f"{what} {_show(a)} m is beyond {MAX_LENGTH_M:g} m (a unit mistake?)",
                key,
                accepted=f"metres, |x| <= {MAX_LENGTH_M:g}",
            )
        return a

    def positive_length(self, value: float, key: str, what: str) -> None:
        self.length(value, key, what)
        if not value > 0:
            self.fail(f"{what} must be > 0, got {value:g}", key, accepted=f"0 < {what} <= {MAX_LENGTH_M:g} m")

    def rotation(self, R, key: str) -> None:
        a = self.finite(R, key, "rotation matrix")
        if a.shape != (3, 3) or not np.allclose(a @ a.T, np.eye(3), atol=1e-6) or np.linalg.det(a) < 0:
            self.fail("not a rotation matrix", key, accepted="3x3 orthonormal rows, determinant +1")

    def axis(self, v, key: str) -> None:
        a = self.finite(v, key, "axis")
        n = float(np.linalg.norm(a))
        if not n >= MIN_AXIS_NORM:
            self.fail(f"axis {_show(a)} has length {n:g}", key, accepted=f"a vector of length >= {MIN_AXIS_NORM:g}")

    def unique(self, names: list[str], what: str, key_of) -> None:
        seen: dict[str, int] = {}
        for i, n in enumerate(names):
            if n in seen:
                self.fail(
                    f"duplicate {what} name {n!r} (also {key_of(seen[n])})", key_of(i), accepted=f"unique {what} names"
                )
            seen[n] = i


def _show(a: np.ndarray) -> str:
    a = np.atleast_1d(a)
    return ("[" + ", ".join(f"{x:g}" for x in a.ravel()[:9]) + "]") if a.size > 1 else f"{a.ravel()[0]:g}"


def check_spec(spec: ModelSpec, file: str | None = None, *, signs: bool = True, prefix: str = "") -> ModelSpec:
    """Return ``spec`` unchanged if it satisfies the module's rules, else raise ModelFormatError.

    ``file`` is named in every error; ``prefix`` goes before every key (the .osim importer says
    ``thumb model: `` because the keys are those of the reduced model). ``signs=False`` accepts
    anatomical signs still unset (0), as the importer has them before it infers them.
    """
    c = _Checker(None if file is None else str(file), prefix)
    _check_coordinates(c, spec, signs)
    body_names = _check_bodies(c, spec)
    _check_wraps(c, spec, body_names)
    _check_muscles(c, spec, body_names)
    _check_tip(c, spec, body_names)
    for k, v in spec.fixed_posture_rad.items():
        c.finite(math.degrees(v), f"model.fixed_posture_deg.{k}", "fixed coordinate value (deg)")
    return spec


def _check_coordinates(c: _Checker, spec: ModelSpec, signs: bool) -> None:
    coords = spec.coordinates
    if not 3 <= len(coords) <= 5:
        c.fail(
            f"a thumb model needs 3 to 5 coordinates, this one has {len(coords)}",
            "coordinate",
            accepted="3, 4 or 5 coordinates",
        )
    c.unique([x.name for x in coords], "coordinate", lambda i: f"coordinate[{i}]")
    c.unique([x.anatomical_dof for x in coords], "anatomical_dof", lambda i: f"coordinate[{i}].anatomical_dof")
    for i, co in enumerate(coords):
        key = f"coordinate[{i}]"
        lo, hi = np.radians(c.finite(np.degrees(co.range_rad), f"{key}.range_deg", "range (deg)"))
        if not lo < hi:
            c.fail(
                f"range [{math.degrees(lo):g}, {math.degrees(hi):g}] deg is reversed or empty",
                f"{key}.range_deg",
                accepted="[lower, upper] with lower < upper",
            )
        c.finite(math.degrees(co.default_rad), f"{key}.default_deg", "default (deg)")
        if signs and co.anatomical_sign not in (-1, 1):
            c.fail(
                f"anatomical_sign must be +1 or -1, got {co.anatomical_sign}",
                f"{key}.anatomical_sign",
                accepted="1, -1",
            )
    driven: dict[str, int] = {}
    for i, b in enumerate(spec.bodies):
        if b.joint is not None:
            if b.joint.coordinate in driven:
                c.fail(
                    f"coordinate {b.joint.coordinate!r} drives a second joint (also body[{driven[b.joint.coordinate]}])",
                    f"body[{i}].joint.coordinate",
                    accepted="one joint per coordinate",
                )
            driven[b.joint.coordinate] = i
    free = [x.name for x in coords if x.name not in driven]
    if free:
        c.fail(f"coordinates {free} drive no joint", "coordinate", accepted="every coordinate drives one body's joint")


def _check_bodies(c: _Checker, spec: ModelSpec) -> set[str]:
    names = [b.name for b in spec.bodies]
    c.unique(names, "body", lambda i: f"body[{i}]")
    if spec.base_body in names:
        i = names.index(spec.base_body)
        c.fail(f"body {spec.base_body!r} is the base body and cannot also be listed as a body", f"body[{i}].name")
    known = set(names) | {spec.base_body}
    coord_names = set(spec.coordinate_names)
    by = {b.name: b for b in spec.bodies}
    for i, b in enumerate(spec.bodies):
        key = f"body[{i}]"
        if b.parent not in known:
            c.fail(f"parent body {b.parent!r} does not exist", f"{key}.parent", accepted=sorted(known))
        c.rotation(b.parent_offset_rotation, f"{key}.parent_offset_rotation")
        c.rotation(b.child_offset_rotation, f"{key}.child_offset_rotation")
        c.length(b.parent_offset_m, f"{key}.parent_offset_m", "offset")
        c.length(b.child_offset_m, f"{key}.child_offset_m", "offset")
        if b.joint is not None:
            j = b.joint
            if j.coordinate not in coord_names:
                c.fail(
                    f"joint coordinate {j.coordinate!r} is not a model coordinate",
                    f"{key}.joint.coordinate",
                    accepted=sorted(coord_names),
                )
            c.axis(j.axis, f"{key}.joint.axis")
            c.finite(j.slope, f"{key}.joint.slope", "slope")
            c.finite(j.intercept, f"{key}.joint.intercept_rad", "intercept")
            if j.slope == 0:
                c.fail("slope 0: the joint would not move", f"{key}.joint.slope", accepted="a non-zero slope")
    for i, b in enumerate(spec.bodies):  # every body reaches the base without a loop
        seen, x = set(), b.name
        while x != spec.base_body:
            if x in seen:
                c.fail(f"body loop through {x!r}", f"body[{i}].parent", accepted="a tree rooted at the base body")
            seen.add(x)
            x = by[x].parent
    return known


def _check_wraps(c: _Checker, spec: ModelSpec, bodies: set[str]) -> None:
    c.unique([w.name for w in spec.wraps], "wrap object", lambda i: f"wrap[{i}]")
    for i, w in enumerate(spec.wraps):
        key = f"wrap[{i}]"
        if w.body not in bodies:
            c.fail(f"wrap body {w.body!r} does not exist", f"{key}.body", accepted=sorted(bodies))
        c.rotation(w.rotation, f"{key}.rotation")
        c.length(w.translation_m, f"{key}.translation_m", "translation")
        if w.kind in ("cylinder", "sphere"):
            c.positive_length(w.radius_m, f"{key}.radius_m", "radius")
        if w.kind == "cylinder":
            c.positive_length(w.length_m, f"{key}.length_m", "length")
        if w.kind == "ellipsoid":
            for k, d in enumerate(w.dimensions_m):
                c.positive_length(d, f"{key}.dimensions_m[{k}]", "semi-axis")


def _rigid_root(spec: ModelSpec, body: str, location) -> tuple[str, np.ndarray]:
    """The nearest body at or above ``body`` that has a joint (or the base), and ``location``
    expressed in it: points on bodies welded together compare in one frame."""
    by = {b.name: b for b in spec.bodies}
    x = np.asarray(location, dtype=float)
    seen = set()
    while body in by and by[body].joint is None and body not in seen:
        seen.add(body)
        b = by[body]
        Rpf, ppf = np.asarray(b.parent_offset_rotation), np.asarray(b.parent_offset_m)
        Rbm, pbm = np.asarray(b.child_offset_rotation), np.asarray(b.child_offset_m)
        x = ppf + Rpf @ (Rbm.T @ (x - pbm))
        body = b.parent
    return body, x


def _check_muscles(c: _Checker, spec: ModelSpec, bodies: set[str]) -> None:
    if not spec.muscles:
        c.fail("the model has no muscles", "muscle", accepted="at least one of " + ", ".join(THUMB_MUSCLES))
    names = [m.name for m in spec.muscles]
    c.unique(names, "muscle", lambda i: f"muscle[{i}] ({names[i]})")
    if not set(names) & set(THUMB_MUSCLES):
        c.fail(f"none of the muscles {names[:6]} is a thumb muscle", "muscle", accepted=THUMB_MUSCLES)
    coord_names = set(spec.coordinate_names)
    wrap_names = {w.name for w in spec.wraps}
    table_muscles = {m for _, m in literature.smutz_moment_arms("lateral")}
    for mu in spec.muscles:
        key = f"muscle.{mu.name}"
        f = c.finite(mu.max_isometric_force_N, f"{key}.max_isometric_force_N", "max_isometric_force_N")
        if not 0 < f <= MAX_FORCE_N:
            c.fail(
                f"max_isometric_force_N = {float(f):g} N is out of range",
                f"{key}.max_isometric_force_N",
                accepted=f"0 < F <= {MAX_FORCE_N:g} N",
            )
        if not mu.has_path:
            if mu.points:
                c.fail(
                    "a path needs at least 2 points",
                    f"{key}.point",
                    accepted=">= 2 points, or none and a moment_arm_table",
                )
            if mu.moment_arm_table is None:
                c.fail(
                    "a muscle needs a path (>= 2 points) or a moment_arm_table",
                    key,
                    accepted="point tables, or moment_arm_table = " + ", ".join(MOMENT_ARM_TABLES),
                )
            if mu.moment_arm_table not in MOMENT_ARM_TABLES:
                c.fail(
                    f"unknown moment_arm_table {mu.moment_arm_table!r}",
                    f"{key}.moment_arm_table",
                    accepted=MOMENT_ARM_TABLES,
                )
            if mu.name not in table_muscles:
                c.fail(
                    f"the {mu.moment_arm_table} table has no moment arms for {mu.name!r}",
                    f"{key}.moment_arm_table",
                    accepted="a path, or one of " + ", ".join(sorted(table_muscles)),
                )
        elif mu.moment_arm_table is not None and mu.moment_arm_table not in MOMENT_ARM_TABLES:
            c.fail(
                f"unknown moment_arm_table {mu.moment_arm_table!r}",
                f"{key}.moment_arm_table",
                accepted=MOMENT_ARM_TABLES,
            )
        for k, p in enumerate(mu.points):
            _check_point(c, p, f"{key}.point[{k}]", bodies, coord_names)
        _check_coincident(c, spec, mu.points, key)
        for k, pw in enumerate(mu.wraps):
            # start/end below 1 mean the first/last point and beyond the path the last one, as
            # OpenSim's PathWrap range (thumbopt.model.paths); a reversed range would never wrap.
            wkey = f"{key}.wrap[{k}]"
            if pw.wrap not in wrap_names:
                c.fail(f"wrap object {pw.wrap!r} does not exist", f"{wkey}.object", accepted=sorted(wrap_names))
            if pw.start >= 1 and pw.end >= 1 and pw.start > pw.end:
                c.fail(
                    f"reversed point range {pw.start}..{pw.end}: the wrap would never apply",
                    wkey,
                    accepted="start <= end (-1: the first or last point)",
                )


def _check_point(c: _Checker, p: PathPoint, key: str, bodies: set[str], coords: set[str]) -> None:
    if p.body not in bodies:
        c.fail(f"path point body {p.body!r} does not exist", f"{key}.body", accepted=sorted(bodies))
    c.length(p.location_m, f"{key}.location_m", "location")
    if p.kind == "conditional":
        if p.coordinate not in coords:
            c.fail(
                f"coordinate {p.coordinate!r} is not a model coordinate", f"{key}.coordinate", accepted=sorted(coords)
            )
        if p.range_rad is None:
            c.fail("a conditional point without a range", f"{key}.range_deg", accepted="[lower, upper] in degrees")
        lo, hi = np.radians(c.finite(np.degrees(p.range_rad), f"{key}.range_deg", "range (deg)"))
        if not lo <= hi:
            c.fail(
                f"reversed range [{math.degrees(lo):g}, {math.degrees(hi):g}] deg",
                f"{key}.range_deg",
                accepted="[lower, upper] with lower <= upper",
            )
    elif p.kind == "moving":
        if not p.terms:
            c.fail("a moving point without terms", f"{key}.term", accepted="at least one term")
        for t_i, t in enumerate(p.terms):
            tkey = f"{key}.term[{t_i}]"
            if t.coordinate not in coords:
                c.fail(
                    f"coordinate {t.coordinate!r} is not a model coordinate",
                    f"{tkey}.coordinate",
                    accepted=sorted(coords),
                )
            c.axis(t.axis, f"{tkey}.axis")
            fd = t.function.to_dict()
            for name, v in fd.items():
                if name != "type":
                    c.finite(v, f"{tkey}.function.{name}", f"function {name}")
            if fd["type"] == "polynomial" and not fd["coefficients"]:
                c.fail(
                    "a polynomial without coefficients", f"{tkey}.function.coefficients", accepted=">= 1 coefficient"
                )
    elif p.kind != "fixed":
        c.fail(f"unknown point kind {p.kind!r}", f"{key}.kind", accepted="fixed, conditional, moving")


def _check_coincident(c: _Checker, spec: ModelSpec, points: tuple[PathPoint, ...], key: str) -> None:
    prev = None
    for k, p in enumerate(points):
        if p.kind != "fixed":
            prev = None
            continue
        here = _rigid_root(spec, p.body, p.location_m)
        if prev is not None and prev[0] == here[0] and float(np.linalg.norm(prev[1] - here[1])) < COINCIDENT_M:
            c.fail(
                f"points {k - 1} and {k} coincide (on {p.body!r}): the segment between them has no direction",
                f"{key}.point[{k}]",
                accepted="consecutive points at distinct places",
            )
        prev = here


def _check_tip(c: _Checker, spec: ModelSpec, bodies: set[str]) -> None:
    if spec.tip_body not in bodies:
        c.fail(f"tip body {spec.tip_body!r} does not exist", "model.tip_body", accepted=sorted(bodies))
    tip = c.length(spec.tip_location_m, "model.tip_location_m", "tip location")
    body = next((b for b in spec.bodies if b.name == spec.tip_body), None)
    if body is None or body.joint is None:
        c.fail(
            f"tip body {spec.tip_body!r} is not moved by a joint",
            "model.tip_body",
            accepted="the body moved by the IP joint (distal phalanx)",
        )
    if float(np.linalg.norm(tip - np.asarray(body.child_offset_m))) < COINCIDENT_M:
        c.fail(
            "the tip point is the IP joint centre: the tip frame has no direction",
            "model.tip_location_m",
            accepted="a point on the distal phalanx away from its joint centre",
        )
