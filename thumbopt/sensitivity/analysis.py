"""Indices from stored design rows: SALib's Sobol' and Morris analyses with bootstrap intervals.

Only certified rows enter the indices. The Saltelli estimators need every row of a block (A,
its AB rows and B of one base sample), so a block with any uncertified row is dropped whole for
that output; the estimator on the remaining blocks is the same estimator with fewer base
samples. The share dropped is reported per (context, output), and above the spec's
``max_dropped_fraction`` the analysis refuses (:class:`~thumbopt.errors.ResultsError`) rather
than report indices of a censored sample. Morris trajectories are dropped the same way.

Consistency, per (context, output), from SALib's paired bootstrap resamples:

- ``ST >= S1`` within the intervals: for every group the upper end of ST's interval is at least
  the lower end of S1's (``interval_gap`` = (ST + ST_conf) - (S1 - S1_conf) >= 0);
- the S1 of an output sum to at most 1 within the interval of the sum (from the resamples).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import norm

from thumbopt.errors import ResultsError
from thumbopt.sensitivity.design import stream_seed
from thumbopt.sensitivity.spec import DesignSettings

SOBOL_COLUMNS = ("posture", "direction", "parameter", "S1", "S1_conf", "ST", "ST_conf")
MORRIS_COLUMNS = ("posture", "direction", "parameter", "mu", "mu_star", "mu_star_conf", "sigma")


@dataclass(frozen=True)
class OutputIndices:
    """Indices of one (context, output) at ``n_blocks`` base samples (or trajectories).

    rows : one dict per group (:data:`SOBOL_COLUMNS` or :data:`MORRIS_COLUMNS`); n_kept : blocks
    that entered; checks : sum of S1 with its half-width, ST - S1 per group with half-widths
    (Sobol only); mean, sd : of the output over the kept A and B rows (Sobol) or all kept rows.
    """

    context: str
    output: str
    n_blocks: int
    n_kept: int
    rows: tuple[dict, ...]
    checks: dict
    mean: float
    sd: float

    @property
    def dropped(self) -> int:
        return self.n_blocks - self.n_kept


def kept_blocks(certified: np.ndarray, block_size: int) -> np.ndarray:
    """(n_blocks,) True where every row of the block is certified; certified (rows,) in design order."""
    c = np.asarray(certified, dtype=bool)
    return np.asarray(c.reshape(-1, block_size).all(axis=1))


def _problem(groups: Sequence[str]) -> dict:
    return {
        "num_vars": len(groups),
        "names": [f"p{i}" for i in range(len(groups))],
        "bounds": [[0.0, 1.0]] * len(groups),
        "groups": list(groups),
    }


def sobol_output(
    groups: Sequence[str],
    y: np.ndarray,
    certified: np.ndarray,
    settings: DesignSettings,
    *,
    n_blocks: int,
    seed: int,
    context: str,
    output: str,
) -> OutputIndices:
    """Sobol' indices of one output from the first ``n_blocks`` blocks of its design rows."""
    from SALib.analyze import sobol

    names = tuple(dict.fromkeys(groups))
    size = len(names) + 2
    rows = slice(0, n_blocks * size)
    keep = kept_blocks(certified[rows], size)
    Y = np.asarray(y[rows], dtype=float).reshape(n_blocks, size)[keep]
    _check_dropped(keep, settings, context, output)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        S = sobol.analyze(
            _problem(groups),
            Y.ravel(),
            calc_second_order=False,
            num_resamples=settings.bootstrap,
            conf_level=settings.confidence,
            keep_resamples=True,
            seed=seed,
        )
    z = norm.ppf(0.5 + settings.confidence / 2)
    s1, st = np.asarray(S["S1"]), np.asarray(S["ST"])
    s1c, stc = np.asarray(S["S1_conf"]), np.asarray(S["ST_conf"])
    checks: dict[str, Any] = {
        "sum_S1": float(s1.sum()),
        "sum_S1_conf": float(z * np.std(np.asarray(S["S1_conf_all"]).sum(axis=1), ddof=1)),
        "ST_minus_S1": [float(v) for v in st - s1],
        "interval_gap": [float(v) for v in (st + stc) - (s1 - s1c)],
    }
    checks["sum_S1_ok"] = bool(checks["sum_S1"] - checks["sum_S1_conf"] <= 1.0)
    checks["ST_ge_S1_ok"] = bool(min(checks["interval_gap"]) >= 0.0)
    out = tuple(
        {
            "posture": context,
            "direction": output,
            "parameter": g,
            "S1": float(S["S1"][j]),
            "S1_conf": float(S["S1_conf"][j]),
            "ST": float(S["ST"][j]),
            "ST_conf": float(S["ST_conf"][j]),
        }
        for j, g in enumerate(names)
    )
    ab = Y[:, [0, size - 1]]
    return OutputIndices(
        context, output, n_blocks, int(keep.sum()), out, checks, float(ab.mean()), float(ab.std(ddof=1))
    )


def morris_output(
    groups: Sequence[str],
    unit: np.ndarray,
    y: np.ndarray,
    certified: np.ndarray,
    settings: DesignSettings,
    *,
    n_blocks: int,
    seed: int,
    context: str,
    output: str,
) -> OutputIndices:
    """Morris elementary effects (mu, mu*, sigma; mu* with a bootstrap interval) of one output."""
    from SALib.analyze import morris

    names = tuple(dict.fromkeys(groups))
    size = len(names) + 1
    rows = slice(0, n_blocks * size)
    keep = kept_blocks(certified[rows], size)
    _check_dropped(keep, settings, context, output)
    X = np.asarray(unit[rows], dtype=float).reshape(n_blocks, size, -1)[keep].reshape(-1, unit.shape[1])
    Y = np.asarray(y[rows], dtype=float).reshape(n_blocks, size)[keep].ravel()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        S = morris.analyze(
            _problem(groups),
            X,
            Y,
            num_resamples=settings.bootstrap,
            conf_level=settings.confidence,
            num_levels=settings.levels,
            seed=seed,
        )
    out = tuple(
        {
            "posture": context,
            "direction": output,
            "parameter": g,
            "mu": float(S["mu"][j]),
            "mu_star": float(S["mu_star"][j]),
            "mu_star_conf": float(S["mu_star_conf"][j]),
            "sigma": float(S["sigma"][j]),
        }
        for j, g in enumerate(names)
    )
    return OutputIndices(context, output, n_blocks, int(keep.sum()), out, {}, float(Y.mean()), float(Y.std(ddof=1)))


def _check_dropped(keep: np.ndarray, settings: DesignSettings, context: str, output: str) -> None:
    dropped = int((~keep).sum())
    if dropped > settings.max_dropped_fraction * keep.size or not keep.any():
        raise ResultsError(
            f"{dropped} of {keep.size} blocks of {context} {output} hold an uncertified or singular row, more than "
            f"max_dropped_fraction = {settings.max_dropped_fraction:g} allows: indices of such a censored sample are "
            "not reported (samples.parquet keeps every row and its status)",
            key="design.max_dropped_fraction",
        )


def convergence_counts(n: int) -> tuple[int, ...]:
    """The base-sample counts of the convergence check: N/4, N/2, N (those that are >= 1)."""
    return tuple(dict.fromkeys(c for c in (n // 4, n // 2, n) if c >= 1))


def analyze_context(
    method: str,
    groups: Sequence[str],
    unit: np.ndarray,
    values: dict[str, np.ndarray],
    certified: dict[str, np.ndarray],
    settings: DesignSettings,
    *,
    context: str,
    context_index: int,
    stream: int,
    outputs: Sequence[str],
    n_blocks: int,
) -> dict[int, list]:
    """{n: [OutputIndices per output]} at each convergence count n (design rows in order)."""
    out: dict[int, list] = {}
    for n in convergence_counts(n_blocks):
        res = []
        for i, o in enumerate(outputs):
            seed = stream_seed(settings.seed, stream, context_index, 1 + i, n)
            if method == "sobol":
                res.append(
                    sobol_output(
                        groups, values[o], certified[o], settings, n_blocks=n, seed=seed, context=context, output=o
                    )
                )
            else:
                res.append(
                    morris_output(
                        groups,
                        unit,
                        values[o],
                        certified[o],
                        settings,
                        n_blocks=n,
                        seed=seed,
                        context=context,
                        output=o,
                    )
                )
        out[n] = res
    return out


def top_groups(indices: Sequence[OutputIndices], method: str, k: int = 3) -> dict[str, list[str]]:
    """{"posture direction": the k groups with the largest ST (Sobol) or mu* (Morris)}."""
    key = "ST" if method == "sobol" else "mu_star"
    return {
        f"{r.context} {r.output}": [x["parameter"] for x in sorted(r.rows, key=lambda x: -x[key])[:k]] for r in indices
    }


def by_kind(rows: Sequence[dict], kinds: dict[str, str]) -> list[dict]:
    """Per (posture, direction, kind): the sum of the groups' S1 (a lower bound of the kind's own
    first-order index) and of their ST (an upper bound of the kind's total index)."""
    acc: dict[tuple[str, str, str], dict] = {}
    for r in rows:
        k = (r["posture"], r["direction"], kinds.get(r["parameter"], r["parameter"]))
        a = acc.setdefault(
            k, {"posture": k[0], "direction": k[1], "kind": k[2], "sum_S1": 0.0, "sum_ST": 0.0, "groups": 0}
        )
        a["sum_S1"] += r["S1"]
        a["sum_ST"] += r["ST"]
        a["groups"] += 1
    return list(acc.values())


def format_csv(rows: Sequence[dict], columns: Sequence[str]) -> str:
    """CSV text with 6 significant digits (never full-precision floats in compared text)."""
    lines = [",".join(columns)]
    for r in rows:
        lines.append(",".join(f"{r[c]:.6g}" if isinstance(r[c], float) else str(r[c]) for c in columns))
    return "\n".join(lines) + "\n"
