"""Forward-mode automatic differentiation on batched numpy arrays.

A :class:`Dual` carries a value ``v`` of shape ``(N,)`` (one scalar per
configuration) and its derivatives ``d`` of shape ``(K, N)`` with respect to ``K``
seeded inputs (derivative-major, so that every operation loops over ``N``
contiguous values). A dual that is the same for every configuration (a
parameter) has ``v`` of shape ``()`` and ``d`` of shape ``(K, 1)``; broadcasting
does the rest. Models written with the functions of this module (``sin``, ``cos``,
``sqrt``, ``atan2``, ``arcsin``) run unchanged on plain arrays (values only) and on
duals (values and exact derivatives), so one forward model serves both the fast
evaluation and the identification Jacobian.

Derivatives are exact up to rounding: no step size is involved.
"""

from __future__ import annotations

from typing import Union

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class Dual:
    """A batch of scalars with their derivatives.

    Parameters
    ----------
    v : ndarray, shape (N,)
        Values.
    d : ndarray, shape (K, N) or (K, 1)
        Derivatives of each value with respect to the ``K`` seeded inputs.
    """

    __slots__ = ("v", "d")
    __array_priority__ = 100.0

    def __init__(self, v: Array, d: Array) -> None:
        self.v = v
        self.d = d

    @staticmethod
    def seed(values: Array, column: int, width: int) -> "Dual":
        """An input variable: value ``values`` (N,) or (), derivative 1 in row ``column`` of ``width``."""
        values = np.asarray(values, dtype=float)
        d = np.zeros((width,) + (values.shape or (1,)))
        d[column] = 1.0
        return Dual(values, d)

    # arithmetic --------------------------------------------------------------
    def __add__(self, other: Scalar) -> "Dual":
        if isinstance(other, Dual):
            return Dual(self.v + other.v, self.d + other.d)
        return Dual(self.v + other, self.d)

    __radd__ = __add__

    def __sub__(self, other: Scalar) -> "Dual":
        if isinstance(other, Dual):
            return Dual(self.v - other.v, self.d - other.d)
        return Dual(self.v - other, self.d)

    def __rsub__(self, other: Array | float) -> "Dual":
        return Dual(other - self.v, -self.d)

    def __neg__(self) -> "Dual":
        return Dual(-self.v, -self.d)

    def __mul__(self, other: Scalar) -> "Dual":
        if isinstance(other, Dual):
            return Dual(self.v * other.v, self.d * other.v + other.d * self.v)
        other_arr = np.asarray(other, dtype=float)
        return Dual(self.v * other_arr, self.d * other_arr)

    __rmul__ = __mul__

    def __truediv__(self, other: Scalar) -> "Dual":
        if isinstance(other, Dual):
            inv = 1.0 / other.v
            value = self.v * inv
            return Dual(value, (self.d - other.d * value) * inv)
        inv = 1.0 / np.asarray(other, dtype=float)
        return Dual(self.v * inv, self.d * inv)

    def __rtruediv__(self, other: Array | float) -> "Dual":
        inv = 1.0 / self.v
        value = other * inv
        return Dual(value, -self.d * (value * inv))


Scalar = Union[Dual, Array, float]


def value(x: Scalar) -> Array:
    """The value part of ``x`` (``x`` itself for a plain array)."""
    return x.v if isinstance(x, Dual) else np.asarray(x, dtype=float)


def as_dual(x: Scalar) -> Dual:
    """``x`` itself, known to be a :class:`Dual` (a model run on duals returns duals).

    Raises
    ------
    TypeError
        If ``x`` is a plain value.
    """
    if not isinstance(x, Dual):
        raise TypeError(f"expected a Dual, got {type(x).__name__}")
    return x


def sin(x: Scalar) -> Scalar:
    """Sine, elementwise."""
    if isinstance(x, Dual):
        return Dual(np.sin(x.v), x.d * np.cos(x.v))
    return np.sin(x)


def cos(x: Scalar) -> Scalar:
    """Cosine, elementwise."""
    if isinstance(x, Dual):
        return Dual(np.cos(x.v), -x.d * np.sin(x.v))
    return np.cos(x)


def sqrt(x: Scalar) -> Scalar:
    """Square root, elementwise (NaN for negative arguments, as numpy)."""
    if isinstance(x, Dual):
        with np.errstate(invalid="ignore", divide="ignore"):
            root = np.sqrt(x.v)
            return Dual(root, x.d * (0.5 / root))
    with np.errstate(invalid="ignore"):
        return np.sqrt(x)


def arcsin(x: Scalar) -> Scalar:
    """Arc sine, elementwise (NaN outside [-1, 1])."""
    if isinstance(x, Dual):
        with np.errstate(invalid="ignore", divide="ignore"):
            return Dual(np.arcsin(x.v), x.d / np.sqrt(1.0 - x.v * x.v))
    with np.errstate(invalid="ignore"):
        return np.arcsin(x)


def atan2(y: Scalar, x: Scalar) -> Scalar:
    """Four-quadrant arc tangent of ``y / x``, elementwise."""
    if isinstance(y, Dual) or isinstance(x, Dual):
        yv, xv = value(y), value(x)
        inv_r2 = 1.0 / (xv * xv + yv * yv)
        dy = y.d if isinstance(y, Dual) else 0.0
        dx = x.d if isinstance(x, Dual) else 0.0
        d = (dy * xv - dx * yv) * inv_r2
        return Dual(np.arctan2(yv, xv), d)
    return np.arctan2(y, x)
