r"""Typed reading of one TOML table, with the key path in every error: the rig file's building block.

A :class:`Table` wraps a parsed TOML table (a dict) with the file it came from and its key path
(``branches.drill.base``). Each getter checks one key's type (and shape or range) and marks it as
read; :meth:`Table.done` then refuses any key that was not read, so a typo is an error rather than a
silently ignored setting. Every failure raises :class:`RigFileError` with one line
``<file>: <key path>: <what is wrong>``.

Units are the caller's: a getter for an angle reads ``<key>_rad`` or ``<key>_deg`` (exactly one
of the two) and returns radians (``np.deg2rad``, so ``90`` deg is ``π/2`` bit for bit).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["RigFileError", "Table", "kind_of", "read_table"]


class RigFileError(ValueError):
    """A rig file that cannot be used: one line naming the file, the key path and the problem."""


def kind_of(v) -> str:
    """A TOML value's type, in words, for messages."""
    kinds = {dict: "a table", list: "an array", str: "a string", bool: "a boolean", int: "an integer",
             float: "a number"}
    return kinds.get(type(v), type(v).__name__)


def _is_number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class Table:
    """One TOML table of file ``src`` at key path ``path`` (``""`` for the top level).

    Args:
        data: the parsed table.
        src: the file's name as written in messages (the path given to the loader).
        path: dotted key path of this table.
        base_dir: directory against which relative file paths resolve (the TOML file's).
    """

    def __init__(self, data: dict, src: str, path: str, base_dir: Path) -> None:
        self.data, self.src, self.path, self.base_dir = data, src, path, base_dir
        self._read: set[str] = set()

    # -- errors -------------------------------------------------------------------------------------
    def key(self, key: str) -> str:
        """The dotted key path of ``key`` in this table."""
        return f"{self.path}.{key}" if self.path else key

    def error(self, key: str | None, what: str) -> RigFileError:
        """``RigFileError('<src>: <path.key>: <what>')`` (``key`` None: this table itself)."""
        where = self.key(key) if key is not None else (self.path or "top level")
        return RigFileError(f"{self.src}: {where}: {what}")

    # -- presence -----------------------------------------------------------------------------------
    def has(self, key: str) -> bool:
        return key in self.data

    def value(self, key: str, optional: bool = False):
        """The raw value of ``key`` (marked as read); None when optional and absent."""
        self._read.add(key)
        if key not in self.data:
            if optional:
                return None
            raise self.error(key, "missing")
        return self.data[key]

    def done(self) -> None:
        """Refuse the keys no getter read (unknown keys, typos), naming the first and the known ones."""
        extra = [k for k in self.data if k not in self._read]
        if extra:
            known = ", ".join(sorted(self._read)) or "none"
            raise self.error(extra[0], f"unknown key (known here: {known})")

    # -- scalars ------------------------------------------------------------------------------------
    def string(self, key: str, optional: bool = False, default: str | None = None) -> str | None:
        v = self.value(key, optional)
        if v is None:
            return default
        if not isinstance(v, str):
            raise self.error(key, f"expected a string, got {kind_of(v)}")
        return v

    def choice(self, key: str, allowed: tuple[str, ...], what: str) -> str:
        """A string out of ``allowed``; ``what`` names the thing (``"driver kind"``) in the message."""
        v = self.string(key)
        if v not in allowed:
            raise self.error(key, f"{v!r} is not a known {what}; allowed: {', '.join(map(repr, allowed))}")
        return v

    def number(self, key: str, *, optional: bool = False, default: float | None = None,
               positive: bool = False, nonnegative: bool = False) -> float | None:
        """A finite number (integers accepted, booleans refused) as float."""
        v = self.value(key, optional)
        if v is None:
            return default
        if not _is_number(v):
            raise self.error(key, f"expected a number, got {kind_of(v)}")
        v = float(v)
        if not math.isfinite(v):
            raise self.error(key, f"= {v} is not finite")
        if positive and not v > 0:
            raise self.error(key, f"= {v!r} must be > 0")
        if nonnegative and v < 0:
            raise self.error(key, f"= {v!r} must be >= 0")
        return v

    def integer(self, key: str, *, positive: bool = False) -> int:
        v = self.value(key)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(key, f"expected an integer, got {kind_of(v)}")
        if positive and v <= 0:
            raise self.error(key, f"= {v} must be > 0")
        return v

    def vector(self, key: str, size: int, optional: bool = False) -> np.ndarray | None:
        """An array of ``size`` finite numbers as a read-only float64 array."""
        v = self.value(key, optional)
        if v is None:
            return None
        if not isinstance(v, list):
            raise self.error(key, f"expected an array of {size} numbers, got {kind_of(v)}")
        if len(v) != size:
            raise self.error(key, f"has {len(v)} entries, expected {size}")
        for i, e in enumerate(v):
            if not _is_number(e) or not math.isfinite(e):
                raise self.error(f"{key}[{i}]", f"= {e!r} is not a finite number")
        out = np.array(v, dtype=np.float64)
        out.setflags(write=False)
        return out

    def strings(self, key: str, allowed: tuple[str, ...]) -> tuple[str, ...]:
        """A non-empty array of distinct strings out of ``allowed``."""
        v = self.value(key)
        if not isinstance(v, list) or not v:
            raise self.error(key, f"expected a non-empty array of strings, got {kind_of(v)}")
        for i, e in enumerate(v):
            if e not in allowed:
                raise self.error(f"{key}[{i}]", f"{e!r} is not one of {', '.join(map(repr, allowed))}")
        if len(set(v)) != len(v):
            raise self.error(key, "lists an entry twice")
        return tuple(v)

    # -- units --------------------------------------------------------------------------------------
    def unit_key(self, stem: str, units: tuple[str, ...], optional: bool = False) -> str | None:
        """Which of ``<stem>_<unit>`` is given (exactly one; None when optional and absent)."""
        given = [f"{stem}_{u}" for u in units if f"{stem}_{u}" in self.data]
        for u in units:
            self._read.add(f"{stem}_{u}")
        if len(given) > 1:
            raise self.error(given[1], f"give one of {' or '.join(given)}, not both")
        if not given:
            if optional:
                return None
            raise self.error(f"{stem}_{units[0]}", f"missing (or {' / '.join(f'{stem}_{u}' for u in units[1:])})")
        return given[0]

    def angle(self, stem: str, *, optional: bool = False, default: float | None = None,
              nonnegative: bool = False) -> float | None:
        """``<stem>_rad`` or ``<stem>_deg`` (exactly one), in radians."""
        key = self.unit_key(stem, ("rad", "deg"), optional)
        if key is None:
            return default
        v = self.number(key, nonnegative=nonnegative)
        return float(np.deg2rad(v)) if key.endswith("_deg") else v

    def angles(self, stem: str, size: int, optional: bool = False) -> np.ndarray | None:
        """``<stem>_rad`` or ``<stem>_deg`` array of ``size``, in radians."""
        key = self.unit_key(stem, ("rad", "deg"), optional)
        if key is None:
            return None
        v = self.vector(key, size)
        if key.endswith("_deg"):
            v = np.deg2rad(v)
            v.setflags(write=False)
        return v

    # -- nesting and files --------------------------------------------------------------------------
    def table(self, key: str, optional: bool = False) -> Table | None:
        v = self.value(key, optional)
        if v is None:
            return None
        if not isinstance(v, dict):
            raise self.error(key, f"expected a table, got {kind_of(v)}")
        return Table(v, self.src, self.key(key), self.base_dir)

    def tables(self, key: str, optional: bool = False) -> list[Table]:
        """An array of tables (``[[key]]``); ``[]`` when optional and absent."""
        v = self.value(key, optional)
        if v is None:
            return []
        if not isinstance(v, list) or not all(isinstance(e, dict) for e in v):
            raise self.error(key, f"expected an array of tables ([[{self.key(key)}]]), got {kind_of(v)}")
        return [Table(e, self.src, f"{self.key(key)}[{i}]", self.base_dir) for i, e in enumerate(v)]

    def file(self, key: str, optional: bool = False, must_exist: bool = True) -> Path | None:
        """A file path; relative paths resolve against the TOML file's directory."""
        v = self.string(key, optional)
        if v is None:
            return None
        p = Path(v)
        p = p if p.is_absolute() else self.base_dir / p
        if must_exist and not p.is_file():
            raise self.error(key, f"no such file {str(p)!r}")
        return p


def read_table(path: Path, src: str) -> Table:
    """The top-level :class:`Table` of the TOML file ``path`` (``src``: its name in messages).

    Raises:
        RigFileError: a missing or unreadable file, or not TOML.
    """
    import tomllib

    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RigFileError(f"{src}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise RigFileError(f"{src}: cannot read ({getattr(e, 'strerror', None) or type(e).__name__})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RigFileError(f"{src}: not TOML: {e}") from None
    return Table(data, src, "", path.parent)
