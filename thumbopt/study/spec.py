"""Study specs (``studies/*.toml``): what a factorial Monte Carlo study runs.

A spec names the model, the problem spec, the solver, the sample count, the seed, the postures
and directions, the factors and their levels, the sampling distributions and the reference data.
:func:`load_study` checks the type and range of every key before any work starts: a bad spec
raises :class:`~thumbopt.errors.SpecError` naming the file and key (and the line when it can),
never another exception. The limits (``samples`` at most :data:`~thumbopt.limits.MAX_STUDY_SAMPLES`,
``seed`` an unsigned 32-bit integer) and why are in :mod:`thumbopt.limits` and docs/study.md.

:meth:`StudySpec.fingerprint_inputs` lists everything that changes a study's answers (spec
values, the content of the problem spec and every spec it references, of the model file and of
thumbopt's data files, the thumbopt version); the results store keys every task by it.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import asdict, dataclass, field, replace
from itertools import product
from pathlib import Path
from typing import Any

from thumbopt.errors import SpecError
from thumbopt.files import toml_type_name
from thumbopt.limits import MAX_SEED, MAX_STUDY_SAMPLES, STUDY_BYTES_PER_SAMPLE
from thumbopt.model.constants import (
    ABDUCTION_SIDES,
    DIRECTION_ALIASES,
    DIRECTIONS,
    HOOD_VARIANTS,
    JOINT_ORDERS,
    POSTURES_ANATOMICAL_DEG,
    TORQUE_PAIRS,
)
from thumbopt.study.methods import DEFAULT_SOLVER, Method, default_label, parse_methods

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
#: Spec values that choose how the LPs are solved, not what is sampled: the samples fingerprint
#: (the same draws of the same problem, what ``thumbopt report --compare`` needs) leaves them out.
SOLVE_KEYS = ("solver", "methods")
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
        return {
            "torque_components": self.torque_components,
            "cmc_order": self.cmc_order,
            "mp_order": self.mp_order,
            "abduction_moves_tip": self.abduction_moves_tip,
        }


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
    #: keys given on the command line instead of the spec (``--samples``, ``--solver``): errors
    #: about them name the option, not the spec's key; no part of the spec's values
    overridden: tuple[str, ...] = field(default=(), compare=False)

    #: the ``[[methods]]`` of the spec; empty for a one-method spec (``problem`` and ``solver``)
    methods: tuple[Method, ...] = ()

    def key_of(self, key: str) -> tuple[str | None, str]:
        """``(file, key)`` an error about ``key`` names: the option if it was overridden."""
        return (None, f"--{key}") if key in self.overridden else (self.path, key)

    #: thumbopt.forcesets.study.ForceSetOptions when the spec has a [forcesets] table (or
    #: ``--forcesets``): per-sample feasible-set summaries are stored beside the LPs.
    forcesets: Any = None

    def study_methods(self) -> tuple[Method, ...]:
        """The methods the spec lists: its ``[[methods]]``, or the one of ``problem`` and ``solver``
        (``problem`` and ``solver`` are the first method's in a ``[[methods]]`` spec)."""
        if self.methods:
            return self.methods
        from thumbopt.problems import load_spec_cached

        return (
            Method(
                default_label(load_spec_cached(self.problem).name, self.solver),
                self.problem,
                self.solver,
                key="--solver" if "solver" in self.overridden else "",
            ),
        )

    @property
    def cells(self) -> tuple[Cell, ...]:
        f = self.factors
        return tuple(Cell(k, m, x) for k, m, x in product(f["kinematics"], f["moment_arms"], f["max_forces"]))

    def tasks(self) -> tuple[tuple[Cell, str], ...]:
        """(cell, posture) pairs: the unit of work, of random streams and of stored results."""
        return tuple((c, p) for c in self.cells for p in self.postures)

    def with_overrides(
        self, *, samples: int | None = None, solver: str | None = None, forcesets: bool = False
    ) -> StudySpec:
        """The spec with ``--samples`` / ``--solver`` given on the command line (checked as the spec's keys)
        and, with ``forcesets``, the [forcesets] option (its defaults) when the spec has none."""
        out = self
        if forcesets and out.forcesets is None:
            from thumbopt.forcesets.study import ForceSetOptions

            out = replace(out, forcesets=ForceSetOptions())
        if samples is not None:
            problem = _sample_count_problem(samples)
            if problem:
                raise SpecError(problem, key="--samples", accepted=f"10..{MAX_STUDY_SAMPLES}")
            out = replace(out, samples=int(samples), overridden=out.overridden + ("samples",))
        if solver is not None:
            if not isinstance(solver, str) or not solver.strip():
                raise SpecError(f"expected a solver name, got {solver!r}", key="--solver")
            if self.methods:
                raise SpecError(
                    f"--solver overrides the solver of a one-method spec; {self.path} lists its methods "
                    f"({len(self.methods)} in [[methods]]), each with its solver",
                    key="--solver",
                    accepted="a spec with problem and solver keys, or edit [[methods]]",
                )
            out = replace(out, solver=solver, overridden=out.overridden + ("solver",))
        return out

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["factors"] = {k: list(v) for k, v in self.factors.items()}
        for k in ("postures", "directions", "muscles", "vary"):
            d[k] = list(d[k])
        d["orthogonal"]["torque_components"] = list(self.orthogonal.torque_components)
        d.pop("overridden")
        if self.forcesets is None:  # absent, so that specs without the option keep their fingerprint
            d.pop("forcesets")
        else:
            from thumbopt.forcesets.study import options_dict

            d["forcesets"] = options_dict(self.forcesets)
        d["methods"] = [m.to_dict() for m in self.methods]
        return d

    def fingerprint_inputs(self) -> dict[str, Any]:
        """What the answers of this study depend on, as JSON-ready values.

        ``spec``: every spec value but the labels (``path``, ``description``), with the problem
        and model paths replaced by the sha256 of their content (a moved file is the same
        input), the methods (label, solver, options, role) included with their problems' sha256;
        ``problem_files``: sha256 of every method's problem spec and every spec they reference
        (fraction targets); ``data``: sha256 of each of thumbopt's data files; ``thumbopt``: the
        version. SpecError if a file cannot be read.
        """
        from thumbopt import __version__

        d = self.to_dict()
        for k in ("path", "description"):
            d.pop(k)
        problems = _problem_files(self)
        d["problem"] = problems[str(self.problem)]
        d["methods"] = [dict(m, problem=problems[m["problem"]]) for m in d["methods"]]
        d["model"] = "default" if self.model == "default" else _sha256(self.model, "model file", "model")
        return {"spec": d, "problem_files": problems, "data": _data_hashes(), "thumbopt": __version__}

    def fingerprint(self, inputs: dict[str, Any] | None = None) -> str:
        """Hash of :meth:`fingerprint_inputs` (or of ``inputs``, computed before): the results
        fingerprint; equal fingerprints give equal answers."""
        return _digest(self.fingerprint_inputs() if inputs is None else inputs)

    def samples_fingerprint(self, inputs: dict[str, Any] | None = None) -> str:
        """Hash of :meth:`fingerprint_inputs` without the solver choice (:data:`SOLVE_KEYS`): equal
        fingerprints mean the same draws of the same problem, whatever solved them."""
        inputs = self.fingerprint_inputs() if inputs is None else inputs
        return _digest(dict(inputs, spec={k: v for k, v in inputs["spec"].items() if k not in SOLVE_KEYS}))

    def sampling_fingerprint(self, inputs: dict[str, Any] | None = None) -> str:
        """Hash of what the sampled parameters (the draws) depend on: :data:`SAMPLING_KEYS` of the
        spec (the model by its content), thumbopt's data files and version. Equal sampling
        fingerprints mean the same samples, whatever problems and solvers solved them
        (``thumbopt study compare`` checks it)."""
        inputs = self.fingerprint_inputs() if inputs is None else inputs
        return _digest(
            {
                "spec": {k: v for k, v in inputs["spec"].items() if k in SAMPLING_KEYS},
                "data": inputs["data"],
                "thumbopt": inputs["thumbopt"],
            }
        )


#: The spec values the sampled parameters depend on (:meth:`StudySpec.sampling_fingerprint`).
SAMPLING_KEYS = (
    "model",
    "muscles",
    "samples",
    "seed",
    "postures",
    "factors",
    "distribution",
    "truncation",
    "vary",
    "orthogonal",
)


def _digest(inputs: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True).encode()).hexdigest()[:16]


def _sha256(path: str | Path, what: str, key: str) -> str:
    from thumbopt.files import read_bytes

    return hashlib.sha256(read_bytes(path, what=what, error=SpecError, key=key)).hexdigest()


def _problem_files(spec: StudySpec) -> dict[str, str]:
    """{path: sha256} of the spec's problem, of every method's problem (multi-method studies) and
    of every problem spec they reference."""
    from thumbopt.problems import FractionOfMax, load_spec

    paths = [str(spec.problem)] + [
        str(m.problem) for m in getattr(spec, "methods", ()) or () if getattr(m, "problem", None)
    ]
    out: dict[str, str] = {}
    while paths:
        path = paths.pop()
        if path in out:
            continue
        out[path] = _sha256(path, "problem spec", "problem")
        for _, target in load_spec(path).targets:
            if isinstance(target, FractionOfMax) and target.reference.file:
                paths.append(str(target.reference.file))
    return out


def _data_hashes() -> dict[str, str]:
    """{name: sha256} of every file shipped in ``thumbopt/data`` (model, literature tables)."""
    from importlib import resources

    root = resources.files("thumbopt.data")
    return {
        f.name: hashlib.sha256(f.read_bytes()).hexdigest()
        for f in sorted(root.iterdir(), key=lambda f: f.name)
        if f.is_file() and not f.name.endswith((".py", ".pyc"))
    }


def _sample_count_problem(n: Any) -> str | None:
    """Why ``n`` is not an accepted sample count (None if it is)."""
    if isinstance(n, bool) or not isinstance(n, int):
        return f"expected an integer, got {toml_type_name(n)}"
    if n < 10:
        return f"{n} samples is below 10 (the convergence check needs a last fraction of several samples)"
    if n > MAX_STUDY_SAMPLES:
        return (
            f"{n} samples is above the limit of {MAX_STUDY_SAMPLES} (memory: a task holds all its samples, "
            f"about {STUDY_BYTES_PER_SAMPLE // 1000} kB each at its peak)"
        )
    return None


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

    def known_keys(table: dict, where: str, allowed) -> None:
        for k in table:
            if k not in allowed:
                raise err(f"unknown key {k!r}", f"{where}.{k}" if where else k, accepted=sorted(allowed))

    known_keys(
        d,
        "",
        {
            "name",
            "description",
            "model",
            "problem",
            "solver",
            "methods",
            "samples",
            "seed",
            "postures",
            "directions",
            "muscles",
            "factors",
            "sampling",
            "reference",
            "convergence",
            "orthogonal",
            "analysis",
            "forcesets",
        },
    )
    kinds = {str: "a string", int: "an integer", list: "a list", dict: "a table"}

    def get(key: str, kind, default=..., table: dict | None = None, where: str = ""):
        table = d if table is None else table
        full = f"{where}.{key}" if where else key
        if key not in table:
            if default is ...:
                raise err("missing key", full)
            return default
        v = table[key]
        if not isinstance(v, kind) or (kind is int and isinstance(v, bool)):
            raise err(f"expected {kinds[kind]}, got {toml_type_name(v)}", full)
        return v

    def choice(table: dict, where: str, key: str, accepted, default: str) -> str:
        v = get(key, str, default, table, where)
        if v not in accepted:
            raise err(f"unknown {key} {v!r}", f"{where}.{key}", accepted=accepted)
        return v

    def fraction(table: dict, where: str, key: str, default: float, upper_open: bool) -> float:
        full = f"{where}.{key}"
        v = table.get(key, default)
        accepted = "a number 0 < x < 1" if upper_open else "a number 0 < x <= 1"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise err(f"expected a number, got {toml_type_name(v)}", full, accepted=accepted)
        if not math.isfinite(v) or not (0 < v < 1 if upper_open else 0 < v <= 1):
            raise err(f"{key} = {v!r} is outside (0, {'1)' if upper_open else '1]'}", full, accepted=accepted)
        return float(v)

    name = get("name", str, p.stem)
    if not name.strip() or not name.isprintable() or len(name) > 200:
        raise err(f"the name must be one printable line of at most 200 characters, got {name[:40]!r}", "name")
    if "samples" not in d:
        raise err("missing key", "samples", accepted=f"10..{MAX_STUDY_SAMPLES}")
    samples = d["samples"]
    problem = _sample_count_problem(samples)
    if problem:
        raise err(problem, "samples", accepted=f"10..{MAX_STUDY_SAMPLES}")
    seed = get("seed", int)
    if not 0 <= seed <= MAX_SEED:
        raise err(
            f"seed {seed} is outside 0..{MAX_SEED} (an unsigned 32-bit integer)", "seed", accepted=f"0..{MAX_SEED}"
        )
    methods: tuple[Method, ...] = ()
    if "methods" in d:
        if "problem" in d:
            raise err(
                "a spec names its problem either with problem (one method) or in [[methods]], not both",
                "problem",
                accepted="problem and solver, or [[methods]] tables",
            )
        methods = parse_methods(
            d["methods"], file=file, text=text, base=p.parent, default_solver=get("solver", str, DEFAULT_SOLVER)
        )
        problem_path = Path(methods[0].problem)
    else:
        problem_rel = get("problem", str)
        problem_path = _input_file(p, problem_rel)
        if not _is_file(problem_path):
            raise err(
                f"problem spec not found: {problem_rel} (resolved to {problem_path})",
                "problem",
                accepted="a problem spec file, relative to the study spec",
            )
    model = get("model", str, "default")
    if model != "default":
        mp = _input_file(p, model)
        if not _is_file(mp):
            raise err(
                f"model file not found: {model} (resolved to {mp})", "model", accepted="default, a .toml or .osim path"
            )
        model = str(mp)
    solver = methods[0].solver if methods else get("solver", str, DEFAULT_SOLVER)
    if not solver.strip():
        raise err("the solver name is empty", "solver", accepted="a registered backend (thumbopt solve --solver all)")

    def names(key: str, allowed, aliases=None):
        v = get(key, list)
        if not v:
            raise err("must not be empty", key, accepted=allowed)
        out = []
        for x in v:
            if not isinstance(x, str):
                raise err(f"expected names, got {toml_type_name(x)} {x!r}", key, accepted=allowed)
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
    for fname in fd:
        if fname not in FACTORS:
            raise err(f"unknown factor {fname!r}", f"factors.{fname}", accepted=list(FACTORS))
    for fname, levels in FACTORS.items():
        if fname not in fd:
            raise err("missing factor", f"factors.{fname}", accepted=levels)
        v = fd[fname]
        if not isinstance(v, list) or not v:
            raise err(
                f"expected a non-empty list of levels, got {toml_type_name(v)}", f"factors.{fname}", accepted=levels
            )
        for lv in v:
            if not isinstance(lv, str) or lv not in levels:
                raise err(f"unknown level {lv!r} of factor {fname!r}", f"factors.{fname}", accepted=levels)
        if len(set(v)) != len(v):
            raise err("a level is listed twice", f"factors.{fname}")
        factors[fname] = tuple(v)
    if "ADD" in muscles and "model" in factors["moment_arms"]:
        raise err(
            "ADD has no muscle path: use moment_arms = ['literature'] with the eight-muscle set",
            "factors.moment_arms",
            accepted="literature",
        )
    if "ADD" in muscles and "imaging" in factors["max_forces"]:
        raise err("ADD has no imaging-based maximal force", "factors.max_forces", accepted="cadaveric")
    sd = get("sampling", dict, {})
    known_keys(sd, "sampling", ("distribution", "truncation", "vary"))
    distribution = choice(sd, "sampling", "distribution", DISTRIBUTIONS, "normal")
    truncation = choice(sd, "sampling", "truncation", TRUNCATIONS, "resample")
    vary = get("vary", list, list(VARIED), sd, "sampling")
    for v in vary:
        if not isinstance(v, str) or v not in VARIED:
            raise err(f"unknown parameter group {v!r}", "sampling.vary", accepted=VARIED)
    if len(set(vary)) != len(vary):
        raise err("a parameter group is listed twice", "sampling.vary", accepted=VARIED)
    rd = get("reference", dict, {})
    known_keys(rd, "reference", ("human", "published"))
    human = choice(rd, "reference", "human", HUMAN_REFERENCES, "valero_cuevas_2003")
    published = choice(rd, "reference", "published", PUBLISHED, "wohlman_2013")
    cd = get("convergence", dict, {})
    known_keys(cd, "convergence", ("last_fraction", "tolerance"))
    last_fraction = fraction(cd, "convergence", "last_fraction", 0.10, upper_open=True)
    tolerance = fraction(cd, "convergence", "tolerance", 0.02, upper_open=False)
    orthogonal = _orthogonal_options(get("orthogonal", dict, {}), err)
    analysis = _analysis_options(get("analysis", dict, {}), err, directions)
    forcesets = None
    if "forcesets" in d:
        from thumbopt.forcesets.study import parse_options

        forcesets = parse_options(d["forcesets"], err)
    return StudySpec(
        forcesets=forcesets,
        name=name,
        path=file,
        model=model,
        problem=str(problem_path),
        solver=solver,
        samples=samples,
        seed=seed,
        postures=postures,
        directions=directions,
        factors=factors,
        muscles=muscles,
        distribution=distribution,
        truncation=truncation,
        vary=tuple(vary),
        human=human,
        published=published,
        last_fraction=last_fraction,
        tolerance=tolerance,
        orthogonal=orthogonal,
        analysis=analysis,
        description=get("description", str, ""),
        methods=methods,
    )


def _is_file(p: Path) -> bool:
    try:
        return p.is_file()
    except (OSError, ValueError):  # a name too long, an embedded NUL
        return False


def _input_file(spec_path: Path, value: str) -> Path:
    """A path named in the spec: absolute, or relative to the spec's directory (resolved)."""
    try:
        return Path(value) if Path(value).is_absolute() else (spec_path.parent / value).resolve()
    except (OSError, RuntimeError, ValueError):  # a symlink loop, an embedded NUL
        return Path(value)


def _orthogonal_options(od: dict, err) -> OrthogonalOptions:
    choices = {
        "cmc_order": JOINT_ORDERS,
        "mp_order": JOINT_ORDERS,
        "abduction_moves_tip": ABDUCTION_SIDES,
        "hood": HOOD_VARIANTS,
    }
    for k in od:
        if k not in ("torque_components", *choices):
            raise err(f"unknown key {k!r}", f"orthogonal.{k}", accepted=["torque_components", *choices])
    out: dict[str, Any] = {}
    if "torque_components" in od:
        v = od["torque_components"]
        pair = tuple(v) if isinstance(v, list) else ()
        if pair not in TORQUE_PAIRS:
            raise err(
                f"unknown tip torque pair {v!r}",
                "orthogonal.torque_components",
                accepted=[str(list(p)).replace("'", '"') for p in TORQUE_PAIRS],
            )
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
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not lo < v < math.inf:
                raise err(f"expected a finite number > {lo:g}, got {v!r}", f"analysis.{k}", accepted=f"> {lo:g}")
            out[k] = float(v)
    if validity != "none":
        missing = [d for d in DIRECTIONS if d not in directions]
        if missing:
            raise err(
                f"the {validity} validity filter needs all five directions; missing {', '.join(missing)}",
                "analysis.validity",
                accepted='directions = all five, or validity = "none"',
            )
    return AnalysisOptions(**out)
