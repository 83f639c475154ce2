"""Field validators of the bus's JSON payloads and the metric → wire conversions.

Each validator reads one field of a decoded JSON object and returns it as a Python value, or raises
:class:`ValidationError` naming the field and the limit it broke (bools are never numbers, numbers
are finite). The ``finite_*`` helpers turn a metric (numpy or float) into its JSON value, None when it
is absent, of another shape or not finite. :mod:`controller.bus.messages` declares its message fields
with these (``wire(vector, n=16)``); commands and the console's uploads use them directly.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["ValidationError", "boolean", "finite_matrix", "finite_number", "finite_vector", "integer", "json_object",
           "matrix", "number", "number_map", "string", "vector"]


class ValidationError(ValueError):
    """A payload field failed validation: ``field`` names it, ``reason`` says which limit."""

    def __init__(self, field: str, reason: str):
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def _given(d: dict, name: str, optional: bool, what: str) -> bool:
    """True when ``d[name]`` is set; False when it is absent or null and ``optional``; else the error."""
    if name in d and d[name] is not None:
        return True
    if optional:
        return False
    raise ValidationError(name, f"required {what} is missing")


def number(d: dict, name: str, *, optional: bool = False, lo: float | None = None,
           hi: float | None = None) -> float | None:
    """A finite JSON number (bools rejected), optionally within ``[lo, hi]``."""
    if not _given(d, name, optional, "number"):
        return None
    x = d[name]
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValidationError(name, f"must be a number, got {type(x).__name__}")
    if not math.isfinite(x):
        raise ValidationError(name, f"must be finite, got {x}")
    if lo is not None and x < lo:
        raise ValidationError(name, f"must be >= {lo}, got {x}")
    if hi is not None and x > hi:
        raise ValidationError(name, f"must be <= {hi}, got {x}")
    return float(x)


def integer(d: dict, name: str, *, lo: int | None = None, optional: bool = False) -> int | None:
    if not _given(d, name, optional, "integer"):
        return None
    x = d[name]
    if type(x) is not int:
        raise ValidationError(name, f"must be an integer, got {type(x).__name__}")
    if lo is not None and x < lo:
        raise ValidationError(name, f"must be >= {lo}, got {x}")
    return x


def boolean(d: dict, name: str, *, optional: bool = False) -> bool | None:
    if not _given(d, name, optional, "boolean"):
        return None
    if not isinstance(d[name], bool):
        raise ValidationError(name, f"must be true/false, got {type(d[name]).__name__}")
    return d[name]


def string(d: dict, name: str, *, choices: tuple[str, ...] | None = None, optional: bool = False,
           max_len: int = 4096) -> str | None:
    if not _given(d, name, optional, "string"):
        return None
    s = d[name]
    if not isinstance(s, str):
        raise ValidationError(name, f"must be a string, got {type(s).__name__}")
    if len(s) > max_len:
        raise ValidationError(name, f"longer than {max_len} characters")
    if choices is not None and s not in choices:
        raise ValidationError(name, f"must be one of {list(choices)}, got {s!r}")
    return s


def vector(d: dict, name: str, n: int | None, *, optional: bool = False) -> list[float] | None:
    """A list of ``n`` finite numbers (any length when ``n`` is None)."""
    if not _given(d, name, optional, "array"):
        return None
    xs = d[name]
    if not isinstance(xs, list):
        raise ValidationError(name, f"must be an array, got {type(xs).__name__}")
    if n is not None and len(xs) != n:
        raise ValidationError(name, f"must have {n} elements, got {len(xs)}")
    for i, x in enumerate(xs):
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise ValidationError(f"{name}[{i}]", f"must be a finite number, got {x!r}")
    return [float(x) for x in xs]


def matrix(d: dict, name: str, rows: int, cols: int, *, optional: bool = False) -> list[list[float]] | None:
    """A ``rows`` × ``cols`` array of finite numbers (list of lists)."""
    if not _given(d, name, optional, "array"):
        return None
    xs = d[name]
    if not isinstance(xs, list) or len(xs) != rows:
        raise ValidationError(name, f"must be an array of {rows} rows, got "
                                    f"{len(xs) if isinstance(xs, list) else type(xs).__name__}")
    return [vector({f"{name}[{i}]": r}, f"{name}[{i}]", cols) for i, r in enumerate(xs)]


def number_map(d: dict, name: str, *, optional: bool = False) -> dict[str, float] | None:
    """An object of name -> finite number."""
    if not _given(d, name, optional, "object"):
        return None
    m = d[name]
    if not isinstance(m, dict):
        raise ValidationError(name, "must be an object of kind -> number")
    return {str(k): number(m, k) for k in m}


def json_object(d: dict, name: str) -> dict:
    """Any JSON object; missing or null is ``{}``."""
    m = d.get(name) or {}
    if not isinstance(m, dict):
        raise ValidationError(name, "must be an object")
    return m


def finite_number(x) -> float | None:
    """``x`` as a float, or None when absent or not finite."""
    return float(x) if x is not None and math.isfinite(x) else None


def finite_vector(x, n: int) -> list[float] | None:
    """(n,) vector as a list of floats, or None when absent, of another size, or not finite."""
    if x is None:
        return None
    v = x.tolist() if isinstance(x, np.ndarray) and x.ndim == 1 else np.asarray(x, float).reshape(-1).tolist()
    return v if len(v) == n and math.isfinite(sum(v)) else None


def finite_matrix(a, rows: int, cols: int) -> list[list[float]] | None:
    """(rows, cols) array as nested lists, or None when absent, of another shape, or not finite."""
    if a is None:
        return None
    a = np.asarray(a, dtype=float)
    return a.tolist() if a.shape == (rows, cols) and math.isfinite(a.sum()) else None
