"""The batch a compiled problem is solved on: :class:`TaskData`, and the named directions.

Tip frame (fixed to the distal phalanx): +x palmar, +y ulnar, +z proximal. Named directions and
their perpendicular unit vectors (``perp1``, ``perp2``: the other two axes, in x, y, z order):

============  ===========  ==========  ==========
direction     vector       perp1       perp2
============  ===========  ==========  ==========
palmar        (+1, 0, 0)   (0, 1, 0)   (0, 0, 1)
dorsal        (-1, 0, 0)   (0, 1, 0)   (0, 0, 1)
medial        (0, +1, 0)   (1, 0, 0)   (0, 0, 1)
lateral       (0, -1, 0)   (1, 0, 0)   (0, 0, 1)
distal        (0, 0, -1)   (1, 0, 0)   (0, 1, 0)
============  ===========  ==========  ==========

``ulnar`` is ``medial`` and ``radial`` is ``lateral``. Any other unit 3-vector d is accepted:
``perp1`` is the tip-frame axis e least aligned with d (smallest |d_i|, first on ties) made
perpendicular to d and normalized, ``perp2 = d x perp1``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from thumbopt.errors import InputError
from thumbopt.model.thumb import DIRECTION_ALIASES, DIRECTION_NAMES, DIRECTIONS

FORCE_NAMES = ("force_x", "force_y", "force_z")

#: name -> (direction, perp1, perp2): the model's five tip-frame directions, each with the two
#: other tip-frame axes (in x, y, z order) as its perpendiculars.
NAMED_DIRECTIONS: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {
    name: (np.asarray(v, dtype=float), *np.eye(3)[np.asarray(v) == 0.0]) for name, v in DIRECTIONS.items()
}


def direction_vectors(
    direction: str | Sequence[float] | np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, str | None]:
    """``(d, perp1, perp2, name)`` for a named direction or a 3-vector (normalized here).

    Each vector has shape (3,); ``name`` is the canonical name (``"medial"`` for ``"ulnar"``) or
    None for a vector. Raises :class:`InputError` for an unknown name or a zero vector.
    """
    if isinstance(direction, str):
        key = DIRECTION_ALIASES.get(direction.lower(), direction.lower())
        if key not in NAMED_DIRECTIONS:
            raise InputError(f"unknown direction {direction!r}", key="direction", accepted=DIRECTION_NAMES)
        d, p1, p2 = NAMED_DIRECTIONS[key]
        return d.copy(), p1.copy(), p2.copy(), key
    v = np.asarray(direction, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise InputError(f"a direction vector must be 3 finite numbers, got {direction!r}", key="direction")
    norm = np.linalg.norm(v)
    if norm < 1e-12:
        raise InputError("a direction vector must not be zero", key="direction")
    d = v / norm
    e = np.eye(3)[int(np.argmin(np.abs(d)))]
    p1 = e - (e @ d) * d
    p1 /= np.linalg.norm(p1)
    p2 = np.cross(d, p1)
    return d, p1, p2, None


def _batch(a, N: int, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.shape == shape:
        arr = np.broadcast_to(arr, (N, *shape))
    if arr.shape != (N, *shape):
        raise ValueError(f"TaskData.{what} must have shape {shape} or {(N, *shape)}, got {arr.shape}")
    return np.ascontiguousarray(arr)


@dataclass(frozen=True)
class TaskData:
    """N samples of what a task is solved on.

    Attributes
    ----------
    C : (N, n_out, n_muscles) wrench per unit activation: rows ``output_names`` (forces in N in
        the tip frame, then torque components in N m).
    output_names : ``("force_x", "force_y", "force_z", "torque_z")`` for the 4-DOF thumb; a 5-DOF
        model has two torque rows (e.g. ``"torque_x", "torque_z"``). Torques are ``torque_<c>``.
    muscle_names : names of the activation columns.
    max_force_N : (N, n_muscles) maximal isometric forces (N).
    pcsa_cm2 : (N, n_muscles) physiological cross-sectional areas (cm^2), for stress.
    direction, perp1, perp2 : (N, 3) unit vectors (see the module docstring).
    direction_name : canonical name when a named direction was given, else None.
    targets : target name -> (N,) per-sample values (filled by the solve driver for fraction
        targets).

    Build with :meth:`build`, which broadcasts per-model arrays over the batch.
    """

    C: np.ndarray
    output_names: tuple[str, ...]
    muscle_names: tuple[str, ...]
    max_force_N: np.ndarray
    pcsa_cm2: np.ndarray
    direction: np.ndarray
    perp1: np.ndarray
    perp2: np.ndarray
    direction_name: str | None = None
    targets: Mapping[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        C = np.asarray(self.C, dtype=float)
        if C.ndim != 3:
            raise ValueError(f"TaskData.C must have shape (N, n_out, n_muscles), got {C.shape}")
        N, n_out, n_m = C.shape
        names = tuple(self.output_names)
        if len(names) != n_out or names[:3] != FORCE_NAMES or not all(n.startswith("torque_") for n in names[3:]):
            raise ValueError(
                f"TaskData.output_names must be {FORCE_NAMES} followed by torque_<c> names, one per row of C "
                f"({n_out}), got {names}"
            )
        if len(self.muscle_names) != n_m:
            raise ValueError(f"TaskData.muscle_names has {len(self.muscle_names)} names for {n_m} columns of C")
        object.__setattr__(self, "C", np.ascontiguousarray(C))
        object.__setattr__(self, "output_names", names)
        object.__setattr__(self, "muscle_names", tuple(self.muscle_names))
        for what in ("max_force_N", "pcsa_cm2"):
            object.__setattr__(self, what, _batch(getattr(self, what), N, (n_m,), what))
        for what in ("direction", "perp1", "perp2"):
            object.__setattr__(self, what, _batch(getattr(self, what), N, (3,), what))
        targets = {}
        for k, v in dict(self.targets).items():
            arr = np.asarray(v, dtype=float)
            targets[k] = np.ascontiguousarray(np.broadcast_to(arr, (N,)) if arr.ndim == 0 else arr)
            if targets[k].shape != (N,):
                raise ValueError(f"TaskData.targets[{k!r}] must have shape (N,) = ({N},), got {arr.shape}")
        object.__setattr__(self, "targets", MappingProxyType(targets))

    @classmethod
    def build(
        cls,
        C: np.ndarray,
        *,
        output_names: tuple[str, ...],
        muscle_names: tuple[str, ...],
        max_force_N: np.ndarray,
        pcsa_cm2: np.ndarray,
        direction: str | Sequence[float] | np.ndarray,
        targets: Mapping[str, np.ndarray | float] | None = None,
    ) -> TaskData:
        """TaskData for C of shape (N, n_out, n_m) or (n_out, n_m), one direction for the batch.

        ``direction`` is a name (palmar, dorsal, distal, medial|ulnar, lateral|radial), a
        3-vector, or an (N, 3) array of per-sample vectors (each normalized, perpendiculars as for
        a vector).
        """
        C = np.asarray(C, dtype=float)
        if C.ndim == 2:
            C = C[None]
        N = C.shape[0]
        dir_arr = None if isinstance(direction, str) else np.asarray(direction, dtype=float)
        if dir_arr is not None and dir_arr.ndim == 2:
            if dir_arr.shape != (N, 3):
                raise ValueError(f"per-sample directions must have shape ({N}, 3), got {dir_arr.shape}")
            vecs = [direction_vectors(v)[:3] for v in dir_arr]
            d, p1, p2 = (np.stack(x) for x in zip(*vecs, strict=True))
            name = None
        else:
            d, p1, p2, name = direction_vectors(direction)
        return cls(
            C=C,
            output_names=tuple(output_names),
            muscle_names=tuple(muscle_names),
            max_force_N=max_force_N,
            pcsa_cm2=pcsa_cm2,
            direction=d,
            perp1=p1,
            perp2=p2,
            direction_name=name,
            targets=_target_arrays(targets or {}),
        )

    @classmethod
    def concatenate(cls, parts: Sequence[TaskData]) -> TaskData:
        """One batch of ``parts`` in order (e.g. one per direction, so that one solve covers all).

        The parts must share output and muscle names and target names; ``direction_name`` is
        kept where every part has the same one, else None.
        """
        if not parts:
            raise ValueError("TaskData.concatenate needs at least one part")
        first = parts[0]
        for p in parts[1:]:
            if (p.output_names, p.muscle_names, set(p.targets)) != (
                first.output_names,
                first.muscle_names,
                set(first.targets),
            ):
                raise ValueError("TaskData.concatenate: the parts differ in output, muscle or target names")

        def cat(arrays) -> np.ndarray:
            return np.concatenate(list(arrays))

        names = {p.direction_name for p in parts}
        return cls(
            C=cat(p.C for p in parts),
            output_names=first.output_names,
            muscle_names=first.muscle_names,
            max_force_N=cat(p.max_force_N for p in parts),
            pcsa_cm2=cat(p.pcsa_cm2 for p in parts),
            direction=cat(p.direction for p in parts),
            perp1=cat(p.perp1 for p in parts),
            perp2=cat(p.perp2 for p in parts),
            direction_name=names.pop() if len(names) == 1 else None,
            targets={k: cat(p.targets[k] for p in parts) for k in first.targets},
        )

    @property
    def N(self) -> int:
        return int(self.C.shape[0])

    @property
    def n_muscles(self) -> int:
        return int(self.C.shape[2])

    @property
    def torque_names(self) -> tuple[str, ...]:
        """Output names of the torque rows (``("torque_z",)`` for the 4-DOF thumb)."""
        return self.output_names[3:]

    @property
    def stress_per_activation(self) -> np.ndarray:
        """(N, n_muscles) stress at full activation, max_force_N / pcsa_cm2 (N/cm^2)."""
        return self.max_force_N / self.pcsa_cm2

    def with_targets(self, **targets: np.ndarray | float) -> TaskData:
        """The same data with some target values set (scalars are broadcast over the batch)."""
        merged = dict(self.targets)
        merged.update(_target_arrays(targets))
        return _replace(self, targets=merged)

    def take(self, index) -> TaskData:
        """The sub-batch ``index`` (index array, boolean mask or slice over N)."""
        return _replace(
            self,
            C=self.C[index],
            max_force_N=self.max_force_N[index],
            pcsa_cm2=self.pcsa_cm2[index],
            direction=self.direction[index],
            perp1=self.perp1[index],
            perp2=self.perp2[index],
            targets={k: v[index] for k, v in self.targets.items()},
        )


def _target_arrays(targets: Mapping[str, np.ndarray | float]) -> dict[str, np.ndarray]:
    """Target values as arrays (a scalar as a 0-d array: TaskData broadcasts it over the batch)."""
    return {k: np.asarray(v, dtype=float) for k, v in targets.items()}


def _replace(data: TaskData, **changes: Any) -> TaskData:
    fields: dict[str, Any] = dict(
        C=data.C,
        output_names=data.output_names,
        muscle_names=data.muscle_names,
        max_force_N=data.max_force_N,
        pcsa_cm2=data.pcsa_cm2,
        direction=data.direction,
        perp1=data.perp1,
        perp2=data.perp2,
        direction_name=data.direction_name,
        targets=dict(data.targets),
    )
    fields.update(changes)
    return TaskData(**fields)
