"""The house rules of docs/architecture.md, checked on the code's own imports (every import, lazy ones too).

- no import cycle among the modules of ``controller/`` and ``server/``;
- imports run only downward through the layers below (a package imports itself or lower ranks);
- no module of ``server/`` imports torch, proxsuite or numba.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: layer of each package: a module may import its own package or any package of a lower rank
RANKS = {
    "controller.kinematics": 0,
    "controller.bus": 0,
    "controller.control": 1,
    "controller.hardware": 1,
    "controller.rig": 1,
    "controller.foxglove": 1,
    "controller.tracker": 2,
    "controller.calibration": 2,
    "controller.replay": 2,
    "controller.sim": 3,
    "controller.runtime": 3,
    "controller.experiment": 4,
    "controller.twin": 4,
    "controller.settings": 5,
    "server": 5,
    "controller.cli": 6,
    "controller": 7,  # the package's own __init__
}


def modules() -> dict[str, Path]:
    out = {}
    for top in ("controller", "server"):
        for f in (ROOT / top).rglob("*.py"):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def imports(mods: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the tree's modules it imports (``from a import b`` names module ``a.b`` if it is one)."""
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, f in mods.items():
        pkg = name if f.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for t in targets:
                while t and t not in mods:
                    t = t.rpartition(".")[0]
                if t and t != name:
                    graph[name].add(t)
    return graph


def layer(module: str) -> str:
    best = ""
    for pkg in RANKS:
        if (module == pkg or module.startswith(pkg + ".")) and len(pkg) > len(best):
            best = pkg
    return best


def test_every_module_has_a_layer():
    missing = [m for m in modules() if not layer(m)]
    assert not missing, f"add these to RANKS in tests/test_layers.py (and docs/architecture.md): {missing}"


def test_no_import_cycles():
    graph = imports(modules())
    index, low, stack, on, cycles, counter = {}, {}, [], set(), [], [0]

    def strong(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    sys.setrecursionlimit(10_000)
    for v in graph:
        if v not in index:
            strong(v)
    assert not cycles, f"import cycles: {cycles}"


def test_imports_only_go_down():
    graph = imports(modules())
    bad = []
    for a, targets in graph.items():
        la = layer(a)
        for b in targets:
            lb = layer(b)
            if lb != la and RANKS[lb] >= RANKS[la] and not la.startswith(lb + ".") and lb != "controller":
                bad.append(f"{a} ({la}, rank {RANKS[la]}) -> {b} ({lb}, rank {RANKS[lb]})")
    assert not bad, "imports that run up or sideways:\n" + "\n".join(bad)


def test_server_imports_no_torch_proxsuite_or_numba():
    mods = sorted(m for m in modules() if m == "server" or m.startswith("server."))
    code = ("import importlib, sys\n"
            f"for m in {mods!r}: importlib.import_module(m)\n"
            "print([m for m in ('torch', 'proxsuite', 'numba') if m in sys.modules])")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]", f"server imports heavy modules: {r.stdout.strip()}"
