"""Validators: ``check_*`` functions that convert input and raise naming the argument.

Each one takes the value and the name to use in its message, returns the value
converted (a float array of the stated shape), and raises :class:`ValueError`
for a programming mistake or :class:`~wrenchcal.errors.InputError` (also a
``ValueError``) where the value comes from a user's file or option. Messages
stay under :data:`wrenchcal.errors.MAX_MESSAGE` characters: long index lists
are cut (:func:`wrenchcal.errors.format_items`).
"""

from __future__ import annotations

import math
import numbers
from typing import TypeGuard

import numpy as np
from numpy.typing import NDArray

from wrenchcal.errors import InputError, format_items

Array = NDArray[np.float64]

#: Largest magnitude accepted for a force (N) or torque (N·m) read from a file:
#: far above any F/T sensor's range, far below where arithmetic overflows.
MAX_WRENCH = 1e6


def check_parameter_vector(p: object, n_params: int, name: str = "p") -> Array:
    """Convert ``p`` to a finite float array of shape ``(n_params,)``.

    Raises
    ------
    ValueError
        If the shape differs or a value is not finite.
    """
    arr = np.asarray(p, dtype=float)
    if arr.shape != (n_params,):
        raise ValueError(f"{name} must have shape ({n_params},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (non-finite at indices {format_items(np.flatnonzero(~np.isfinite(arr)).tolist())})")
    return arr


def check_joint_array(q: object, n_joints: int, name: str = "q") -> Array:
    """Convert ``q`` to a finite float array ``(N, n_joints)``; one configuration ``(n_joints,)`` becomes ``(1, n_joints)``.

    Raises
    ------
    ValueError
        If the shape is not ``(N, n_joints)`` or a value is not finite.
    """
    arr = np.asarray(q, dtype=float)
    given = arr.shape
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != n_joints:
        raise ValueError(f"{name} must have shape (N, {n_joints}), got {given}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite (non-finite in rows {format_items(np.flatnonzero(~np.all(np.isfinite(arr), axis=1)).tolist())})")
    return arr


def is_real_number(value: object) -> TypeGuard[numbers.Real]:
    """A real number that is not a bool (JSON ``true`` is not 1 here)."""
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


def is_finite_number(value: object) -> TypeGuard[numbers.Real]:
    """A real number (not a bool) that is finite as a float; ints too large for a float are not."""
    if not is_real_number(value):
        return False
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def check_finite_number(value: object, name: str, bound: float = math.inf) -> float:
    """``value`` as a float, refused unless it is a real number (not a bool), finite, and ``|value| <= bound``.

    Raises
    ------
    InputError
        Naming ``name`` and what is wrong.
    """
    if not is_real_number(value):
        raise InputError(f"{name} must be a number, got {type(value).__name__} {str(value)[:30]!r}")
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        raise InputError(f"{name} must be finite, got {str(value)[:30]}")
    if abs(number) > bound:
        raise InputError(f"{name} = {number:g} is beyond ±{bound:g}")
    return number


def check_wrench_values(values: object, name: str, bound: float = MAX_WRENCH) -> Array:
    """Six wrench numbers (N, N·m) from a file, each finite, not a bool and within ``±bound``.

    Raises
    ------
    InputError
        Naming ``name`` and the first bad entry.
    """
    if not isinstance(values, (list, tuple)) or len(values) != 6:
        raise InputError(f"{name} must hold 6 numbers (N, N·m)")
    return np.array([check_finite_number(v, f"{name}[{k}]", bound) for k, v in enumerate(values)], dtype=float)
