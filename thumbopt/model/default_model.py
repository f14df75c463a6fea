"""The embedded default model and how it is built.

``thumbopt/data/holzbaur2005_thumb.toml`` is the Holzbaur et al. (2005) thumb, imported from the
OpenSim 1.9 conversion of the Stanford VA upper limb model (``Stanford_VA_upper_limb_model_0.osim``,
sha256 4fbc7224..., the SIMM originals beside it agree), with three documented changes
(docs/model.md):

1. FPL wrap ranges: the file lets the FPL ellipsoid, IPthumb and MPthumb wrap anywhere along the
   path. With the quadrant-restricted IPthumb and FPL ellipsoid that produces forced wraps on
   forearm segments at some postures within range (OpenSim 4.6 itself then reports an FPL path
   of 1.09 m at cmc_flexion -10, cmc_abduction 16.6, mp_flexion 21.9, ip_flexion -51.1 deg).
   The default model restricts them as the ARMS hand-wrist model (the same lab's successor)
   does: FPL ellipsoid over points 1-6, IPthumb over points 10-11, MPthumb over the whole path.
2. Maximal isometric forces: the ``imaging`` set of the seed (extrinsic MoBL-ARMS 4.1 values,
   intrinsic PCSA x 50.8 N/cm^2), not the 2005 values in the file.
3. The five intrinsic muscles (APB, ADPt, ADPo, FPB, OPP), which the file does not have:
   :func:`build_default_spec` adds them with Smutz 1998 moment arms and no path
   (``moment_arm_table = "smutz1998"``, the *pre-fit* model); the embedded file then has their
   paths fitted to Pearlman et al.'s (2004) endpoint forces by ``thumbopt pathfit run`` (the
   seed's section 2.1; :mod:`thumbopt.pathfit`, docs/pathfit.md), which also adds the fixed body
   ``thirdmc`` the adductor's transverse head starts on, and a note.

The embedded file is rebuilt in two steps (from the repository root; the second takes about
half a minute on two cores; the model core does not import :mod:`thumbopt.pathfit`, so the fit is a
separate command)::

    thumbopt model build-default ../shared/reference/model/Stanford_VA_upper_limb_model_0.osim -o prefit.toml
    thumbopt pathfit run --model prefit.toml -o thumbopt/data/holzbaur2005_thumb.toml

The second command also writes the fit record ``thumbopt/data/holzbaur2005_thumb.pathfit.json``
(every start, the spread of the solutions). ``tests/test_model_reader.py`` checks that everything
but the fitted paths equals :func:`build_default_spec`; ``tests/test_pathfit_default.py`` that the
fitted paths follow exactly from the recorded solution (and, marked slow, that a refit gives them).
"""

from __future__ import annotations

from dataclasses import replace
from importlib import resources
from pathlib import Path

from thumbopt.model import literature
from thumbopt.model.osim import load_osim_spec
from thumbopt.model.spec import EXTRINSIC, INTRINSIC, THUMB_MUSCLES, ModelSpec, Muscle, PathWrap

DEFAULT_MODEL_FILE = "holzbaur2005_thumb.toml"
#: FPL wrap ranges of the ARMS hand-wrist model (1-based path points; -1 = whole path).
FPL_WRAP_RANGES = {"FPL": (1, 6), "IPthumb": (10, 11), "MPthumb": (-1, -1)}
FPL_RANGE_SOURCE = (
    "wrap ranges as in the ARMS hand-wrist model (Hand_Wrist_Model_for_development.osim, FPL PathWraps "
    "'1 6', '-1 -1', '10 11'); the Holzbaur file has whole-path wraps (docs/model.md, FPL wrap ranges)"
)


def default_model_path() -> Path:
    return Path(str(resources.files("thumbopt.data").joinpath(DEFAULT_MODEL_FILE)))


def with_fpl_wrap_ranges(spec: ModelSpec) -> ModelSpec:
    muscles = []
    for m in spec.muscles:
        if m.name == "FPL":
            wraps = tuple(PathWrap(w.wrap, *FPL_WRAP_RANGES.get(w.wrap, (w.start, w.end))) for w in m.wraps)
            m = replace(m, wraps=wraps, source=m.source + "; " + FPL_RANGE_SOURCE)
        muscles.append(m)
    return spec.with_muscles(tuple(muscles))


def with_max_forces(spec: ModelSpec, which: str = "imaging") -> ModelSpec:
    """Every thumb muscle's max_isometric_force_N from the ``imaging`` or ``cadaveric`` set."""
    names = tuple(m.name for m in spec.muscles if m.name in THUMB_MUSCLES)
    forces = dict(zip(names, literature.max_forces(which, names), strict=True))
    params = literature.muscle_parameters()
    muscles = []
    for m in spec.muscles:
        if m.name in forces:
            src = params[m.name].imaging_source if which == "imaging" else "PCSA x 35.4 N/cm^2 (Brand 1981)"
            m = replace(
                m,
                max_isometric_force_N=float(forces[m.name]),
                source=m.source + f"; max_isometric_force_N: {which} set ({src})",
            )
        muscles.append(m)
    return spec.with_muscles(tuple(muscles))


def with_literature_intrinsics(spec: ModelSpec, which: str = "imaging") -> ModelSpec:
    """Add the intrinsic muscles the spec lacks, with Smutz 1998 moment arms and no path."""
    have = {m.name for m in spec.muscles}
    missing = [m for m in INTRINSIC if m not in have]
    forces = dict(zip(missing, literature.max_forces(which, tuple(missing)), strict=True)) if missing else {}
    added = tuple(
        Muscle(
            name=m,
            max_isometric_force_N=float(forces[m]),
            moment_arm_table="smutz1998",
            source=(
                "no path yet: Smutz et al. 1998 moment arms via Valero-Cuevas et al. 2003 Table 1 "
                f"(thumbopt/data/smutz_1998_moment_arms.csv); max force {which} set"
            ),
            confidence="from-secondary-source",
        )
        for m in missing
    )
    order = {n: i for i, n in enumerate(THUMB_MUSCLES)}
    muscles = sorted(spec.muscles + added, key=lambda mu: (order.get(mu.name, len(order)), mu.name))
    return spec.with_muscles(tuple(muscles))


def build_default_spec(osim_path: str | Path) -> ModelSpec:
    """The default model from ``Stanford_VA_upper_limb_model_0.osim`` (see the module docstring)."""
    spec = load_osim_spec(osim_path)
    spec = with_fpl_wrap_ranges(spec)
    spec = with_max_forces(spec, "imaging")
    spec = with_literature_intrinsics(spec, "imaging")
    spec = spec.with_muscles(tuple(m for m in spec.muscles if m.name in THUMB_MUSCLES))
    notes = (
        "Holzbaur et al. 2005 thumb (Stanford VA upper limb model, OpenSim 1.9 conversion of the SIMM files).",
        "Changed from the file: FPL wrap ranges as the ARMS model; imaging maximal forces; intrinsic muscles added.",
        "Extrinsic paths: " + ", ".join(EXTRINSIC) + " verbatim from the file.",
        "Built by thumbopt.model.default_model.build_default_spec (thumbopt model build-default).",
    )
    return replace(spec, name="Holzbaur 2005 thumb (thumbopt default)", notes=notes)
