"""Where each intrinsic muscle's fitted points may lie: bodies, anatomical frames, boxes, anchors.

The fit varies two points per muscle: the last point on the origin body and the first point on
the insertion body (the segment between them is the only one that crosses a joint). As in the
seed, these are points of the muscle's *line of action*, not necessarily on bone: connecting
points on the same bodies join them to the bone (a segment within one body has constant length,
so it does not change the moment arms). Each fitted point is parameterized by its coordinates,
in mm, in an *anatomical frame* with axes (palmar, radial, distal), and bounded by a box in those
coordinates (:class:`PointRegion`).

Anatomical frames (:func:`anatomical_frame`):

- **carpal bodies** (fixed in the base frame: trapezium, capitate, thirdmc): the hand's axes with
  the origin at the CMC centre (the origin of the base frame, the trapezium's, on the CMC
  flexion axis), whichever carpal body stores the point. In the Holzbaur 2005 carpal frames +x is
  radial, +y proximal, +z dorsal (read from the model's own tendon positions: the finger flexors
  lie at -z in the carpal tunnel, the index finger's tendons at larger x than the little
  finger's; ``tests/test_pathfit_regions.py`` checks it), so palmar = -z, radial = +x,
  distal = -y.
- **thumb bones** (firstmc, proximal_thumb): the bone's own axes. Origin: the proximal joint
  centre (the body frame's origin in the Holzbaur chain); distal: toward the distal joint centre;
  palmar: the direction a point on the bone moves under anatomical flexion of the *distal* joint
  (MCP for the metacarpal, IP for the proximal phalanx), made perpendicular to the distal axis;
  radial = distal x palmar. These are the thumb's own palmar and radial (the thumb is rotated
  about 90 deg from the hand), the tip frame's convention (there ulnar = -radial).

Bony ends of the path: on a body with a bone proxy (trapezium, first metacarpal, proximal
phalanx) the path is joined to the nearest point of the proxy's surface. The capitate and the
third metacarpal have no mesh here, so the bony origins of the adductor heads are *anchors*
placed from the model's landmarks (:data:`ANCHORS`).

The boxes (:data:`SETUPS`) are the soft-tissue region each muscle occupies between its bony
origin and the thumb (origin side) and around its insertion (insertion side), written from the
anatomy and placed with the model's landmarks (bone proxies, joint centres, tendon points of the
Holzbaur file); they are anatomical judgement, recorded with their reasons. docs/pathfit.md says
how they came about (a first, narrower version confined the points to the bony attachment sites).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from thumbopt.errors import SpecError
from thumbopt.model.spec import ModelSpec, vec3
from thumbopt.pathfit.proxies import ProxySet

#: Rows: the body-frame components of palmar, radial, distal; i.e. palmar = -z, radial = +x,
#: distal = -y. As a matrix with columns (palmar, radial, distal) in the body frame: CARPAL_AXES.T.
CARPAL_AXES = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]).T


@dataclass(frozen=True)
class AnatomicalFrame:
    """Origin (m) and rotation (columns palmar, radial, distal) of an anatomical frame in ``body``."""

    body: str
    kind: str  # "carpal" or "bone"
    origin_m: tuple[float, float, float]
    rotation: tuple[tuple[float, float, float], ...]
    source: str

    def to_body(self, u_mm: np.ndarray) -> np.ndarray:
        """Body-frame points (..., 3) m from anatomical coordinates (..., 3) mm."""
        return np.asarray(self.origin_m) + np.asarray(u_mm, dtype=float) @ np.asarray(self.rotation).T * 1e-3

    def from_body(self, x_m: np.ndarray) -> np.ndarray:
        """Anatomical coordinates (..., 3) mm of body-frame points (..., 3) m."""
        return (np.asarray(x_m, dtype=float) - np.asarray(self.origin_m)) @ np.asarray(self.rotation) * 1e3


@dataclass(frozen=True)
class PointRegion:
    """A box (mm; palmar, radial, distal in the anatomical frame of ``body``) for one fitted point."""

    body: str
    lower_mm: tuple[float, float, float]
    upper_mm: tuple[float, float, float]
    rationale: str


@dataclass(frozen=True)
class Anchor:
    """A bony origin placed from landmarks: mean of ``landmarks`` + ``offset_mm`` (body frame)."""

    body: str
    landmarks: tuple[str, ...]
    offset_mm: tuple[float, float, float]
    rationale: str

    def location_m(self, proxies: ProxySet) -> np.ndarray:
        pts = []
        for name in self.landmarks:
            lm = proxies.landmark(name)
            if lm.body != self.body:
                raise SpecError(
                    f"landmark {name!r} is on {lm.body!r}, not {self.body!r}",
                    file=proxies.file,
                    key=f"landmark {name!r}",
                )
            pts.append(lm.location_m)
        return np.mean(np.asarray(pts, dtype=float), axis=0) + 1e-3 * np.asarray(self.offset_mm)


@dataclass(frozen=True)
class MuscleSetup:
    """The fitted points of one intrinsic muscle and how its path reaches the bone."""

    muscle: str
    origin: PointRegion
    insertion: PointRegion
    rationale: str
    origin_anchor: Anchor | None = None  # None: the nearest point of the origin body's bone proxy


#: Bony origins of the adductor heads (the capitate and 3rd metacarpal have no mesh here).
ANCHORS = {
    "ADPt": Anchor(
        "thirdmc",
        ("MCP3 centre",),
        (0.0, 10.0, -6.0),
        "palmar ridge of the distal 3rd metacarpal (Pearlman's eyehook for ADDt: distal palmar 3rd "
        "metacarpal): 10 mm proximal of the MCP3 joint centre (+y) and 6 mm palmar of it (-z), "
        "about the radius of a metacarpal head",
    ),
    "ADPo": Anchor(
        "capitate",
        tuple(f"{m} tendon at the capitate" for m in ("FDPL", "FDPR", "FDPM", "FDPI")),
        (0.0, 0.0, 3.0),
        "palmar surface of the capitate (Pearlman routed ADDo via the capitate): the floor of the carpal "
        "tunnel, 3 mm dorsal (+z) of the mean of the four deep flexor tendons where they cross the "
        "capitate (a tendon's radius)",
    ),
}

_THENAR = (
    "the thenar eminence between the carpus and the thumb: palmar of the CMC centre (0-25 mm), from "
    "15 mm ulnar (the flexor retinaculum) to 25 mm radial, 10 mm proximal to 30 mm distal"
)
_WEB = (
    "the palm and first web space between the 3rd metacarpal and the thumb, where the adductor lies: "
    "15 mm dorsal to 20 mm palmar of the CMC centre, 20 mm ulnar to 25 mm radial, 0-55 mm distal (the 3rd "
    "metacarpal head is 61 mm distal)"
)

SETUPS: dict[str, MuscleSetup] = {
    "APB": MuscleSetup(
        "APB",
        PointRegion("trapezium", (0.0, -15.0, -10.0), (25.0, 25.0, 30.0), _THENAR),
        PointRegion(
            "proximal_thumb",
            (-10.0, 0.0, -12.0),
            (12.0, 15.0, 12.0),
            "radial side of the base of the proximal phalanx and the radial slip to the extensor hood: "
            "radial half, 12 mm either side of the MCP centre along the bone",
        ),
        "origin (flexor retinaculum, scaphoid tubercle, trapezium ridge) on the carpus, joined to the trapezium "
        "proxy; insertion on the proximal phalanx: crosses CMC and MCP",
    ),
    "FPB": MuscleSetup(
        "FPB",
        PointRegion("trapezium", (0.0, -15.0, -10.0), (25.0, 25.0, 30.0), _THENAR),
        PointRegion(
            "proximal_thumb",
            (0.0, -3.0, -12.0),
            (15.0, 12.0, 12.0),
            "radial sesamoid and the radial palmar base of the proximal phalanx: palmar, mostly radial",
        ),
        "origin (flexor retinaculum, trapezium tubercle) on the carpus, joined to the trapezium proxy; insertion "
        "on the proximal phalanx: crosses CMC and MCP",
    ),
    "OPP": MuscleSetup(
        "OPP",
        PointRegion("trapezium", (0.0, -15.0, -10.0), (25.0, 25.0, 30.0), _THENAR),
        PointRegion(
            "firstmc",
            (-4.0, -2.0, 5.0),
            (15.0, 15.0, 38.0),
            "the radial border and radial half of the palmar surface of the first metacarpal shaft, base "
            "(5 mm) to head (the MCP centre is 35.9 mm distal)",
        ),
        "origin (flexor retinaculum, trapezium tubercle) on the carpus, joined to the trapezium proxy; insertion "
        "on the first metacarpal: crosses the CMC only",
    ),
    "ADPo": MuscleSetup(
        "ADPo",
        PointRegion("capitate", (-15.0, -20.0, 0.0), (20.0, 25.0, 55.0), _WEB),
        PointRegion(
            "proximal_thumb",
            (-8.0, -15.0, -12.0),
            (15.0, 0.0, 12.0),
            "ulnar sesamoid, ulnar base of the proximal phalanx and the extensor hood: ulnar half",
        ),
        "origin on the capitate (anchor), insertion on the proximal phalanx: crosses CMC and MCP",
        ANCHORS["ADPo"],
    ),
    "ADPt": MuscleSetup(
        "ADPt",
        PointRegion("thirdmc", (-15.0, -20.0, 0.0), (20.0, 25.0, 55.0), _WEB),
        PointRegion(
            "proximal_thumb",
            (-8.0, -15.0, -12.0),
            (15.0, 0.0, 12.0),
            "ulnar sesamoid, ulnar base of the proximal phalanx and the extensor hood: ulnar half",
        ),
        "origin on the 3rd metacarpal (anchor), insertion on the proximal phalanx: crosses CMC and MCP",
        ANCHORS["ADPt"],
    ),
}


def setup(muscle: str) -> MuscleSetup:
    try:
        return SETUPS[muscle]
    except KeyError:
        raise SpecError(f"no path-fit setup for muscle {muscle!r}", key="muscle", accepted=list(SETUPS)) from None


def _body_in_base(spec: ModelSpec, body: str) -> tuple[np.ndarray, np.ndarray]:
    """(R, p) of a carpal body (fixed, no joint on its way to the base) in the base frame."""
    R, p = np.eye(3), np.zeros(3)
    by = {b.name: b for b in spec.bodies}
    chain = []
    while body != spec.base_body:
        b = by[body]
        chain.append(b)
        body = b.parent
    for b in reversed(chain):
        Rpf, ppf = np.asarray(b.parent_offset_rotation), np.asarray(b.parent_offset_m)
        Rbm, pbm = np.asarray(b.child_offset_rotation), np.asarray(b.child_offset_m)
        Rb = Rpf @ Rbm.T
        pb = ppf - Rb @ pbm
        p = p + R @ pb
        R = R @ Rb
    return R, p


def anatomical_frame(spec: ModelSpec, body: str) -> AnatomicalFrame:
    """The anatomical frame of ``body`` (see the module docstring)."""
    if body == spec.base_body or not _moves(spec, body):
        if body != spec.base_body:
            spec.body(body)  # ModelFormatError naming the body if missing
        R, p = _body_in_base(spec, body) if body != spec.base_body else (np.eye(3), np.zeros(3))
        origin = -R.T @ p  # the base origin (CMC centre) in this body's frame
        rot = R.T @ CARPAL_AXES  # palmar, radial, distal of the base frame, in this body's frame
        return AnatomicalFrame(
            body,
            "carpal",
            vec3(origin),
            tuple(vec3(r) for r in rot),
            "hand axes of the Holzbaur 2005 carpal frame (+x radial, +y proximal, +z dorsal), origin at "
            f"the CMC centre (origin of {spec.base_body!r})",
        )
    b = spec.body(body)
    children = [(c, c.joint) for c in spec.bodies if c.parent == body and c.joint is not None]
    if len(children) != 1:
        raise SpecError(
            f"body {body!r} needs exactly one child joint for an anatomical frame",
            key=f"body {body!r}",
            accepted="a thumb bone of the chain with a distal joint",
        )
    child, joint = children[0]
    origin = np.array(b.child_offset_m, dtype=float)  # the proximal joint centre in the body frame
    d = np.asarray(child.parent_offset_m, dtype=float) - origin
    d /= np.linalg.norm(d)
    coord = spec.coordinate(joint.coordinate)
    axis = np.asarray(child.parent_offset_rotation) @ np.asarray(joint.axis, dtype=float)
    axis = axis / np.linalg.norm(axis) * np.sign(joint.slope) * coord.anatomical_sign  # anatomical flexion
    palmar = np.cross(axis, d)
    palmar -= palmar @ d * d
    palmar /= np.linalg.norm(palmar)
    radial = np.cross(d, palmar)
    R = np.stack([palmar, radial, d], axis=1)
    return AnatomicalFrame(
        body,
        "bone",
        vec3(origin),
        tuple(vec3(r) for r in R),
        f"origin at the proximal joint centre of {body!r}; distal toward joint {joint.name!r}; "
        f"palmar = motion under anatomical flexion of {joint.coordinate!r}",
    )


def _moves(spec: ModelSpec, body: str) -> bool:
    by = {b.name: b for b in spec.bodies}
    while body in by:
        if by[body].joint is not None:
            return True
        body = by[body].parent
    return False
