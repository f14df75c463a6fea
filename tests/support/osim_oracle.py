"""OpenSim 4.6 as a test oracle (test extra only; the library never imports opensim).

OpenSim 4 reads a CustomJoint TransformAxis that names a coordinate but has no function as
``Constant(0)``; OpenSim 1.9 (and the SIMM originals it was converted from) meant the identity.
:func:`patched_legacy_copy` writes a copy of a 1.9 file with those functions made explicit
(``LinearFunction 1 0``), so OpenSim 4.6 evaluates the model the way its SIMM original defines it.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

IDENTITY = "<function><LinearFunction><coefficients> 1 0 </coefficients></LinearFunction></function>"


def patched_legacy_copy(src: Path, dst: Path) -> Path:
    text = Path(src).read_text(encoding="utf-8")

    def fix(m: re.Match) -> str:
        block = m.group(0)
        if "<coordinates>" in block and "<function" not in block and re.search(r"<coordinates>\s*\S", block):
            block = block.replace("</TransformAxis>", IDENTITY + "</TransformAxis>")
        return block

    text = re.sub(r"<TransformAxis\b.*?</TransformAxis>", fix, text, flags=re.S)
    dst.write_text(text, encoding="utf-8")
    return dst


class Oracle:
    """Moment arms and lengths from OpenSim 4.6 for one model file."""

    def __init__(self, path: Path) -> None:
        import opensim as osim

        osim.Logger.setLevelString("error")
        self.osim = osim
        self.model = osim.Model(str(path))
        self.state = self.model.initSystem()
        self.coords = self.model.getCoordinateSet()

    def set(self, values: dict[str, float]) -> None:
        for name, v in values.items():
            self.coords.get(name).setValue(self.state, float(v), False)
        self.model.assemble(self.state)
        self.model.realizePosition(self.state)

    def moment_arm(self, muscle: str, coordinate: str) -> float:
        mus = self.model.getMuscles().get(muscle)
        return mus.computeMomentArm(self.state, self.coords.get(coordinate))

    def length(self, muscle: str) -> float:
        return self.model.getMuscles().get(muscle).getLength(self.state)

    def ground_pose(self, body: str) -> tuple[np.ndarray, np.ndarray]:
        T = self.model.getBodySet().get(body).getTransformInGround(self.state)
        R = np.array([[T.R().get(i, j) for j in range(3)] for i in range(3)])
        p = np.array([T.p().get(i) for i in range(3)])
        return R, p


#: The wrap ranges the ARMS hand-wrist model gives the FPL (the Holzbaur file has none: whole
#: path), which thumbopt's default model adopts (docs/model.md "FPL wrap ranges").
FPL_WRAP_RANGES = {"FPL": (1, 6), "IPthumb": (10, 11), "MPthumb": (-1, -1)}


def with_fpl_wrap_ranges(src: Path, dst: Path, ranges: dict[str, tuple[int, int]] = FPL_WRAP_RANGES) -> Path:
    """Copy of a model file whose FPL PathWraps carry ``ranges`` (inserted or replaced)."""
    text = Path(src).read_text(encoding="utf-8")
    start = re.search(r'<[A-Za-z0-9]+Muscle name="FPL">', text).start()
    end = text.index("</GeometryPath>", start)
    block = text[start:end]

    def fix(m: re.Match) -> str:
        pw = m.group(0)
        obj = re.search(r"<wrap_object>\s*(\S+)\s*</wrap_object>", pw).group(1)
        if obj not in ranges:
            return pw
        a, b = ranges[obj]
        pw = re.sub(r"<range>.*?</range>", "", pw, flags=re.S)
        return pw.replace("</PathWrap>", f"<range> {a} {b} </range></PathWrap>")

    block = re.sub(r"<PathWrap\b.*?</PathWrap>", fix, block, flags=re.S)
    Path(dst).write_text(text[:start] + block + text[end:], encoding="utf-8")
    return dst
