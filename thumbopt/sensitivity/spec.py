"""Sensitivity specs (``studies/sobol.toml``): which study cell, which design, which grouping.

A sensitivity spec names a study spec (its model, problem, solver, muscles and sampling
distributions are used as they are) and one cell of it by the seed's Table 3 number, the
postures and directions, the design (``[design]``: method, base samples, seed, grouping, chunk,
bootstrap) and whether the extensor-hood fractions vary (``[extensor_hood]``). :func:`load_sensitivity`
validates everything before any work starts: a bad spec raises
:class:`~thumbopt.errors.SpecError` naming the file, key and line.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace
from importlib import metadata
from pathlib import Path
from typing import Any

from thumbopt.errors import SpecError
from thumbopt.model.thumb import DIRECTION_ALIASES, DIRECTIONS
from thumbopt.study.spec import POSTURES, SIMULATION_NUMBER, Cell, StudySpec, _line_of, load_study

METHODS = ("sobol", "morris")
GROUPINGS = ("parameter", "muscle", "kind")
#: Half width of the varied extensor-hood fractions (assumption S11) when a spec does not say.
HOOD_HALF_WIDTH = 0.2


@dataclass(frozen=True)
class DesignSettings:
    """How the design is drawn and analysed.

    method : ``sobol`` (Saltelli design, N (D + 2) rows for D groups) or ``morris``
        (``trajectories`` x (D + 1) rows); samples : Sobol base samples N (a power of 2);
    seed : root seed of the design and the bootstrap; grouping : ``parameter`` | ``muscle`` |
        ``kind``; chunk : base samples (or trajectories) per stored task; bootstrap, confidence :
        resamples and level of the confidence intervals; levels : Morris grid levels;
        max_dropped_fraction : largest share of Saltelli blocks (Morris trajectories) that may be
        dropped for an uncertified row before the analysis refuses.
    """

    method: str = "sobol"
    samples: int = 1024
    trajectories: int = 64
    seed: int = 20130101
    grouping: str = "muscle"
    chunk: int = 256
    bootstrap: int = 1000
    confidence: float = 0.95
    levels: int = 4
    max_dropped_fraction: float = 0.01

    @property
    def base_count(self) -> int:
        """Base samples (Sobol) or trajectories (Morris) of the design."""
        return self.samples if self.method == "sobol" else self.trajectories

    def answers_key(self) -> dict[str, Any]:
        """What changes the design rows (so the LP answers), not the analysis."""
        return {k: getattr(self, k) for k in ("method", "base_count", "seed", "grouping", "chunk")} | (
            {"levels": self.levels} if self.method == "morris" else {}
        )


@dataclass(frozen=True)
class SensitivitySpec:
    """A sensitivity spec: one study cell, its postures and directions, the design."""

    name: str
    path: str
    study: StudySpec
    cell: Cell
    postures: tuple[str, ...]
    directions: tuple[str, ...]
    design: DesignSettings
    hood_half_width: float = HOOD_HALF_WIDTH
    description: str = ""

    def with_overrides(
        self,
        *,
        seed: int | None = None,
        samples: int | None = None,
        method: str | None = None,
        grouping: str | None = None,
    ) -> SensitivitySpec:
        d = self.design
        if method is not None:
            if method not in METHODS:
                raise SpecError(f"unknown method {method!r}", key="--method", accepted=METHODS)
            d = replace(d, method=method)
        if grouping is not None:
            if grouping not in GROUPINGS:
                raise SpecError(f"unknown grouping {grouping!r}", key="--grouping", accepted=GROUPINGS)
            d = replace(d, grouping=grouping)
        if seed is not None:
            if seed < 0:
                raise SpecError("the seed must be >= 0", key="--seed")
            d = replace(d, seed=int(seed))
        if samples is not None:
            _check_count(d.method, int(samples), lambda msg, acc: SpecError(msg, key="--samples", accepted=acc))
            if d.method == "sobol":
                d = replace(d, samples=int(samples))
            else:
                d = replace(d, trajectories=int(samples))
        return replace(self, design=d)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "path": self.path,
            "description": self.description,
            "study": self.study.path,
            "simulation": self.cell.simulation,
            "cell": asdict(self.cell),
            "postures": list(self.postures),
            "directions": list(self.directions),
            "design": asdict(self.design),
            "extensor_hood_half_width": self.hood_half_width,
            "solver": self.study.solver,
            "problem": self.study.problem,
            "model": self.study.model,
        }

    def fingerprint(self) -> str:
        """Hash of everything that determines the LP answers (the study's results fingerprint, its
        solver included; not the analysis)."""
        d = {
            "study": self.study.fingerprint(),
            "cell": asdict(self.cell),
            "postures": list(self.postures),
            "directions": list(self.directions),
            "design": self.design.answers_key(),
            "hood_half_width": self.hood_half_width,
            "SALib": _salib_version(),
        }
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


#: The keys of a sensitivity spec's [design] table (the run manifest records each one's value).
DESIGN_KEYS = (
    "method",
    "samples",
    "trajectories",
    "seed",
    "grouping",
    "chunk",
    "bootstrap",
    "confidence",
    "levels",
    "max_dropped_fraction",
)


def _salib_version() -> str:
    try:
        return metadata.version("SALib")
    except metadata.PackageNotFoundError:  # pragma: no cover - a dependency
        return "absent"


def _check_count(method: str, n: int, err) -> None:
    if method == "sobol" and (n < 16 or n & (n - 1)):
        raise err(
            f"Sobol base samples must be a power of 2 of at least 16 (the Sobol' sequence's balance; the "
            f"convergence check uses N/4), got {n}",
            "16, 32, 64, ..., 1024, ...",
        )
    if method == "morris" and n < 4:
        raise err(f"Morris needs at least 4 trajectories, got {n}", ">= 4")


def load_sensitivity(path: str | Path) -> SensitivitySpec:
    """Read and validate a sensitivity spec; SpecError names the file, key and line."""
    from thumbopt.files import load_toml

    p = Path(path)
    file = str(p)
    d, text = load_toml(p, what="sensitivity spec", error=SpecError)

    def err(msg: str, key: str, accepted=None) -> SpecError:
        return SpecError(msg, file=file, key=key, line=_line_of(text, key.split(".")[-1]), accepted=accepted)

    known = {"name", "description", "study", "simulation", "postures", "directions", "design", "extensor_hood"}
    for k in d:
        if k not in known:
            raise err(f"unknown key {k!r}", k, accepted=sorted(known))

    def typed(table: dict, key: str, kind, default, prefix: str = ""):
        v = table.get(key, default)
        if v is ...:
            raise err("missing key", prefix + key)
        ok = isinstance(v, kind) and not (isinstance(v, bool) and kind is not bool)
        if not ok:
            raise err(f"expected {getattr(kind, '__name__', 'a number')}, got {type(v).__name__}", prefix + key)
        return v

    study_rel = typed(d, "study", str, ...)
    study_path = (p.parent / study_rel).resolve() if not Path(study_rel).is_absolute() else Path(study_rel)
    if not study_path.exists():
        raise err(f"study spec not found: {study_rel} (resolved to {study_path})", "study")
    study = load_study(study_path)
    sim = typed(d, "simulation", int, ...)
    levels = {v: k for k, v in SIMULATION_NUMBER.items()}
    if sim not in levels:
        raise err(f"unknown simulation {sim}", "simulation", accepted=sorted(levels))
    cell = Cell(*levels[sim])
    for fname, level in zip(("kinematics", "moment_arms", "max_forces"), levels[sim], strict=True):
        if level not in study.factors[fname]:
            raise err(
                f"simulation {sim} needs {fname} = {level!r}, which {study_path.name} does not list",
                "simulation",
                accepted=", ".join(str(c.simulation) for c in study.cells),
            )
    study = replace(
        study,
        factors={
            "kinematics": (cell.kinematics,),
            "moment_arms": (cell.moment_arms,),
            "max_forces": (cell.max_forces,),
        },
    )

    def names(key: str, allowed, default, aliases=None):
        v = d.get(key, list(default))
        if not isinstance(v, list) or not v:
            raise err("expected a non-empty list of names", key, accepted=allowed)
        out = []
        for x in v:
            x = (aliases or {}).get(x, x) if isinstance(x, str) else x
            if x not in allowed or x in out:
                raise err(f"unknown or repeated name {x!r}", key, accepted=allowed)
            out.append(x)
        return tuple(out)

    postures = names("postures", POSTURES, study.postures)
    directions = names("directions", tuple(DIRECTIONS), study.directions, DIRECTION_ALIASES)
    dd = typed(d, "design", dict, {})
    dknown = set(DESIGN_KEYS)
    for k in dd:
        if k not in dknown:
            raise err(f"unknown key {k!r}", f"design.{k}", accepted=sorted(dknown))
    base = DesignSettings(seed=study.seed)
    get = {
        k: typed(
            dd,
            k,
            type(getattr(base, k)) if k not in ("confidence", "max_dropped_fraction") else (int, float),
            getattr(base, k),
            "design.",
        )
        for k in dknown
    }
    if get["method"] not in METHODS:
        raise err(f"unknown method {get['method']!r}", "design.method", accepted=METHODS)
    if get["grouping"] not in GROUPINGS:
        raise err(f"unknown grouping {get['grouping']!r}", "design.grouping", accepted=GROUPINGS)
    _check_count("sobol", get["samples"], lambda m, a: err(m, "design.samples", a))
    _check_count("morris", get["trajectories"], lambda m, a: err(m, "design.trajectories", a))
    for k, lo, hi in (("seed", 0, 2**32 - 1), ("chunk", 1, None), ("bootstrap", 10, None), ("levels", 2, None)):
        if get[k] < lo or (hi is not None and get[k] > hi):
            raise err(
                f"{k} must lie in {lo}..{hi if hi is not None else ''}",
                f"design.{k}",
                accepted=f"{lo}..{hi}" if hi is not None else f">= {lo}",
            )
    if get["levels"] % 2:
        raise err(
            "Morris levels must be even (SALib's step of levels / (2 (levels - 1)))",
            "design.levels",
            accepted="2, 4, 6, ...",
        )
    if not 0 < get["confidence"] < 1:
        raise err("confidence must lie in (0, 1)", "design.confidence", accepted="e.g. 0.95")
    if not 0 <= get["max_dropped_fraction"] < 1:
        raise err("max_dropped_fraction must lie in [0, 1)", "design.max_dropped_fraction")
    values: dict[str, Any] = {
        k: (float(v) if k in ("confidence", "max_dropped_fraction") else v) for k, v in get.items()
    }
    design = DesignSettings(**values)
    hd = typed(d, "extensor_hood", dict, {})
    for k in hd:
        if k not in ("vary", "half_width"):
            raise err(f"unknown key {k!r}", f"extensor_hood.{k}", accepted="vary, half_width")
    vary_hood = typed(hd, "vary", bool, True, "extensor_hood.")
    half = float(typed(hd, "half_width", (int, float), HOOD_HALF_WIDTH, "extensor_hood."))
    if not 0 < half <= 0.2:
        raise err(
            "half_width must lie in (0, 0.2]: the ADPo fraction (0.819) times 1.2 is the largest below 1 "
            "(all of its tension)",
            "extensor_hood.half_width",
            accepted="(0, 0.2]",
        )
    return SensitivitySpec(
        name=typed(d, "name", str, p.stem),
        path=file,
        study=study,
        cell=cell,
        postures=postures,
        directions=directions,
        design=design,
        hood_half_width=half if vary_hood else 0.0,
        description=typed(d, "description", str, ""),
    )
