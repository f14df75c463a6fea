"""The reduced thumb model as data: what an imported ``.osim`` file becomes, and what the
project's own TOML model format stores.

Everything above the base body (the trapezium) is held at a fixed posture when the model is
built, so every body is either rigidly fixed in the base frame or moves through one revolute
joint of the thumb chain. All values are SI (m, rad, N); TOML keys carry units in their names.

A :class:`ModelSpec` is immutable and carries, for each number, where it came from
(``source`` strings on the spec, bodies and muscles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from thumbopt.errors import ModelFormatError
from thumbopt.model.functions import FUNCTION_TYPES, Function, function_from_dict

#: The nine thumb muscles, in the column order of every C matrix.
THUMB_MUSCLES = ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP")
EXTRINSIC = ("APL", "EPB", "EPL", "FPL")
INTRINSIC = ("APB", "ADPt", "ADPo", "FPB", "OPP")
#: Anatomical degrees of freedom used by literature tables (Smutz 1998 via Valero-Cuevas 2003).
ANATOMICAL_DOFS = ("CMC_flexion", "CMC_abduction", "MP_flexion", "MP_abduction", "IP_flexion")
QUADRANTS = ("all", "+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class Coordinate:
    """A thumb joint coordinate.

    ``anatomical_sign`` is +1 when a positive coordinate is anatomical flexion (or abduction) of
    ``anatomical_dof`` and -1 when it is extension (adduction): the Holzbaur 2005 flexion
    coordinates have -1, the ARMS model's +1. Literature values (flexion +, abduction +) are
    converted to model coordinates by multiplying by this sign.
    """

    name: str
    range_rad: tuple[float, float]
    anatomical_dof: str
    anatomical_sign: int
    default_rad: float = 0.0
    source: str = ""


@dataclass(frozen=True)
class Joint:
    """Revolute joint ``coordinate`` between ``parent`` and the body that owns it.

    Transform of the child body in its parent: ``X_PF * Rot(axis, slope*q + intercept) * inv(X_BM)``
    with ``X_PF = (R_parent_offset, p_parent_offset_m)`` and ``X_BM = (R_child_offset, p_child_offset_m)``.
    The axis is expressed in the parent offset frame F.
    """

    name: str
    coordinate: str
    axis: tuple[float, float, float]
    slope: float = 1.0
    intercept: float = 0.0


@dataclass(frozen=True)
class Body:
    """A rigid body: fixed to its parent (``joint is None``) or moving through a revolute joint."""

    name: str
    parent: str
    parent_offset_rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    parent_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    child_offset_rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    child_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint: Joint | None = None
    source: str = ""


@dataclass(frozen=True)
class WrapObject:
    """A wrapping surface fixed to ``body``; its frame is ``(rotation, translation_m)`` in the body.

    ``kind``: ``cylinder`` (``radius_m``, ``length_m``, axis = local z), ``ellipsoid``
    (``dimensions_m``: semi-axes), ``sphere`` (``radius_m``). ``quadrant`` restricts the side
    of the surface the path may use (``+x``, ``-z``, ... or ``all``). An inactive object is ignored.
    """

    name: str
    kind: str
    body: str
    rotation: tuple[tuple[float, ...], ...]
    translation_m: tuple[float, float, float]
    radius_m: float = 0.0
    length_m: float = 0.0
    dimensions_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    quadrant: str = "all"
    active: bool = True
    source: str = ""


@dataclass(frozen=True)
class MovingTerm:
    """One term ``function(coordinate) * axis`` of a moving path point's location."""

    coordinate: str
    axis: tuple[float, float, float]
    function: Function


@dataclass(frozen=True)
class PathPoint:
    """A path point on ``body``.

    ``kind``: ``fixed`` (at ``location_m``); ``conditional`` (at ``location_m``, present only
    while ``coordinate`` lies in ``range_rad``); ``moving`` (at ``location_m`` plus the sum of
    its ``terms``).
    """

    body: str
    location_m: tuple[float, float, float]
    kind: str = "fixed"
    coordinate: str | None = None
    range_rad: tuple[float, float] | None = None
    terms: tuple[MovingTerm, ...] = ()
    name: str = ""


@dataclass(frozen=True)
class PathWrap:
    """Wrapping of a muscle path over ``wrap``, allowed between 1-based points ``start``..``end``
    (-1 means the first or last point), as OpenSim's PathWrap ``range``."""

    wrap: str
    start: int = -1
    end: int = -1


@dataclass(frozen=True)
class Muscle:
    """A musculotendon actuator. ``points`` empty means no path: its moment arms come from the
    literature table named by ``moment_arm_table`` (an intrinsic muscle before its path is fitted)."""

    name: str
    max_isometric_force_N: float
    points: tuple[PathPoint, ...] = ()
    wraps: tuple[PathWrap, ...] = ()
    moment_arm_table: str | None = None
    source: str = ""
    confidence: str = ""

    @property
    def has_path(self) -> bool:
        return len(self.points) >= 2


@dataclass(frozen=True)
class ModelSpec:
    """A reduced thumb model: base body, moving chain, fixed bodies, wrap objects, muscles, tip."""

    name: str
    base_body: str
    coordinates: tuple[Coordinate, ...]
    bodies: tuple[Body, ...]
    wraps: tuple[WrapObject, ...]
    muscles: tuple[Muscle, ...]
    tip_body: str
    tip_location_m: tuple[float, float, float]
    tip_source: str = ""
    source: str = ""
    fixed_posture_rad: dict[str, float] = field(default_factory=dict)
    notes: tuple[str, ...] = ()

    # ----------------------------------------------------------------- lookups
    @property
    def coordinate_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.coordinates)

    def coordinate(self, name: str) -> Coordinate:
        for c in self.coordinates:
            if c.name == name:
                return c
        raise ModelFormatError(f"no coordinate {name!r}", key="coordinate", accepted=self.coordinate_names)

    def body(self, name: str) -> Body:
        for b in self.bodies:
            if b.name == name:
                return b
        raise ModelFormatError(f"no body {name!r}", key="body", accepted=[b.name for b in self.bodies])

    def muscle(self, name: str) -> Muscle:
        for m in self.muscles:
            if m.name == name:
                return m
        raise ModelFormatError(f"no muscle {name!r}", key="muscle", accepted=[m.name for m in self.muscles])

    def wrap(self, name: str) -> WrapObject:
        for w in self.wraps:
            if w.name == name:
                return w
        raise ModelFormatError(f"no wrap object {name!r}", key="wrap", accepted=[w.name for w in self.wraps])

    def with_muscles(self, muscles: tuple[Muscle, ...]) -> ModelSpec:
        return replace(self, muscles=tuple(muscles))


# ===================================================================== TOML I/O
def _vec(v: Any) -> list[float]:
    return [float(x) for x in v]


def _mat(m: Any) -> list[list[float]]:
    return [[float(x) for x in row] for row in m]


def _deg(v: float) -> float:
    return math.degrees(v)


def spec_to_dict(spec: ModelSpec) -> dict[str, Any]:
    """Plain dict for TOML; angles in degrees where keys say ``_deg``."""
    out: dict[str, Any] = {
        "format": "thumbopt-model-1",
        "model": {
            "name": spec.name,
            "source": spec.source,
            "base_body": spec.base_body,
            "tip_body": spec.tip_body,
            "tip_location_m": _vec(spec.tip_location_m),
            "tip_source": spec.tip_source,
            "fixed_posture_deg": {k: _deg(v) for k, v in spec.fixed_posture_rad.items()},
            "notes": list(spec.notes),
        },
        "coordinate": [],
        "body": [],
        "wrap": [],
        "muscle": [],
    }
    for c in spec.coordinates:
        out["coordinate"].append(
            {
                "name": c.name,
                "range_deg": [_deg(c.range_rad[0]), _deg(c.range_rad[1])],
                "default_deg": _deg(c.default_rad),
                "anatomical_dof": c.anatomical_dof,
                "anatomical_sign": int(c.anatomical_sign),
                "source": c.source,
            }
        )
    for b in spec.bodies:
        d: dict[str, Any] = {
            "name": b.name,
            "parent": b.parent,
            "parent_offset_rotation": _mat(b.parent_offset_rotation),
            "parent_offset_m": _vec(b.parent_offset_m),
            "child_offset_rotation": _mat(b.child_offset_rotation),
            "child_offset_m": _vec(b.child_offset_m),
            "source": b.source,
        }
        if b.joint is not None:
            d["joint"] = {
                "name": b.joint.name,
                "coordinate": b.joint.coordinate,
                "axis": _vec(b.joint.axis),
                "slope": float(b.joint.slope),
                "intercept_rad": float(b.joint.intercept),
            }
        out["body"].append(d)
    for w in spec.wraps:
        out["wrap"].append(
            {
                "name": w.name,
                "kind": w.kind,
                "body": w.body,
                "rotation": _mat(w.rotation),
                "translation_m": _vec(w.translation_m),
                "radius_m": float(w.radius_m),
                "length_m": float(w.length_m),
                "dimensions_m": _vec(w.dimensions_m),
                "quadrant": w.quadrant,
                "active": bool(w.active),
                "source": w.source,
            }
        )
    for m in spec.muscles:
        md: dict[str, Any] = {
            "name": m.name,
            "max_isometric_force_N": float(m.max_isometric_force_N),
            "source": m.source,
            "confidence": m.confidence,
        }
        if m.moment_arm_table:
            md["moment_arm_table"] = m.moment_arm_table
        md["point"] = []
        for p in m.points:
            pd: dict[str, Any] = {"body": p.body, "location_m": _vec(p.location_m), "kind": p.kind}
            if p.name:
                pd["name"] = p.name
            if p.kind == "conditional":
                pd["coordinate"] = p.coordinate
                pd["range_deg"] = [_deg(p.range_rad[0]), _deg(p.range_rad[1])]
            if p.kind == "moving":
                pd["term"] = [
                    {"coordinate": t.coordinate, "axis": _vec(t.axis), "function": t.function.to_dict()} for t in p.terms
                ]
            md["point"].append(pd)
        md["wrap"] = [{"object": pw.wrap, "start": int(pw.start), "end": int(pw.end)} for pw in m.wraps]
        out["muscle"].append(md)
    return out


def write_spec(spec: ModelSpec, path: str | Path, header: str = "") -> None:
    """Write ``spec`` as a thumbopt TOML model file."""
    text = tomli_w.dumps(spec_to_dict(spec))
    if header:
        text = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines()) + "\n" + text
    Path(path).write_text(text, encoding="utf-8")


class _Reader:
    """Typed access to a TOML dict that names the file and key in every error."""

    def __init__(self, file: str) -> None:
        self.file = file

    def get(self, d: dict[str, Any], key: str, where: str, kind: type | tuple[type, ...] | None = None, default: Any = ...):
        if key not in d:
            if default is not ...:
                return default
            raise ModelFormatError(f"missing key {key!r}", file=self.file, key=f"{where}.{key}" if where else key)
        v = d[key]
        if kind is not None and not isinstance(v, kind):
            names = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
            raise ModelFormatError(
                f"expected {names}, got {type(v).__name__}", file=self.file, key=f"{where}.{key}" if where else key
            )
        return v

    def vec(self, d: dict[str, Any], key: str, where: str, n: int = 3, default: Any = ...) -> tuple[float, ...]:
        v = self.get(d, key, where, list, default)
        if v is default and default is not ...:
            return default
        if len(v) != n or not all(isinstance(x, (int, float)) for x in v):
            raise ModelFormatError(f"expected a list of {n} numbers", file=self.file, key=f"{where}.{key}")
        return tuple(float(x) for x in v)

    def mat(self, d: dict[str, Any], key: str, where: str) -> tuple[tuple[float, ...], ...]:
        v = self.get(d, key, where, list, default=None)
        if v is None:
            return ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
        try:
            R = np.array(v, dtype=float)
        except (TypeError, ValueError):
            R = np.zeros((0,))
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-6):
            raise ModelFormatError("expected a 3x3 rotation matrix (orthonormal rows)", file=self.file, key=f"{where}.{key}")
        return tuple(tuple(float(x) for x in row) for row in R)


def spec_from_dict(d: dict[str, Any], file: str = "<dict>") -> ModelSpec:
    r = _Reader(file)
    if d.get("format") != "thumbopt-model-1":
        raise ModelFormatError(
            f"not a thumbopt model file (format = {d.get('format')!r})", file=file, key="format", accepted="thumbopt-model-1"
        )
    m = r.get(d, "model", "", dict)
    coords = []
    for i, c in enumerate(r.get(d, "coordinate", "", list)):
        w = f"coordinate[{i}]"
        rng = r.vec(c, "range_deg", w, 2)
        dof = r.get(c, "anatomical_dof", w, str)
        if dof not in ANATOMICAL_DOFS:
            raise ModelFormatError(f"unknown anatomical_dof {dof!r}", file=file, key=f"{w}.anatomical_dof", accepted=ANATOMICAL_DOFS)
        sign = r.get(c, "anatomical_sign", w, int)
        if sign not in (-1, 1):
            raise ModelFormatError("anatomical_sign must be +1 or -1", file=file, key=f"{w}.anatomical_sign", accepted="1, -1")
        coords.append(
            Coordinate(
                name=r.get(c, "name", w, str),
                range_rad=(math.radians(rng[0]), math.radians(rng[1])),
                anatomical_dof=dof,
                anatomical_sign=sign,
                default_rad=math.radians(float(r.get(c, "default_deg", w, (int, float), 0.0))),
                source=r.get(c, "source", w, str, ""),
            )
        )
    coord_names = {c.name for c in coords}
    bodies = []
    for i, b in enumerate(r.get(d, "body", "", list)):
        w = f"body[{i}]"
        joint = None
        if "joint" in b:
            j = r.get(b, "joint", w, dict)
            cn = r.get(j, "coordinate", w + ".joint", str)
            if cn not in coord_names:
                raise ModelFormatError(f"joint coordinate {cn!r} is not a model coordinate", file=file,
                                       key=f"{w}.joint.coordinate", accepted=sorted(coord_names))
            joint = Joint(
                name=r.get(j, "name", w + ".joint", str),
                coordinate=cn,
                axis=r.vec(j, "axis", w + ".joint"),
                slope=float(r.get(j, "slope", w + ".joint", (int, float), 1.0)),
                intercept=float(r.get(j, "intercept_rad", w + ".joint", (int, float), 0.0)),
            )
        bodies.append(
            Body(
                name=r.get(b, "name", w, str),
                parent=r.get(b, "parent", w, str),
                parent_offset_rotation=r.mat(b, "parent_offset_rotation", w),
                parent_offset_m=r.vec(b, "parent_offset_m", w, default=(0.0, 0.0, 0.0)),
                child_offset_rotation=r.mat(b, "child_offset_rotation", w),
                child_offset_m=r.vec(b, "child_offset_m", w, default=(0.0, 0.0, 0.0)),
                joint=joint,
                source=r.get(b, "source", w, str, ""),
            )
        )
    body_names = {b.name for b in bodies} | {r.get(m, "base_body", "model", str)}
    for i, b in enumerate(bodies):
        if b.parent not in body_names:
            raise ModelFormatError(f"parent body {b.parent!r} does not exist", file=file, key=f"body[{i}].parent",
                                   accepted=sorted(body_names))
    wraps = []
    for i, wo in enumerate(r.get(d, "wrap", "", list, [])):
        w = f"wrap[{i}]"
        kind = r.get(wo, "kind", w, str)
        if kind not in ("cylinder", "ellipsoid", "sphere"):
            raise ModelFormatError(f"unknown wrap kind {kind!r}", file=file, key=f"{w}.kind", accepted="cylinder, ellipsoid, sphere")
        quad = r.get(wo, "quadrant", w, str, "all")
        if quad not in QUADRANTS:
            raise ModelFormatError(f"unknown quadrant {quad!r}", file=file, key=f"{w}.quadrant", accepted=QUADRANTS)
        body = r.get(wo, "body", w, str)
        if body not in body_names:
            raise ModelFormatError(f"wrap body {body!r} does not exist", file=file, key=f"{w}.body", accepted=sorted(body_names))
        wraps.append(
            WrapObject(
                name=r.get(wo, "name", w, str),
                kind=kind,
                body=body,
                rotation=r.mat(wo, "rotation", w),
                translation_m=r.vec(wo, "translation_m", w),
                radius_m=float(r.get(wo, "radius_m", w, (int, float), 0.0)),
                length_m=float(r.get(wo, "length_m", w, (int, float), 0.0)),
                dimensions_m=r.vec(wo, "dimensions_m", w, default=(0.0, 0.0, 0.0)),
                quadrant=quad,
                active=bool(r.get(wo, "active", w, bool, True)),
                source=r.get(wo, "source", w, str, ""),
            )
        )
    wrap_names = {w.name for w in wraps}
    muscles = []
    for i, mu in enumerate(r.get(d, "muscle", "", list)):
        w = f"muscle[{i}]"
        name = r.get(mu, "name", w, str)
        w = f"muscle.{name}"
        points = []
        for k, p in enumerate(r.get(mu, "point", w, list, [])):
            pw = f"{w}.point[{k}]"
            kind = r.get(p, "kind", pw, str, "fixed")
            body = r.get(p, "body", pw, str)
            if body not in body_names:
                raise ModelFormatError(f"path point body {body!r} does not exist", file=file, key=f"{pw}.body",
                                       accepted=sorted(body_names))
            loc = r.vec(p, "location_m", pw)
            if kind == "fixed":
                points.append(PathPoint(body, loc, name=r.get(p, "name", pw, str, "")))
            elif kind == "conditional":
                cn = r.get(p, "coordinate", pw, str)
                if cn not in coord_names:
                    raise ModelFormatError(f"coordinate {cn!r} is not a model coordinate", file=file,
                                           key=f"{pw}.coordinate", accepted=sorted(coord_names))
                rng = r.vec(p, "range_deg", pw, 2)
                points.append(PathPoint(body, loc, "conditional", cn, (math.radians(rng[0]), math.radians(rng[1])),
                                        name=r.get(p, "name", pw, str, "")))
            elif kind == "moving":
                terms = []
                for t_i, t in enumerate(r.get(p, "term", pw, list)):
                    tw = f"{pw}.term[{t_i}]"
                    cn = r.get(t, "coordinate", tw, str)
                    if cn not in coord_names:
                        raise ModelFormatError(f"coordinate {cn!r} is not a model coordinate", file=file,
                                               key=f"{tw}.coordinate", accepted=sorted(coord_names))
                    fd = r.get(t, "function", tw, dict)
                    try:
                        fn = function_from_dict(fd)
                    except (KeyError, ValueError, TypeError) as exc:
                        raise ModelFormatError(f"bad function: {exc}", file=file, key=f"{tw}.function",
                                               accepted=FUNCTION_TYPES) from None
                    terms.append(MovingTerm(cn, r.vec(t, "axis", tw), fn))
                points.append(PathPoint(body, loc, "moving", terms=tuple(terms), name=r.get(p, "name", pw, str, "")))
            else:
                raise ModelFormatError(f"unknown point kind {kind!r}", file=file, key=f"{pw}.kind",
                                       accepted="fixed, conditional, moving")
        pws = []
        for k, pwd in enumerate(r.get(mu, "wrap", w, list, [])):
            ww = f"{w}.wrap[{k}]"
            obj = r.get(pwd, "object", ww, str)
            if obj not in wrap_names:
                raise ModelFormatError(f"wrap object {obj!r} does not exist", file=file, key=f"{ww}.object",
                                       accepted=sorted(wrap_names))
            pws.append(PathWrap(obj, int(r.get(pwd, "start", ww, int, -1)), int(r.get(pwd, "end", ww, int, -1))))
        table = r.get(mu, "moment_arm_table", w, str, None)
        if len(points) < 2 and table is None:
            raise ModelFormatError("a muscle needs a path (>= 2 points) or a moment_arm_table", file=file, key=w)
        fmax = float(r.get(mu, "max_isometric_force_N", w, (int, float)))
        if not fmax > 0:
            raise ModelFormatError("max_isometric_force_N must be > 0", file=file, key=f"{w}.max_isometric_force_N")
        muscles.append(
            Muscle(
                name=name,
                max_isometric_force_N=fmax,
                points=tuple(points),
                wraps=tuple(pws),
                moment_arm_table=table,
                source=r.get(mu, "source", w, str, ""),
                confidence=r.get(mu, "confidence", w, str, ""),
            )
        )
    tip_body = r.get(m, "tip_body", "model", str)
    if tip_body not in body_names:
        raise ModelFormatError(f"tip body {tip_body!r} does not exist", file=file, key="model.tip_body",
                               accepted=sorted(body_names))
    return ModelSpec(
        name=r.get(m, "name", "model", str),
        base_body=r.get(m, "base_body", "model", str),
        coordinates=tuple(coords),
        bodies=tuple(bodies),
        wraps=tuple(wraps),
        muscles=tuple(muscles),
        tip_body=tip_body,
        tip_location_m=r.vec(m, "tip_location_m", "model"),
        tip_source=r.get(m, "tip_source", "model", str, ""),
        source=r.get(m, "source", "model", str, ""),
        fixed_posture_rad={k: math.radians(float(v)) for k, v in r.get(m, "fixed_posture_deg", "model", dict, {}).items()},
        notes=tuple(r.get(m, "notes", "model", list, [])),
    )


def read_spec(path: str | Path) -> ModelSpec:
    """Read a thumbopt TOML model file; :class:`ModelFormatError` names the file and key."""
    from thumbopt.files import load_toml

    path = Path(path)
    d, _ = load_toml(path, what="model file", error=ModelFormatError)
    return spec_from_dict(d, file=str(path))
