"""Intrinsic muscle paths fitted to cadaveric endpoint forces (Wohlman & Murray 2013, section 2.1).

>>> from thumbopt.model import load_spec
>>> from thumbopt.pathfit import run_fit, build_report
>>> run = run_fit(load_spec("default"))          # fit APB, ADPt, ADPo, FPB, OPP   # doctest: +SKIP
>>> rep = build_report(run.spec)                  # forces vs Pearlman, moment arms vs Smutz  # doctest: +SKIP

Modules: :mod:`~thumbopt.pathfit.proxies` (bone capsules from the meshes, geometry),
:mod:`~thumbopt.pathfit.regions` (anatomical frames, boxes, anchors), :mod:`~thumbopt.pathfit.fit`
(the least-squares fit), :mod:`~thumbopt.pathfit.fitted` (fitted paths into a model, the fit
record), :mod:`~thumbopt.pathfit.report` and :mod:`~thumbopt.pathfit.figures` (the report).
The model core never imports this package.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from thumbopt.pathfit.fit import FitOptions, MuscleFit, SegmentModel, fit_muscle, targets, with_fit_bodies
    from thumbopt.pathfit.fitted import FitRun, fitted_spec, read_record, run_fit, write_fitted_model
    from thumbopt.pathfit.proxies import CapsuleProxy, ProxySet, derive_proxies, load_proxies
    from thumbopt.pathfit.regions import SETUPS, MuscleSetup, PointRegion, anatomical_frame, setup
    from thumbopt.pathfit.report import CSV_COLUMNS, PathfitReport, build_report, write_report

#: Where each public name lives: imported on first use, so that ``thumbopt.pathfit.report`` (the study
#: report's figures) does not import the fit and with it scipy.optimize and scipy.stats.
_HOME = {
    **dict.fromkeys(("FitOptions", "MuscleFit", "SegmentModel", "fit_muscle", "targets", "with_fit_bodies"), "fit"),
    **dict.fromkeys(("FitRun", "fitted_spec", "read_record", "run_fit", "write_fitted_model"), "fitted"),
    **dict.fromkeys(("CapsuleProxy", "ProxySet", "derive_proxies", "load_proxies"), "proxies"),
    **dict.fromkeys(("SETUPS", "MuscleSetup", "PointRegion", "anatomical_frame", "setup"), "regions"),
    **dict.fromkeys(("CSV_COLUMNS", "PathfitReport", "build_report", "write_report"), "report"),
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{home}"), name)
    globals()[name] = value
    return value


__all__ = [
    "CSV_COLUMNS",
    "SETUPS",
    "CapsuleProxy",
    "FitOptions",
    "FitRun",
    "MuscleFit",
    "MuscleSetup",
    "PathfitReport",
    "PointRegion",
    "ProxySet",
    "SegmentModel",
    "anatomical_frame",
    "build_report",
    "derive_proxies",
    "fit_muscle",
    "fitted_spec",
    "load_proxies",
    "read_record",
    "run_fit",
    "setup",
    "targets",
    "with_fit_bodies",
    "write_fitted_model",
    "write_report",
]
