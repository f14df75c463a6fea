"""The choices Valero-Cuevas 2003 leave unstated, enumerated and scored against their simulations 1 and 2.

``thumbopt study vc2003-choices SIM1.toml SIM2.toml -o DIR [--samples N] [--workers N]``, or
``python -m thumbopt.study.vc2003_choices SIM1.toml SIM2.toml -o DIR``, with the shipped
``studies/valero_cuevas2003.toml`` and ``studies/valero_cuevas2003_sim2.toml``. Every
configuration is the product of one level of each axis:

- ``torque_components``: the tip torques J_s keeps, x y (A6) or y z ((x, z) is singular at the key
  posture, where both abduction angles are 0 with SD 0, so it is left out);
- ``cmc_order``, ``mp_order``: rotation order within the joint (flexion first or abduction first);
- ``abduction_moves_tip``: radial (A11) or ulnar;
- ``hood``: the extensor mechanism, linear (A4), none, full (thumbopt.model.orthogonal);
- ``direction_constraint``: box (each perpendicular component <= 17 % of the maximized one, the
  shipped problems) or cone (the octagon inscribed in VC2003's 10 deg cone, the ``*_cone.toml``
  beside each spec's problem);
- ``validity``: off, or VC2003's filter with the experimental range mean +- k SD (k = 0.5, 1,
  1.35, 2) and "non-zero" above 0.01 N, and k = 1 with the threshold 1e-6, 0.1 and 1 N.

The first six axes change the LPs (2 x 2 x 2 x 2 x 3 x 2 = 96 configurations, each solved for
both simulations, postures and all five directions on the same random draws: the specs' seeds);
the filter only changes which samples are averaged, so it multiplies them to 768 rows per
simulation. Scores, per row:

- simulation 1 (VC2003 Table 3 model column, 10 means): ``sim1_score`` = mean |ln(ours / theirs)|
  over the 10 (posture, direction) means, and ``sim1_within_1sd`` = how many of ours lie within
  their SD;
- simulation 2 (their 1.96 +- 1.28 and 0.64 +- 0.28 N m): ``sim2_exp_model`` and
  ``sim2_tip_torque_Nm`` (mean over the 10 means), ``sim2_score`` = the mean of |ln(ours /
  theirs)| of the two, ``sim2_within_25pct`` = both within 25 %;
- the valid share per posture (``sim1_valid_lateral`` ...: valid samples of N; VC2003 kept at least
  1620 and 2250 of 5000).

Writes ``DIR/vc2003_choices.csv`` (one row per configuration and filter) and
``DIR/vc2003_choices.json`` (the specs, axes, filters, samples, run time, versions).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from itertools import product
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from thumbopt.errors import InputError, SpecError
from thumbopt.model.constants import ABDUCTION_SIDES, HOOD_VARIANTS, JOINT_ORDERS
from thumbopt.study.analysis import VC2003_SIMULATION, human_forces, summarize_study, vc2003_simulation_results
from thumbopt.study.spec import OrthogonalOptions, StudySpec, load_study
from thumbopt.study.validity import ALL_FIVE, CertifiedSamples, SampleFilter, ValeroCuevas2003Validity

#: The axes that change the LPs, each with its levels (the first level is the shipped choice).
AXES: dict[str, tuple] = {
    "torque_components": (("x", "y"), ("y", "z")),
    "cmc_order": JOINT_ORDERS,
    "mp_order": JOINT_ORDERS,
    "abduction_moves_tip": ABDUCTION_SIDES,
    "hood": HOOD_VARIANTS,
    "direction_constraint": ("box", "cone"),
}
#: Validity filters: None (off) or (range_sd, nonzero_N); (1.0, 0.01) is the shipped one (S10).
FILTERS: tuple[tuple[float, float] | None, ...] = (
    None,
    (0.5, 0.01),
    (1.0, 0.01),
    (1.35, 0.01),
    (2.0, 0.01),
    (1.0, 1e-6),
    (1.0, 0.1),
    (1.0, 1.0),
)
#: Simulation 2 passes when exp:model and the tip torque are each within this fraction of VC2003's.
SIM2_TOLERANCE = 0.25


@dataclass(frozen=True)
class Configuration:
    """One level of each LP-changing axis."""

    torque_components: tuple[str, str]
    cmc_order: str
    mp_order: str
    abduction_moves_tip: str
    hood: str
    direction_constraint: str

    def orthogonal(self) -> OrthogonalOptions:
        return OrthogonalOptions(
            torque_components=self.torque_components,
            cmc_order=self.cmc_order,
            mp_order=self.mp_order,
            abduction_moves_tip=self.abduction_moves_tip,
            hood=self.hood,
        )

    def labels(self) -> dict[str, str]:
        return {
            "torque_components": "".join(self.torque_components),
            "cmc_order": self.cmc_order,
            "mp_order": self.mp_order,
            "abduction_moves_tip": self.abduction_moves_tip,
            "hood": self.hood,
            "direction_constraint": self.direction_constraint,
        }


def configurations(axes: dict[str, tuple] | None = None) -> list[Configuration]:
    """Every combination of the levels of ``axes`` (default :data:`AXES`; a partial dict keeps the
    other axes at their shipped level)."""
    levels = {k: (axes[k] if axes and k in axes else (v if axes is None else v[:1])) for k, v in AXES.items()}
    return [Configuration(*combo) for combo in product(*levels.values())]


def _cone_problem(problem: str) -> str:
    p = Path(problem)
    cone = p.with_name(f"{p.stem}_cone.toml")
    if not cone.exists():
        raise SpecError(
            f"the cone variant of {p.name} is missing: {cone}",
            file=str(p),
            key="problem",
            accepted=f"{cone.name} beside the problem",
        )
    return str(cone)


def _variant(spec: StudySpec, config: Configuration) -> StudySpec:
    problem = spec.problem if config.direction_constraint == "box" else _cone_problem(spec.problem)
    return replace(spec, orthogonal=config.orthogonal(), problem=problem)


def _solve_table(spec: StudySpec) -> pa.Table:
    """samples.parquet of ``spec`` (every task, in order), made in this process without a results directory."""
    from thumbopt.study.execute import run_task
    from thumbopt.study.store import task_table

    return pa.concat_tables(
        [task_table(run_task(spec, cell, posture)) for cell, posture in spec.tasks()], promote_options="default"
    )


def _filter(f: tuple[float, float] | None, human) -> SampleFilter:
    return CertifiedSamples() if f is None else ValeroCuevas2003Validity(human=human, range_sd=f[0], nonzero_N=f[1])


def _log_error(ours: float, theirs: float) -> float:
    return abs(math.log(ours / theirs)) if ours > 0 and theirs > 0 and math.isfinite(ours) else float("inf")


def score_configuration(
    sim1: StudySpec, sim2: StudySpec, config: Configuration, filters: tuple = FILTERS
) -> list[dict[str, Any]]:
    """One row per filter: the configuration's levels, its simulation 1 and 2 scores, valid shares
    and the simulation 1 means per (posture, direction)."""
    human = human_forces(sim1.human)
    tables = {"sim1": _solve_table(_variant(sim1, config)), "sim2": _solve_table(_variant(sim2, config))}
    pub = vc2003_simulation_results()
    em_pub = pub[(2, "exp_model_ratio")][0]
    tq_pub = pub[(2, "tip_torque")][0]
    cond = tables["sim1"].column("jacobian_condition").to_numpy(zero_copy_only=False)
    out = []
    for f in filters:
        flt = _filter(f, human)
        row: dict[str, Any] = {
            **config.labels(),
            "validity": "off" if f is None else "valero_cuevas_2003",
            "validity_range_sd": float("nan") if f is None else f[0],
            "validity_nonzero_N": float("nan") if f is None else f[1],
        }
        for name, spec in (("sim1", sim1), ("sim2", sim2)):
            s = summarize_study(tables[name], spec, flt)
            for t in s.table3:
                row[f"{name}_valid_{t['posture']}"] = t["n_valid"]
            if name == "sim1":
                errs = [_log_error(r["force_mean_N"], r["published_mean_N"]) for r in s.rows]
                row["sim1_score"] = float(np.mean(errs))
                row["sim1_within_1sd"] = int(
                    sum(abs(r["force_mean_N"] - r["published_mean_N"]) <= r["published_sd_N"] for r in s.rows)
                )
                row["sim1_exp_model"] = s.headline["exp_model_mean"]
                for r in s.rows:
                    row[f"sim1_{r['posture']}_{r['direction']}_N"] = r["force_mean_N"]
            else:
                em, tq = s.headline["exp_model_mean"], s.headline["tip_torque_mean_Nm"]
                row["sim2_exp_model"] = em
                row["sim2_tip_torque_Nm"] = tq
                row["sim2_score"] = (_log_error(em, em_pub) + _log_error(tq, tq_pub)) / 2
                row["sim2_within_25pct"] = bool(
                    abs(em / em_pub - 1) <= SIM2_TOLERANCE and abs(tq / tq_pub - 1) <= SIM2_TOLERANCE
                )
        row["jacobian_condition_median"] = float(np.median(cond))
        row["jacobian_condition_max"] = float(np.max(cond))
        out.append(row)
    return out


def _check(spec: StudySpec, simulation: int) -> None:
    if VC2003_SIMULATION.get(spec.published) != simulation:
        want = [k for k, v in VC2003_SIMULATION.items() if v == simulation][0]
        raise SpecError(
            f"expected a VC2003 simulation {simulation} spec (published = {want!r}), got {spec.published!r}",
            file=spec.path,
            key="reference.published",
            accepted=want,
        )
    if any(c.kinematics != "orthogonal" for c in spec.cells):
        raise SpecError(
            "the enumeration varies the orthogonal kinematics: every cell must be orthogonal",
            file=spec.path,
            key="factors.kinematics",
            accepted="orthogonal",
        )
    missing = [d for d in ALL_FIVE if d not in spec.directions]
    if missing:
        raise SpecError(
            f"the scores need all five directions; missing {', '.join(missing)}", file=spec.path, key="directions"
        )


def _init_worker() -> None:
    from thumbopt.study.execute import worker_init

    worker_init()


def enumerate_choices(
    sim1: StudySpec,
    sim2: StudySpec,
    *,
    axes: dict[str, tuple] | None = None,
    filters: tuple = FILTERS,
    workers: int = 1,
    progress=None,
) -> list[dict[str, Any]]:
    """Score every configuration of ``axes`` (default :data:`AXES`) with every filter; rows in
    configuration order. ``progress(done, total)`` is called as configurations finish."""
    _check(sim1, 1)
    _check(sim2, 2)
    configs = configurations(axes)
    for c in configs:  # a missing cone problem fails before any work
        _variant(sim1, c), _variant(sim2, c)
    results: dict[int, list[dict]] = {}
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker) as pool:
            futures = {pool.submit(score_configuration, sim1, sim2, c, filters): i for i, c in enumerate(configs)}
            for n, fut in enumerate(as_completed(futures), 1):
                results[futures[fut]] = fut.result()
                if progress:
                    progress(n, len(configs))
    else:
        for i, c in enumerate(configs):
            results[i] = score_configuration(sim1, sim2, c, filters)
            if progress:
                progress(i + 1, len(configs))
    return [r for i in range(len(configs)) for r in results[i]]


def axis_summary(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per axis and level: the best and the median simulation 1 score, the most means within 1 SD,
    and how many rows pass simulation 2, over every row with that level (what identifies a choice)."""
    out = []
    axes = list(AXES) + ["validity_range_sd"]
    for axis in axes:
        levels = sorted({str(r[axis]) for r in rows})
        for level in levels:
            sub = [r for r in rows if str(r[axis]) == level]
            s1 = np.array([r["sim1_score"] for r in sub])
            out.append(
                {
                    "axis": axis,
                    "level": level,
                    "rows": len(sub),
                    "sim1_score_best": float(np.min(s1)),
                    "sim1_score_median": float(np.median(s1)),
                    "sim1_within_1sd_max": int(max(r["sim1_within_1sd"] for r in sub)),
                    "sim2_within_25pct": int(sum(r["sim2_within_25pct"] for r in sub)),
                    "sim2_score_best": float(min(r["sim2_score"] for r in sub)),
                }
            )
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, bool) or not isinstance(v, float):
        return str(v)
    return "nan" if math.isnan(v) else ("inf" if math.isinf(v) else f"{v:.4g}")


def to_csv(rows: list[dict[str, Any]]) -> str:
    cols = list(rows[0])
    lines = [",".join(cols)] + [",".join(_fmt(r[c]) for c in cols) for r in rows]
    return "\n".join(lines) + "\n"


def write(rows: list[dict[str, Any]], out_dir: Path, meta: dict[str, Any]) -> None:
    from thumbopt.files import atomic_write_text

    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "vc2003_choices.csv", to_csv(rows))
    atomic_write_text(out_dir / "vc2003_choices_axes.csv", to_csv(axis_summary(rows)))
    atomic_write_text(out_dir / "vc2003_choices.json", json.dumps(meta, indent=2, default=str))


def run(
    sim1_path: str, sim2_path: str, out_dir: str, *, samples: int | None = None, workers: int = 1, quiet: bool = False
) -> list[dict[str, Any]]:
    """Load both specs, enumerate, write DIR/vc2003_choices.csv (+ _axes.csv, .json); return the rows."""
    from thumbopt.files import output_dir
    from thumbopt.study.run import _versions

    out = output_dir(out_dir, what="output directory", key="-o")
    if (out / "vc2003_choices.csv").exists():
        raise InputError(
            "the output directory already holds vc2003_choices.csv; choose a new directory", file=str(out), key="-o"
        )
    if workers < 1:
        raise InputError("--workers must be >= 1", key="--workers")
    sim1 = load_study(sim1_path).with_overrides(samples=samples)
    sim2 = load_study(sim2_path).with_overrides(samples=samples)
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        if not quiet and sys.stderr.isatty():
            print(f"\rconfigurations: {done} of {total}", end="" if done < total else "\n", file=sys.stderr, flush=True)

    rows = enumerate_choices(sim1, sim2, workers=workers, progress=progress)
    seconds = time.perf_counter() - t0
    meta = {
        "format": "thumbopt-vc2003-choices-1",
        "seconds": seconds,
        "workers": workers,
        "samples": sim1.samples,
        "axes": {k: ["".join(v) if isinstance(v, tuple) else v for v in lv] for k, lv in AXES.items()},
        "filters": [None if f is None else {"range_sd": f[0], "nonzero_N": f[1]} for f in FILTERS],
        "specs": {
            name: {"path": s.path, "sha256": hashlib.sha256(Path(s.path).read_bytes()).hexdigest(), "spec": s.to_dict()}
            for name, s in (("sim1", sim1), ("sim2", sim2))
        },
        "versions": _versions(),
        "rows": len(rows),
    }
    write(rows, out, meta)
    return rows


def print_report(rows: list[dict[str, Any]], out_dir: str) -> None:
    """The shipped configuration, the best by each score, and the per-axis summary."""
    from thumbopt.commands._table import format_table

    keys = [
        "torque_components",
        "cmc_order",
        "mp_order",
        "abduction_moves_tip",
        "hood",
        "direction_constraint",
        "validity_range_sd",
        "validity_nonzero_N",
    ]
    show = keys + [
        "sim1_score",
        "sim1_within_1sd",
        "sim1_valid_lateral",
        "sim1_valid_opposition",
        "sim2_exp_model",
        "sim2_tip_torque_Nm",
        "sim2_within_25pct",
    ]
    shipped = [
        r
        for r in rows
        if all(
            r[k] == v
            for k, v in (
                ("torque_components", "xy"),
                ("cmc_order", "flexion_first"),
                ("mp_order", "flexion_first"),
                ("hood", "linear"),
                ("abduction_moves_tip", "radial"),
                ("direction_constraint", "box"),
            )
        )
    ]
    best = sorted(rows, key=lambda r: (r["sim1_score"], -r["sim1_within_1sd"]))[:10]
    print(f"{len(rows)} rows ({len(rows) // len(FILTERS)} configurations x {len(FILTERS)} filters)")
    print("\nthe shipped configuration, every filter:")
    print(format_table(show, [[_fmt(r[c]) for c in show] for r in shipped]))
    print("\nthe 10 best simulation 1 scores (mean |ln(ours / VC2003)| over the 10 means):")
    print(format_table(show, [[_fmt(r[c]) for c in show] for r in best]))
    summ = axis_summary(rows)
    cols = list(summ[0])
    print("\nper axis and level, over every row with that level:")
    print(format_table(cols, [[_fmt(r[c]) for c in cols] for r in summ]))
    print(f"\nwritten: {out_dir}/vc2003_choices.csv, vc2003_choices_axes.csv, vc2003_choices.json")


def add_arguments(p: argparse.ArgumentParser) -> None:
    from thumbopt.commands._args import MAX_STUDY_SAMPLES, MAX_WORKERS, integer

    p.add_argument(
        "sim1",
        metavar="SIM1",
        nargs="?",
        default="valero_cuevas2003",
        help="VC2003 simulation 1 spec, a path or a shipped name (default: valero_cuevas2003)",
    )
    p.add_argument(
        "sim2",
        metavar="SIM2",
        nargs="?",
        default="valero_cuevas2003_sim2",
        help="VC2003 simulation 2 spec, a path or a shipped name (default: valero_cuevas2003_sim2)",
    )
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory (new, or without results)")
    p.add_argument(
        "--samples",
        type=integer(10, MAX_STUDY_SAMPLES, why="memory: a task holds all its samples"),
        default=None,
        help=f"samples per posture, 10..{MAX_STUDY_SAMPLES} (overrides the specs' 5000)",
    )
    p.add_argument(
        "--workers", type=integer(1, MAX_WORKERS), default=1, help=f"worker processes, 1..{MAX_WORKERS} (default 1)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")


def main_args(args) -> int:
    t0 = time.perf_counter()
    from thumbopt.specs import resolve_spec

    sim1 = str(resolve_spec(args.sim1, "study", key="SIM1"))
    sim2 = str(resolve_spec(args.sim2, "study", key="SIM2"))
    rows = run(sim1, sim2, args.output, samples=args.samples, workers=args.workers, quiet=args.quiet)
    print_report(rows, args.output)
    print(f"run time: {time.perf_counter() - t0:.0f} s")
    return 0


def main(argv: list[str] | None = None) -> int:
    from thumbopt.commands._args import ArgumentParser

    p = ArgumentParser(prog="python -m thumbopt.study.vc2003_choices", description=__doc__.splitlines()[0])
    add_arguments(p)
    try:
        return main_args(p.parse_args(argv))
    except InputError as exc:
        print(f"thumbopt: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
