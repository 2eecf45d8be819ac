"""Field checks of the scene sections: each names the field, the value and what is allowed.

Every check raises :class:`SceneError` with the message ``"{field} = {value!r}: {rule}"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["SceneError"]


class SceneError(ValueError):
    """A scene field holds a value that is not allowed."""


def fail(name: str, value: Any, allowed: str) -> None:
    """Raise SceneError ``"{name} = {value!r}: {allowed}"``."""
    raise SceneError(f"{name} = {value!r}: {allowed}")


def finite(name: str, value: Any) -> float:
    """``value`` as a float; refused unless a finite real number (bool is not one)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        fail(name, value, "must be a number")
    value = float(value)
    if not math.isfinite(value):
        fail(name, value, "must be finite")
    return value


def positive(name: str, value: Any) -> None:
    """Refuse unless finite and > 0."""
    if finite(name, value) <= 0.0:
        fail(name, value, "must be a finite number > 0")


def non_negative(name: str, value: Any) -> None:
    """Refuse unless finite and >= 0."""
    if finite(name, value) < 0.0:
        fail(name, value, "must be a finite number >= 0")


def in_range(name: str, value: Any, low: float, high: float, closed_high: bool = False) -> None:
    """Refuse unless in [low, high) (or [low, high] with ``closed_high``)."""
    v = finite(name, value)
    ok = low <= v <= high if closed_high else low <= v < high
    if not ok:
        bracket = "]" if closed_high else ")"
        fail(name, value, f"must lie in [{low}, {high}{bracket}")


def choice(name: str, value: Any, allowed: tuple[str, ...]) -> None:
    """Refuse unless one of the ``allowed`` options."""
    if value not in allowed:
        fail(name, value, "must be one of " + ", ".join(repr(a) for a in allowed))


def boolean(name: str, value: Any) -> None:
    """Refuse anything but true or false."""
    if not isinstance(value, bool):
        fail(name, value, "must be true or false")


def integer(name: str, value: Any, minimum: int) -> None:
    """Refuse unless an integer (not bool) >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        fail(name, value, f"must be an integer >= {minimum}")


def points(name: str, value: Any) -> tuple[tuple[float, float], ...]:
    """``value`` as a tuple of finite (x, y) float pairs; refused otherwise."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        fail(name, value, "must be a list of [x, y] pairs of numbers")
    if arr.size == 0:
        return ()
    if arr.ndim != 2 or arr.shape[1] != 2:
        fail(name, f"array of shape {arr.shape}", "must be a list of [x, y] pairs")
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        fail(f"{name}[{bad[0]}]", arr[bad[0]].tolist(), "must be finite")
    return tuple((float(x), float(y)) for x, y in arr)
