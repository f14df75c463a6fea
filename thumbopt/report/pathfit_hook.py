"""The path-fit figures of a report (the seed's Fig. 4 and Fig. 5 analogs), through a small hook.

The report includes them when both hold:

1. the study's model carried fitted intrinsic paths: the manifest's
   ``model.moment_arms_of_muscles`` says ``path`` for every one of APB, ADPt, ADPo, FPB, OPP;
2. ``thumbopt.pathfit.report`` exists and offers the figure function below.

**Interface** (implemented by the path-fit package, called here)::

    thumbopt.pathfit.report.figures_from_data(data: dict)
        -> list[tuple[str, matplotlib.figure.Figure, str]]     # (name, figure, caption)
    thumbopt.pathfit.report.figures(model: thumbopt.model.ThumbModel)
        -> the same

- ``data`` is the results directory's ``pathfit.json``, which the study wrote from its model
  (:func:`thumbopt.pathfit.report.figure_data`): the figures of the model the study ran, drawn
  without loading or evaluating a model (no numba in the report). Where the directory has none
  (results of an earlier version) or it cannot be read or drawn (said in a note), ``model`` is the
  study's model file as it is now, loaded with :func:`thumbopt.model.load_model` from the
  manifest's ``spec.model`` (``default`` = the embedded model), with a note if it changed since.
- ``name``: a file stem, ``[a-z0-9_-]+`` (e.g. ``fig4_moment_arms``, ``fig5_endpoint_forces``);
  the report writes ``figures/pathfit_<name>.png`` (and ``.svg`` when asked for).
- ``caption``: plain text (`backticks` for code); say what is drawn and from which data.
- The function draws from the model's stored paths and the shipped literature data: it must not
  refit, must not import the solver or problem layers, and should build figures as
  ``matplotlib.figure.Figure`` objects (not through pyplot).

Otherwise the section says why the figures are absent. Every outcome is a
:class:`PathfitFigures`; an exception inside the provider is reported (as a problem of the
report), never raised into a study run.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

INTRINSIC = ("APB", "ADPt", "ADPo", "FPB", "OPP")
PROVIDER_MODULE = "thumbopt.pathfit.report"
PROVIDER_FUNCTION = "figures"
DATA_FUNCTION = "figures_from_data"
#: The path-fit figures' data a study writes into its results directory
#: (``thumbopt.study.store.PATHFIT_FILE``; that module is the study runner's, not imported here).
DATA_FILE = "pathfit.json"
NAME_RE = re.compile(r"^[a-z0-9_-]+$")
DEFAULT_MODEL_FILE = "holzbaur2005_thumb.toml"


@dataclass(frozen=True)
class PathfitFigures:
    """``figures``: [(name, Figure, caption)]; ``absent_reason`` when there are none;
    ``notes``: caveats (e.g. the model changed since the study ran); ``problem``: the provider failed;
    ``source``: what the figures were drawn from, in words."""

    figures: tuple[tuple[str, Figure, str], ...] = ()
    absent_reason: str = ""
    notes: tuple[str, ...] = ()
    problem: str = ""
    source: str = ""


class _ProviderFailed(Exception):
    pass


def _provider(function: str = PROVIDER_FUNCTION) -> tuple[Callable[..., Any] | None, str]:
    try:
        found = importlib.util.find_spec(PROVIDER_MODULE)
    except ModuleNotFoundError:
        found = None
    if found is None:
        return None, (
            f"`{PROVIDER_MODULE}` is not part of this thumbopt installation, so no path-fit figure function "
            "is available"
        )
    try:
        module = importlib.import_module(PROVIDER_MODULE)
    except Exception as exc:  # a broken provider is reported, not raised into a study run
        raise _ProviderFailed(f"importing `{PROVIDER_MODULE}` failed: {type(exc).__name__}: {exc}") from exc
    fn = getattr(module, function, None)
    if not callable(fn):
        what = "(model)" if function == PROVIDER_FUNCTION else "(data)"
        return None, f"`{PROVIDER_MODULE}` has no callable `{function}{what}`"
    return fn, ""


def _model_changed(manifest: dict[str, Any]) -> str:
    """A note when the model file differs from the one the study recorded (by sha256)."""
    spec_model = manifest.get("spec", {}).get("model", "default")
    sources = manifest.get("data_sources", {})
    try:
        if spec_model == "default":
            stored = sources.get(f"thumbopt/data/{DEFAULT_MODEL_FILE}")
            now = hashlib.sha256(resources.files("thumbopt.data").joinpath(DEFAULT_MODEL_FILE).read_bytes()).hexdigest()
        else:
            stored = (sources.get("model") or {}).get("sha256")
            now = hashlib.sha256(Path(spec_model).read_bytes()).hexdigest()
    except OSError:
        return ""
    if stored and stored != now:
        return (
            "the model file has changed since the study ran (sha256 differs from the manifest): the path-fit "
            "figures show the current model, not necessarily the one the study used"
        )
    return ""


def _load_model(manifest: dict[str, Any]):
    from thumbopt.model import load_model

    m = manifest.get("spec", {}).get("model", "default")
    return load_model(None if m == "default" else m)


def _stored_data(results_dir: Path) -> tuple[Any, str]:
    """(the results directory's path-fit data, "") or (None, a note why it cannot be used; "" where
    the directory has none)."""
    path = results_dir / DATA_FILE
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None, ""
    except OSError as exc:
        return None, f"`{DATA_FILE}` could not be read ({exc.strerror or exc})"
    try:
        return json.loads(text), ""
    except ValueError as exc:
        return None, f"`{DATA_FILE}` is not JSON ({exc})"


def _checked(out: list, what: str) -> tuple[tuple[tuple[str, Figure, str], ...], str]:
    """(the provider's figures, "") or ((), what is wrong with them)."""
    for item in out:
        if (
            not isinstance(item, tuple)
            or len(item) != 3
            or not isinstance(item[0], str)
            or not NAME_RE.match(item[0])
            or not isinstance(item[1], Figure)
            or not isinstance(item[2], str)
        ):
            return (), f"`{what}` returned {item!r:.80}, not (name [a-z0-9_-]+, matplotlib Figure, caption)"
    if not out:
        return (), f"`{what}` returned no figures"
    return tuple(out), ""


def pathfit_figures(
    manifest: dict[str, Any],
    *,
    results_dir: str | Path | None = None,
    provider: Callable[..., Any] | None = None,
    model_loader: Callable[[dict[str, Any]], Any] | None = None,
    data_provider: Callable[..., Any] | None = None,
) -> PathfitFigures:
    """The path-fit figures for a study's manifest, or the reason they are absent: drawn from
    ``results_dir``'s ``pathfit.json`` where it has one that draws, else from the model file.

    ``provider``, ``model_loader`` and ``data_provider`` replace the hook's functions and the model
    loading (tests).
    """
    sources = (manifest.get("model") or {}).get("moment_arms_of_muscles")
    if not isinstance(sources, dict):
        return PathfitFigures(
            absent_reason="the manifest does not record where the model's moment arms come from "
            "(`model.moment_arms_of_muscles`)"
        )
    unfitted = [m for m in INTRINSIC if sources.get(m) != "path"]
    if unfitted:
        how = ", ".join(f"{m}: {sources.get(m, 'absent')}" for m in unfitted)
        return PathfitFigures(
            absent_reason=(
                f"the study's model has no fitted path for {len(unfitted)} of the 5 intrinsic muscles ({how}); the "
                "Fig. 4 and Fig. 5 analogs compare fitted intrinsic paths with Smutz 1998 and Pearlman 2004, so they "
                "appear once the model carries paths fitted by `thumbopt.pathfit`"
            )
        )
    notes: list[str] = []
    data, why = _stored_data(Path(results_dir)) if results_dir is not None else (None, "")
    if data is not None:
        fn = data_provider
        if fn is None:
            try:
                fn, why = _provider(DATA_FUNCTION)
            except _ProviderFailed as exc:
                return PathfitFigures(absent_reason=str(exc), problem=str(exc))
        if fn is not None:
            what = f"{PROVIDER_MODULE}.{DATA_FUNCTION}"
            try:
                good, why = _checked(list(fn(data)), what)
            except Exception as exc:  # noqa: BLE001 - bad stored data: said, and the figures drawn from the model
                good, why = (), f"`{what}` could not draw `{DATA_FILE}` ({type(exc).__name__}: {exc})"
            if good:
                return PathfitFigures(
                    figures=good,
                    source=f"`{what}` from the study's `{DATA_FILE}` (written by the study from its model)",
                )
    if why:
        notes.append(f"{why}: the path-fit figures are drawn from the model file as it is now")
    if provider is None:
        try:
            provider, why = _provider()
        except _ProviderFailed as exc:
            return PathfitFigures(absent_reason=str(exc), problem=str(exc), notes=tuple(notes))
        if provider is None:
            return PathfitFigures(absent_reason=why, notes=tuple(notes))
    notes += [n for n in (_model_changed(manifest),) if n]
    try:
        model = (model_loader or _load_model)(manifest)
    except Exception as exc:  # noqa: BLE001 - a missing or unreadable model is reported, not raised into a study run
        return PathfitFigures(
            absent_reason=f"the study's model could not be loaded ({type(exc).__name__}: {exc})", notes=tuple(notes)
        )
    what = f"{PROVIDER_MODULE}.{PROVIDER_FUNCTION}"
    try:
        out = list(provider(model))
    except Exception as exc:  # noqa: BLE001 - the provider's failure is shown in the report and listed as a problem
        msg = f"`{what}` failed: {type(exc).__name__}: {exc}"
        return PathfitFigures(absent_reason=msg, notes=tuple(notes), problem=msg)
    good, msg = _checked(out, what)
    if msg:
        problem = msg if out else ""
        return PathfitFigures(absent_reason=msg, notes=tuple(notes), problem=problem)
    return PathfitFigures(figures=good, notes=tuple(notes), source=f"`{what}(model)` from the study's model file")
