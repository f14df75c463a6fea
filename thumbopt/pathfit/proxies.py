"""Bone proxies: one capsule per thumb bone, derived from the Holzbaur 2005 bone meshes.

A capsule is the set of points within ``radius_m`` of the segment ``axis_start_m`` ->
``axis_end_m`` (body frame, m). The numbers shipped in ``thumbopt/data/bone_proxies.toml`` are
what :func:`derive_capsule` gives for the meshes of ``../shared/reference/model/geometry``
(``trapezium.vtp``, ``1mc.vtp``, ``thumbprox.vtp``, ``thumbdist.vtp``; ASCII VTK XML, vertices
under ``Piece/Points/DataArray``, in m in the frame of the body that names the mesh in
``Stanford_VA_upper_limb_model_0.osim``; scale factors 1). The derivation:

1. axis: the principal axis (largest eigenvalue) of the covariance of the mesh vertices, through
   their centroid;
2. radius: the largest distance of a vertex from that line;
3. segment ends: as close together as keeps every vertex inside the capsule (vertex i at axial
   position s_i and distance rho_i needs the near end within sqrt(r^2 - rho_i^2) of s_i).

So the capsule is the smallest one about that axis that contains the whole mesh (a capsule is
convex, so containing the vertices means containing every triangle): a path that clears the
capsule cannot cut the bone mesh. It is conservative: the shaft of a long bone is thinner than
its ends, and the capsule's radius is set by the widest part.

The end nearer the body frame's origin is ``axis_start_m``. :func:`derive_proxies` re-derives the
file's numbers from the meshes (a test compares them when ``../shared`` is present).

The file carries every length at a resolution of 1e-12 m (:data:`DECIMALS_M`): the axis ends
rounded to it, then the radius recomputed for the rounded ends and rounded *up* to it, so the
written capsule still contains every vertex. The meshes give their vertices to 1e-6 m; the float
noise of the derivation is below 1e-16 m (measured with the vertices in other orders and other
OpenBLAS/numpy kernels), so the file comes out the same on any machine except when a number falls
within that noise of a rounding boundary (odds of order 1e-5 per number).

Geometry helpers (vectorized over leading axes): :func:`segment_segment_distance`,
:func:`closest_point_on_capsule`, :func:`segment_hits_triangles` (exact segment-triangle
intersection, used to check fitted paths against the meshes themselves).
"""

from __future__ import annotations

import hashlib
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from thumbopt.errors import InputError, SpecError
from thumbopt.model.spec import Vec3, vec3

PROXY_FILE = "bone_proxies.toml"
PROXY_FORMAT = "thumbopt-bone-proxies-1"
#: Decimals of the lengths (m) written to the proxy file: a resolution of 1e-12 m (module docstring).
DECIMALS_M = 12
#: Decimals of the rotation entries written to the proxy file.
DECIMALS_ROTATION = 12
#: Mesh file and model body of each thumb bone (Stanford_VA_upper_limb_model_0.osim geometry_files).
BONE_MESHES = (
    ("trapezium", "trapezium", "trapezium.vtp"),
    ("first_metacarpal", "firstmc", "1mc.vtp"),
    ("proximal_phalanx", "proximal_thumb", "thumbprox.vtp"),
    ("distal_phalanx", "distal_thumb", "thumbdist.vtp"),
)


@dataclass(frozen=True)
class CapsuleProxy:
    """A bone as a capsule fixed to ``body``: points within ``radius_m`` of the axis segment."""

    bone: str
    body: str
    axis_start_m: tuple[float, float, float]
    axis_end_m: tuple[float, float, float]
    radius_m: float
    mesh: str = ""
    mesh_sha256: str = ""
    n_vertices: int = 0
    source: str = ""

    @property
    def length_m(self) -> float:
        """Axis segment length (the capsule is this plus two radii long)."""
        return float(np.linalg.norm(np.subtract(self.axis_end_m, self.axis_start_m)))


@dataclass(frozen=True)
class FixedBody:
    """A body rigidly fixed to ``parent`` that the fit may use (e.g. the third metacarpal)."""

    name: str
    parent: str
    parent_offset_m: tuple[float, float, float]
    source: str
    parent_offset_rotation: tuple[tuple[float, ...], ...] = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class Landmark:
    """A named point on a body (m), with its source."""

    name: str
    body: str
    location_m: tuple[float, float, float]
    source: str


@dataclass(frozen=True)
class ProxySet:
    """The contents of ``bone_proxies.toml``."""

    proxies: tuple[CapsuleProxy, ...]
    fixed_bodies: tuple[FixedBody, ...]
    landmarks: tuple[Landmark, ...]
    derivation: str
    file: str = ""

    def proxy(self, bone: str) -> CapsuleProxy:
        for p in self.proxies:
            if p.bone == bone:
                return p
        raise InputError(f"no bone proxy {bone!r}", key="bone", accepted=[p.bone for p in self.proxies])

    def on_body(self, body: str) -> tuple[CapsuleProxy, ...]:
        return tuple(p for p in self.proxies if p.body == body)

    def landmark(self, name: str) -> Landmark:
        for lm in self.landmarks:
            if lm.name == name:
                return lm
        raise InputError(f"no landmark {name!r}", key="landmark", accepted=[lm.name for lm in self.landmarks])


# ============================================================================ meshes
@dataclass(frozen=True)
class Mesh:
    """Vertices (n, 3) m and triangles (k, 3) vertex indices of a VTK PolyData file."""

    vertices: np.ndarray
    triangles: np.ndarray
    sha256: str
    path: str


def _data_text(el: ET.Element, path: Path, key: str) -> str:
    """The text of a DataArray element; an empty element is an InputError."""
    if el.text is None:
        raise InputError("an empty DataArray", file=str(path), key=key, accepted="ASCII VTK XML PolyData")
    return el.text


def read_vtp(path: str | Path) -> Mesh:
    """Read an ASCII VTK XML PolyData file (points and polygons; polygons fanned to triangles)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("mesh file not found", file=str(path)) from None
    try:
        root = ET.fromstring(raw)
    except ET.ParseError as exc:
        raise InputError(f"not XML: {exc}", file=str(path)) from None
    da = root.find(".//Piece/Points/DataArray")
    if da is None or da.get("format", "ascii") != "ascii":
        raise InputError(
            "no ASCII Piece/Points/DataArray",
            file=str(path),
            key="Piece/Points/DataArray",
            accepted="ASCII VTK XML PolyData",
        )
    v = np.array(_data_text(da, path, "Piece/Points/DataArray").split(), dtype=float)
    if v.size % 3:
        raise InputError("point count is not a multiple of 3", file=str(path), key="Piece/Points/DataArray")
    verts = v.reshape(-1, 3)
    tris = np.zeros((0, 3), dtype=int)
    polys = root.find(".//Piece/Polys")
    if polys is not None:
        arrays = {a.get("Name"): a for a in polys.findall("DataArray")}
        if "connectivity" in arrays and "offsets" in arrays:
            conn = np.array(_data_text(arrays["connectivity"], path, "Piece/Polys/connectivity").split(), dtype=int)
            offs = np.array(_data_text(arrays["offsets"], path, "Piece/Polys/offsets").split(), dtype=int)
            starts = np.concatenate([[0], offs[:-1]])
            out = []
            for s, e in zip(starts, offs, strict=True):
                for k in range(s + 1, e - 1):
                    out.append((conn[s], conn[k], conn[k + 1]))
            tris = np.array(out, dtype=int).reshape(-1, 3)
    return Mesh(verts, tris, hashlib.sha256(raw).hexdigest(), str(path))


def point_segment_distance(x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances (...,) of points x (..., 3) from the segment a-b (3,)."""
    ab = b - a
    t = np.clip(((x - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    return np.linalg.norm(x - (a + t[..., None] * ab), axis=-1)


def derive_capsule(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(axis_start, axis_end, radius): the smallest capsule about the vertices' principal axis
    that contains every vertex (see the module docstring)."""
    P = np.asarray(vertices, dtype=float)
    c = P.mean(axis=0)
    _w, V = np.linalg.eigh(np.cov((P - c).T))
    axis = V[:, -1]
    s = (P - c) @ axis
    rho = np.linalg.norm((P - c) - s[:, None] * axis, axis=1)
    r = float(rho.max())
    reach = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
    lo = float(np.min(s + reach))
    hi = float(np.max(s - reach))
    if lo > hi:  # a short, fat cloud: a sphere about the middle still needs every vertex inside
        lo = hi = 0.5 * (lo + hi)
        r = float(np.max(np.linalg.norm(P - (c + lo * axis), axis=1)))
    a, b = c + lo * axis, c + hi * axis
    if np.linalg.norm(a) > np.linalg.norm(b):
        a, b = b, a
    return a, b, r


def _rounded(v, decimals: int = DECIMALS_M) -> Vec3:
    """The three numbers of ``v`` rounded to ``decimals`` (no negative zero)."""
    return vec3(round(float(x), decimals) + 0.0 for x in v)


def written_capsule(vertices: np.ndarray, a: np.ndarray, b: np.ndarray) -> tuple[tuple, tuple, float]:
    """The capsule a-b as the file carries it: ends rounded to :data:`DECIMALS_M`, the radius the
    largest vertex distance from the rounded segment, rounded up (so every vertex stays inside)."""
    a_w, b_w = _rounded(a), _rounded(b)
    r = float(point_segment_distance(np.asarray(vertices, dtype=float), np.array(a_w), np.array(b_w)).max())
    scale = 10.0**DECIMALS_M
    return a_w, b_w, math.ceil(r * scale) / scale


def derive_proxies(geometry_dir: str | Path) -> tuple[CapsuleProxy, ...]:
    """Capsule proxies of the thumb bones from the meshes in ``geometry_dir`` (:data:`BONE_MESHES`),
    at the file's resolution (:func:`written_capsule`)."""
    out = []
    for bone, body, fname in BONE_MESHES:
        mesh = read_vtp(Path(geometry_dir) / fname)
        a, b, r = written_capsule(mesh.vertices, *derive_capsule(mesh.vertices)[:2])
        out.append(
            CapsuleProxy(
                bone=bone,
                body=body,
                axis_start_m=a,
                axis_end_m=b,
                radius_m=r,
                mesh=fname,
                mesh_sha256=mesh.sha256,
                n_vertices=len(mesh.vertices),
                source=(
                    f"derived by thumbopt.pathfit.proxies.derive_capsule from geometry/{fname} (Holzbaur 2005 mesh, "
                    f"sha256 {mesh.sha256[:12]}, {len(mesh.vertices)} vertices, {body} frame): principal axis of the "
                    "vertices through their centroid; radius = the largest vertex distance from that line; the segment "
                    "ends as close together as keeps every vertex inside (smallest enclosing capsule about that axis); "
                    "ends rounded to 1e-12 m, radius rounded up to it"
                ),
            )
        )
    return tuple(out)


# ============================================================================ the data file
def default_proxy_path() -> Path:
    return Path(str(resources.files("thumbopt.data").joinpath(PROXY_FILE)))


def _vec3(d: dict, key: str, where: str, file: str) -> tuple[float, float, float]:
    v = d.get(key)
    if not isinstance(v, list) or len(v) != 3 or not all(isinstance(x, (int, float)) for x in v):
        raise SpecError("expected a list of 3 numbers", file=file, key=f"{where}.{key}")
    return vec3(v)


def _str(d: dict, key: str, where: str, file: str, default: str | None = None) -> str:
    v = d.get(key, default)
    if not isinstance(v, str):
        raise SpecError("expected a string", file=file, key=f"{where}.{key}")
    return v


def load_proxies(path: str | Path | None = None) -> ProxySet:
    """Read ``bone_proxies.toml`` (default: the packaged file); SpecError names file and key."""
    path = Path(path) if path is not None else default_proxy_path()
    file = str(path)
    from thumbopt.files import load_toml

    d, _ = load_toml(path, what="bone proxy file", error=SpecError)
    if d.get("format") != PROXY_FORMAT:
        raise SpecError(
            f"not a bone proxy file (format = {d.get('format')!r})", file=file, key="format", accepted=PROXY_FORMAT
        )
    der = d.get("derivation", {})
    proxies = []
    for i, p in enumerate(d.get("proxy", [])):
        w = f"proxy[{i}]"
        r = p.get("radius_m")
        if not isinstance(r, (int, float)) or not r > 0:
            raise SpecError("radius_m must be a positive number", file=file, key=f"{w}.radius_m")
        proxies.append(
            CapsuleProxy(
                bone=_str(p, "bone", w, file),
                body=_str(p, "body", w, file),
                axis_start_m=_vec3(p, "axis_start_m", w, file),
                axis_end_m=_vec3(p, "axis_end_m", w, file),
                radius_m=float(r),
                mesh=_str(p, "mesh", w, file, ""),
                mesh_sha256=_str(p, "mesh_sha256", w, file, ""),
                n_vertices=int(p.get("n_vertices", 0)),
                source=_str(p, "source", w, file, ""),
            )
        )
    fixed = []
    for i, b in enumerate(d.get("fixed_body", [])):
        w = f"fixed_body[{i}]"
        rot = b.get("parent_offset_rotation", [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
        try:
            R = np.array(rot, dtype=float)
        except (TypeError, ValueError):
            R = np.zeros(0)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9):
            raise SpecError("expected a 3x3 rotation matrix", file=file, key=f"{w}.parent_offset_rotation")
        fixed.append(
            FixedBody(
                _str(b, "name", w, file),
                _str(b, "parent", w, file),
                _vec3(b, "parent_offset_m", w, file),
                _str(b, "source", w, file, ""),
                tuple(tuple(float(x) for x in r) for r in R),
            )
        )
    marks = []
    for i, m in enumerate(d.get("landmark", [])):
        w = f"landmark[{i}]"
        marks.append(
            Landmark(
                _str(m, "name", w, file),
                _str(m, "body", w, file),
                _vec3(m, "location_m", w, file),
                _str(m, "source", w, file, ""),
            )
        )
    return ProxySet(tuple(proxies), tuple(fixed), tuple(marks), _str(der, "method", "derivation", file, ""), file)


#: Bodies the fit may use that the reduced model need not have, with the joint that fixes them
#: (child body, parent body) in Stanford_VA_upper_limb_model_0.osim.
FIXED_BODIES = (("thirdmc", "capitate"),)
#: Joint-centre landmarks: (name, body, child body whose joint centre it is).
LANDMARKS = (("MCP3 centre", "thirdmc", "3proxph"),)
#: Muscle-point landmarks: (name, muscle, 0-based point index, body): the deep finger flexor
#: tendons where they cross the capitate (the floor of the carpal tunnel).
POINT_LANDMARKS = tuple((f"{m} tendon at the capitate", m, 2, "capitate") for m in ("FDPL", "FDPR", "FDPM", "FDPI"))


def derive_fixed_bodies(osim_path: str | Path) -> tuple[tuple[FixedBody, ...], tuple[Landmark, ...]]:
    """The third metacarpal (welded to the capitate) and its MCP joint centre, from the .osim."""
    from thumbopt.model.osim import parse_osim

    doc = parse_osim(osim_path)
    name = Path(doc.path).name
    bodies = []
    for child, parent in FIXED_BODIES:
        j = doc.joints.get(child)
        if j is None or j.parent != parent or j.coordinates:
            raise InputError(
                f"expected {child!r} fixed to {parent!r} by a joint without coordinates",
                file=str(osim_path),
                key=f"joint of {child!r}",
            )
        R, p = j.parent_offset
        Rb, pb = j.child_offset
        Rc = R @ Rb.T
        pc = p - Rc @ pb
        bodies.append(
            FixedBody(
                child,
                parent,
                _rounded(pc),
                f"{name} (sha256 {doc.sha256[:12]}): {j.kind} {j.name!r} ({parent} -> {child}); verbatim",
                tuple(_rounded(r, DECIMALS_ROTATION) for r in Rc),
            )
        )
    marks = []
    for lname, body, child in LANDMARKS:
        j = doc.joints.get(child)
        if j is None or j.parent != body:
            raise InputError(
                f"expected a joint from {body!r} to {child!r}", file=str(osim_path), key=f"joint of {child!r}"
            )
        marks.append(
            Landmark(
                lname,
                body,
                _rounded(j.parent_offset[1]),
                f"{name} (sha256 {doc.sha256[:12]}): centre of joint {j.name!r} ({body} -> {child}); verbatim",
            )
        )
    for lname, muscle, k, body in POINT_LANDMARKS:
        mu = doc.muscles.get(muscle)
        if mu is None or len(mu.points) <= k or mu.points[k].body != body:
            raise InputError(
                f"expected point {k + 1} of {muscle} on {body!r}", file=str(osim_path), key=f"muscle {muscle!r}"
            )
        marks.append(
            Landmark(
                lname,
                body,
                _rounded(mu.points[k].location),
                f"{name} (sha256 {doc.sha256[:12]}): path point {k + 1} of {muscle} ({body}); verbatim",
            )
        )
    return tuple(bodies), tuple(marks)


def proxy_file_text(geometry_dir: str | Path, osim_path: str | Path) -> str:
    """The text of ``bone_proxies.toml`` derived from the meshes and the .osim file."""
    import tomli_w

    proxies = derive_proxies(geometry_dir)
    bodies, marks = derive_fixed_bodies(osim_path)
    doc = {
        "format": PROXY_FORMAT,
        "derivation": {"method": DERIVATION},
        "proxy": [
            {
                "bone": p.bone,
                "body": p.body,
                "axis_start_m": list(p.axis_start_m),
                "axis_end_m": list(p.axis_end_m),
                "radius_m": p.radius_m,
                "mesh": p.mesh,
                "mesh_sha256": p.mesh_sha256,
                "n_vertices": p.n_vertices,
                "source": p.source,
            }
            for p in proxies
        ],
        "fixed_body": [
            {
                "name": b.name,
                "parent": b.parent,
                "parent_offset_m": list(b.parent_offset_m),
                "parent_offset_rotation": [list(r) for r in b.parent_offset_rotation],
                "source": b.source,
            }
            for b in bodies
        ],
        "landmark": [
            {"name": m.name, "body": m.body, "location_m": list(m.location_m), "source": m.source} for m in marks
        ],
    }
    header = (
        [
            "thumbopt bone proxies: one capsule per thumb bone (points within radius_m of the segment",
            "axis_start_m -> axis_end_m, body frame, m), for the intrinsic path fit (docs/pathfit.md).",
            "Generated; do not edit by hand. Re-derive with:",
            (
                "  thumbopt pathfit proxies ../shared/reference/model/geometry "
                "../shared/reference/model/Stanford_VA_upper_limb_model_0.osim -o thumbopt/data/bone_proxies.toml"
            ),
            "Derivation (thumbopt.pathfit.proxies.derive_capsule):",
        ]
        + ["  " + line for line in DERIVATION.split("; ")]
        + [
            "fixed_body: bodies the fit may use that the reduced model may lack (the third metacarpal);",
            "landmark: named points used to place the fit's boxes (thumbopt/pathfit/regions.py).",
        ]
    )
    return "".join(f"# {h}\n" for h in header) + "\n" + tomli_w.dumps(doc)


DERIVATION = (
    "vertices of the Holzbaur 2005 mesh (ASCII VTK XML, Piece/Points/DataArray, m, in the frame of the body that "
    "names the mesh in Stanford_VA_upper_limb_model_0.osim, scale factors 1); axis = principal axis (largest "
    "eigenvalue of the vertex covariance) through the vertex centroid; radius = the largest vertex distance from "
    "that line; segment ends as close together as keeps every vertex inside: the smallest capsule about that axis "
    "that contains the mesh, so a path clear of the capsule cannot cut the bone mesh (conservative at the shaft); "
    "lengths written at 1e-12 m: the ends rounded to it, the radius for the rounded ends rounded up to it"
)


# ============================================================================ geometry
def segment_segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Shortest distance (...,) between segments p1-q1 and p2-q2 (..., 3), broadcasting.

    Closest points of two segments (Ericson, Real-Time Collision Detection, 5.1.9), with the
    degenerate cases (a segment of zero length, parallel segments) handled.
    """
    p1, q1, p2, q2 = (np.asarray(v, dtype=float) for v in (p1, q1, p2, q2))
    d1 = q1 - p1
    d2 = q2 - p2
    r = p1 - p2
    a = np.sum(d1 * d1, axis=-1)
    e = np.sum(d2 * d2, axis=-1)
    f = np.sum(d2 * r, axis=-1)
    c = np.sum(d1 * r, axis=-1)
    b = np.sum(d1 * d2, axis=-1)
    eps = 1e-30
    a_ok = a > eps
    e_ok = e > eps
    a_safe = np.where(a_ok, a, 1.0)
    e_safe = np.where(e_ok, e, 1.0)
    denom = a * e - b * b
    general = a_ok & e_ok
    s = np.where(
        general & (denom > 1e-14 * a * e), np.clip((b * f - c * e) / np.where(denom > 0, denom, 1.0), 0.0, 1.0), 0.0
    )
    t = np.where(e_ok, (b * s + f) / e_safe, 0.0)
    # t outside [0, 1]: clamp t and recompute s for the clamped t
    s = np.where(general & (t < 0.0), np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(general & (t > 1.0), np.clip((b - c) / a_safe, 0.0, 1.0), s)
    t = np.clip(t, 0.0, 1.0)
    # degenerate segments: a point against a segment, or two points
    s = np.where(a_ok & ~e_ok, np.clip(-c / a_safe, 0.0, 1.0), s)
    s = np.where(~a_ok, 0.0, s)
    t = np.where(~a_ok & e_ok, np.clip(f / e_safe, 0.0, 1.0), t)
    c1 = p1 + s[..., None] * d1
    c2 = p2 + t[..., None] * d2
    return np.linalg.norm(c1 - c2, axis=-1)


def closest_point_on_capsule(x: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> np.ndarray:
    """The point of the capsule's surface nearest to x (..., 3) (x outside or on the capsule)."""
    x = np.asarray(x, dtype=float)
    ab = b - a
    t = np.clip(((x - a) @ ab) / float(ab @ ab), 0.0, 1.0)
    foot = a + t[..., None] * ab
    d = x - foot
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    return foot + radius * d / np.where(n > 0, n, 1.0)


def segment_hits_triangles(
    p: np.ndarray, q: np.ndarray, vertices: np.ndarray, triangles: np.ndarray, eps: float = 1e-12
) -> np.ndarray:
    """(N,) bool: does segment p-q (N, 3) cross any triangle of the mesh (Moller-Trumbore)?"""
    p = np.atleast_2d(np.asarray(p, dtype=float))
    q = np.atleast_2d(np.asarray(q, dtype=float))
    v0 = vertices[triangles[:, 0]]
    e1 = vertices[triangles[:, 1]] - v0
    e2 = vertices[triangles[:, 2]] - v0
    out = np.zeros(p.shape[0], dtype=bool)
    for i in range(p.shape[0]):
        d = q[i] - p[i]
        h = np.cross(d, e2)
        a = np.einsum("kj,kj->k", e1, h)
        ok = np.abs(a) > eps
        f = np.where(ok, 1.0 / np.where(ok, a, 1.0), 0.0)
        s = p[i] - v0
        u = f * np.einsum("kj,kj->k", s, h)
        qq = np.cross(s, e1)
        v = f * (qq @ d)
        t = f * np.einsum("kj,kj->k", e2, qq)
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
        out[i] = bool(hit.any())
    return out
