"""Study specs (``studies/*.toml``): what a factorial Monte Carlo study runs.

A spec names the model, the problem spec, the solver, the sample count, the seed, the postures
and directions, the factors and their levels, the sampling distributions and the reference data.
:func:`load_study` validates everything before any work starts: a bad spec raises
:class:`~thumbopt.errors.SpecError` naming the file and key (and the line when it can).
"""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import asdict, dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any

from thumbopt.errors import SpecError
from thumbopt.model.orthogonal import ABDUCTION_SIDES, HOOD_VARIANTS, JOINT_ORDERS, TORQUE_PAIRS
from thumbopt.model.thumb import DIRECTION_ALIASES, DIRECTIONS, POSTURES_ANATOMICAL_DEG

FACTORS = {
    "kinematics": ("experimental", "orthogonal"),
    "moment_arms": ("model", "literature"),
    "max_forces": ("imaging", "cadaveric"),
}
POSTURES = tuple(POSTURES_ANATOMICAL_DEG)
DISTRIBUTIONS = ("normal", "uniform")
TRUNCATIONS = ("resample", "clip")
VARIED = ("joint_angles", "moment_arms", "max_forces", "bone_lengths")
HUMAN_REFERENCES = ("valero_cuevas_2003",)
PUBLISHED = ("wohlman_2013", "valero_cuevas_2003", "valero_cuevas_2003_sim2", "none")
VALIDITY = ("none", "valero_cuevas_2003")
NINE = ("APL", "EPB", "EPL", "FPL", "APB", "ADPt", "ADPo", "FPB", "OPP")
EIGHT = ("APL", "EPB", "EPL", "FPL", "APB", "ADD", "FPB", "OPP")
KNOWN_MUSCLES = NINE + ("ADD",)
#: The seed's Table 3 numbering of the 2 x 2 x 2 cells.
SIMULATION_NUMBER = {
    ("experimental", "model", "imaging"): 1,
    ("experimental", "model", "cadaveric"): 2,
    ("orthogonal", "model", "imaging"): 3,
    ("orthogonal", "model", "cadaveric"): 4,
    ("experimental", "literature", "imaging"): 5,
    ("experimental", "literature", "cadaveric"): 6,
    ("orthogonal", "literature", "imaging"): 7,
    ("orthogonal", "literature", "cadaveric"): 8,
}


@dataclass(frozen=True)
class Cell:
    """One factorial cell: a level of each factor."""

    kinematics: str
    moment_arms: str
    max_forces: str

    @property
    def simulation(self) -> int:
        return SIMULATION_NUMBER[(self.kinematics, self.moment_arms, self.max_forces)]

    @property
    def key(self) -> str:
        return f"sim{self.simulation}_{self.kinematics}_{self.moment_arms}_{self.max_forces}"


@dataclass(frozen=True)
class OrthogonalOptions:
    """``[orthogonal]``: how the orthogonal (VC2003) kinematics is built (thumbopt.model.orthogonal).

    torque_components : the two tip torques J_s keeps (default x and y, A6).
    cmc_order, mp_order : rotation order within the joint (default flexion first, A6).
    abduction_moves_tip : radial (default, A11) or ulnar.
    hood : extensor-mechanism variant of the orthogonal cells (default linear, A4).
    """

    torque_components: tuple[str, str] = ("x", "y")
    cmc_order: str = "flexion_first"
    mp_order: str = "flexion_first"
    abduction_moves_tip: str = "radial"
    hood: str = "linear"

    def model_options(self) -> dict[str, Any]:
        """Keyword arguments of :class:`~thumbopt.model.orthogonal.OrthogonalThumbModel`."""
        return {"torque_components": self.torque_components, "cmc_order": self.cmc_order,
                "mp_order": self.mp_order, "abduction_moves_tip": self.abduction_moves_tip}


@dataclass(frozen=True)
class AnalysisOptions:
    """``[analysis]``: which samples the summaries average (thumbopt.study.validity).

    validity : ``none`` (every certified sample) or ``valero_cuevas_2003`` (VC2003's valid runs).
    validity_range_sd : the experimental range of each force is its mean +- this many SDs.
    validity_nonzero_N : a force counts as non-zero above this (N).
    """

    validity: str = "none"
    validity_range_sd: float = 1.0
    validity_nonzero_N: float = 0.01


@dataclass(frozen=True)
class StudySpec:
    name: str
    path: str
    model: str
    problem: str  # resolved path of the problem spec
    solver: str
    samples: int
    seed: int
    postures: tuple[str, ...]
    directions: tuple[str, ...]
    factors: dict[str, tuple[str, ...]]
    muscles: tuple[str, ...] = NINE
    distribution: str = "normal"
    truncation: str = "resample"
    vary: tuple[str, ...] = VARIED
    human: str = "valero_cuevas_2003"
    published: str = "wohlman_2013"
    last_fraction: float = 0.10
    tolerance: float = 0.02
    orthogonal: OrthogonalOptions = OrthogonalOptions()
    analysis: AnalysisOptions = AnalysisOptions()
    description: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def cells(self) -> tuple[Cell, ...]:
        f = self.factors
        return tuple(Cell(k, m, x) for k, m, x in product(f["kinematics"], f["moment_arms"], f["max_forces"]))

    def tasks(self) -> tuple[tuple[Cell, str], ...]:
        """(cell, posture) pairs: the unit of work, of random streams and of stored results."""
        return tuple((c, p) for c in self.cells for p in self.postures)

    def with_overrides(self, *, samples: int | None = None, solver: str | None = None) -> StudySpec:
        out = self
        if samples is not None:
            if samples < 10:
                raise SpecError("the sample count must be at least 10", key="--samples", accepted=">= 10")
            out = replace(out, samples=int(samples))
        if solver is not None:
            out = replace(out, solver=solver)
        return out

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["factors"] = {k: list(v) for k, v in self.factors.items()}
        for k in ("postures", "directions", "muscles", "vary"):
            d[k] = list(d[k])
        d["orthogonal"]["torque_components"] = list(self.orthogonal.torque_components)
        return d

    def fingerprint(self) -> str:
        """Hash of everything that determines the numbers (not the solver choice)."""
        d = self.to_dict()
        d.pop("path")
        d.pop("description")
        d.pop("solver")
        problem_text = Path(self.problem).read_text(encoding="utf-8") if Path(self.problem).exists() else ""
        d["problem_text"] = problem_text
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def _line_of(text: str, key: str) -> int | None:
    pat = re.compile(rf"^\s*{re.escape(key)}\s*=", re.M)
    m = pat.search(text)
    return text.count("\n", 0, m.start()) + 1 if m else None


def load_study(path: str | Path) -> StudySpec:
    """Read and validate a study spec; SpecError names the file, key and line."""
    p = Path(path)
    file = str(p)
    from thumbopt.files import load_toml

    d, text = load_toml(p, what="study spec", error=SpecError)

    def err(msg: str, key: str, accepted=None) -> SpecError:
        leaf = key.split(".")[-1]
        return SpecError(msg, file=file, key=key, line=_line_of(text, leaf), accepted=accepted)

    known = {"name", "description", "model", "problem", "solver", "samples", "seed", "postures", "directions",
             "muscles", "factors", "sampling", "reference", "convergence", "orthogonal", "analysis"}
    for k in d:
        if k not in known:
            raise err(f"unknown key {k!r}", k, accepted=sorted(known))

    def get(key: str, kind, default=...):
        if key not in d:
            if default is ...:
                raise err("missing key", key)
            return default
        v = d[key]
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise err(f"expected {getattr(kind, '__name__', kind)}, got {type(v).__name__}", key)
        return v

    name = get("name", str, p.stem)
    samples = get("samples", int)
    if samples < 10:
        raise err(f"samples must be at least 10, got {samples}", "samples", accepted=">= 10")
    seed = get("seed", int)
    if seed < 0:
        raise err("seed must be >= 0", "seed")
    problem_rel = get("problem", str)
    problem = (p.parent / problem_rel).resolve() if not Path(problem_rel).is_absolute() else Path(problem_rel)
    if not problem.exists():
        raise err(f"problem spec not found: {problem_rel} (resolved to {problem})", "problem")
    model = get("model", str, "default")
    if model != "default":
        mp = (p.parent / model).resolve() if not Path(model).is_absolute() else Path(model)
        if not mp.exists():
            raise err(f"model file not found: {model}", "model", accepted="default, a .toml or .osim path")
        model = str(mp)
    solver = get("solver", str, "batched-simplex")

    def names(key: str, allowed, aliases=None):
        v = get(key, list)
        if not v:
            raise err("must not be empty", key)
        out = []
        for x in v:
            if not isinstance(x, str):
                raise err(f"expected names, got {x!r}", key, accepted=allowed)
            x = (aliases or {}).get(x, x)
            if x not in allowed:
                raise err(f"unknown {key[:-1] if key.endswith('s') else key} {x!r}", key, accepted=allowed)
            if x in out:
                raise err(f"{x!r} listed twice", key)
            out.append(x)
        return tuple(out)

    postures = names("postures", POSTURES)
    directions = names("directions", DIRECTIONS, DIRECTION_ALIASES)
    muscles = names("muscles", KNOWN_MUSCLES) if "muscles" in d else NINE
    if set(muscles) & {"ADPt", "ADPo"} and "ADD" in muscles:
        raise err("ADD (the whole adductor) cannot be listed with ADPt or ADPo", "muscles")
    fd = get("factors", dict)
    factors: dict[str, tuple[str, ...]] = {}
    for fname, levels in FACTORS.items():
        if fname not in fd:
            raise err("missing factor", f"factors.{fname}", accepted=levels)
        v = fd[fname]
        if not isinstance(v, list) or not v:
            raise err("expected a non-empty list of levels", f"factors.{fname}", accepted=levels)
        for lv in v:
            if lv not in levels:
                raise err(f"unknown level {lv!r} of factor {fname!r}", f"factors.{fname}", accepted=levels)
        if len(set(v)) != len(v):
            raise err("a level is listed twice", f"factors.{fname}")
        factors[fname] = tuple(v)
    for fname in fd:
        if fname not in FACTORS:
            raise err(f"unknown factor {fname!r}", f"factors.{fname}", accepted=list(FACTORS))
    if "ADD" in muscles and "model" in factors["moment_arms"]:
        raise err("ADD has no muscle path: use moment_arms = ['literature'] with the eight-muscle set",
                  "factors.moment_arms", accepted="literature")
    if "ADD" in muscles and "imaging" in factors["max_forces"]:
        raise err("ADD has no imaging-based maximal force", "factors.max_forces", accepted="cadaveric")
    sd = get("sampling", dict, {})
    for k in sd:
        if k not in ("distribution", "truncation", "vary"):
            raise err(f"unknown key {k!r}", f"sampling.{k}", accepted="distribution, truncation, vary")
    distribution = sd.get("distribution", "normal")
    if distribution not in DISTRIBUTIONS:
        raise err(f"unknown distribution {distribution!r}", "sampling.distribution", accepted=DISTRIBUTIONS)
    truncation = sd.get("truncation", "resample")
    if truncation not in TRUNCATIONS:
        raise err(f"unknown truncation {truncation!r}", "sampling.truncation", accepted=TRUNCATIONS)
    vary = sd.get("vary", list(VARIED))
    if not isinstance(vary, list) or any(v not in VARIED for v in vary):
        raise err(f"unknown parameter group in {vary!r}", "sampling.vary", accepted=VARIED)
    rd = get("reference", dict, {})
    human = rd.get("human", "valero_cuevas_2003")
    if human not in HUMAN_REFERENCES:
        raise err(f"unknown human reference {human!r}", "reference.human", accepted=HUMAN_REFERENCES)
    published = rd.get("published", "wohlman_2013")
    if published not in PUBLISHED:
        raise err(f"unknown published reference {published!r}", "reference.published", accepted=PUBLISHED)
    cd = get("convergence", dict, {})
    last_fraction = float(cd.get("last_fraction", 0.10))
    tolerance = float(cd.get("tolerance", 0.02))
    if not 0 < last_fraction < 1:
        raise err("last_fraction must lie in (0, 1)", "convergence.last_fraction")
    if not tolerance > 0:
        raise err("tolerance must be > 0", "convergence.tolerance")
    orthogonal = _orthogonal_options(get("orthogonal", dict, {}), err)
    analysis = _analysis_options(get("analysis", dict, {}), err, directions)
    return StudySpec(
        name=name, path=file, model=model, problem=str(problem), solver=solver, samples=samples, seed=seed,
        postures=postures, directions=directions, factors=factors, muscles=muscles, distribution=distribution,
        truncation=truncation, vary=tuple(vary), human=human, published=published, last_fraction=last_fraction,
        tolerance=tolerance, orthogonal=orthogonal, analysis=analysis, description=get("description", str, ""),
    )


def _orthogonal_options(od: dict, err) -> OrthogonalOptions:
    choices = {"cmc_order": JOINT_ORDERS, "mp_order": JOINT_ORDERS, "abduction_moves_tip": ABDUCTION_SIDES,
               "hood": HOOD_VARIANTS}
    for k in od:
        if k not in ("torque_components", *choices):
            raise err(f"unknown key {k!r}", f"orthogonal.{k}", accepted=["torque_components", *choices])
    out = {}
    if "torque_components" in od:
        v = od["torque_components"]
        pair = tuple(v) if isinstance(v, list) else ()
        if pair not in TORQUE_PAIRS:
            raise err(f"unknown tip torque pair {v!r}", "orthogonal.torque_components",
                      accepted=[str(list(p)).replace("'", '"') for p in TORQUE_PAIRS])
        out["torque_components"] = pair
    for k, accepted in choices.items():
        if k in od:
            if od[k] not in accepted:
                raise err(f"unknown {k} {od[k]!r}", f"orthogonal.{k}", accepted=accepted)
            out[k] = od[k]
    return OrthogonalOptions(**out)


def _analysis_options(ad: dict, err, directions: tuple[str, ...]) -> AnalysisOptions:
    keys = ("validity", "validity_range_sd", "validity_nonzero_N")
    for k in ad:
        if k not in keys:
            raise err(f"unknown key {k!r}", f"analysis.{k}", accepted=keys)
    validity = ad.get("validity", "none")
    if validity not in VALIDITY:
        raise err(f"unknown validity filter {validity!r}", "analysis.validity", accepted=VALIDITY)
    out: dict[str, Any] = {"validity": validity}
    for k, lo in (("validity_range_sd", 0.0), ("validity_nonzero_N", 0.0)):
        if k in ad:
            v = ad[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not v > lo:
                raise err(f"expected a number > {lo:g}, got {v!r}", f"analysis.{k}", accepted=f"> {lo:g}")
            out[k] = float(v)
    if validity != "none":
        missing = [d for d in DIRECTIONS if d not in directions]
        if missing:
            raise err(f"the {validity} validity filter needs all five directions; missing {', '.join(missing)}",
                      "analysis.validity", accepted="directions = all five, or validity = \"none\"")
    return AnalysisOptions(**out)
