"""proxsuite, loaded as its SSE build (see :func:`_import_proxsuite`); ``qp.py`` takes it from here."""

from __future__ import annotations

import sys
import types

__all__ = ["proxsuite"]


def _import_proxsuite():
    """proxsuite, its SSE build. Its AVX2 and AVX-512 builds vectorise sums whose result depends on where the
    solver's own memory lies (numpy and malloc align to 16 bytes, AVX packets are 32): the same problem
    solved differently in different processes, and a 4 s adaptive experiment took one of two trajectories
    (4 of 6 processes one, 2 the other); with the SSE build 6 of 6 agree bit for bit, at the same speed
    for these small QPs. proxsuite picks its build in ``__init__`` through ``proxsuite.instructionset``."""
    if "proxsuite" in sys.modules:
        return sys.modules["proxsuite"]
    key = "proxsuite.instructionset"
    sys.modules[key] = types.SimpleNamespace(has_AVX512F=lambda: False, has_AVX2=lambda: False)
    try:
        import proxsuite
    finally:
        del sys.modules[key]
    return proxsuite


proxsuite = _import_proxsuite()
