"""Summaries of a study's samples: per cell, posture and direction; the seed's Table 3 analog;
factor effects; convergence. Pure functions of the stored table (numpy), so a report can
recompute them without rerunning anything.

Conventions:

- A sample counts when its LP answer is certified optimal by thumbopt (``certified``); failed,
  infeasible and singular samples keep their status in ``samples.parquet`` and are excluded here
  (their count is in ``summary.csv``). With a validity filter (``[analysis] validity``,
  :mod:`thumbopt.study.validity`) only the valid samples count; ``n_valid`` and ``sample_set``
  say which samples every averaged column of a row averages.
- ``tip_torque_magnitude_mean_Nm``: mean over the counted samples of the length of the output
  tip torque vector (|tau_z| for the 4-DOF thumb; the two output torques for the 5-DOF one).
  ``jacobian_condition_median`` / ``_max``: the unit-free J_s condition number
  (thumbopt.model.conditioning) over every sample of the row, singular ones included.
- Headline (``Summary.headline``): exp:model = human mean / model mean per (posture,
  direction), mean and SD (ddof 1) over the rows, and the mean and SD of the rows' tip torque
  means: the numbers Valero-Cuevas 2003 report per simulation (4.1 +- 2.9 for simulation 1;
  1.96 +- 1.28 and 0.64 +- 0.28 N m for simulation 2).
- ratio = Monte Carlo mean force / human mean force (Valero-Cuevas 2003 Table 3; their "key"
  posture is the lateral pinch).
- Table 3: per cell and posture, ``mean_ratio`` and ``sd_ratio`` are the mean and SD (ddof = 1)
  of the five per-direction ratios, the convention of Valero-Cuevas 2003 (their 4.1 +- 2.9 is the
  mean and SD of exp:model over directions and postures) that the seed's Table 3 follows.
- Convergence (the seed's criterion, read literally): the mean over the last 10 % of
  samples within 2 % of the final mean, per cell, posture and direction (``converged``). Also
  reported, Valero-Cuevas 2003's wording of the same idea ("mean ... within 2 % over the last
  10 % of valid runs"): the running mean stays within 2 % of the final mean over the last 10 %
  of samples (``running_mean_converged``, with its largest deviation). The first is a far
  stricter test: the mean of the last 500 of 5000 samples has a standard error of
  SD / sqrt(500), about 3-5 % of the mean for these heavy-tailed forces. A mean that is the
  same in every sample (0 N where the muscles cannot push at all) converges with error 0; with
  no counted sample, or a final mean of 0 from samples that differ, the error is NaN (not
  converged): :func:`convergence`.
- Factor effects: for each pair of cells that differ only in one factor, the ratio of their
  Table-3 mean ratios (e.g. experimental / orthogonal), averaged over the pairs; per posture and
  over both postures.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from importlib import resources
from typing import Any

import numpy as np
import pyarrow as pa

from thumbopt.model import literature
from thumbopt.study.columns import numbers, text_codes
from thumbopt.study.spec import SIMULATION_NUMBER, StudySpec
from thumbopt.study.validity import ALL_FIVE, CertifiedSamples, SampleFilter

LIT_POSTURE = {"lateral": "key", "opposition": "opposition"}
FACTOR_PAIRS = {
    "kinematics": ("experimental", "orthogonal"),
    "max_forces": ("imaging", "cadaveric"),
    "moment_arms": ("model", "literature"),
}
SEED_FACTOR_EFFECTS = {"kinematics": 3.2, "max_forces": 1.8, "moment_arms": 1.0}
SUMMARY_COLUMNS = (
    "simulation",
    "kinematics",
    "moment_arms",
    "max_forces",
    "posture",
    "direction",
    "n_samples",
    "n_certified",
    "n_failed",
    "force_mean_N",
    "force_sd_N",
    "human_mean_N",
    "human_sd_N",
    "ratio",
    "last_fraction_mean_N",
    "convergence_error",
    "converged",
    "running_mean_max_deviation",
    "running_mean_converged",
    "n_valid",
    "sample_set",
    "tip_torque_magnitude_mean_Nm",
    "jacobian_condition_median",
    "jacobian_condition_max",
    "published_mean_N",
    "published_sd_N",
)
TABLE3_COLUMNS = (
    "simulation",
    "kinematics",
    "moment_arms",
    "max_forces",
    "posture",
    "mean_ratio",
    "sd_ratio",
    "published_mean_ratio",
    "published_sd_ratio",
    "n_samples",
    "n_valid",
)
#: Published references that are Valero-Cuevas 2003 simulations: {name: simulation number}.
VC2003_SIMULATION = {"valero_cuevas_2003": 1, "valero_cuevas_2003_sim2": 2}


def human_forces(reference: str = "valero_cuevas_2003") -> dict[tuple[str, str], tuple[float, float]]:
    """{(posture, direction): (mean, sd)} in N; posture names lateral/opposition."""
    out = {}
    inv = {v: k for k, v in LIT_POSTURE.items()}
    for r in literature.subject_forces():
        if r["direction"] == "MEAN_RATIO":
            continue
        out[(inv[r["posture"]], r["direction"])] = (float(r["experiment_mean_N"]), float(r["experiment_sd_N"]))
    return out


def published_table3(which: str) -> dict[tuple[int, str], tuple[float, float]]:
    """{(simulation, posture): (mean_ratio, sd_ratio)} as published (model / human)."""
    if which == "wohlman_2013":
        text = resources.files("thumbopt.data").joinpath("wohlman_2013_table3.csv").read_text(encoding="utf-8")
        rows = csv.DictReader(io.StringIO("\n".join(ln for ln in text.splitlines() if not ln.startswith("#"))))
        return {(int(r["simulation"]), r["posture"]): (float(r["mean_ratio"]), float(r["sd_ratio"])) for r in rows}
    if which == "valero_cuevas_2003":  # simulation 1; simulation 2 has no per-posture numbers
        # VC2003 Table 3 reports exp:model per direction; the model/human ratio is its inverse.
        out = {}
        by: dict[str, list[float]] = {}
        for r in literature.subject_forces():
            if r["direction"] != "MEAN_RATIO":
                by.setdefault(r["posture"], []).append(
                    float(r["model_LP_torque_constrained_mean_N"]) / float(r["experiment_mean_N"])
                )
        for lit, vals in by.items():
            p = {v: k for k, v in LIT_POSTURE.items()}[lit]
            out[(8, p)] = (float(np.mean(vals)), float(np.std(vals, ddof=1)))
        return out
    return {}


def published_direction_forces(which: str) -> dict[tuple[str, str], tuple[float, float]]:
    """{(posture, direction): (mean, sd)} N of a published model per direction (VC2003 simulation 1's
    Table 3 model column for ``valero_cuevas_2003``; empty otherwise)."""
    if which != "valero_cuevas_2003":
        return {}
    inv = {v: k for k, v in LIT_POSTURE.items()}
    return {
        (inv[r["posture"]], r["direction"]): (float(r["model_LP_torque_constrained_mean_N"]), float(r["model_sd_N"]))
        for r in literature.subject_forces()
        if r["direction"] != "MEAN_RATIO"
    }


def vc2003_simulation_results() -> dict[tuple[int, str], tuple[float, float]]:
    """{(simulation, quantity): (mean, sd)} of VC2003's headline results (exp_model_ratio, tip_torque in
    N m, valid_runs_min; sd NaN where none), ``thumbopt/data/valero_cuevas_2003_simulation_results.csv``."""
    text = (
        resources.files("thumbopt.data")
        .joinpath("valero_cuevas_2003_simulation_results.csv")
        .read_text(encoding="utf-8")
    )
    rows = csv.DictReader(io.StringIO("\n".join(ln for ln in text.splitlines() if not ln.startswith("#"))))
    return {
        (int(r["simulation"]), r["quantity"]): (float(r["mean"]), float(r["sd"]) if r["sd"] else float("nan"))
        for r in rows
    }


@dataclass(frozen=True)
class Summary:
    rows: list[dict]
    table3: list[dict]
    factor_effects: dict[str, dict[str, float]]
    headline: dict[str, float] = field(default_factory=dict)
    #: which samples the means average, in words (``sample_set`` in ``rows`` is its short label)
    sample_set: str = "certified samples"

    def all_converged(self) -> bool:
        return all(r["converged"] for r in self.rows)


def _column(table: pa.Table, name: str) -> np.ndarray:
    """A float column, or NaN where the table (older results) lacks it."""
    if name not in table.column_names:
        return np.full(table.num_rows, np.nan)
    return numbers(table, name).astype(float)


def _unique_strings(table: pa.Table, name: str) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(column as str, return_inverse=True)`` of a text column (plain or dictionary): its
    sorted distinct values and each row's index among them, from :func:`text_codes` (the strings
    themselves never become Python or numpy strings row by row)."""
    codes, values = text_codes(table.column(name))
    words = np.asarray(values, dtype=str)
    order = np.argsort(words, kind="stable")
    rank = np.empty(order.size, dtype=np.int64)
    rank[order] = np.arange(order.size)
    return words[order], rank[codes]


def tip_torque_magnitude(table: pa.Table) -> np.ndarray:
    """(rows,) |tip torque vector| (N m) over the torque columns the model outputs."""
    cols = [_column(table, f"torque_{c}_Nm") for c in "xyz"]
    present = [c for c in cols if np.isfinite(c).any()]
    if not present:
        return np.full(table.num_rows, np.nan)
    return np.sqrt(sum(np.where(np.isfinite(c), c, 0.0) ** 2 for c in present))


def sample_validity(table: pa.Table, sample_filter: SampleFilter) -> np.ndarray:
    """(rows,) bool: does the row's sample (its simulation, posture and sample index) pass the filter?

    The filter sees each sample's maximal force and certification in every direction of the table;
    a filter that needs the five directions (``valero_cuevas_2003``) treats a missing one as failed.
    """
    if isinstance(sample_filter, CertifiedSamples):
        return np.ones(table.num_rows, dtype=bool)
    sim = numbers(table, "simulation").astype(np.int64)
    p_words, p_code = _unique_strings(table, "posture")
    d_words, d_code = _unique_strings(table, "direction")
    posture, direction = p_words[p_code], d_words[d_code]
    sample = numbers(table, "sample").astype(np.int64)
    force = numbers(table, "force_N").astype(float)
    certified = numbers(table, "certified").astype(bool)
    out = np.zeros(table.num_rows, dtype=bool)
    for s_ in np.unique(sim):
        for p in np.unique(posture[sim == s_]):
            rows = np.flatnonzero((sim == s_) & (posture == p))
            n = int(sample[rows].max()) + 1
            forces = {d: np.full(n, np.nan) for d in ALL_FIVE}
            cert = {d: np.zeros(n, dtype=bool) for d in ALL_FIVE}
            for d in ALL_FIVE:
                r = rows[direction[rows] == d]
                forces[d][sample[r]] = force[r]
                cert[d][sample[r]] = certified[r]
            ok = sample_filter.valid(forces, cert, p)
            out[rows] = ok[sample[rows]]
    return out


def summarize_study(table: pa.Table, spec: StudySpec, sample_filter: SampleFilter | None = None) -> Summary:
    """:func:`summarize` with a study spec's settings (directions, postures, convergence window and
    tolerance, human and published references); ``sample_filter`` by default the spec's
    ``[analysis]`` filter (:func:`thumbopt.study.validity.filter_of_spec`)."""
    from thumbopt.study.validity import filter_of_spec

    if sample_filter is None:
        sample_filter = filter_of_spec(spec.analysis, human_forces(spec.human))
    return summarize(
        table,
        directions=spec.directions,
        postures=spec.postures,
        last_fraction=spec.last_fraction,
        tolerance=spec.tolerance,
        human=spec.human,
        published=spec.published,
        sample_filter=sample_filter,
    )


def summarize(
    table: pa.Table,
    *,
    directions: tuple[str, ...],
    postures: tuple[str, ...],
    last_fraction: float,
    tolerance: float,
    human: str = "valero_cuevas_2003",
    published: str = "wohlman_2013",
    sample_filter: SampleFilter | None = None,
) -> Summary:
    """Summaries of ``table`` (samples.parquet); ``sample_filter`` picks the samples averaged
    (default every certified one; :func:`thumbopt.study.validity.sample_filter`)."""
    sample_filter = sample_filter or CertifiedSamples()
    sim_col = numbers(table, "simulation").astype(np.int64)
    sample = numbers(table, "sample").astype(np.int64)
    force = numbers(table, "force_N")
    certified = numbers(table, "certified").astype(bool)
    counted = certified & sample_validity(table, sample_filter)
    torque_mag = tip_torque_magnitude(table)
    condition = _column(table, "jacobian_condition")
    sample_set = sample_filter.label()
    pub_forces = published_direction_forces(published)
    p_names, p_code = _unique_strings(table, "posture")
    d_names, d_code = _unique_strings(table, "direction")
    key = (sim_col * len(p_names) + p_code) * len(d_names) + d_code
    order = np.lexsort((sample, key))  # groups contiguous, each in draw order
    key_s = key[order]
    bounds = np.flatnonzero(np.diff(key_s)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [key_s.size]])
    hum = human_forces(human)
    pub = published_table3(published)
    sim_levels = {v: k for k, v in SIMULATION_NUMBER.items()}
    groups = []
    for a, b in zip(starts, ends, strict=True):
        k = int(key_s[a])
        d_i = k % len(d_names)
        p_i = (k // len(d_names)) % len(p_names)
        groups.append((k // (len(d_names) * len(p_names)), str(p_names[p_i]), str(d_names[d_i]), order[a:b]))
    groups.sort(
        key=lambda g: (
            g[0],
            postures.index(g[1]) if g[1] in postures else 9,
            directions.index(g[2]) if g[2] in directions else 9,
        )
    )
    rows: list[dict[str, Any]] = []
    for sim_n, posture, direction, idx in groups:
        cert = certified[idx]
        use = counted[idx]
        vals = force[idx][use]
        n = int(idx.size)
        mean = float(np.mean(vals)) if vals.size else float("nan")
        sd = float(np.std(vals, ddof=1)) if vals.size > 1 else float("nan")
        last, err, run_dev = convergence(vals, last_fraction)
        hm, hs = hum.get((posture, direction), (float("nan"), float("nan")))
        pm_, ps_ = pub_forces.get((posture, direction), (float("nan"), float("nan")))
        cond = condition[idx]
        cond_known = cond[~np.isnan(cond)]
        kin, ma, mf = sim_levels[sim_n]
        rows.append(
            {
                "simulation": sim_n,
                "kinematics": kin,
                "moment_arms": ma,
                "max_forces": mf,
                "posture": posture,
                "direction": direction,
                "n_samples": n,
                "n_certified": int(cert.sum()),
                "n_failed": int(n - cert.sum()),
                "force_mean_N": mean,
                "force_sd_N": sd,
                "human_mean_N": hm,
                "human_sd_N": hs,
                "ratio": mean / hm,
                "last_fraction_mean_N": last,
                "convergence_error": err,
                "converged": bool(err <= tolerance),
                "running_mean_max_deviation": run_dev,
                "running_mean_converged": bool(run_dev <= tolerance),
                "n_valid": int(use.sum()),
                "sample_set": sample_set,
                "tip_torque_magnitude_mean_Nm": float(np.mean(torque_mag[idx][use])) if use.any() else float("nan"),
                "jacobian_condition_median": float(np.median(cond_known)) if cond_known.size else float("nan"),
                "jacobian_condition_max": float(np.max(cond_known)) if cond_known.size else float("nan"),
                "published_mean_N": pm_,
                "published_sd_N": ps_,
            }
        )
    table3 = []
    for sim, posture in sorted(
        {(r["simulation"], r["posture"]) for r in rows},
        key=lambda k: (k[0], postures.index(k[1]) if k[1] in postures else 9),
    ):
        ratios = np.array([r["ratio"] for r in rows if r["simulation"] == sim and r["posture"] == posture])
        kin, ma, mf = sim_levels[sim]
        pm, ps = pub.get((sim, posture), (float("nan"), float("nan")))
        here = (sim_col == sim) & (p_code == list(p_names).index(posture))
        n_rows = np.bincount(sample[here])  # rows (directions) per sample
        n_counted = np.bincount(sample[here], weights=counted[here], minlength=n_rows.size)
        table3.append(
            {
                "simulation": sim,
                "kinematics": kin,
                "moment_arms": ma,
                "max_forces": mf,
                "posture": posture,
                "mean_ratio": float(np.mean(ratios)),
                "sd_ratio": float(np.std(ratios, ddof=1)) if ratios.size > 1 else float("nan"),
                "published_mean_ratio": pm,
                "published_sd_ratio": ps,
                "n_samples": int((n_rows > 0).sum()),
                "n_valid": int(((n_rows > 0) & (n_counted == n_rows)).sum()),
            }
        )
    return Summary(rows, table3, factor_effects(table3, postures), headline(rows), sample_filter.describe())


def headline(rows: list[dict]) -> dict[str, float]:
    """exp:model (human mean / model mean) and the tip torque means over ``rows``: mean and SD (ddof 1)."""
    em = np.array([r["human_mean_N"] / r["force_mean_N"] for r in rows if r["force_mean_N"] and r["force_mean_N"] > 0])
    em = em[np.isfinite(em)]
    tq = np.array([r["tip_torque_magnitude_mean_Nm"] for r in rows], dtype=float)
    tq = tq[np.isfinite(tq)]

    def msd(x: np.ndarray) -> tuple[float, float]:
        return (float(np.mean(x)) if x.size else float("nan"), float(np.std(x, ddof=1)) if x.size > 1 else float("nan"))

    (em_m, em_s), (tq_m, tq_s) = msd(em), msd(tq)
    return {
        "exp_model_mean": em_m,
        "exp_model_sd": em_s,
        "tip_torque_mean_Nm": tq_m,
        "tip_torque_sd_Nm": tq_s,
        "n_means": int(em.size),
    }


def convergence(vals: np.ndarray, last_fraction: float) -> tuple[float, float, float]:
    """``(last_mean, error, running_deviation)`` of the counted values ``vals`` (n,), in draw order.

    ``last_mean``: mean of the last ``last_fraction`` of the values; ``error``: its distance from
    the final mean relative to |final mean|; ``running_deviation``: the largest distance of the
    running mean from the final mean over the last fraction, relative likewise. Values that are
    all the same (a direction a single muscle cannot push in gives 0 N in every sample) have a
    mean that never moves: both are 0 (converged). No values, or a final mean of 0 from values
    that differ, leave the relative criterion undefined: NaN (not converged).
    """
    if not vals.size:
        return float("nan"), float("nan"), float("nan")
    k = max(1, int(round(last_fraction * vals.size)))
    mean = float(np.mean(vals))
    last = float(np.mean(vals[-k:]))
    if np.all(vals == vals[0]):
        return last, 0.0, 0.0
    if mean == 0:
        return last, float("nan"), float("nan")
    running = np.cumsum(vals) / np.arange(1, vals.size + 1)
    return last, abs(last - mean) / abs(mean), float(np.max(np.abs(running[-k:] - mean)) / abs(mean))


def constant_mean(row: dict) -> bool:
    """Is a summary row's mean the same in every counted sample (its convergence is trivial)?"""
    return row["convergence_error"] == 0 and row["running_mean_max_deviation"] == 0


def factor_effects(table3: list[dict], postures: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """{factor: {posture or 'both': mean ratio of level A over level B}} over pairs of cells."""
    out: dict[str, dict[str, float]] = {}
    index = {(r["kinematics"], r["moment_arms"], r["max_forces"], r["posture"]): r["mean_ratio"] for r in table3}
    names = ("kinematics", "moment_arms", "max_forces")
    for f, (a, b) in FACTOR_PAIRS.items():
        i = names.index(f)
        per: dict[str, list[float]] = {}
        for key, v in index.items():
            if key[i] != a:
                continue
            other = list(key)
            other[i] = b
            w = index.get(tuple(other))
            if w is not None and w > 0:
                per.setdefault(key[3], []).append(v / w)
        if per:
            out[f] = {p: float(np.mean(v)) for p, v in per.items()}
            out[f]["both"] = float(np.mean([x for v in per.values() for x in v]))
    return out


def write_csv(rows: list[dict], columns: tuple[str, ...]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()
