"""Read OpenSim model files (4.x XML and the 1.9 format, document version 10902) and reduce them
to a thumb :class:`~thumbopt.model.spec.ModelSpec`.

Two steps:

1. :func:`parse_osim` reads the XML into plain records (:class:`OsimDocument`): bodies, joints
   (CustomJoint spatial transforms, WeldJoint, PinJoint), coordinates, coordinate coupler
   constraints, wrap objects, and every path actuator (PathPoint, ConditionalPathPoint,
   MovingPathPoint, PathWrap with range).
2. :func:`reduce_to_thumb` holds every coordinate outside the thumb chain at a fixed posture
   (the file's defaults; the wrist neutral unless told otherwise), evaluates coupler constraints,
   and returns the base body (trapezium), the four-joint thumb chain, every body a thumb muscle
   touches as a rigid offset in the base frame (or as moving path points where a coupler ties it
   to a thumb coordinate, as Holzbaur's FPLpt2 phantom body), the wrap objects and the muscles.

Unsupported or malformed input raises :class:`~thumbopt.errors.ModelFormatError` or
:class:`~thumbopt.errors.UnsupportedElementError` naming the element and the file.

Nothing here imports OpenSim: it is a reader of the file format, checked against OpenSim 4.6 in
the tests.
"""

from __future__ import annotations

import hashlib
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import numpy as np

from thumbopt.errors import ModelFormatError, UnsupportedElementError
from thumbopt.model import spatial
from thumbopt.model.checks import COINCIDENT_M, MAX_FORCE_N, MIN_AXIS_NORM, RANGE_TOLERANCE, check_spec
from thumbopt.model.functions import Constant, Function, Linear, PiecewiseLinear, Polynomial, SimmSpline
from thumbopt.model.spec import (
    THUMB_MUSCLES,
    Body,
    Coordinate,
    Joint,
    ModelSpec,
    MovingTerm,
    Muscle,
    PathPoint,
    PathWrap,
    WrapObject,
    vec3,
)

#: Default thumb chain (Holzbaur 2005 and the ARMS model share it).
THUMB_CHAIN = ("trapezium", "firstmc1", "firstmc", "proximal_thumb", "distal_thumb")
#: Anatomical DOF of each thumb coordinate name.
ANATOMICAL_DOF_OF = {
    "cmc_flexion": "CMC_flexion",
    "cmc_abduction": "CMC_abduction",
    "mp_flexion": "MP_flexion",
    "mp_abduction": "MP_abduction",
    "ip_flexion": "IP_flexion",
}
#: The wrist coordinates held neutral (0 rad) unless the caller says otherwise.
WRIST_COORDINATES = ("flexion", "deviation")

_FUNCTION_TAGS = {
    "Constant",
    "LinearFunction",
    "SimmSpline",
    "NaturalCubicSpline",
    "PiecewiseLinearFunction",
    "PolynomialFunction",
    "GCVSpline",
    "MultiplierFunction",
    "PiecewiseConstantFunction",
    "StepFunction",
    "Sine",
    "MultivariatePolynomialFunction",
    "ExpressionBasedFunction",
}
_SUPPORTED_FUNCTIONS = (
    "Constant, LinearFunction, SimmSpline, NaturalCubicSpline, PiecewiseLinearFunction, PolynomialFunction"
)
_SUPPORTED_JOINTS = ("CustomJoint", "WeldJoint", "PinJoint")
_SUPPORTED_WRAPS = ("WrapCylinder", "WrapEllipsoid", "WrapSphere")
#: Document versions read: the layout with joints inside bodies (OpenSim 1.x/2.x; the Holzbaur file is
#: 10902) and the OpenSim 4 layout (JointSet, offset frames; 40000 and later 4.x). OpenSim 3.x
#: documents (30000-39999) nest joints as ``<joint>`` in bodies and are not read.
LEGACY_VERSIONS = (10000, 30000)
OPENSIM4_VERSIONS = (40000, 50000)
SUPPORTED_VERSIONS = "10000-29999 (OpenSim 1.x/2.x, e.g. 10902), 40000-49999 (OpenSim 4.x)"
#: Range of a Coordinate without a <range> element: OpenSim 4's property default (rad; the
#: value of ``opensim.Coordinate().getRangeMin()/getRangeMax()`` in OpenSim 4.6).
OPENSIM_DEFAULT_RANGE = (-10.0, 10.0)


# ============================================================================ records
@dataclass(frozen=True)
class TransformAxis:
    kind: str  # "rotation" | "translation"
    axis: np.ndarray
    coordinate: str | None
    function: Function


@dataclass(frozen=True)
class ThumbAxis:
    """The one moving axis of a thumb joint: a rotation about ``axis`` (3,) of the joint frame by
    ``function.slope * q + function.intercept`` rad, q the value of ``coordinate``."""

    coordinate: str
    axis: np.ndarray
    function: Linear


@dataclass(frozen=True)
class OsimJoint:
    name: str
    kind: str
    parent: str
    child: str
    parent_offset: tuple[np.ndarray, np.ndarray]  # (R, p) of the joint frame F in the parent body
    child_offset: tuple[np.ndarray, np.ndarray]  # (R, p) of the joint frame M in the child body
    axes: tuple[TransformAxis, ...]
    coordinates: tuple[str, ...]


@dataclass(frozen=True)
class OsimCoordinate:
    name: str
    joint: str
    default: float
    range: tuple[float, float]
    locked: bool


@dataclass(frozen=True)
class OsimCoupler:
    name: str
    dependent: str
    independent: str
    function: Function
    scale: float


@dataclass(frozen=True)
class OsimWrap:
    name: str
    kind: str
    body: str
    rotation: np.ndarray
    translation: np.ndarray
    radius: float
    length: float
    dimensions: np.ndarray
    quadrant: str
    active: bool


@dataclass(frozen=True)
class OsimPoint:
    kind: str  # PathPoint | ConditionalPathPoint | MovingPathPoint
    body: str
    location: np.ndarray
    coordinate: str | None = None
    range: tuple[float, float] | None = None
    moving: tuple[tuple[str | None, Function | None], ...] = ()  # (coordinate, function) for x, y, z
    name: str = ""


@dataclass(frozen=True)
class OsimMuscle:
    name: str
    kind: str
    max_isometric_force: float | None  # None: neither the muscle nor the defaults give it
    points: tuple[OsimPoint, ...]
    wraps: tuple[tuple[str, int, int], ...]


@dataclass
class OsimDocument:
    path: str
    version: int
    sha256: str
    model_name: str
    bodies: set[str] = field(default_factory=set)
    joints: dict[str, OsimJoint] = field(default_factory=dict)  # keyed by child body
    coordinates: dict[str, OsimCoordinate] = field(default_factory=dict)
    couplers: dict[str, OsimCoupler] = field(default_factory=dict)  # keyed by dependent coordinate
    wraps: dict[str, OsimWrap] = field(default_factory=dict)
    muscles: dict[str, OsimMuscle] = field(default_factory=dict)

    @property
    def legacy(self) -> bool:
        return self.version < 30000


# ============================================================================ parsing helpers
def _add_body(doc: OsimDocument, name: str, file: str) -> None:
    if name in doc.bodies:
        raise ModelFormatError(
            f"duplicate body name {name!r}", file=file, key=f"Body {name!r}", accepted="unique body names"
        )
    doc.bodies.add(name)


def _floats(text: str | None, file: str, key: str, n: int | None = None) -> np.ndarray:
    if text is None:
        raise ModelFormatError("missing value", file=file, key=key)
    try:
        vals = np.array([float(t) for t in text.split()], dtype=float)
    except ValueError:
        raise ModelFormatError(f"expected numbers, got {text.strip()[:60]!r}", file=file, key=key) from None
    if n is not None and vals.size != n:
        raise ModelFormatError(f"expected {n} numbers, got {vals.size}", file=file, key=key)
    if not np.isfinite(vals).all():
        bad = "NaN" if np.isnan(vals).any() else "infinite"
        raise ModelFormatError(
            f"the value is {bad}: {text.strip()[:60]!r}", file=file, key=key, accepted="finite numbers"
        )
    return vals


def _text(el: ET.Element, tag: str) -> str | None:
    t = el.findtext(tag)
    return None if t is None else t.strip()


def _strip_path(p: str | None) -> str | None:
    """'/bodyset/firstmc' -> 'firstmc'; '/jointset/IP/ip_flexion' -> 'ip_flexion'; '/ground' -> 'ground'."""
    if p is None:
        return None
    p = p.strip()
    if not p:
        return None
    return p.rstrip("/").split("/")[-1]


def _parse_function(el: ET.Element | None, file: str, key: str) -> Function | None:
    """A function element, or a wrapper element holding exactly one function element."""
    if el is None:
        return None
    if el.tag not in _FUNCTION_TAGS:
        inner = [c for c in el if isinstance(c.tag, str)]
        if not inner:
            return None
        fn_children = [c for c in inner if c.tag in _FUNCTION_TAGS]
        if len(fn_children) != 1:
            tags = ", ".join(c.tag for c in inner)
            raise UnsupportedElementError(
                f"cannot read function element(s) <{tags}>", file=file, key=key, accepted=_SUPPORTED_FUNCTIONS
            )
        el = fn_children[0]
    tag = el.tag
    where = f"{key}/{tag}"
    if tag == "Constant":
        return Constant(float(_floats(_text(el, "value"), file, where + "/value", 1)[0]))
    if tag == "LinearFunction":
        co = _floats(_text(el, "coefficients"), file, where + "/coefficients", 2)
        return Linear(float(co[0]), float(co[1]))
    if tag in ("SimmSpline", "NaturalCubicSpline"):
        x = _floats(_text(el, "x"), file, where + "/x")
        y = _floats(_text(el, "y"), file, where + "/y")
        if x.size != y.size or x.size < 1:
            raise ModelFormatError("spline x and y differ in length or are empty", file=file, key=where)
        if x.size == 1:  # OpenSim extends a one-point spline to a constant
            return Constant(float(y[0]))
        try:
            return SimmSpline(tuple(x), tuple(y))
        except ValueError as exc:
            raise ModelFormatError(str(exc), file=file, key=where) from None
    if tag == "PiecewiseLinearFunction":
        x = _floats(_text(el, "x"), file, where + "/x")
        y = _floats(_text(el, "y"), file, where + "/y")
        try:
            return PiecewiseLinear(tuple(x), tuple(y))
        except ValueError as exc:
            raise ModelFormatError(str(exc), file=file, key=where) from None
    if tag == "PolynomialFunction":
        return Polynomial(tuple(_floats(_text(el, "coefficients"), file, where + "/coefficients")))
    raise UnsupportedElementError(
        f"function type <{tag}> cannot be evaluated", file=file, key=where, accepted=_SUPPORTED_FUNCTIONS
    )


def _parse_coordinate(c: ET.Element, joint: str, file: str) -> OsimCoordinate:
    name = c.get("name") or ""
    key = f"Coordinate {name!r} of joint {joint!r}"
    default = float(_floats(_text(c, "default_value") or "0", file, key + "/default_value", 1)[0])
    rng_text = _text(c, "range")
    rng = _floats(rng_text, file, key + "/range", 2) if rng_text else np.array(OPENSIM_DEFAULT_RANGE)
    if not rng[0] < rng[1]:
        raise ModelFormatError(
            f"range {rng_text!r} is reversed or empty",
            file=file,
            key=key + "/range",
            accepted="'lower upper' with lower < upper",
        )
    locked = (_text(c, "locked") or "false").lower() == "true"
    return OsimCoordinate(name, joint, default, (float(rng[0]), float(rng[1])), locked)


def _parse_spatial_transform(
    st: ET.Element | None, joint: str, file: str, missing_function: str
) -> tuple[TransformAxis, ...]:
    if st is None:
        return ()
    axes = []
    for ta in st.findall("TransformAxis"):
        tname = ta.get("name") or ""
        key = f"CustomJoint {joint!r}/TransformAxis {tname!r}"
        kind = (
            "rotation" if tname.startswith("rotation") else "translation" if tname.startswith("translation") else None
        )
        if kind is None:
            raise ModelFormatError(
                f"TransformAxis name {tname!r} is neither rotationN nor translationN", file=file, key=key
            )
        axis = _floats(_text(ta, "axis"), file, key + "/axis", 3)
        with np.errstate(over="ignore"):
            length = float(np.linalg.norm(axis))
        if not MIN_AXIS_NORM <= length < np.inf:
            raise ModelFormatError(
                f"axis {_text(ta, 'axis')!r} has length {length:g}",
                file=file,
                key=key + "/axis",
                accepted=f"a vector of length >= {MIN_AXIS_NORM:g}",
            )
        coords = (_text(ta, "coordinates") or "").split()
        if len(coords) > 1:
            raise UnsupportedElementError(
                "a TransformAxis driven by more than one coordinate",
                file=file,
                key=key,
                accepted="zero or one coordinate per TransformAxis",
            )
        fn_el = None
        for ch in ta:
            if isinstance(ch.tag, str) and (ch.tag in _FUNCTION_TAGS or ch.tag == "function"):
                fn_el = ch
        fn = _parse_function(fn_el, file, key)
        coord = coords[0] if coords else None
        if fn is None:
            # A TransformAxis with a coordinate and no function: the identity in OpenSim 1.9 files
            # (what the SIMM originals mean), Constant 0 in OpenSim 4 (its property default).
            fn = Linear(1.0, 0.0) if (coord and missing_function == "identity") else Constant(0.0)
        axes.append(TransformAxis(kind, axis, coord, fn))
    return tuple(axes)


def _offset(translation: np.ndarray | None, orientation: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    R = spatial.body_fixed_xyz(orientation) if orientation is not None else np.eye(3)
    p = translation if translation is not None else np.zeros(3)
    return R, np.asarray(p, dtype=float)


def _legacy_vec(joint: ET.Element, tag: str, file: str) -> np.ndarray | None:
    """(3,) numbers of ``tag`` in an OpenSim 1.9 joint element, or None when it is absent or empty."""
    t = _text(joint, tag)
    return _floats(t, file, f"{joint.tag} {joint.get('name')!r}/{tag}", 3) if t else None


_Offset = tuple[np.ndarray, np.ndarray]


def _resolve_frame(frames: dict[str, tuple[str | None, _Offset]], sock: str | None) -> tuple[str | None, _Offset]:
    """(body, offset) of a joint's socket: one of the joint's own offset ``frames`` by name, else the
    body the socket path names, with no offset."""
    s = (sock or "").strip()
    if s in frames:
        return frames[s]
    return _strip_path(s), (np.eye(3), np.zeros(3))


def _parse_wrapset(body_el: ET.Element, body: str, file: str, out: dict[str, OsimWrap]) -> None:
    for ws in body_el.findall("WrapObjectSet"):
        for w in ws.findall("objects/*"):
            if not isinstance(w.tag, str):
                continue
            name = w.get("name") or ""
            key = f"{w.tag} {name!r} on body {body!r}"
            rot = _floats(_text(w, "xyz_body_rotation") or "0 0 0", file, key + "/xyz_body_rotation", 3)
            trans = _floats(_text(w, "translation") or "0 0 0", file, key + "/translation", 3)
            active = (_text(w, "active") or "true").lower() == "true"
            quadrant = (_text(w, "quadrant") or "all").strip()
            q = quadrant.lower()
            if q in ("x", "y", "z"):
                q = "+" + q
            if q not in ("all", "+x", "-x", "+y", "-y", "+z", "-z"):
                raise ModelFormatError(
                    f"unknown quadrant {quadrant!r}",
                    file=file,
                    key=key + "/quadrant",
                    accepted="all, x, +x, -x, y, +y, -y, z, +z, -z",
                )
            radius = float(_floats(_text(w, "radius") or "0", file, key + "/radius", 1)[0])
            length = float(_floats(_text(w, "length") or "0", file, key + "/length", 1)[0])
            dims = _floats(_text(w, "dimensions") or "0 0 0", file, key + "/dimensions", 3)
            if name in out:
                raise ModelFormatError(
                    f"duplicate wrap object name {name!r} (also on body {out[name].body!r})",
                    file=file,
                    key=key,
                    accepted="unique wrap object names",
                )
            out[name] = OsimWrap(name, w.tag, body, spatial.body_fixed_xyz(rot), trans, radius, length, dims, q, active)


def _parse_points(gp: ET.Element, muscle: str, file: str) -> tuple[OsimPoint, ...]:
    pts = []
    for i, p in enumerate(gp.findall("PathPointSet/objects/*")):
        if not isinstance(p.tag, str):
            continue
        key = f"muscle {muscle!r}/path point {i + 1} <{p.tag}>"
        body = _strip_path(_text(p, "socket_parent_frame") or _text(p, "body"))
        if body is None:
            raise ModelFormatError("path point without a body", file=file, key=key)
        tag = p.tag
        loc_text = _text(p, "location")
        loc = _floats(loc_text, file, key + "/location", 3) if loc_text else np.zeros(3)
        name = p.get("name") or ""
        if tag in ("PathPoint", "MusclePoint"):
            pts.append(OsimPoint("PathPoint", body, loc, name=name))
        elif tag in ("ConditionalPathPoint", "MuscleViaPoint"):
            coord = _strip_path(_text(p, "socket_coordinate") or _text(p, "coordinate"))
            rng = _floats(_text(p, "range"), file, key + "/range", 2)
            pts.append(OsimPoint("ConditionalPathPoint", body, loc, coord, (float(rng[0]), float(rng[1])), name=name))
        elif tag in ("MovingPathPoint", "MovingMusclePoint"):
            moving = []
            for ax in ("x", "y", "z"):
                coord = _strip_path(_text(p, f"socket_{ax}_coordinate") or _text(p, f"{ax}_coordinate"))
                fn = _parse_function(p.find(f"{ax}_location"), file, f"{key}/{ax}_location")
                moving.append((coord, fn))
            pts.append(OsimPoint("MovingPathPoint", body, loc, moving=tuple(moving), name=name))
        else:
            raise UnsupportedElementError(
                f"path point type <{tag}>",
                file=file,
                key=key,
                accepted="PathPoint, ConditionalPathPoint, MovingPathPoint",
            )
        if len(pts) > 1 and _coincident(pts[-2], pts[-1]):
            raise ModelFormatError(
                f"path points {len(pts) - 1} and {len(pts)} are at the same place on body {body!r}: "
                "the segment between them has no direction",
                file=file,
                key=key,
                accepted="consecutive points at distinct places",
            )
    return tuple(pts)


def _coincident(a: OsimPoint, b: OsimPoint) -> bool:
    return (
        a.kind == b.kind == "PathPoint"
        and a.body == b.body
        and float(np.linalg.norm(a.location - b.location)) < COINCIDENT_M
    )


def _parse_wraps_of_path(gp: ET.Element, muscle: str, file: str) -> tuple[tuple[str, int, int], ...]:
    out = []
    for w in gp.findall("PathWrapSet/objects/PathWrap"):
        obj = _text(w, "wrap_object")
        if not obj:
            raise ModelFormatError("PathWrap without wrap_object", file=file, key=f"muscle {muscle!r}/PathWrap")
        rng_text = _text(w, "range")
        rng = (
            _floats(rng_text, file, f"muscle {muscle!r}/PathWrap {obj!r}/range", 2) if rng_text else np.array([-1, -1])
        )
        out.append((obj, int(rng[0]), int(rng[1])))
    return tuple(out)


def _parse_xml(raw: bytes, file: str) -> ET.Element:
    """The root element of the XML bytes; every way the XML can fail is a ModelFormatError."""
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise ModelFormatError(f"not well-formed XML: {exc}", file=file) from None
    except (LookupError, ValueError) as exc:  # an unknown or multi-byte encoding declaration
        m = re.match(rb"\s*<\?xml[^>]*encoding\s*=\s*[\"']([^\"']*)", raw)
        declared = m.group(1).decode("ascii", "replace") if m else "?"
        raise ModelFormatError(
            f"cannot read the XML encoding declared as {declared!r} ({exc})",
            file=file,
            key="<?xml encoding?>",
            accepted="UTF-8, US-ASCII, ISO-8859-1 (latin-1), UTF-16",
        ) from None
    except RecursionError:
        raise ModelFormatError("the XML nests elements too deeply", file=file) from None
    if root.tag != "OpenSimDocument":
        raise ModelFormatError(f"root element is <{root.tag}>, not <OpenSimDocument>", file=file)
    return root


def _document_version(root: ET.Element, file: str) -> int:
    text = root.get("Version")
    key = "OpenSimDocument/@Version"
    if text is None:
        raise ModelFormatError("the document has no Version attribute", file=file, key=key, accepted=SUPPORTED_VERSIONS)
    try:
        version = int(text)
    except ValueError:
        raise ModelFormatError(
            f"bad document Version {text!r}", file=file, key=key, accepted=SUPPORTED_VERSIONS
        ) from None
    if not any(lo <= version < hi for lo, hi in (LEGACY_VERSIONS, OPENSIM4_VERSIONS)):
        raise ModelFormatError(
            f"unsupported document Version {version}", file=file, key=key, accepted=SUPPORTED_VERSIONS
        )
    return version


def parse_osim(path: str | Path, *, missing_transform_function: str = "auto") -> OsimDocument:
    """Read an OpenSim model file into plain records. Raises ModelFormatError naming the file.

    ``missing_transform_function`` says what a CustomJoint TransformAxis that names a coordinate
    but has no function means: ``"identity"`` (angle or translation = coordinate: OpenSim 1.9 and
    the SIMM originals, e.g. Holzbaur's FPLpt2 phantom body that follows cmc_flexion through a
    coupler), ``"zero"`` (OpenSim 4's property default ``Constant(0)``: OpenSim 4.x reads such an
    axis as not moving), or ``"auto"`` (identity for 1.9 documents, zero for 4.x ones).
    """
    if missing_transform_function not in ("auto", "identity", "zero"):
        raise ValueError("missing_transform_function must be 'auto', 'identity' or 'zero'")
    path = Path(path)
    file = str(path)
    from thumbopt.files import read_bytes

    raw = read_bytes(path, what="OpenSim model file", error=ModelFormatError)
    root = _parse_xml(raw, file)
    version = _document_version(root, file)
    model = root.find("Model")
    if model is None:
        raise ModelFormatError("no <Model> element", file=file)
    doc = OsimDocument(file, version, hashlib.sha256(raw).hexdigest(), model.get("name") or "")
    if missing_transform_function == "auto":
        missing_transform_function = "identity" if doc.legacy else "zero"

    defaults: dict[str, float] = {}
    for dflt in list(model.findall("defaults/*")) + list(root.findall("defaults/*")):
        if isinstance(dflt.tag, str) and dflt.findtext("max_isometric_force") is not None:
            value = _floats(dflt.findtext("max_isometric_force"), file, f"defaults/{dflt.tag}/max_isometric_force", 1)
            defaults.setdefault(dflt.tag, float(value[0]))

    def add_joint(j: ET.Element, parent: str, child: str, pofs, cofs) -> None:
        name = j.get("name") or ""
        kind = j.tag
        axes: tuple[TransformAxis, ...] | None
        if kind == "CustomJoint":
            axes = _parse_spatial_transform(j.find("SpatialTransform"), name, file, missing_transform_function)
        elif kind == "WeldJoint":
            axes = ()
        elif kind == "PinJoint":
            axes = None  # filled from the coordinate below
        else:
            axes = ()
            # Remember the type; it is an error only if the reduction needs this joint.
            kind = f"unsupported:{kind}"
        coord_els = j.findall("CoordinateSet/objects/Coordinate") + j.findall("coordinates/Coordinate")
        coords = []
        for c in coord_els:
            oc = _parse_coordinate(c, name, file)
            if oc.name in doc.coordinates:
                raise ModelFormatError(
                    f"duplicate coordinate name {oc.name!r} (also in joint {doc.coordinates[oc.name].joint!r})",
                    file=file,
                    key=f"Coordinate {oc.name!r} of joint {name!r}",
                    accepted="unique coordinate names",
                )
            doc.coordinates[oc.name] = oc
            coords.append(oc.name)
        if axes is None:  # PinJoint: rotation about z of the joint frame
            axes = (
                TransformAxis("rotation", np.array([0.0, 0.0, 1.0]), coords[0] if coords else None, Linear(1.0, 0.0)),
            )
        if child in doc.joints:
            raise ModelFormatError(
                f"body {child!r} is the child of two joints ({doc.joints[child].name!r}, {name!r})",
                file=file,
                key=f"{kind} {name!r}",
                accepted="one joint per body",
            )
        doc.joints[child] = OsimJoint(name, kind, parent, child, pofs, cofs, axes, tuple(coords))

    if doc.legacy:
        for b in model.iter("Body"):
            bname = b.get("name") or ""
            _add_body(doc, bname, file)
            _parse_wrapset(b, bname, file, doc.wraps)
            jw = b.find("Joint")
            if jw is None:
                continue
            js = [c for c in jw if isinstance(c.tag, str)]
            if not js:
                continue
            j = js[0]
            parent = _text(j, "parent_body")
            if not parent:
                raise ModelFormatError("joint without parent_body", file=file, key=f"Body {bname!r}/{j.tag}")
            pofs = _offset(_legacy_vec(j, "location_in_parent", file), _legacy_vec(j, "orientation_in_parent", file))
            cofs = _offset(_legacy_vec(j, "location", file), _legacy_vec(j, "orientation", file))
            add_joint(j, parent, bname, pofs, cofs)
        doc.bodies.add("ground")
    else:
        g = model.find("Ground")
        doc.bodies.add("ground")
        if g is not None:
            _parse_wrapset(g, "ground", file, doc.wraps)
        for b in model.findall("BodySet/objects/Body"):
            bname = b.get("name") or ""
            _add_body(doc, bname, file)
            _parse_wrapset(b, bname, file, doc.wraps)
        for j in model.findall("JointSet/objects/*"):
            if not isinstance(j.tag, str):
                continue
            jname = j.get("name") or ""
            frames: dict[str, tuple[str | None, _Offset]] = {}
            for f in j.findall("frames/PhysicalOffsetFrame"):
                fname = f.get("name") or ""
                key = f"{j.tag} {jname!r}/PhysicalOffsetFrame {fname!r}"
                t = _floats(_text(f, "translation") or "0 0 0", file, key + "/translation", 3)
                o = _floats(_text(f, "orientation") or "0 0 0", file, key + "/orientation", 3)
                frames[fname] = (_strip_path(_text(f, "socket_parent")), _offset(t, o))
            parent, pofs = _resolve_frame(frames, _text(j, "socket_parent_frame"))
            child, cofs = _resolve_frame(frames, _text(j, "socket_child_frame"))
            if not parent or not child:
                raise ModelFormatError("joint without parent or child frame", file=file, key=f"{j.tag} {jname!r}")
            add_joint(j, parent, child, pofs, cofs)

    for c in model.findall("ConstraintSet/objects/CoordinateCouplerConstraint"):
        cname = c.get("name") or ""
        key = f"CoordinateCouplerConstraint {cname!r}"
        disabled = (_text(c, "isDisabled") or "false").lower() == "true"
        enforced = (_text(c, "isEnforced") or "true").lower() == "true"
        if disabled or not enforced:
            continue
        dep = _text(c, "dependent_coordinate_name")
        ind = (_text(c, "independent_coordinate_names") or "").split()
        if not dep or len(ind) != 1:
            raise UnsupportedElementError(
                "coupler without exactly one independent coordinate",
                file=file,
                key=key,
                accepted="one independent coordinate",
            )
        fn = _parse_function(c.find("coupled_coordinates_function"), file, key + "/coupled_coordinates_function")
        if fn is None:
            raise ModelFormatError("coupler without a function", file=file, key=key)
        scale = float(_floats(_text(c, "scale_factor") or "1", file, key + "/scale_factor", 1)[0])
        doc.couplers[dep] = OsimCoupler(cname, dep, ind[0], fn, scale)

    fs = model.find("ForceSet/objects")
    for mu in [] if fs is None else list(fs):
        if not isinstance(mu.tag, str):
            continue
        gp = mu.find("GeometryPath")
        if gp is None:
            continue
        name = mu.get("name") or ""
        fmax_text = _text(mu, "max_isometric_force")
        if fmax_text is None:
            fmax = defaults.get(mu.tag)
        else:
            fmax = float(_floats(fmax_text, file, f"muscle {name!r}/max_isometric_force", 1)[0])
        if name in doc.muscles:
            raise ModelFormatError(
                f"duplicate muscle name {name!r}", file=file, key=f"{mu.tag} {name!r}", accepted="unique muscle names"
            )
        doc.muscles[name] = OsimMuscle(
            name, mu.tag, fmax, _parse_points(gp, name, file), _parse_wraps_of_path(gp, name, file)
        )
    return doc


# ============================================================================ evaluation at a posture
def coordinate_values(doc: OsimDocument, overrides: dict[str, float] | None = None) -> dict[str, float]:
    """Every coordinate's value: defaults, then ``overrides`` (rad), then coupler constraints.

    A dependent coordinate of a coupler is ``scale * f(independent)``; chains of couplers are
    resolved in dependency order. Overriding a dependent coordinate is refused.
    """
    values = {name: c.default for name, c in doc.coordinates.items()}
    for name, v in (overrides or {}).items():
        if name not in doc.coordinates:
            raise ModelFormatError(
                f"no coordinate {name!r} in the model",
                file=doc.path,
                key="fixed posture",
                accepted=sorted(doc.coordinates),
            )
        if name in doc.couplers:
            raise ModelFormatError(
                f"coordinate {name!r} is set by coupler {doc.couplers[name].name!r} and cannot be fixed",
                file=doc.path,
                key="fixed posture",
            )
        values[name] = float(v)
    pending = dict(doc.couplers)
    for _ in range(len(pending) + 1):
        progressed = False
        for dep, cp in list(pending.items()):
            if cp.independent in pending:
                continue
            if cp.independent not in values:
                raise ModelFormatError(
                    f"coupler independent coordinate {cp.independent!r} does not exist",
                    file=doc.path,
                    key=f"CoordinateCouplerConstraint {cp.name!r}",
                )
            values[dep] = cp.scale * float(cp.function(np.array(values[cp.independent])))
            del pending[dep]
            progressed = True
        if not progressed:
            break
    if pending:
        raise ModelFormatError(
            "circular coordinate coupler constraints", file=doc.path, key=", ".join(cp.name for cp in pending.values())
        )
    return values


def joint_transform(doc: OsimDocument, joint: OsimJoint, values: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Pose (R, p) of ``joint.child`` in ``joint.parent`` at the coordinate ``values``.

    CustomJoint: rotations about rotation1, rotation2, rotation3 in sequence (each axis in the
    frame produced by the previous rotations), translations along their axes in the parent
    joint frame F: ``X_parent_child = X_PF * (R1 R2 R3, sum t_i a_i) * inv(X_BM)``.
    """
    if joint.kind.startswith("unsupported:"):
        raise UnsupportedElementError(
            f"joint type <{joint.kind.split(':', 1)[1]}>",
            file=doc.path,
            key=f"joint {joint.name!r}",
            accepted=", ".join(_SUPPORTED_JOINTS),
        )
    R = np.eye(3)
    p = np.zeros(3)
    for ta in joint.axes:
        x = values[ta.coordinate] if ta.coordinate else 0.0
        v = float(ta.function(np.array(x)))
        if ta.kind == "rotation":
            if v != 0.0:
                R = R @ spatial.axis_angle(ta.axis, v)
        else:
            p = p + v * np.asarray(ta.axis, dtype=float) / np.linalg.norm(ta.axis)
    Rpf, ppf = joint.parent_offset
    Rbm, pbm = joint.child_offset
    R1, p1 = spatial.compose(Rpf, ppf, R, p)
    Ri, pi = spatial.invert(Rbm, pbm)
    return spatial.compose(R1, p1, Ri, pi)


def ground_transform(doc: OsimDocument, body: str, values: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Pose of ``body`` in ground at the coordinate ``values``."""
    chain = []
    b = body
    seen = set()
    while b != "ground":
        if b not in doc.joints:
            raise ModelFormatError(f"body {b!r} has no joint to its parent", file=doc.path, key=f"body {b!r}")
        if b in seen:
            raise ModelFormatError("joint loop", file=doc.path, key=f"body {b!r}")
        seen.add(b)
        chain.append(doc.joints[b])
        b = doc.joints[b].parent
    R, p = np.eye(3), np.zeros(3)
    for j in reversed(chain):
        Rj, pj = joint_transform(doc, j, values)
        R, p = spatial.compose(R, p, Rj, pj)
    return R, p


# ============================================================================ reduction to the thumb
#: Thumb-tip point in the distal_thumb frame (m), derived from the Holzbaur distal phalanx mesh.
DEFAULT_TIP_M = (0.010386, -0.018086, -0.007410)
DEFAULT_TIP_SOURCE = (
    "derived, not a model quantity: vertex of geometry/thumbdist.vtp (Holzbaur 2005 distal phalanx mesh, "
    "sha256 102bc916...) farthest along the line from the IP joint centre through the mesh centroid, in the "
    "distal_thumb frame; 22.0 mm from the IP centre (shared/reference/model/SUMMARY.md section 7)"
)


def _sha_short(doc: OsimDocument) -> str:
    return f"{Path(doc.path).name} (sha256 {doc.sha256[:12]})"


def _thumb_joint(doc: OsimDocument, child: str, parent: str) -> tuple[OsimJoint, ThumbAxis]:
    """The joint moving ``child`` on ``parent``: it must be a single revolute axis (LinearFunction)."""
    j = doc.joints.get(child)
    if j is None:
        raise ModelFormatError(
            f"missing body {child!r} of the thumb chain",
            file=doc.path,
            key=f"body {child!r}",
            accepted=" -> ".join(THUMB_CHAIN),
        )
    if j.parent != parent:
        raise ModelFormatError(
            f"body {child!r} hangs on {j.parent!r}, not on {parent!r}",
            file=doc.path,
            key=f"joint {j.name!r}",
            accepted=" -> ".join(THUMB_CHAIN),
        )
    if j.kind.startswith("unsupported:"):
        raise UnsupportedElementError(
            f"thumb joint type <{j.kind.split(':', 1)[1]}>",
            file=doc.path,
            key=f"joint {j.name!r}",
            accepted="CustomJoint or PinJoint with one rotation",
        )
    moving = [ta for ta in j.axes if ta.coordinate is not None and not isinstance(ta.function, Constant)]
    if len(moving) != 1 or moving[0].kind != "rotation":
        raise UnsupportedElementError(
            "thumb joint must rotate about exactly one coordinate-driven axis",
            file=doc.path,
            key=f"joint {j.name!r}",
            accepted="one rotation TransformAxis with a LinearFunction of one coordinate; all others Constant 0",
        )
    ta = moving[0]
    assert ta.coordinate is not None  # `moving` holds coordinate-driven axes only
    if not isinstance(ta.function, Linear):
        raise UnsupportedElementError(
            f"thumb joint axis function {type(ta.function).__name__}",
            file=doc.path,
            key=f"joint {j.name!r}/{ta.kind}",
            accepted="LinearFunction",
        )
    for other in j.axes:
        if other is ta:
            continue
        if not (isinstance(other.function, Constant) and other.function.value == 0.0):
            raise UnsupportedElementError(
                "thumb joint has a second non-zero transform axis",
                file=doc.path,
                key=f"joint {j.name!r}",
                accepted="all other TransformAxes Constant 0",
            )
    return j, ThumbAxis(ta.coordinate, ta.axis, ta.function)


def _mat_tuple(R: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(x) for x in row) for row in R)


def _compose_spline(fn: Function, coupler: OsimCoupler | None, file: str, key: str) -> Function:
    """Function of the thumb coordinate: ``fn(scale * coupler(q))``, or ``fn(q)`` without a coupler."""
    if coupler is None:
        return fn
    inner = coupler.function
    if isinstance(fn, Constant):
        return fn
    if not isinstance(fn, Linear):
        raise UnsupportedElementError(
            "a non-linear transform of a coupled coordinate",
            file=file,
            key=key,
            accepted="LinearFunction of a coupler-driven coordinate",
        )
    a, b = fn.slope * coupler.scale, fn.intercept
    if isinstance(inner, SimmSpline):
        return SimmSpline(inner.x, tuple(a * y + b for y in inner.y))
    if isinstance(inner, Linear):
        return Linear(a * inner.slope, a * inner.intercept + b)
    if isinstance(inner, PiecewiseLinear):
        return PiecewiseLinear(inner.x, tuple(a * y + b for y in inner.y))
    if isinstance(inner, Constant):
        return Constant(a * inner.value + b)
    raise UnsupportedElementError(
        f"coupler function {type(inner).__name__}",
        file=file,
        key=key,
        accepted="SimmSpline, NaturalCubicSpline, LinearFunction, PiecewiseLinearFunction",
    )


def _chain_joints(doc: OsimDocument, chain: tuple[str, ...]) -> list[tuple[OsimJoint, ThumbAxis]]:
    """The revolute joint (and its moving axis) of each chain body; thumb coordinates must be independent."""
    base = chain[0]
    if base not in doc.bodies:
        raise ModelFormatError(
            f"missing base body {base!r}", file=doc.path, key=f"body {base!r}", accepted=" -> ".join(chain)
        )
    joints = [_thumb_joint(doc, child, parent) for parent, child in pairwise(chain)]
    for _, ta in joints:
        if ta.coordinate in doc.couplers:
            raise UnsupportedElementError(
                f"thumb coordinate {ta.coordinate!r} is itself driven by a coupler",
                file=doc.path,
                key=f"coordinate {ta.coordinate!r}",
                accepted="independent thumb coordinates",
            )
    return joints


def check_fixed_posture(
    doc: OsimDocument,
    fixed_rad: dict[str, float],
    *,
    chain: tuple[str, ...] = THUMB_CHAIN,
    allow_out_of_range: bool = False,
    key: str = "fixed posture",
    hint: str = "allow_out_of_range=True",
) -> None:
    """Refuse a fixed posture of non-thumb coordinates that names a thumb coordinate or an unknown
    or coupler-driven one, is not finite, or (unless ``allow_out_of_range``) lies outside the
    coordinate's range. ``key`` names where the values came from (``--wrist``), ``hint`` how to
    allow out-of-range values."""
    thumb = set().union(*(doc.joints[c].coordinates for c in chain[1:] if c in doc.joints))
    for name, v in fixed_rad.items():
        if name in thumb:
            raise ModelFormatError(
                f"{name!r} is a thumb coordinate and cannot be fixed",
                file=doc.path,
                key=key,
                accepted="coordinates outside the thumb chain",
            )
        if name not in doc.coordinates:
            raise ModelFormatError(
                f"no coordinate {name!r} in the model",
                file=doc.path,
                key=key,
                accepted=sorted(c for c in doc.coordinates if c not in thumb),
            )
        if name in doc.couplers:
            raise ModelFormatError(
                f"coordinate {name!r} is set by coupler {doc.couplers[name].name!r} and cannot be fixed",
                file=doc.path,
                key=key,
            )
        if not math.isfinite(float(v)):
            raise ModelFormatError(
                f"{name} = {v} is not a finite angle", file=doc.path, key=key, accepted="finite numbers"
            )
        lo, hi = doc.coordinates[name].range
        if not allow_out_of_range and not lo - RANGE_TOLERANCE <= v <= hi + RANGE_TOLERANCE:
            raise ModelFormatError(
                f"{name}={math.degrees(v):g} deg is outside the coordinate's range "
                f"[{math.degrees(lo):g}, {math.degrees(hi):g}] deg",
                file=doc.path,
                key=key,
                accepted=f"angles within the range, or {hint}",
            )


def _driven_coordinates(doc: OsimDocument, thumb_coords: list[str]) -> dict[str, tuple[str, OsimCoupler | None]]:
    """Coordinates whose value follows a thumb coordinate: ``{coordinate: (thumb coordinate, coupler)}``
    (the thumb coordinates themselves with no coupler); a coupler of a coupler is refused."""
    driven: dict[str, tuple[str, OsimCoupler | None]] = {c: (c, None) for c in thumb_coords}
    changed = True
    while changed:
        changed = False
        for dep, cp in doc.couplers.items():
            if dep not in driven and cp.independent in driven:
                root, prev = driven[cp.independent]
                if prev is not None:
                    raise UnsupportedElementError(
                        "a coupler of a coupler of a thumb coordinate",
                        file=doc.path,
                        key=f"CoordinateCouplerConstraint {cp.name!r}",
                        accepted="one coupler between a thumb coordinate and a moving point",
                    )
                driven[dep] = (root, cp)
                changed = True
    return driven


_WRAP_KIND = {"WrapCylinder": "cylinder", "WrapEllipsoid": "ellipsoid", "WrapSphere": "sphere"}


class _ThumbReduction:
    """The state of one reduction: the document at the fixed posture, the chain and the bodies
    collected so far. :func:`reduce_to_thumb` drives it; each method does one job."""

    def __init__(
        self,
        doc: OsimDocument,
        chain: tuple[str, ...],
        joints: list[tuple[OsimJoint, ThumbAxis]],
        fixed: dict[str, float],
    ) -> None:
        self.doc, self.file, self.chain, self.base = doc, doc.path, chain, chain[0]
        self.joints = joints
        self.thumb_coords = [ta.coordinate for _, ta in joints]
        self.fixed = fixed
        self.values = coordinate_values(doc, {**fixed, **{c: 0.0 for c in self.thumb_coords}})
        self.driven = _driven_coordinates(doc, self.thumb_coords)
        self.base_inv = spatial.invert(*ground_transform(doc, self.base, self.values))
        self.chain_moving = set(chain[1:])
        self.src = _sha_short(doc)
        self.bodies: dict[str, Body] = {}
        self.wraps: dict[str, WrapObject] = {}

    # ------------------------------------------------------------------ bodies
    def chain_coords(self, body: str) -> set[str]:
        out: set[str] = set()
        b = body
        while b != "ground" and b in self.doc.joints:
            out.update(self.doc.joints[b].coordinates)
            b = self.doc.joints[b].parent
        return out

    def is_static(self, body: str) -> bool:
        if body in self.chain[1:]:
            return False
        return not (self.chain_coords(body) & set(self.driven))

    def add_chain_bodies(self) -> None:
        for (j, ta), child in zip(self.joints, self.chain[1:], strict=True):
            self.bodies[child] = Body(
                name=child,
                parent=j.parent,
                parent_offset_rotation=_mat_tuple(j.parent_offset[0]),
                parent_offset_m=vec3(j.parent_offset[1]),
                child_offset_rotation=_mat_tuple(j.child_offset[0]),
                child_offset_m=vec3(j.child_offset[1]),
                joint=Joint(
                    j.name,
                    ta.coordinate,
                    vec3(ta.axis / np.linalg.norm(ta.axis)),
                    float(ta.function.slope),
                    float(ta.function.intercept),
                ),
                source=f"{self.src}, joint {j.name!r} ({j.kind}); verbatim",
            )

    def ensure_body(self, name: str, key: str) -> None:
        """Add ``name`` as a body fixed in the base frame or welded to a chain body."""
        doc = self.doc
        if name == self.base or name in self.bodies:
            return
        if name not in doc.bodies:
            raise ModelFormatError(f"missing body {name!r}", file=self.file, key=key, accepted=sorted(doc.bodies))
        if self.is_static(name):
            R, p = spatial.compose(*self.base_inv, *ground_transform(doc, name, self.values))
            posture = ", ".join(f"{k}={math.degrees(v):g} deg" for k, v in sorted(self.fixed.items()))
            self.bodies[name] = Body(
                name=name,
                parent=self.base,
                parent_offset_rotation=_mat_tuple(R),
                parent_offset_m=vec3(p),
                source=f"{self.src}: pose of {name!r} in the {self.base!r} frame at the fixed posture "
                f"({posture or 'file defaults'}; other coordinates at file defaults); derived",
            )
            return
        # Welded (no driven coordinates of its own) below a chain body?
        j = doc.joints.get(name)
        if (
            j is not None
            and not (set(j.coordinates) & set(self.driven))
            and (j.parent in self.chain[1:] or j.parent in self.bodies)
        ):
            self.ensure_body(j.parent, key)
            R, p = joint_transform(doc, j, self.values)
            self.bodies[name] = Body(
                name=name,
                parent=j.parent,
                parent_offset_rotation=_mat_tuple(R),
                parent_offset_m=vec3(p),
                source=f"{self.src}: {name!r} rigidly fixed on {j.parent!r} at the fixed posture; derived",
            )
            return
        raise UnsupportedElementError(
            f"body {name!r} moves with a thumb coordinate in a way the reader cannot represent as a body",
            file=self.file,
            key=key,
            accepted="bodies fixed to the carpus, bodies welded to thumb bones, "
            "translation-only phantom bodies driven by couplers (as moving points)",
        )

    # ------------------------------------------------------------------ path points
    def phantom_point(self, body: str, loc: np.ndarray, key: str) -> PathPoint:
        """A point on a coupler-driven translation-only phantom body, as a moving point on its parent."""
        j = self.doc.joints[body]
        self.ensure_body(j.parent, key)
        if not self.is_static(j.parent) and j.parent not in self.chain[1:]:
            raise UnsupportedElementError(
                f"phantom body {body!r} hangs on a moving non-chain body", file=self.file, key=key
            )
        terms = []
        Rpf, ppf = j.parent_offset
        Rbm, pbm = j.child_offset
        base_loc = ppf + Rpf @ (Rbm.T @ (loc - pbm))
        for ta in j.axes:
            coord = ta.coordinate
            if coord in self.driven:
                if ta.kind != "translation":
                    raise UnsupportedElementError(
                        f"phantom body {body!r} rotates with a thumb coordinate",
                        file=self.file,
                        key=key,
                        accepted="translation-only phantom bodies",
                    )
                root, cp = self.driven[coord]
                fn = _compose_spline(ta.function, cp, self.file, f"{key}/joint {j.name!r}")
                axis = Rpf @ (np.asarray(ta.axis, float) / np.linalg.norm(ta.axis))
                terms.append(MovingTerm(root, vec3(axis), fn))
            else:
                v = float(ta.function(np.array(self.values[coord] if coord else 0.0)))
                if v != 0.0:
                    if ta.kind != "translation":
                        raise UnsupportedElementError(
                            f"phantom body {body!r} has a fixed non-zero rotation", file=self.file, key=key
                        )
                    base_loc = base_loc + v * (Rpf @ (np.asarray(ta.axis, float) / np.linalg.norm(ta.axis)))
        return PathPoint(j.parent, vec3(base_loc), "moving" if terms else "fixed", terms=tuple(terms))

    def moving_point(self, p: OsimPoint, key: str) -> PathPoint:
        """A MovingPathPoint: terms for coordinates that follow the thumb, the rest evaluated."""
        loc = np.array(p.location, dtype=float)
        terms = []
        for k, (coord, fn) in enumerate(p.moving):
            if fn is None:
                continue
            if coord is None or coord not in self.doc.coordinates:
                raise ModelFormatError(
                    f"moving point coordinate {coord!r} does not exist",
                    file=self.file,
                    key=key,
                    accepted=sorted(self.doc.coordinates),
                )
            if coord in self.driven:
                root, cp = self.driven[coord]
                terms.append(MovingTerm(root, tuple(np.eye(3)[k]), _compose_spline(fn, cp, self.file, key)))
                loc[k] = 0.0
            else:
                loc[k] = float(fn(np.array(self.values[coord])))
        if p.body in self.doc.joints and not self.is_static(p.body) and p.body not in self.chain_moving:
            raise UnsupportedElementError("a moving path point on a moving phantom body", file=self.file, key=key)
        self.ensure_body(p.body, key)
        return PathPoint(p.body, vec3(loc), "moving" if terms else "fixed", terms=tuple(terms), name=p.name)

    def point(self, p: OsimPoint, key: str) -> PathPoint | None:
        """The reduced point of ``p`` (None: a conditional point inactive at the fixed posture)."""
        doc, body = self.doc, p.body
        if body not in doc.bodies:
            raise ModelFormatError(
                f"path point on missing body {body!r}", file=self.file, key=key, accepted=sorted(doc.bodies)
            )
        if p.kind == "ConditionalPathPoint":
            assert p.range is not None  # the reader gives every ConditionalPathPoint its range
            if p.coordinate not in doc.coordinates:
                raise ModelFormatError(
                    f"conditional point coordinate {p.coordinate!r} does not exist",
                    file=self.file,
                    key=key,
                    accepted=sorted(doc.coordinates),
                )
            if p.coordinate in self.thumb_coords:
                self.ensure_body(body, key)
                return PathPoint(body, vec3(p.location), "conditional", p.coordinate, p.range, name=p.name)
            if not (p.range[0] <= self.values[p.coordinate] <= p.range[1]):
                return None  # inactive at the fixed posture
            # active at the fixed posture: an ordinary point
        if p.kind == "MovingPathPoint":
            return self.moving_point(p, key)
        if body not in self.chain_moving and body != self.base and not self.is_static(body):
            pt = self.phantom_point(body, np.asarray(p.location, float), key)
            return PathPoint(pt.body, pt.location_m, pt.kind, terms=pt.terms, name=p.name)
        self.ensure_body(body, key)
        return PathPoint(body, vec3(p.location), name=p.name)

    # ------------------------------------------------------------------ wraps and muscles
    def path_wrap(self, obj: str, start: int, end: int, key: str) -> PathWrap | None:
        """The muscle's PathWrap over ``obj``, adding the wrap object (None: the object is inactive)."""
        wo = self.doc.wraps.get(obj)
        if wo is None:
            raise ModelFormatError(
                f"wrap object {obj!r} does not exist", file=self.file, key=key, accepted=sorted(self.doc.wraps)
            )
        if not wo.active:
            return None  # an inactive wrap object is ignored, as OpenSim does
        if wo.kind not in _SUPPORTED_WRAPS:
            raise UnsupportedElementError(
                f"wrap type <{wo.kind}> ({obj!r} on {wo.body!r})",
                file=self.file,
                key=key,
                accepted=", ".join(_SUPPORTED_WRAPS),
            )
        wkey = f"{wo.kind} {obj!r} on body {wo.body!r}"
        sizes = {
            "WrapCylinder": (("radius", wo.radius), ("length", wo.length)),
            "WrapSphere": (("radius", wo.radius),),
            "WrapEllipsoid": tuple((f"dimensions[{i}]", float(d)) for i, d in enumerate(wo.dimensions)),
        }[wo.kind]
        for what, v in sizes:
            if not v > 0:
                raise ModelFormatError(
                    f"{what} = {v:g} must be > 0",
                    file=self.file,
                    key=f"{wkey}/{what}",
                    accepted="a positive size in metres",
                )
        self.ensure_body(wo.body, key)
        if obj not in self.wraps:
            self.wraps[obj] = WrapObject(
                name=obj,
                kind=_WRAP_KIND[wo.kind],
                body=wo.body,
                rotation=_mat_tuple(wo.rotation),
                translation_m=vec3(wo.translation),
                radius_m=float(wo.radius),
                length_m=float(wo.length),
                dimensions_m=vec3(wo.dimensions),
                quadrant=wo.quadrant,
                active=True,
                source=f"{self.src}, {wo.kind} {obj!r} on body {wo.body!r}; verbatim",
            )
        return PathWrap(obj, start, end)

    def muscle(self, mu: OsimMuscle) -> Muscle | None:
        """The reduced muscle (None when it touches no moving thumb body)."""
        if not {p.body for p in mu.points} & self.chain_moving:
            return None
        key_m = f"muscle {mu.name!r}"
        points = [self.point(p, f"{key_m}/path point {i + 1}") for i, p in enumerate(mu.points)]
        pws = [self.path_wrap(obj, start, end, f"{key_m}/PathWrap {obj!r}") for obj, start, end in mu.wraps]
        if mu.max_isometric_force is None:
            raise ModelFormatError(
                f"muscle has no max_isometric_force and no default for <{mu.kind}>",
                file=self.file,
                key=f"{key_m}/max_isometric_force",
                accepted=f"0 < F <= {MAX_FORCE_N:g} N",
            )
        if not 0 < mu.max_isometric_force <= MAX_FORCE_N:
            raise ModelFormatError(
                f"max_isometric_force = {mu.max_isometric_force:g} N is out of range",
                file=self.file,
                key=f"{key_m}/max_isometric_force",
                accepted=f"0 < F <= {MAX_FORCE_N:g} N",
            )
        return Muscle(
            name=mu.name,
            max_isometric_force_N=float(mu.max_isometric_force),
            points=tuple(p for p in points if p is not None),
            wraps=tuple(w for w in pws if w is not None),
            source=f"{self.src}, {mu.kind} {mu.name!r} (path and max_isometric_force)",
            confidence="verbatim",
        )

    def coordinates(self) -> list[Coordinate]:
        """The thumb coordinates (anatomical sign 0: inferred later)."""
        coords = []
        for j, ta in self.joints:
            oc = self.doc.coordinates[ta.coordinate]
            dof = ANATOMICAL_DOF_OF.get(ta.coordinate)
            if dof is None:
                raise ModelFormatError(
                    f"thumb coordinate {ta.coordinate!r} has no known anatomical meaning",
                    file=self.file,
                    key=f"coordinate {ta.coordinate!r}",
                    accepted=sorted(ANATOMICAL_DOF_OF),
                )
            coords.append(
                Coordinate(
                    ta.coordinate,
                    oc.range,
                    dof,
                    0,
                    default_rad=oc.default,
                    source=f"{self.src}, coordinate {ta.coordinate!r} of joint {j.name!r}; range verbatim",
                )
            )
        return coords


def reduce_to_thumb(
    doc: OsimDocument,
    *,
    fixed_coordinates_rad: dict[str, float] | None = None,
    chain: tuple[str, ...] = THUMB_CHAIN,
    tip_location_m: tuple[float, float, float] = DEFAULT_TIP_M,
    tip_source: str = DEFAULT_TIP_SOURCE,
    anatomical_signs: dict[str, int] | None = None,
    allow_out_of_range: bool = False,
) -> ModelSpec:
    """The thumb of ``doc`` as a :class:`ModelSpec` (see the module docstring).

    ``fixed_coordinates_rad`` overrides the fixed posture of coordinates outside the thumb
    (the wrist ``flexion`` and ``deviation`` default to 0, every other one to the file's
    default); a value outside its coordinate's range is refused unless ``allow_out_of_range``.
    ``anatomical_signs`` maps thumb coordinate names to +1/-1 (positive = anatomical
    flexion/abduction or not); those not given are inferred from the muscle geometry by
    :func:`thumbopt.model.thumb.infer_anatomical_signs`. The result passes
    :func:`thumbopt.model.checks.check_spec` before the signs are inferred.
    """
    joints = _chain_joints(doc, chain)
    check_fixed_posture(doc, dict(fixed_coordinates_rad or {}), chain=chain, allow_out_of_range=allow_out_of_range)
    fixed = {c: 0.0 for c in WRIST_COORDINATES if c in doc.coordinates}
    fixed.update({k: float(v) for k, v in (fixed_coordinates_rad or {}).items()})
    red = _ThumbReduction(doc, chain, joints, fixed)
    red.add_chain_bodies()
    muscles = [m for m in (red.muscle(mu) for mu in doc.muscles.values()) if m is not None]
    order = {n: i for i, n in enumerate(THUMB_MUSCLES)}
    muscles.sort(key=lambda m: (order.get(m.name, len(order)), m.name))
    bodies = [red.bodies[b] for b in chain[1:]] + [b for n, b in red.bodies.items() if n not in chain]
    spec = ModelSpec(
        name=doc.model_name or Path(doc.path).stem,
        base_body=chain[0],
        coordinates=tuple(red.coordinates()),
        bodies=tuple(bodies),
        wraps=tuple(red.wraps.values()),
        muscles=tuple(muscles),
        tip_body=chain[-1],
        tip_location_m=vec3(tip_location_m),
        tip_source=tip_source,
        source=f"imported from {red.src} by thumbopt.model.osim (document version {doc.version})",
        fixed_posture_rad=dict(sorted(fixed.items())),
    )
    check_spec(spec, doc.path, signs=False, prefix="thumb model: ")
    return _with_anatomical_signs(spec, anatomical_signs)


def _with_anatomical_signs(spec: ModelSpec, given: dict[str, int] | None) -> ModelSpec:
    """``spec`` with each coordinate's anatomical sign: ``given``, else inferred from the geometry."""
    from dataclasses import replace

    from thumbopt.model.thumb import infer_anatomical_signs  # late import: thumb builds on this module's output

    signs = infer_anatomical_signs(spec)
    signs.update(given or {})
    bad = {k: v for k, v in signs.items() if v not in (-1, 1)}
    if bad:
        raise ModelFormatError(
            f"anatomical signs must be +1 or -1, got {bad}", key="anatomical_signs", accepted="1, -1"
        )
    return replace(spec, coordinates=tuple(replace(c, anatomical_sign=int(signs[c.name])) for c in spec.coordinates))


def load_osim_spec(path: str | Path, **kwargs) -> ModelSpec:
    """Parse ``path`` and reduce it to the thumb (keyword arguments of both functions accepted)."""
    mode = kwargs.pop("missing_transform_function", "auto")
    return reduce_to_thumb(parse_osim(path, missing_transform_function=mode), **kwargs)
