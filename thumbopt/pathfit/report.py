"""``thumbopt pathfit report``: the fitted intrinsic muscles against the cadaveric data, from a model.

It reads the model it is given (never refits) and computes, for the five intrinsic muscles at the
two seed postures:

- the endpoint-force table (seed eq. 2, IP joint rigid, at Pearlman's applied load) against
  Pearlman et al. 2004: vectors, magnitude error, 3-D direction error, the view-plane angle
  differences beside Pearlman's direction SDs (:func:`thumbopt.model.validation.compare_model`);
- the moment arms (anatomical signs: flexion +, abduction +) against Smutz et al. 1998 and the
  list of those with the sign opposite to Smutz's, beside the seed's list;
- the seed's discussion claim: the same endpoint forces with Smutz 1998 moment arms instead of
  the model's, as a ratio to Pearlman's magnitudes (the seed: "nearly 4 times");
- where the ARMS hand-wrist model file is available, its intrinsic endpoint forces and moment
  arms beside ours (compared only: its numbers are never shipped);
- the fit record (every start, the spread of the solutions) when one lies beside the model file.

:func:`write_report` writes ``pathfit.csv`` (the table, fixed columns), ``moment_arms.csv``,
``report.md`` and the figures (Fig. 5 and Fig. 4 analogs, PNG and SVG).
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from thumbopt.model import literature
from thumbopt.model.spec import INTRINSIC, ModelSpec
from thumbopt.model.validation import EndpointComparison, compare_model

if TYPE_CHECKING:  # (imported where a model is evaluated: drawing stored data needs no numba)
    from thumbopt.model.thumb import ThumbModel

POSTURES = ("lateral", "opposition")
CSV_COLUMNS = (
    "muscle",
    "posture",
    "fit_palmar_N",
    "fit_ulnar_N",
    "fit_proximal_N",
    "target_palmar_N",
    "target_ulnar_N",
    "target_proximal_N",
    "magnitude_error_pct",
    "direction_error_deg",
)
#: The three DOFs of the seed's Fig. 4 (anatomical names of literature.smutz_moment_arms).
FIG4_DOFS = ("CMC_flexion", "CMC_abduction", "MP_flexion")
DOF_LABEL = {
    "CMC_flexion": "CMC flexion (+) / extension",
    "CMC_abduction": "CMC abduction (+) / adduction",
    "MP_flexion": "MCP flexion (+) / extension",
}
#: Moment arms whose sign the seed reports opposite to Smutz 1998 (section 3, Fig. 4).
SEED_SIGN_MISMATCHES = (
    ("FPB", "CMC_abduction", "lateral"),
    ("FPB", "CMC_abduction", "opposition"),
    ("OPP", "CMC_abduction", "lateral"),
    ("ADPt", "MP_flexion", "lateral"),
)
SEED_SMUTZ_RATIO = "nearly 4"
#: "At the mean" (the seed says ADPo, ADPt and APB "matched the mean"; read here as within 5 % of
#: the magnitude): the whole vector error within this percentage of Pearlman's magnitude, which
#: bounds the magnitude error and the direction error.
AT_MEAN_PCT = 5.0
#: Okabe-Ito colour-blind-safe palette.
COLOURS = {
    "fit": "#0072B2",
    "target": "#000000",
    "sd": "#E69F00",
    "smutz": "#999999",
    "arms": "#009E73",
    "seed": "#D55E00",
}
SMALL_MOMENT_ARM_MM = 0.5  # below this a sign is reported but flagged as not meaningful


@dataclass(frozen=True)
class ForceRow:
    """One muscle and posture: the model's fitted force against Pearlman's."""

    comparison: EndpointComparison

    @property
    def muscle(self) -> str:
        return self.comparison.muscle

    @property
    def posture(self) -> str:
        return self.comparison.posture

    @property
    def vector_error_pct(self) -> float:
        """|F_model - F_pearlman| as a percentage of |F_pearlman|."""
        c = self.comparison
        return float(100.0 * np.linalg.norm(c.model_force_N - c.target_force_N) / np.linalg.norm(c.target_force_N))

    @property
    def at_mean(self) -> bool:
        """At Pearlman's mean: the vector error within AT_MEAN_PCT of his magnitude (so the magnitude
        is within 5 % and the direction within 2.9 deg)."""
        return self.vector_error_pct <= AT_MEAN_PCT

    def csv_row(self) -> list[object]:
        c = self.comparison
        return [
            c.muscle,
            c.posture,
            *[float(v) for v in c.model_force_N],
            *[float(v) for v in c.target_force_N],
            float(c.magnitude_error_pct),
            float(c.angle_deg),
        ]


@dataclass(frozen=True)
class MomentArmRow:
    """Moment arm (mm, anatomical sign) of one muscle, DOF and posture: ours, Smutz, ARMS."""

    muscle: str
    dof: str
    posture: str
    model_mm: float
    smutz_mean_mm: float | None
    smutz_sd_mm: float | None
    arms_mm: float | None = None

    @property
    def sign_opposite(self) -> bool:
        return self.smutz_mean_mm is not None and self.smutz_mean_mm != 0.0 and self.model_mm * self.smutz_mean_mm < 0

    @property
    def arms_sign_opposite(self) -> bool:
        return (
            self.smutz_mean_mm is not None
            and self.arms_mm is not None
            and self.smutz_mean_mm != 0.0
            and self.arms_mm * self.smutz_mean_mm < 0
        )


@dataclass(frozen=True)
class SmutzCheck:
    """The intrinsic endpoint forces with Smutz 1998 moment arms, against Pearlman's magnitudes."""

    comparisons: tuple[EndpointComparison, ...]

    @property
    def ratios(self) -> np.ndarray:
        return np.array([np.linalg.norm(c.model_force_N) / np.linalg.norm(c.target_force_N) for c in self.comparisons])

    @property
    def mean_ratio(self) -> float:
        return float(self.ratios.mean())


@dataclass(frozen=True)
class PathfitReport:
    model_name: str
    forces: tuple[ForceRow, ...]
    moment_arms: tuple[MomentArmRow, ...]
    smutz: SmutzCheck
    fitted_smutz_ratio: float  # mean |F_model| / |F_pearlman| of the model itself
    muscles_with_path: tuple[str, ...]
    arms_forces: tuple[ForceRow, ...] = ()
    arms_source: str = ""
    record: dict | None = field(default=None, compare=False)

    @property
    def sign_mismatches(self) -> tuple[MomentArmRow, ...]:
        return tuple(r for r in self.moment_arms if r.sign_opposite)


# ============================================================================ computing
def _anatomical_moment_arms(model: ThumbModel, posture: str) -> dict[tuple[str, str], float]:
    """{(muscle, dof): mm} at a seed posture, flexion and abduction positive (no extensor hood)."""
    q = model.posture(posture)[None]
    R = model.moment_arms(q, posture=posture, extensor_hood=False)[0] * 1e3
    out = {}
    for i, c in enumerate(model.spec.coordinates):
        for k, m in enumerate(model.muscle_names):
            out[(m, c.anatomical_dof)] = float(R[i, k] * c.anatomical_sign)
    return out


def smutz_check(model: ThumbModel, muscles: tuple[str, ...] = INTRINSIC) -> SmutzCheck:
    """The seed's discussion claim: endpoint forces with Smutz 1998 moment arms (via the model's
    table, ``moment_arm_table = "smutz1998"``) in the model's kinematics, at Pearlman's load."""
    spec = model.spec
    muscles_tab = tuple(
        replace(m, points=(), wraps=(), moment_arm_table="smutz1998") if m.name in muscles else m for m in spec.muscles
    )
    from thumbopt.model.thumb import ThumbModel

    tab = ThumbModel(replace(spec, muscles=muscles_tab), muscles=model.muscle_names, extensor_hood=False)
    return SmutzCheck(tuple(compare_model(tab, muscles, map="3x3")))


def _force_rows(model: ThumbModel, muscles: tuple[str, ...]) -> tuple[ForceRow, ...]:
    rows = compare_model(model, muscles, map="3x3")
    order = {m: i for i, m in enumerate(muscles)}
    return tuple(ForceRow(c) for c in sorted(rows, key=lambda c: (order[c.muscle], POSTURES.index(c.posture))))


def build_report(
    spec: ModelSpec,
    *,
    arms_spec: ModelSpec | None = None,
    arms_source: str = "",
    record: dict | None = None,
    muscles: tuple[str, ...] = INTRINSIC,
) -> PathfitReport:
    """Everything the report shows, from a model (and optionally the ARMS model and a fit record)."""
    from thumbopt.model.thumb import ThumbModel

    model = ThumbModel(spec)
    forces = _force_rows(model, muscles)
    ours = {p: _anatomical_moment_arms(model, p) for p in POSTURES}
    arms = None
    arms_forces: tuple[ForceRow, ...] = ()
    if arms_spec is not None:
        am = ThumbModel(arms_spec)
        arms = {p: _anatomical_moment_arms(am, p) for p in POSTURES}
        arms_forces = _force_rows(am, tuple(m for m in muscles if m in am.muscle_names))
    rows = []
    for m in muscles:
        for dof in FIG4_DOFS:
            for p in POSTURES:
                e = literature.smutz_moment_arms(p).get((dof, m))
                rows.append(
                    MomentArmRow(
                        m,
                        dof,
                        p,
                        ours[p].get((m, dof), 0.0),
                        None if e is None else e.mean_mm,
                        None if e is None else e.sd_mm,
                        None if arms is None else arms[p].get((m, dof)),
                    )
                )
    sm = smutz_check(model, muscles)
    fitted_ratio = float(
        np.mean(
            [np.linalg.norm(r.comparison.model_force_N) / np.linalg.norm(r.comparison.target_force_N) for r in forces]
        )
    )
    with_path = tuple(m for m in muscles if spec.muscle(m).has_path)
    return PathfitReport(spec.name, forces, tuple(rows), sm, fitted_ratio, with_path, arms_forces, arms_source, record)


# ============================================================================ text
def _vec(v) -> str:
    return "(" + ", ".join(f"{x:+.2f}" for x in v) + ")"


def force_table(rows: tuple[ForceRow, ...]) -> tuple[list[str], list[list[object]]]:
    header = [
        "muscle",
        "posture",
        "fit_N (plm, uln, prx)",
        "pearlman_N",
        "vector_error_pct",
        "magnitude_error_pct",
        "magnitude_sd_pct",
        "direction_error_deg",
        "radial_view_diff_deg",
        "radial_view_sd_deg",
        "dorsal_view_diff_deg",
        "dorsal_view_sd_deg",
        "at_mean",
        "within_1sd",
    ]
    out = []
    for r in rows:
        c = r.comparison
        t = float(np.linalg.norm(c.target_force_N))
        out.append(
            [
                c.muscle,
                c.posture,
                _vec(c.model_force_N),
                _vec(c.target_force_N),
                r.vector_error_pct,
                float(c.magnitude_error_pct),
                float(100.0 * c.target_magnitude_sd_N / t),
                float(c.angle_deg),
                float(c.radial_view_deg),
                float(c.radial_view_sd_deg),
                float(c.dorsal_view_deg),
                float(c.dorsal_view_sd_deg),
                "yes" if r.at_mean else "no",
                "yes" if c.within_sd else "no",
            ]
        )
    return header, out


def _md_table(header, rows) -> str:
    def cell(v):
        return f"{v:.1f}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def markdown(rep: PathfitReport) -> str:
    """The whole report as Markdown (report.md)."""
    out = [f"# Intrinsic path fit report: {rep.model_name}", ""]
    tabled = [m for m in INTRINSIC if m not in rep.muscles_with_path]
    if tabled:
        out += [f"**Note:** {', '.join(tabled)} have no path in this model (Smutz 1998 moment arms).", ""]
    out += [
        "## Endpoint forces against Pearlman et al. 2004",
        "",
        (
            "Tip frame (+palmar, +ulnar, +proximal), N at Pearlman's applied load, seed eq. 2 with the IP joint rigid. "
            "`vector_error_pct`: |F - F_pearlman| / |F_pearlman|; `at_mean`: that within 5 % (so the magnitude is "
            "within 5 % and the direction within 2.9 deg); `within_1sd`: magnitude within Pearlman's magnitude SD and "
            "both view-plane directions (radial view: palmar-proximal plane; dorsal view: ulnar-proximal plane) "
            "within his SDs (thumbopt.model.validation)."
        ),
        "",
    ]
    out += [_md_table(*force_table(rep.forces)), ""]
    out += ["## Moment arms against Smutz et al. 1998 (mm; flexion +, abduction +)", ""]
    header = [
        "muscle",
        "dof",
        "posture",
        "model_mm",
        "smutz_mean_mm",
        "smutz_sd_mm",
        "within_smutz_sd",
        "sign_opposite",
    ]
    if any(r.arms_mm is not None for r in rep.moment_arms):
        header.append("arms_mm")
    rows = []
    for r in rep.moment_arms:
        if r.smutz_mean_mm is None or r.smutz_sd_mm is None:  # (the two are given together)
            within = "-"
        else:
            within = "yes" if abs(r.model_mm - r.smutz_mean_mm) <= r.smutz_sd_mm else "no"
        row = [
            r.muscle,
            r.dof,
            r.posture,
            r.model_mm,
            "-" if r.smutz_mean_mm is None else r.smutz_mean_mm,
            "-" if r.smutz_sd_mm is None else r.smutz_sd_mm,
            within,
            "yes" if r.sign_opposite else "no",
        ]
        if "arms_mm" in header:
            row.append("-" if r.arms_mm is None else r.arms_mm)
        rows.append(row)
    out += [_md_table(header, rows), ""]
    out += ["## Moment arms with the sign opposite to Smutz 1998", ""]
    seed = {(m, d, p) for m, d, p in SEED_SIGN_MISMATCHES}
    ours = {(r.muscle, r.dof, r.posture) for r in rep.sign_mismatches}
    mrows = []
    for key in sorted(seed | ours, key=lambda k: (INTRINSIC.index(k[0]), FIG4_DOFS.index(k[1]), POSTURES.index(k[2]))):
        r = next(x for x in rep.moment_arms if (x.muscle, x.dof, x.posture) == key)
        small = " (under 0.5 mm)" if abs(r.model_mm) < SMALL_MOMENT_ARM_MM else ""
        mrows.append(
            [
                *key,
                f"{r.model_mm:+.2f}{small}",
                f"{r.smutz_mean_mm:+.2f}",
                "yes" if key in seed else "no",
                "yes" if key in ours else "no",
            ]
            + (["yes" if r.arms_sign_opposite else "no"] if r.arms_mm is not None else [])
        )
    mh = ["muscle", "dof", "posture", "model_mm", "smutz_mean_mm", "opposite_in_seed", "opposite_here"]
    if any(r.arms_mm is not None for r in rep.moment_arms):
        mh.append("opposite_in_arms")
    out += [_md_table(mh, mrows), ""]
    out += [
        "## The seed's claim: endpoint forces with Smutz 1998 moment arms",
        "",
        (
            f"Mean |F| / |F_pearlman| over the ten muscle-posture pairs with Smutz 1998 moment arms in this model's "
            f"kinematics: **{rep.smutz.mean_ratio:.2f}** (the seed: {SEED_SMUTZ_RATIO}); with the model's own moment arms: "
            f"{rep.fitted_smutz_ratio:.2f}."
        ),
        "",
    ]
    srows = [
        [
            c.muscle,
            c.posture,
            _vec(c.model_force_N),
            _vec(c.target_force_N),
            float(np.linalg.norm(c.model_force_N) / np.linalg.norm(c.target_force_N)),
            float(c.angle_deg),
        ]
        for c in rep.smutz.comparisons
    ]
    out += [
        _md_table(
            ["muscle", "posture", "smutz_moment_arms_N", "pearlman_N", "magnitude_ratio", "direction_error_deg"], srows
        ),
        "",
    ]
    if rep.arms_forces:
        out += [
            "## The ARMS hand-wrist model's intrinsic paths (published reference, compared only)",
            "",
            (
                f"Source: {rep.arms_source}. Its own kinematics (the same Holzbaur joints, flexion axes negated) and "
                "tip point; same map and loads."
            ),
            "",
            _md_table(*force_table(rep.arms_forces)),
            "",
        ]
    if rep.record:
        out += ["## The fit (record beside the model file)", ""]
        rrows = []
        for m, d in rep.record.get("muscles", {}).items():
            s = d.get("spread", {})
            rrows.append(
                [
                    m,
                    d["origin_body"],
                    d["insertion_body"],
                    f"{d['residual_N']:.3g}",
                    s.get("n_starts"),
                    s.get("n_feasible"),
                    s.get("n_equivalent"),
                    float(s.get("origin_spread_mm", float("nan"))),
                    float(s.get("insertion_spread_mm", float("nan"))),
                    float(s.get("moment_arm_spread_mm", float("nan"))),
                    f"{s.get('residual_median_N', float('nan')):.3g}",
                    _active_bounds(d),
                    _nearest_bone(d),
                ]
            )
        out += [
            _md_table(
                [
                    "muscle",
                    "origin_body",
                    "insertion_body",
                    "residual_N",
                    "starts",
                    "feasible",
                    "equivalent",
                    "origin_spread_mm",
                    "insertion_spread_mm",
                    "moment_arm_spread_mm",
                    "median_start_residual_N",
                    "at_bounds",
                    "nearest_bone_mm (lateral; opposition)",
                ],
                rrows,
            ),
            "",
            (
                "`equivalent`: starts within 1e-3 N of the best residual that clear bone; the spreads are the largest "
                "distances of their fitted points (and moment arms) from the chosen solution's. `at_bounds`: fitted "
                "coordinates on their box bound (o = origin side, i = insertion side)."
            ),
            "",
        ]
    return "\n".join(out)


def _nearest_bone(d: dict) -> str:
    by = d.get("clearance_by_bone_mm")
    if not by:
        return "-"
    parts = []
    for p in POSTURES:
        bone, v = min(by[p].items(), key=lambda kv: kv[1])
        parts.append(f"{bone} {v:.3f}")
    return "; ".join(parts)


def _active_bounds(d: dict) -> str:
    names = ["o.palmar", "o.radial", "o.distal", "i.palmar", "i.radial", "i.distal"]
    x, lo, hi = (np.asarray(d[k], dtype=float) for k in ("x_mm", "lower_mm", "upper_mm"))
    at = [
        f"{n}={'lo' if abs(v - a) < 1e-6 else 'hi'}"
        for n, v, a, b in zip(names, x, lo, hi, strict=True)
        if abs(v - a) < 1e-6 or abs(v - b) < 1e-6
    ]
    return ", ".join(at) or "-"


# ============================================================================ files
def _write_rows(path: str | Path, header: list[str], rows) -> None:
    """CSV of ``rows`` under ``header``, written atomically (a temporary file renamed into place)."""
    from thumbopt.files import atomic_write_text

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    atomic_write_text(path, buf.getvalue())


def write_csv(rep: PathfitReport, path: str | Path) -> None:
    _write_rows(
        path, list(CSV_COLUMNS), ([repr(v) if isinstance(v, float) else v for v in r.csv_row()] for r in rep.forces)
    )


def write_moment_arm_csv(rep: PathfitReport, path: str | Path) -> None:
    _write_rows(
        path,
        ["muscle", "dof", "posture", "model_mm", "smutz_mean_mm", "smutz_sd_mm", "sign_opposite", "arms_mm"],
        (
            [
                r.muscle,
                r.dof,
                r.posture,
                repr(r.model_mm),
                "" if r.smutz_mean_mm is None else repr(r.smutz_mean_mm),
                "" if r.smutz_sd_mm is None else repr(r.smutz_sd_mm),
                int(r.sign_opposite),
                "" if r.arms_mm is None else repr(r.arms_mm),
            ]
            for r in rep.moment_arms
        ),
    )


def write_report(rep: PathfitReport, out_dir: str | Path, figures: bool = True) -> list[Path]:
    """Write pathfit.csv, moment_arms.csv, report.md and (``figures``) the two figures; returns the paths."""
    from thumbopt.files import atomic_write_text

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "pathfit.csv", out / "moment_arms.csv", out / "report.md"]
    write_csv(rep, paths[0])
    write_moment_arm_csv(rep, paths[1])
    atomic_write_text(paths[2], markdown(rep) + "\n")
    if figures:
        from thumbopt.pathfit import figures as figs

        paths += figs.fig5(rep, out / "fig5_endpoint_forces")
        paths += figs.fig4(rep, out / "fig4_moment_arms")
    return paths


def figures(model: ThumbModel) -> list[tuple[str, object, str]]:
    """The Fig. 5 and Fig. 4 analogs of ``model``'s intrinsic paths, for study reports.

    The interface of :mod:`thumbopt.report.pathfit_hook`: ``[(name, Figure, caption)]``; drawn
    from the model's stored paths and the shipped literature data (no refit).
    """
    return _figures(build_report(model.spec))


def figures_from_data(data: dict[str, Any]) -> list[tuple[str, object, str]]:
    """:func:`figures` drawn from :func:`figure_data` (a study's ``pathfit.json``) instead of a model:
    no model is loaded or evaluated (nor numba imported). ValueError if ``data`` is not such data."""
    return _figures(report_from_data(data))


def _figures(rep: PathfitReport) -> list[tuple[str, object, str]]:
    from thumbopt.pathfit import figures as figs

    return [
        (
            "fig5_endpoint_forces",
            figs.fig5_figure(rep),
            "Seed Fig. 5 analog: tip forces of the fitted intrinsic paths (eq. 2, IP joint rigid) against Pearlman et al. "
            "2004 mean +- 1 SD (magnitude and radial-view direction), in the proximal-palmar plane, at Pearlman's loads.",
        ),
        (
            "fig4_moment_arms",
            figs.fig4_figure(rep),
            "Seed Fig. 4 analog: moment arms of the fitted intrinsic paths against Smutz et al. 1998 mean +- SD "
            "(flexion and abduction positive); * marks a sign opposite to Smutz's.",
        ),
    ]


# ============================================================================ stored data
#: Format tag of :func:`figure_data` (a study's ``pathfit.json``).
FIGURE_DATA_FORMAT = "thumbopt-pathfit-figures-1"
_VECTORS = ("model_force_N", "target_force_N")


def figure_data(spec: ModelSpec) -> dict[str, Any]:
    """What :func:`figures` draws for the model ``spec``, as JSON-able data (the study stores it as
    ``pathfit.json`` beside its results, so that its report draws the figures of the model the study
    ran, from the results): :func:`report_data` of :func:`build_report` (no ARMS model, no record)."""
    return report_data(build_report(spec))


def _comparison_data(c: EndpointComparison) -> dict[str, Any]:
    return {f.name: (getattr(c, f.name).tolist() if f.name in _VECTORS else getattr(c, f.name)) for f in fields(c)}


def _comparison(d: Any) -> EndpointComparison:
    if not isinstance(d, dict) or set(d) != {f.name for f in fields(EndpointComparison)}:
        raise ValueError(
            f"an endpoint comparison needs exactly the keys {[f.name for f in fields(EndpointComparison)]}"
        )
    vec = {k: np.asarray(d[k], dtype=float) for k in _VECTORS}
    if any(v.shape != (3,) for v in vec.values()):
        raise ValueError("an endpoint comparison's forces are 3-vectors")
    return EndpointComparison(**{**d, **vec})


def report_data(rep: PathfitReport) -> dict[str, Any]:
    """``rep`` as JSON-able data (its fit record left out); :func:`report_from_data` reads it back."""
    return {
        "format": FIGURE_DATA_FORMAT,
        "model_name": rep.model_name,
        "forces": [_comparison_data(r.comparison) for r in rep.forces],
        "moment_arms": [{f.name: getattr(r, f.name) for f in fields(r)} for r in rep.moment_arms],
        "smutz": [_comparison_data(c) for c in rep.smutz.comparisons],
        "fitted_smutz_ratio": rep.fitted_smutz_ratio,
        "muscles_with_path": list(rep.muscles_with_path),
        "arms_forces": [_comparison_data(r.comparison) for r in rep.arms_forces],
        "arms_source": rep.arms_source,
    }


def report_from_data(data: Any) -> PathfitReport:
    """The :class:`PathfitReport` of :func:`report_data`'s output; ValueError naming what is wrong."""
    if not isinstance(data, dict) or data.get("format") != FIGURE_DATA_FORMAT:
        raise ValueError(f"not path-fit figure data (format {FIGURE_DATA_FORMAT!r} expected)")
    try:
        return PathfitReport(
            str(data["model_name"]),
            tuple(ForceRow(_comparison(c)) for c in data["forces"]),
            tuple(MomentArmRow(**r) for r in data["moment_arms"]),
            SmutzCheck(tuple(_comparison(c) for c in data["smutz"])),
            float(data["fitted_smutz_ratio"]),
            tuple(str(m) for m in data["muscles_with_path"]),
            tuple(ForceRow(_comparison(c)) for c in data["arms_forces"]),
            str(data["arms_source"]),
        )
    except (KeyError, TypeError) as exc:
        raise ValueError(f"path-fit figure data: {type(exc).__name__}: {exc}") from None


def radial_view(v: np.ndarray) -> tuple[float, float]:
    """(proximal, palmar) components: the palmar-proximal plane of Pearlman's radial view."""
    return float(v[2]), float(v[0])


def sd_region(c: EndpointComparison, n: int = 60) -> np.ndarray:
    """(k, 2) polygon (proximal, palmar) of the +-1 SD region of Pearlman's vector in the radial view:
    angles within his radial-view direction SD of his vector's, lengths within his magnitude SD
    (scaled by the vector's projection onto the plane)."""
    T = c.target_force_N
    px, py = radial_view(T)
    L = math.hypot(px, py)
    th = math.atan2(py, px)
    scale = L / float(np.linalg.norm(T))
    r0 = max(0.0, (float(np.linalg.norm(T)) - c.target_magnitude_sd_N) * scale)
    r1 = (float(np.linalg.norm(T)) + c.target_magnitude_sd_N) * scale
    sd = math.radians(c.radial_view_sd_deg)
    a = np.linspace(th - sd, th + sd, n)
    outer = np.stack([r1 * np.cos(a), r1 * np.sin(a)], axis=1)
    inner = np.stack([r0 * np.cos(a[::-1]), r0 * np.sin(a[::-1])], axis=1)
    return np.vstack([outer, inner])


__all__ = [
    "CSV_COLUMNS",
    "PathfitReport",
    "build_report",
    "figure_data",
    "figures_from_data",
    "markdown",
    "report_data",
    "report_from_data",
    "smutz_check",
    "write_report",
]
