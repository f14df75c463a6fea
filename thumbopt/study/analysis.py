"""Summaries of a study's samples: per cell, posture and direction; the seed's Table 3 analog;
factor effects; convergence. Pure functions of the stored table (numpy), so a report can
recompute them without rerunning anything.

Conventions:

- A sample counts when its LP answer is certified optimal by thumbopt (``certified``); failed,
  infeasible and singular samples keep their status in ``samples.parquet`` and are excluded here
  (their count is in ``summary.csv``).
- ratio = Monte Carlo mean force / human mean force (Valero-Cuevas 2003 Table 3; their "key"
  posture is the lateral pinch).
- Table 3: per cell and posture, ``mean_ratio`` and ``sd_ratio`` are the mean and SD (ddof = 1)
  of the five per-direction ratios, the convention of Valero-Cuevas 2003 (their 4.1 +- 2.9 is the
  mean and SD of exp:model over directions and postures) that the seed's Table 3 follows.
- Convergence (the seed's criterion, as the issue states it): the mean over the last 10 % of
  samples within 2 % of the final mean, per cell, posture and direction (``converged``). Also
  reported, Valero-Cuevas 2003's wording of the same idea ("mean ... within 2 % over the last
  10 % of valid runs"): the running mean stays within 2 % of the final mean over the last 10 %
  of samples (``running_mean_converged``, with its largest deviation). The first is a far
  stricter test: the mean of the last 500 of 5000 samples has a standard error of
  SD / sqrt(500), about 3-5 % of the mean for these heavy-tailed forces.
- Factor effects: for each pair of cells that differ only in one factor, the ratio of their
  Table-3 mean ratios (e.g. experimental / orthogonal), averaged over the pairs; per posture and
  over both postures.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from importlib import resources

import numpy as np
import pyarrow as pa

from thumbopt.model import literature
from thumbopt.study.spec import SIMULATION_NUMBER

LIT_POSTURE = {"lateral": "key", "opposition": "opposition"}
FACTOR_PAIRS = {
    "kinematics": ("experimental", "orthogonal"),
    "max_forces": ("imaging", "cadaveric"),
    "moment_arms": ("model", "literature"),
}
SEED_FACTOR_EFFECTS = {"kinematics": 3.2, "max_forces": 1.8, "moment_arms": 1.0}
SUMMARY_COLUMNS = ("simulation", "kinematics", "moment_arms", "max_forces", "posture", "direction", "n_samples",
                   "n_certified", "n_failed", "force_mean_N", "force_sd_N", "human_mean_N", "human_sd_N", "ratio",
                   "last_fraction_mean_N", "convergence_error", "converged", "running_mean_max_deviation",
                   "running_mean_converged")
TABLE3_COLUMNS = ("simulation", "kinematics", "moment_arms", "max_forces", "posture", "mean_ratio", "sd_ratio",
                  "published_mean_ratio", "published_sd_ratio")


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
    if which == "valero_cuevas_2003":
        # VC2003 Table 3 reports exp:model per direction; the model/human ratio is its inverse.
        out = {}
        by: dict[str, list[float]] = {}
        for r in literature.subject_forces():
            if r["direction"] != "MEAN_RATIO":
                by.setdefault(r["posture"], []).append(float(r["model_LP_torque_constrained_mean_N"]) / float(r["experiment_mean_N"]))
        for lit, vals in by.items():
            p = {v: k for k, v in LIT_POSTURE.items()}[lit]
            out[(8, p)] = (float(np.mean(vals)), float(np.std(vals, ddof=1)))
        return out
    return {}


@dataclass(frozen=True)
class Summary:
    rows: list[dict]
    table3: list[dict]
    factor_effects: dict[str, dict[str, float]]

    def all_converged(self) -> bool:
        return all(r["converged"] for r in self.rows)


def summarize(table: pa.Table, *, directions: tuple[str, ...], postures: tuple[str, ...], last_fraction: float,
              tolerance: float, human: str = "valero_cuevas_2003", published: str = "wohlman_2013") -> Summary:
    sim = table.column("simulation").to_numpy(zero_copy_only=False).astype(np.int64)
    posture_col = table.column("posture").to_numpy(zero_copy_only=False)
    direction_col = table.column("direction").to_numpy(zero_copy_only=False)
    sample = table.column("sample").to_numpy(zero_copy_only=False).astype(np.int64)
    force = table.column("force_N").to_numpy(zero_copy_only=False)
    certified = table.column("certified").to_numpy(zero_copy_only=False).astype(bool)
    p_names, p_code = np.unique(posture_col.astype(str), return_inverse=True)
    d_names, d_code = np.unique(direction_col.astype(str), return_inverse=True)
    key = (sim * len(p_names) + p_code) * len(d_names) + d_code
    order = np.lexsort((sample, key))  # groups contiguous, each in draw order
    key_s = key[order]
    bounds = np.flatnonzero(np.diff(key_s)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [key_s.size]])
    hum = human_forces(human)
    pub = published_table3(published)
    sim_levels = {v: k for k, v in SIMULATION_NUMBER.items()}
    groups = []
    for a, b in zip(starts, ends):
        k = int(key_s[a])
        d_i = k % len(d_names)
        p_i = (k // len(d_names)) % len(p_names)
        groups.append((k // (len(d_names) * len(p_names)), str(p_names[p_i]), str(d_names[d_i]), order[a:b]))
    groups.sort(key=lambda g: (g[0], postures.index(g[1]) if g[1] in postures else 9,
                               directions.index(g[2]) if g[2] in directions else 9))
    rows = []
    for sim_n, posture, direction, idx in groups:
        cert = certified[idx]
        vals = force[idx][cert]
        n = int(idx.size)
        mean = float(np.mean(vals)) if vals.size else float("nan")
        sd = float(np.std(vals, ddof=1)) if vals.size > 1 else float("nan")
        k = max(1, int(round(last_fraction * vals.size)))
        last = float(np.mean(vals[-k:])) if vals.size else float("nan")
        err = abs(last - mean) / abs(mean) if vals.size and mean != 0 else float("inf")
        if vals.size and mean != 0:
            running = np.cumsum(vals) / np.arange(1, vals.size + 1)
            run_dev = float(np.max(np.abs(running[-k:] - mean)) / abs(mean))
        else:
            run_dev = float("inf")
        hm, hs = hum.get((posture, direction), (float("nan"), float("nan")))
        kin, ma, mf = sim_levels[sim_n]
        rows.append({
            "simulation": sim_n, "kinematics": kin, "moment_arms": ma, "max_forces": mf, "posture": posture,
            "direction": direction, "n_samples": n, "n_certified": int(cert.sum()), "n_failed": int(n - cert.sum()),
            "force_mean_N": mean, "force_sd_N": sd, "human_mean_N": hm, "human_sd_N": hs, "ratio": mean / hm,
            "last_fraction_mean_N": last, "convergence_error": err, "converged": bool(err <= tolerance),
            "running_mean_max_deviation": run_dev, "running_mean_converged": bool(run_dev <= tolerance),
        })
    table3 = []
    for sim, posture in sorted({(r["simulation"], r["posture"]) for r in rows},
                               key=lambda k: (k[0], postures.index(k[1]) if k[1] in postures else 9)):
        ratios = np.array([r["ratio"] for r in rows if r["simulation"] == sim and r["posture"] == posture])
        kin, ma, mf = sim_levels[sim]
        pm, ps = pub.get((sim, posture), (float("nan"), float("nan")))
        table3.append({"simulation": sim, "kinematics": kin, "moment_arms": ma, "max_forces": mf, "posture": posture,
                       "mean_ratio": float(np.mean(ratios)), "sd_ratio": float(np.std(ratios, ddof=1)) if ratios.size > 1 else float("nan"),
                       "published_mean_ratio": pm, "published_sd_ratio": ps})
    return Summary(rows, table3, factor_effects(table3, postures))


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
