"""Model core: kinematics, muscle paths, moment arms, tip Jacobian and the C matrix (numpy only).

This package never imports the problem, solver or study layers.

>>> from thumbopt.model import load_model
>>> model = load_model()                       # the embedded default (Holzbaur 2005 thumb)
>>> q = model.posture("lateral")               # (4,) rad, seed Table 1
>>> C = model.c_matrix(q[None, :])             # (1, 4, 9): tip wrench per unit activation
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from thumbopt._lazy import lazy_names
from thumbopt.errors import ModelFormatError

if TYPE_CHECKING:
    from thumbopt.model.constants import DIRECTIONS, POSTURES_ANATOMICAL_DEG, resolve_direction
    from thumbopt.model.spec import EXTRINSIC, INTRINSIC, THUMB_MUSCLES, ModelSpec, read_spec, write_spec
    from thumbopt.model.thumb import ThumbModel

#: The package's names, each imported from its module when first used (PEP 562): importing
#: ``thumbopt.model`` or one of its kernel-free modules (``constants``, ``spec``, ``literature``)
#: does not load numba; ``ThumbModel`` (and :func:`load_model`) does.
_LAZY = {
    "DIRECTIONS": "thumbopt.model.constants",
    "POSTURES_ANATOMICAL_DEG": "thumbopt.model.constants",
    "resolve_direction": "thumbopt.model.constants",
    "EXTRINSIC": "thumbopt.model.spec",
    "INTRINSIC": "thumbopt.model.spec",
    "THUMB_MUSCLES": "thumbopt.model.spec",
    "ModelSpec": "thumbopt.model.spec",
    "read_spec": "thumbopt.model.spec",
    "write_spec": "thumbopt.model.spec",
    "ThumbModel": "thumbopt.model.thumb",
}

__all__ = [
    "DIRECTIONS",
    "EXTRINSIC",
    "INTRINSIC",
    "POSTURES_ANATOMICAL_DEG",
    "THUMB_MUSCLES",
    "ModelSpec",
    "ThumbModel",
    "load_model",
    "load_osim",
    "load_spec",
    "read_spec",
    "resolve_direction",
    "write_spec",
]


__getattr__, __dir__ = lazy_names(__name__, _LAZY, __all__)


def load_osim(path: str | Path, **kwargs) -> ModelSpec:
    """Read an OpenSim model (4.x XML or the 1.9 format) and reduce it to its thumb.

    Keyword arguments go to :func:`thumbopt.model.osim.reduce_to_thumb` (``fixed_coordinates_rad``,
    ``anatomical_signs``, ``tip_location_m``, ...) and :func:`~thumbopt.model.osim.parse_osim`
    (``missing_transform_function``).
    """
    from thumbopt.model.osim import load_osim_spec

    return load_osim_spec(path, **kwargs)


def load_spec(path: str | Path | None = None) -> ModelSpec:
    """The model data at ``path``: None (embedded default), a thumbopt ``.toml`` or an ``.osim``."""
    if path is None or str(path) in ("default", "embedded"):
        from thumbopt.model.default_model import default_model_path
        from thumbopt.model.spec import read_spec

        return read_spec(default_model_path())
    p = Path(path)
    if p.suffix.lower() == ".osim":
        return load_osim(p)
    if p.suffix.lower() == ".toml":
        from thumbopt.model.spec import read_spec

        return read_spec(p)
    raise ModelFormatError(f"unknown model file type {p.suffix!r}", file=str(p), accepted=".toml, .osim, default")


def load_model(path: str | Path | None = None, **kwargs) -> ThumbModel:
    """A :class:`ThumbModel` from ``path`` (see :func:`load_spec`); kwargs go to ThumbModel."""
    from thumbopt.model.thumb import ThumbModel

    return ThumbModel(load_spec(path), **kwargs)
