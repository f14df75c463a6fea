"""Scalar functions of one coordinate, as OpenSim model files use them, vectorized over arrays.

Supported: ``Constant``, ``LinearFunction`` (``a*x + b``), ``SimmSpline`` (the SIMM / Forsythe,
Malcolm & Moler cubic spline with third-derivative end conditions and linear extrapolation with
the end slopes; OpenSim 4 reads the OpenSim 1.9 ``NaturalCubicSpline`` as this same function),
``PiecewiseLinearFunction`` (linear extrapolation with the end slopes) and
``PolynomialFunction`` (coefficients highest power first, as OpenSim stores them).

Each function is a frozen dataclass with ``__call__(x)`` and ``derivative(x)`` over numpy arrays
and ``to_dict()`` / :func:`function_from_dict` for the project's TOML model format.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Constant:
    value: float

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return np.full(np.shape(x), float(self.value))

    def derivative(self, x: np.ndarray) -> np.ndarray:
        return np.zeros(np.shape(x))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "constant", "value": float(self.value)}


@dataclass(frozen=True)
class Linear:
    """``slope * x + intercept``."""

    slope: float = 1.0
    intercept: float = 0.0

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.slope * np.asarray(x, dtype=float) + self.intercept

    def derivative(self, x: np.ndarray) -> np.ndarray:
        return np.full(np.shape(x), float(self.slope))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "linear", "slope": float(self.slope), "intercept": float(self.intercept)}


def _simm_spline_coefficients(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cubic coefficients (b, c, d) of the SIMM spline through (x, y).

    On segment k the spline is ``y[k] + t*(b[k] + t*(c[k] + t*d[k]))`` with ``t = X - x[k]``.
    End conditions: the third derivative at each end equals that of the cubic through the four
    nearest points (divided differences); with three points, zero; with two points, a line.
    This is the classic Forsythe-Malcolm-Moler ``spline`` routine used by SIMM.
    """
    n = x.size
    b = np.zeros(n)
    c = np.zeros(n)
    d = np.zeros(n)
    if n == 2:
        b[:] = (y[1] - y[0]) / (x[1] - x[0])
        return b, c, d
    h = np.diff(x)
    d[:-1] = h
    c[1] = (y[1] - y[0]) / h[0]
    for i in range(1, n - 1):
        b[i] = 2.0 * (h[i - 1] + h[i])
        c[i + 1] = (y[i + 1] - y[i]) / h[i]
        c[i] = c[i + 1] - c[i]
    b[0] = -h[0]
    b[n - 1] = -h[n - 2]
    c[0] = 0.0
    c[n - 1] = 0.0
    if n > 3:
        c0 = c[2] / (x[3] - x[1]) - c[1] / (x[2] - x[0])
        cn = c[n - 2] / (x[n - 1] - x[n - 3]) - c[n - 3] / (x[n - 2] - x[n - 4])
        c[0] = c0 * h[0] * h[0] / (x[3] - x[0])
        c[n - 1] = -cn * h[n - 2] * h[n - 2] / (x[n - 1] - x[n - 4])
    for i in range(1, n):  # forward elimination (tridiagonal, off-diagonal d)
        t = d[i - 1] / b[i - 1]
        b[i] -= t * d[i - 1]
        c[i] -= t * c[i - 1]
    c[n - 1] /= b[n - 1]
    for i in range(n - 2, -1, -1):  # back substitution
        c[i] = (c[i] - d[i] * c[i + 1]) / b[i]
    b[n - 1] = (y[n - 1] - y[n - 2]) / h[n - 2] + h[n - 2] * (c[n - 2] + 2.0 * c[n - 1])
    for i in range(n - 1):
        b[i] = (y[i + 1] - y[i]) / h[i] - h[i] * (c[i + 1] + 2.0 * c[i])
        d[i] = (c[i + 1] - c[i]) / h[i]
        c[i] *= 3.0
    c[n - 1] *= 3.0
    d[n - 1] = d[n - 2]
    return b, c, d


@dataclass(frozen=True)
class SimmSpline:
    """SIMM cubic spline through the knots (x, y), linear beyond the end knots."""

    x: tuple[float, ...]
    y: tuple[float, ...]
    _coef: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        x = np.asarray(self.x, dtype=float)
        y = np.asarray(self.y, dtype=float)
        if x.ndim != 1 or x.size < 2 or x.size != y.size:
            raise ValueError("SimmSpline needs at least two (x, y) knots of equal count")
        if np.any(np.diff(x) <= 0):
            raise ValueError("SimmSpline knots must be strictly increasing in x")
        object.__setattr__(self, "x", tuple(float(v) for v in x))
        object.__setattr__(self, "y", tuple(float(v) for v in y))
        object.__setattr__(self, "_coef", _simm_spline_coefficients(x, y))

    def _segment(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xk = np.asarray(self.x)
        k = np.clip(np.searchsorted(xk, X, side="right") - 1, 0, xk.size - 2)
        return k, X - xk[k]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        xk, yk = np.asarray(self.x), np.asarray(self.y)
        b, c, d = self._coef
        k, t = self._segment(X)
        v = yk[k] + t * (b[k] + t * (c[k] + t * d[k]))
        v = np.where(X < xk[0], yk[0] + (X - xk[0]) * b[0], v)
        return np.where(X > xk[-1], yk[-1] + (X - xk[-1]) * b[-1], v)

    def derivative(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        xk = np.asarray(self.x)
        b, c, d = self._coef
        k, t = self._segment(X)
        v = b[k] + t * (2.0 * c[k] + 3.0 * t * d[k])
        v = np.where(X < xk[0], b[0], v)
        return np.where(X > xk[-1], b[-1], v)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "simm_spline", "x": list(self.x), "y": list(self.y)}


@dataclass(frozen=True)
class PiecewiseLinear:
    """Linear interpolation through (x, y), linear extrapolation with the end slopes."""

    x: tuple[float, ...]
    y: tuple[float, ...]

    def __post_init__(self) -> None:
        if len(self.x) < 2 or len(self.x) != len(self.y) or np.any(np.diff(self.x) <= 0):
            raise ValueError("PiecewiseLinear needs >= 2 knots with strictly increasing x")
        object.__setattr__(self, "x", tuple(float(v) for v in self.x))
        object.__setattr__(self, "y", tuple(float(v) for v in self.y))

    def _slopes(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xk, yk = np.asarray(self.x), np.asarray(self.y)
        k = np.clip(np.searchsorted(xk, X, side="right") - 1, 0, xk.size - 2)
        s = (yk[k + 1] - yk[k]) / (xk[k + 1] - xk[k])
        return k, s

    def __call__(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=float)
        k, s = self._slopes(X)
        return np.asarray(self.y)[k] + s * (X - np.asarray(self.x)[k])

    def derivative(self, X: np.ndarray) -> np.ndarray:
        return self._slopes(np.asarray(X, dtype=float))[1]

    def to_dict(self) -> dict[str, Any]:
        return {"type": "piecewise_linear", "x": list(self.x), "y": list(self.y)}


@dataclass(frozen=True)
class Polynomial:
    """``sum(coefficients[i] * x**(n-1-i))``: highest power first, as OpenSim stores it."""

    coefficients: tuple[float, ...]

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return np.polyval(np.asarray(self.coefficients, dtype=float), np.asarray(X, dtype=float))

    def derivative(self, X: np.ndarray) -> np.ndarray:
        return np.polyval(np.polyder(np.asarray(self.coefficients, dtype=float)), np.asarray(X, dtype=float))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "polynomial", "coefficients": [float(c) for c in self.coefficients]}


Function = Constant | Linear | SimmSpline | PiecewiseLinear | Polynomial

FUNCTION_TYPES = ("constant", "linear", "simm_spline", "piecewise_linear", "polynomial")


def function_from_dict(d: dict[str, Any]) -> Function:
    """Inverse of ``to_dict``; raises KeyError/ValueError on malformed input (callers wrap it)."""
    kind = d["type"]
    if kind == "constant":
        return Constant(float(d["value"]))
    if kind == "linear":
        return Linear(float(d.get("slope", 1.0)), float(d.get("intercept", 0.0)))
    if kind == "simm_spline":
        return SimmSpline(tuple(d["x"]), tuple(d["y"]))
    if kind == "piecewise_linear":
        return PiecewiseLinear(tuple(d["x"]), tuple(d["y"]))
    if kind == "polynomial":
        return Polynomial(tuple(d["coefficients"]))
    raise ValueError(f"unknown function type {kind!r}")
