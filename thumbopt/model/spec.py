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
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from thumbopt.errors import ModelFormatError
from thumbopt.files import toml_type_name
from thumbopt.model.functions import FUNCTION_TYPES, Function, function_from_dict

#: The nine thumb muscles, in the column order of every C matrix.
THUMB_MUSCLES = ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP")
EXTRINSIC = ("APL", "EPB", "EPL", "FPL")
INTRINSIC = ("APB", "ADPt", "ADPo", "FPB", "OPP")
#: Anatomical degrees of freedom used by literature tables (Smutz 1998 via Valero-Cuevas 2003).
ANATOMICAL_DOFS = ("CMC_flexion", "CMC_abduction", "MP_flexion", "MP_abduction", "IP_flexion")
QUADRANTS = ("all", "+x", "-x", "+y", "-y", "+z", "-z")

#: A point or direction in a body frame (m, or unitless for an axis).
Vec3 = tuple[float, float, float]


def vec3(values: Iterable[Any]) -> Vec3:
    """``(x, y, z)`` floats from exactly three numbers (a ValueError for any other count)."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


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
    axis: Vec3
    slope: float = 1.0
    intercept: float = 0.0


@dataclass(frozen=True)
class Body:
    """A rigid body: fixed to its parent (``joint is None``) or moving through a revolute joint."""

    name: str
    parent: str
    parent_offset_rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    parent_offset_m: Vec3 = (0.0, 0.0, 0.0)
    child_offset_rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    child_offset_m: Vec3 = (0.0, 0.0, 0.0)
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
    translation_m: Vec3
    radius_m: float = 0.0
    length_m: float = 0.0
    dimensions_m: Vec3 = (0.0, 0.0, 0.0)
    quadrant: str = "all"
    active: bool = True
    source: str = ""


@dataclass(frozen=True)
class MovingTerm:
    """One term ``function(coordinate) * axis`` of a moving path point's location."""

    coordinate: str
    axis: Vec3
    function: Function


@dataclass(frozen=True)
class PathPoint:
    """A path point on ``body``.

    ``kind``: ``fixed`` (at ``location_m``); ``conditional`` (at ``location_m``, present only
    while ``coordinate`` lies in ``range_rad``); ``moving`` (at ``location_m`` plus the sum of
    its ``terms``).
    """

    body: str
    location_m: Vec3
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
    tip_location_m: Vec3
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
                assert p.range_rad is not None, "a conditional point has a range (check_spec)"
                pd["coordinate"] = p.coordinate
                pd["range_deg"] = [_deg(p.range_rad[0]), _deg(p.range_rad[1])]
            if p.kind == "moving":
                pd["term"] = [
                    {"coordinate": t.coordinate, "axis": _vec(t.axis), "function": t.function.to_dict()}
                    for t in p.terms
                ]
            md["point"].append(pd)
        md["wrap"] = [{"object": pw.wrap, "start": int(pw.start), "end": int(pw.end)} for pw in m.wraps]
        out["muscle"].append(md)
    return out


def write_spec(spec: ModelSpec, path: str | Path, header: str = "") -> None:
    """Write ``spec`` as a thumbopt TOML model file, atomically: the text goes to a temporary file
    beside ``path``, is read back with :func:`read_spec` (so a file that would not load is never
    left under ``path``) and then renamed into place. Check ``path`` first with
    :func:`thumbopt.files.output_file`."""
    from thumbopt.files import atomic_write_text

    text = tomli_w.dumps(spec_to_dict(spec))
    if header:
        text = "".join(f"# {line}\n" if line else "#\n" for line in header.splitlines()) + "\n" + text

    def loads_again(tmp: str) -> None:
        try:
            read_spec(tmp)
        except ModelFormatError as exc:
            raise ModelFormatError(
                f"the model written does not load again ({exc.message}); nothing was written",
                file=str(path),
                key=exc.key,
            ) from None

    atomic_write_text(path, text, check=loads_again)


_IDENTITY = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

#: Keys each table of the model format may have (anything else is refused: a misspelt key such
#: as ``radius_mm`` would otherwise be ignored and its default used).
KEYS = {
    "": ("format", "model", "coordinate", "body", "wrap", "muscle"),
    "model": ("name", "source", "base_body", "tip_body", "tip_location_m", "tip_source", "fixed_posture_deg", "notes"),
    "coordinate": ("name", "range_deg", "default_deg", "anatomical_dof", "anatomical_sign", "source"),
    "body": (
        "name",
        "parent",
        "parent_offset_rotation",
        "parent_offset_m",
        "child_offset_rotation",
        "child_offset_m",
        "joint",
        "source",
    ),
    "joint": ("name", "coordinate", "axis", "slope", "intercept_rad"),
    "wrap": (
        "name",
        "kind",
        "body",
        "rotation",
        "translation_m",
        "radius_m",
        "length_m",
        "dimensions_m",
        "quadrant",
        "active",
        "source",
    ),
    "muscle": ("name", "max_isometric_force_N", "source", "confidence", "moment_arm_table", "point", "wrap"),
    "point": ("body", "location_m", "kind", "name", "coordinate", "range_deg", "term"),
    "term": ("coordinate", "axis", "function"),
    "path_wrap": ("object", "start", "end"),
}
#: Keys of each function type (besides ``type``).
FUNCTION_KEYS = {
    "constant": ("value",),
    "linear": ("slope", "intercept"),
    "simm_spline": ("x", "y"),
    "piecewise_linear": ("x", "y"),
    "polynomial": ("coefficients",),
}


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _short(v: Any, width: int = 40) -> str:
    text = repr(v)
    return text if len(text) <= width else text[: width - 3] + "..."


class _Reader:
    """Typed access to a TOML dict that names the file and key in every error."""

    def __init__(self, file: str) -> None:
        self.file = file

    def fail(self, message: str, key: str, accepted: Any = None) -> ModelFormatError:
        return ModelFormatError(message, file=self.file, key=key, accepted=accepted)

    @staticmethod
    def _key(where: str, key: str) -> str:
        return f"{where}.{key}" if where else key

    def table(self, v: Any, where: str, kind: str) -> dict[str, Any]:
        """``v`` as a table of the format's ``kind``, refusing keys the kind does not have."""
        if not isinstance(v, dict):
            raise self.fail(f"expected a table, got {toml_type_name(v)}", where or "(document)")
        unknown = [k for k in v if k not in KEYS[kind]]
        if unknown:
            raise self.fail(f"unknown key {unknown[0]!r}", self._key(where, unknown[0]), accepted=KEYS[kind])
        return v

    def get(self, d: dict[str, Any], key: str, where: str, kind: str | None = None, default: Any = ...):
        """``d[key]`` checked to be a ``kind`` ("str", "int", "number", "bool", "list", "table")."""
        k = self._key(where, key)
        if key not in d:
            if default is not ...:
                return default
            raise self.fail(f"missing key {key!r}", k)
        v = d[key]
        ok = {
            None: True,
            "str": isinstance(v, str),
            "int": isinstance(v, int) and not isinstance(v, bool),
            "number": _is_number(v),
            "bool": isinstance(v, bool),
            "list": isinstance(v, list),
            "table": isinstance(v, dict),
        }[kind]
        if kind is not None and not ok:  # (no kind is always ok)
            want = {
                "str": "a string",
                "int": "an integer",
                "number": "a number",
                "bool": "true or false",
                "list": "a list",
                "table": "a table",
            }[kind]
            raise self.fail(f"expected {want}, got {toml_type_name(v)}", k)
        return v

    def tables(self, d: dict[str, Any], key: str, where: str, kind: str, required: bool = True) -> list[dict[str, Any]]:
        """The array of tables ``d[key]`` (``[[key]]``), each checked with :meth:`table`."""
        v = self.get(d, key, where, "list", ... if required else [])
        base = self._key(where, key)
        return [self.table(item, f"{base}[{i}]", kind) for i, item in enumerate(v)]

    def number(self, d: dict[str, Any], key: str, where: str, default: Any = ...) -> float:
        v = self.get(d, key, where, "number", default)
        return float(v)

    def numbers(self, v: Any, key: str, n: int | None = None) -> tuple[float, ...]:
        if not isinstance(v, list) or (n is not None and len(v) != n) or not all(_is_number(x) for x in v):
            size = "numbers" if n is None else f"{n} numbers"
            got = toml_type_name(v) if not isinstance(v, list) else f"{len(v)} items: {_short(v)}"
            raise self.fail(f"expected a list of {size}, got {got}", key)
        return tuple(float(x) for x in v)

    def vec(self, d: dict[str, Any], key: str, where: str, n: int = 3, default: Any = ...) -> tuple[float, ...]:
        if key not in d and default is not ...:
            return default
        return self.numbers(self.get(d, key, where), self._key(where, key), n)

    def vec3(self, d: dict[str, Any], key: str, where: str, default: Vec3 | None = None) -> Vec3:
        """:meth:`vec` of three numbers; ``default`` (when given) for a missing key."""
        if key not in d and default is not None:
            return default
        return vec3(self.numbers(self.get(d, key, where), self._key(where, key), 3))

    def mat(self, d: dict[str, Any], key: str, where: str) -> tuple[tuple[float, ...], ...]:
        if key not in d:
            return _IDENTITY
        v = d[key]
        k = self._key(where, key)
        if not isinstance(v, list) or len(v) != 3:
            raise self.fail(f"expected a 3x3 rotation matrix (three rows of three numbers), got {toml_type_name(v)}", k)
        R = tuple(self.numbers(row, f"{k}[{i}]", 3) for i, row in enumerate(v))
        a = np.array(R)
        if np.isfinite(a).all() and not np.allclose(a @ a.T, np.eye(3), atol=1e-6):
            raise self.fail("expected a 3x3 rotation matrix (orthonormal rows)", k)
        return R

    def one_of(self, d: dict[str, Any], key: str, where: str, accepted: tuple[str, ...], default: Any = ...) -> str:
        v = self.get(d, key, where, "str", default)
        if v not in accepted:
            raise self.fail(f"unknown {key} {v!r}", self._key(where, key), accepted=accepted)
        return v

    def unique(self, names: list[str], what: str, key: str) -> None:
        """Refuse a repeated name (``key`` formats with the index of the repeat)."""
        first: dict[str, int] = {}
        for i, n in enumerate(names):
            if n in first:
                raise self.fail(
                    f"duplicate {what} name {n!r} (also {key.format(first[n])})",
                    key.format(i),
                    accepted=f"unique {what} names",
                )
            first[n] = i

    def known(self, name: str, names: set[str], key: str, what: str) -> str:
        if name not in names:
            raise self.fail(f"{what} {name!r} does not exist", key, accepted=sorted(names))
        return name

    def function(self, d: dict[str, Any], key: str) -> Function:
        kind = d.get("type")
        if not isinstance(kind, str) or kind not in FUNCTION_KEYS:
            raise self.fail(f"unknown function type {kind!r}", f"{key}.type", accepted=FUNCTION_TYPES)
        unknown = [k for k in d if k != "type" and k not in FUNCTION_KEYS[kind]]
        if unknown:
            raise self.fail(
                f"unknown key {unknown[0]!r} for a {kind} function", f"{key}.{unknown[0]}", accepted=FUNCTION_KEYS[kind]
            )
        args: dict[str, Any] = {}
        for name in FUNCTION_KEYS[kind]:
            if kind == "linear" and name not in d:
                continue  # slope 1, intercept 0
            if kind in ("constant", "linear"):
                args[name] = self.number(d, name, key)
            else:
                args[name] = self.numbers(self.get(d, name, key), f"{key}.{name}")
        try:
            return function_from_dict({"type": kind, **args})
        except (KeyError, ValueError, TypeError) as exc:
            raise self.fail(f"bad {kind} function: {exc}", key, accepted=FUNCTION_TYPES) from None


def spec_from_dict(d: dict[str, Any], file: str = "<dict>") -> ModelSpec:
    """A checked :class:`ModelSpec` from the TOML mapping ``d`` (:func:`thumbopt.model.checks.check_spec`)."""
    from thumbopt.model.checks import check_spec

    r = _Reader(file)
    if not isinstance(d, dict) or d.get("format") != "thumbopt-model-1":
        fmt = d.get("format") if isinstance(d, dict) else None
        raise ModelFormatError(
            f"not a thumbopt model file (format = {fmt!r})", file=file, key="format", accepted="thumbopt-model-1"
        )
    r.table(d, "", "")
    m = r.table(r.get(d, "model", "", "table"), "model", "model")
    coords = [_coordinate(r, c, f"coordinate[{i}]") for i, c in enumerate(r.tables(d, "coordinate", "", "coordinate"))]
    r.unique([c.name for c in coords], "coordinate", "coordinate[{}]")
    coord_names = {c.name for c in coords}
    base = r.get(m, "base_body", "model", "str")
    bodies = [_body(r, b, f"body[{i}]", coord_names) for i, b in enumerate(r.tables(d, "body", "", "body"))]
    r.unique([b.name for b in bodies], "body", "body[{}]")
    body_names = {b.name for b in bodies} | {base}
    for i, b in enumerate(bodies):
        r.known(b.parent, body_names, f"body[{i}].parent", "parent body")
    wraps = [
        _wrap_object(r, w, f"wrap[{i}]", body_names)
        for i, w in enumerate(r.tables(d, "wrap", "", "wrap", required=False))
    ]
    r.unique([w.name for w in wraps], "wrap object", "wrap[{}]")
    wrap_names = {w.name for w in wraps}
    muscles = [
        _muscle(r, mu, i, body_names, coord_names, wrap_names)
        for i, mu in enumerate(r.tables(d, "muscle", "", "muscle"))
    ]
    tip_body = r.known(r.get(m, "tip_body", "model", "str"), body_names, "model.tip_body", "tip body")
    fixed = r.get(m, "fixed_posture_deg", "model", "table", {})
    notes = r.get(m, "notes", "model", "list", [])
    for i, n in enumerate(notes):
        if not isinstance(n, str):
            raise r.fail(f"expected a string, got {toml_type_name(n)}", f"model.notes[{i}]")
    spec = ModelSpec(
        name=r.get(m, "name", "model", "str"),
        base_body=base,
        coordinates=tuple(coords),
        bodies=tuple(bodies),
        wraps=tuple(wraps),
        muscles=tuple(muscles),
        tip_body=tip_body,
        tip_location_m=r.vec3(m, "tip_location_m", "model"),
        tip_source=r.get(m, "tip_source", "model", "str", ""),
        source=r.get(m, "source", "model", "str", ""),
        fixed_posture_rad={k: math.radians(r.number(fixed, k, "model.fixed_posture_deg")) for k in fixed},
        notes=tuple(notes),
    )
    return check_spec(spec, file)


def _coordinate(r: _Reader, c: dict[str, Any], w: str) -> Coordinate:
    rng = r.vec(c, "range_deg", w, 2)
    sign = r.get(c, "anatomical_sign", w, "int")
    if sign not in (-1, 1):
        raise r.fail("anatomical_sign must be +1 or -1", f"{w}.anatomical_sign", accepted="1, -1")
    return Coordinate(
        name=r.get(c, "name", w, "str"),
        range_rad=(math.radians(rng[0]), math.radians(rng[1])),
        anatomical_dof=r.one_of(c, "anatomical_dof", w, ANATOMICAL_DOFS),
        anatomical_sign=sign,
        default_rad=math.radians(r.number(c, "default_deg", w, 0.0)),
        source=r.get(c, "source", w, "str", ""),
    )


def _body(r: _Reader, b: dict[str, Any], w: str, coord_names: set[str]) -> Body:
    joint = None
    if "joint" in b:
        jw = f"{w}.joint"
        j = r.table(r.get(b, "joint", w, "table"), jw, "joint")
        joint = Joint(
            name=r.get(j, "name", jw, "str"),
            coordinate=r.known(r.get(j, "coordinate", jw, "str"), coord_names, f"{jw}.coordinate", "joint coordinate"),
            axis=r.vec3(j, "axis", jw),
            slope=r.number(j, "slope", jw, 1.0),
            intercept=r.number(j, "intercept_rad", jw, 0.0),
        )
    return Body(
        name=r.get(b, "name", w, "str"),
        parent=r.get(b, "parent", w, "str"),
        parent_offset_rotation=r.mat(b, "parent_offset_rotation", w),
        parent_offset_m=r.vec3(b, "parent_offset_m", w, default=(0.0, 0.0, 0.0)),
        child_offset_rotation=r.mat(b, "child_offset_rotation", w),
        child_offset_m=r.vec3(b, "child_offset_m", w, default=(0.0, 0.0, 0.0)),
        joint=joint,
        source=r.get(b, "source", w, "str", ""),
    )


def _wrap_object(r: _Reader, wo: dict[str, Any], w: str, body_names: set[str]) -> WrapObject:
    return WrapObject(
        name=r.get(wo, "name", w, "str"),
        kind=r.one_of(wo, "kind", w, ("cylinder", "ellipsoid", "sphere")),
        body=r.known(r.get(wo, "body", w, "str"), body_names, f"{w}.body", "wrap body"),
        rotation=r.mat(wo, "rotation", w),
        translation_m=r.vec3(wo, "translation_m", w),
        radius_m=r.number(wo, "radius_m", w, 0.0),
        length_m=r.number(wo, "length_m", w, 0.0),
        dimensions_m=r.vec3(wo, "dimensions_m", w, default=(0.0, 0.0, 0.0)),
        quadrant=r.one_of(wo, "quadrant", w, QUADRANTS, "all"),
        active=r.get(wo, "active", w, "bool", True),
        source=r.get(wo, "source", w, "str", ""),
    )


def _point(r: _Reader, p: dict[str, Any], pw: str, body_names: set[str], coord_names: set[str]) -> PathPoint:
    kind = r.one_of(p, "kind", pw, ("fixed", "conditional", "moving"), "fixed")
    body = r.known(r.get(p, "body", pw, "str"), body_names, f"{pw}.body", "path point body")
    loc = r.vec3(p, "location_m", pw)
    name = r.get(p, "name", pw, "str", "")
    extra = [
        k
        for k in ("coordinate", "range_deg", "term")
        if k in p and not (kind == "conditional" and k != "term") and not (kind == "moving" and k == "term")
    ]
    if extra:
        raise r.fail(
            f"key {extra[0]!r} does not belong to a {kind} point",
            f"{pw}.{extra[0]}",
            accepted="coordinate and range_deg (conditional), term (moving)",
        )
    if kind == "conditional":
        cn = r.known(r.get(p, "coordinate", pw, "str"), coord_names, f"{pw}.coordinate", "coordinate")
        rng = r.vec(p, "range_deg", pw, 2)
        return PathPoint(body, loc, "conditional", cn, (math.radians(rng[0]), math.radians(rng[1])), name=name)
    if kind == "moving":
        terms = []
        for t_i, t in enumerate(r.tables(p, "term", pw, "term")):
            tw = f"{pw}.term[{t_i}]"
            cn = r.known(r.get(t, "coordinate", tw, "str"), coord_names, f"{tw}.coordinate", "coordinate")
            fn = r.function(r.get(t, "function", tw, "table"), f"{tw}.function")
            terms.append(MovingTerm(cn, r.vec3(t, "axis", tw), fn))
        return PathPoint(body, loc, "moving", terms=tuple(terms), name=name)
    return PathPoint(body, loc, name=name)


def _muscle(
    r: _Reader, mu: dict[str, Any], i: int, body_names: set[str], coord_names: set[str], wrap_names: set[str]
) -> Muscle:
    name = r.get(mu, "name", f"muscle[{i}]", "str")
    w = f"muscle.{name}"
    points = tuple(
        _point(r, p, f"{w}.point[{k}]", body_names, coord_names)
        for k, p in enumerate(r.tables(mu, "point", w, "point", required=False))
    )
    pws = []
    for k, pwd in enumerate(r.tables(mu, "wrap", w, "path_wrap", required=False)):
        ww = f"{w}.wrap[{k}]"
        obj = r.known(r.get(pwd, "object", ww, "str"), wrap_names, f"{ww}.object", "wrap object")
        pws.append(PathWrap(obj, r.get(pwd, "start", ww, "int", -1), r.get(pwd, "end", ww, "int", -1)))
    return Muscle(
        name=name,
        max_isometric_force_N=r.number(mu, "max_isometric_force_N", w),
        points=points,
        wraps=tuple(pws),
        moment_arm_table=r.get(mu, "moment_arm_table", w, "str", None),
        source=r.get(mu, "source", w, "str", ""),
        confidence=r.get(mu, "confidence", w, "str", ""),
    )


def read_spec(path: str | Path) -> ModelSpec:
    """Read a thumbopt TOML model file; :class:`ModelFormatError` names the file and key."""
    from thumbopt.files import load_toml

    path = Path(path)
    d, _ = load_toml(path, what="model file", error=ModelFormatError)
    return spec_from_dict(d, file=str(path))
