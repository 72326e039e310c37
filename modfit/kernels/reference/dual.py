"""Dual numbers: a value and its gradient, carried through plain arithmetic.

The reference of the compiled gradient kernels runs the plain-Python
reference agent on these numbers, so the gradient reference is the value
reference differentiated by the rules of arithmetic, not a second hand-derived
recursion. Comparisons compare values (as Stan's ``fvar`` does).
"""

from __future__ import annotations

import math

import numpy as np


class Dual:
    """``value + grad . epsilon`` with ``epsilon`` a vector of infinitesimals."""

    __slots__ = ("value", "grad")

    def __init__(self, value: float, grad) -> None:
        self.value = float(value)
        self.grad = np.asarray(grad, dtype=float)

    @classmethod
    def seed(cls, value: float, k: int, n: int) -> Dual:
        """The ``k``-th of ``n`` independent variables, at ``value``."""
        g = np.zeros(n)
        g[k] = 1.0
        return cls(value, g)

    def _lift(self, other) -> Dual:
        if isinstance(other, Dual):
            return other
        return Dual(float(other), np.zeros_like(self.grad))

    def __add__(self, other):
        o = self._lift(other)
        return Dual(self.value + o.value, self.grad + o.grad)

    __radd__ = __add__

    def __sub__(self, other):
        o = self._lift(other)
        return Dual(self.value - o.value, self.grad - o.grad)

    def __rsub__(self, other):
        return self._lift(other) - self

    def __mul__(self, other):
        o = self._lift(other)
        return Dual(self.value * o.value, self.grad * o.value + o.grad * self.value)

    __rmul__ = __mul__

    def __truediv__(self, other):
        o = self._lift(other)
        return Dual(
            self.value / o.value, (self.grad * o.value - o.grad * self.value) / o.value**2
        )

    def __rtruediv__(self, other):
        return self._lift(other) / self

    def __neg__(self):
        return Dual(-self.value, -self.grad)

    def __lt__(self, other):
        return self.value < _value(other)

    def __le__(self, other):
        return self.value <= _value(other)

    def __gt__(self, other):
        return self.value > _value(other)

    def __ge__(self, other):
        return self.value >= _value(other)

    def __eq__(self, other):
        return self.value == _value(other)

    __hash__ = None  # type: ignore[assignment]  # unhashable, as it defines __eq__

    def __repr__(self) -> str:
        return f"Dual({self.value!r}, {self.grad!r})"


def _value(x) -> float:
    return x.value if isinstance(x, Dual) else float(x)


def exp(x):
    """``exp`` of a float or a Dual."""
    if isinstance(x, Dual):
        e = math.exp(x.value)
        return Dual(e, x.grad * e)
    return math.exp(x)


def log(x):
    """``log`` of a float or a Dual."""
    if isinstance(x, Dual):
        return Dual(math.log(x.value), x.grad / x.value)
    return math.log(x)


def value(x) -> float:
    """The value of a float or a Dual."""
    return _value(x)


def gradient(x, n: int) -> np.ndarray:
    """The gradient of a Dual (zeros for a plain number)."""
    return x.grad.copy() if isinstance(x, Dual) else np.zeros(n)
