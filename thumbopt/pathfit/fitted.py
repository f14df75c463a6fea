"""Fitted paths into a model: muscles with provenance, the fitted model file and its fit record.

:func:`fitted_spec` replaces each fitted muscle of a :class:`ModelSpec` by its path (connecting
point, fitted origin-side point, fitted insertion-side point, connecting point), with a
``source`` that names the method, the targets, the residual and the bone proxies; it adds the
fixed bodies the paths use (``thirdmc``). Everything else in the spec is unchanged.

:func:`write_fitted_model` writes the model (``.toml``) and, beside it, the fit record
(``<stem>.pathfit.json``: every start, the spread, the options) that ``thumbopt pathfit report``
shows when present. The report itself reads only the model.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from thumbopt.errors import InputError
from thumbopt.files import atomic_write_text
from thumbopt.model.default_model import with_literature_intrinsics
from thumbopt.model.spec import INTRINSIC, ModelSpec, Muscle, PathPoint, write_spec
from thumbopt.pathfit.fit import (
    POSTURES,
    FitOptions,
    MuscleFit,
    StartResult,
    fit_muscle,
    muscle_fit_at,
    with_fit_bodies,
)
from thumbopt.pathfit.proxies import ProxySet, default_proxy_path, load_proxies

RECORD_FORMAT = "thumbopt-pathfit-record-1"
FIT_CONFIDENCE = "fitted (thumbopt.pathfit, seed section 2.1 method, to Pearlman 2004 endpoint forces)"
FIT_NOTE = (
    "Intrinsic paths (APB, ADPt, ADPo, FPB, OPP) fitted by thumbopt.pathfit to Pearlman et al. 2004 endpoint "
    "forces (Wohlman & Murray 2013 section 2.1; docs/pathfit.md)."
)


# The source strings print each number at a precision it has on any machine: numpy and OpenBLAS
# pick SIMD kernels per CPU, so a derived float differs between machines in its last bits. Forces
# and points at 1e-3 (N, mm), clearances at 1e-4 mm; a residual below RESIDUAL_FLOOR_N is float
# noise (forces of 1-5 N carry ~1e-15 N of it) and prints as "< 1e-9 N", larger ones with four
# significant digits (a resolution of 1e-12 N or coarser, three orders above that noise).
RESIDUAL_FLOOR_N = 1e-9


def _fixed(x: float, decimals: int) -> str:
    """``x`` with ``decimals`` decimals, "-0.000" written "0.000" (a sign that is float noise)."""
    return f"{round(float(x), decimals) + 0.0:.{decimals}f}"


def _fmt(v) -> str:
    return "(" + ", ".join(_fixed(x, 3) for x in v) + ")"


def _residual(x: float) -> str:
    return f"< {RESIDUAL_FLOOR_N:g}" if x < RESIDUAL_FLOOR_N else f"{x:.4g}"


def _proxy_id(proxies: ProxySet) -> str:
    path = Path(proxies.file) if proxies.file else default_proxy_path()
    try:
        sha = hashlib.sha256(path.read_bytes()).hexdigest()[:12]
    except OSError:
        sha = "unknown"
    return f"{path.name} (sha256 {sha})"


def muscle_source(fit: MuscleFit, proxies: ProxySet) -> str:
    s = fit.setup
    err = [float(np.linalg.norm(fit.fitted_force_N[i] - fit.target_force_N[i])) for i in range(2)]
    anchor = (
        ("anchor: " + s.origin_anchor.rationale)
        if s.origin_anchor is not None
        else f"origin joined to the nearest point of the {s.origin.body} bone proxy"
    )
    o = fit.options
    return (
        f"path fitted by thumbopt.pathfit (Wohlman & Murray 2013 section 2.1 method: scipy least_squares, eq. 1 over "
        f"the lateral and opposition postures, eq. 2 with the IP joint rigid, {o.n_starts} starts, seed {o.seed}); "
        f"targets: Pearlman et al. 2004 Table 1 mean tip force, key {_fmt(fit.target_force_N[0])} N, opposition "
        f"{_fmt(fit.target_force_N[1])} N (palmar, ulnar, proximal) at FMAX {fit.fmax_N:g} N; "
        f"fitted {_fmt(fit.fitted_force_N[0])} N and {_fmt(fit.fitted_force_N[1])} N; residual "
        f"{_residual(fit.residual_N)} N (lateral {_residual(err[0])}, opposition {_residual(err[1])}); fitted points: "
        f"origin side on {s.origin.body} at {_fmt(fit.x_mm[:3])} mm, insertion side on {s.insertion.body} at "
        f"{_fmt(fit.x_mm[3:])} mm "
        f"(palmar, radial, distal; thumbopt/pathfit/regions.py frames); {anchor}; insertion joined to the nearest point "
        f"of the {s.insertion.body} bone proxy; every segment clears the bone proxies of {_proxy_id(proxies)} in both "
        f"postures (smallest clearance {_fixed(1e3 * float(np.min(fit.clearance_m)), 4)} mm)"
    )


_FORCE_PREFIX = "max_isometric_force_N unchanged from the input model: "


def _force_provenance(source: str) -> str:
    """The parts of a muscle source that say where its maximal force came from."""
    parts = [p.strip() for p in source.split("; ")]
    keep = [p.removeprefix(_FORCE_PREFIX) for p in parts if "max force" in p or "max_isometric_force_N" in p]
    return "; ".join(keep) or "not stated"


def fitted_muscle(fit: MuscleFit, original: Muscle, proxies: ProxySet) -> Muscle:
    points = tuple(PathPoint(body, loc, name=name) for body, loc, name in fit.points())
    source = muscle_source(fit, proxies) + "; " + _FORCE_PREFIX + _force_provenance(original.source)
    return replace(original, points=points, wraps=(), moment_arm_table=None, source=source, confidence=FIT_CONFIDENCE)


def fitted_spec(spec: ModelSpec, fits: dict[str, MuscleFit], proxies: ProxySet | None = None) -> ModelSpec:
    """``spec`` with the fitted muscles' paths (see the module docstring)."""
    proxies = proxies or load_proxies()
    out = with_fit_bodies(spec, proxies)
    if any(m in INTRINSIC and m not in {mu.name for mu in out.muscles} for m in fits):
        out = with_literature_intrinsics(out, "imaging")  # a model without intrinsic muscles (e.g. an .osim)
    by = {m.name: m for m in out.muscles}
    missing = [m for m in fits if m not in by]
    if missing:
        raise InputError(f"the model has no muscles {missing}", key="muscles", accepted=sorted(by))
    muscles = tuple(fitted_muscle(fits[m.name], m, proxies) if m.name in fits else m for m in out.muscles)
    notes = tuple(n for n in out.notes if n != FIT_NOTE) + (FIT_NOTE,)
    return replace(out, muscles=muscles, notes=notes)


@dataclass(frozen=True)
class FitRun:
    """A fitted model with its fits. ``solution_from`` is empty for a fit that ran; for a model
    rebuilt from a recorded solution (:func:`rebuild_from_record`) it says which fit run found it."""

    spec: ModelSpec
    fits: dict[str, MuscleFit]
    proxies: ProxySet
    solution_from: str = ""


def run_fit(
    spec: ModelSpec,
    muscles: tuple[str, ...] = INTRINSIC,
    *,
    options: FitOptions | None = None,
    proxies: ProxySet | None = None,
) -> FitRun:
    """Fit ``muscles`` of ``spec`` and return the fitted model with the fits."""
    proxies = proxies or load_proxies()
    options = options or FitOptions()
    fits = {m: fit_muscle(spec, m, proxies=proxies, options=options) for m in muscles}
    return FitRun(fitted_spec(spec, fits, proxies), fits, proxies)


def rebuild_from_record(spec: ModelSpec, record: dict, *, proxies: ProxySet | None = None) -> FitRun:
    """The fitted model from a fit record's solution (the six fitted numbers per muscle) without
    optimizing: each muscle's fit at its recorded point, against ``proxies`` (default: the shipped
    bone proxies), with the record's starts and spread. For rewriting a model whose fit has not
    changed (a new text format, bone proxies written at another resolution): a refit would be free
    to end elsewhere where the solution is not unique (OPP's points form a family)."""
    proxies = proxies or load_proxies()
    options = FitOptions(**record["options"])
    fits = {}
    for m, d in record["muscles"].items():
        starts = tuple(_start_result(st) for st in d["starts"])
        fits[m] = muscle_fit_at(spec, m, d["x_mm"], proxies=proxies, options=options, starts=starts, spread=d["spread"])
    found = record.get("solution_from") or f"the fit run against {record['proxies']}"
    return FitRun(fitted_spec(spec, fits, proxies), fits, proxies, solution_from=found)


def _start_result(d: dict[str, Any]) -> StartResult:
    """A :class:`StartResult` from its record (JSON lists back to tuples)."""
    values: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
    return StartResult(**values)


# ============================================================================ record
def fit_record(run: FitRun) -> dict:
    """A JSON-able record of the fit: options, and per muscle the result, every start and the spread
    (and ``solution_from`` for a rebuilt model: the starts and spread are that fit run's)."""
    out: dict[str, Any] = {"format": RECORD_FORMAT, "proxies": _proxy_id(run.proxies)}
    if run.solution_from:
        out["solution_from"] = run.solution_from
    out.update(options=None, muscles={})
    for name, f in run.fits.items():
        out["options"] = asdict(f.options)
        out["muscles"][name] = {
            "origin_body": f.setup.origin.body,
            "insertion_body": f.setup.insertion.body,
            "x_mm": list(f.x_mm),
            "lower_mm": list(f.setup.origin.lower_mm + f.setup.insertion.lower_mm),
            "upper_mm": list(f.setup.origin.upper_mm + f.setup.insertion.upper_mm),
            "fmax_N": f.fmax_N,
            "postures": list(POSTURES),
            "fitted_force_N": f.fitted_force_N.tolist(),
            "target_force_N": f.target_force_N.tolist(),
            "residual_N": f.residual_N,
            "clearance_mm": (1e3 * f.clearance_m).tolist(),
            "clearance_by_bone_mm": {p: {b: 1e3 * v for b, v in d.items()} for p, d in f.clearance_by_bone_m.items()},
            "spread": f.spread,
            "starts": [asdict(s) for s in f.starts],
        }
    return out


def record_path(model_path: str | Path) -> Path:
    p = Path(model_path)
    return p.with_name(p.stem + ".pathfit.json")


def read_record(model_path: str | Path) -> dict | None:
    """The fit record beside ``model_path``, or None if there is none."""
    p = record_path(model_path)
    return load_record(p) if p.is_file() else None


def load_record(path: str | Path) -> dict:
    """A fit record (``<stem>.pathfit.json``); InputError names the file and what is wrong."""
    from thumbopt.files import read_text

    p = Path(path)
    try:
        d = json.loads(read_text(p, what="fit record"))
    except json.JSONDecodeError as exc:
        raise InputError(f"invalid JSON: {exc}", file=str(p)) from None
    if d.get("format") != RECORD_FORMAT:
        raise InputError("not a path-fit record", file=str(p), key="format", accepted=RECORD_FORMAT)
    return d


MODEL_HEADER = (
    "thumbopt default model: Holzbaur et al. 2005 thumb + five intrinsic muscles with fitted paths.\n"
    "Generated; do not edit by hand. Rebuild with (from the repository root):\n"
    "  thumbopt model build-default ../shared/reference/model/Stanford_VA_upper_limb_model_0.osim -o prefit.toml\n"
    "  thumbopt pathfit run --model prefit.toml -o thumbopt/data/holzbaur2005_thumb.toml\n"
    "or, to rewrite it from its fit record without refitting (a refit may pick another of OPP's equivalent paths):\n"
    "  thumbopt pathfit run --model prefit.toml --from-record thumbopt/data/holzbaur2005_thumb.pathfit.json \\\n"
    "      -o thumbopt/data/holzbaur2005_thumb.toml\n"
    "Every value carries its source (the `source` keys); docs/model.md explains the changes from the file,\n"
    "docs/pathfit.md the intrinsic path fit."
)


def write_fitted_model(run: FitRun, path: str | Path, header: str = MODEL_HEADER) -> Path:
    """Write the fitted model and its record (``<stem>.pathfit.json``); returns the record path."""
    write_spec(run.spec, path, header=header)
    rp = record_path(path)
    atomic_write_text(rp, json.dumps(fit_record(run), indent=1) + "\n")
    return rp
