"""The house rules of docs/ARCHITECTURE.md: radt never imports lab, and no module imports (at load
time or inside a function) a module that imports it back."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, mod: str) -> set[str]:
    """Every radt/lab module `path` imports anywhere in it (relative imports resolved)."""
    out = set()
    pkg = mod if path.name == "__init__.py" else mod.rsplit(".", 1)[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}  # `from radt.data import relabel`
    return {m for m in out if m.split(".")[0] in ("radt", "lab")}


def _graph() -> dict[str, set[str]]:
    files = {_module(p): p for d in ("radt", "lab") for p in (ROOT / d).rglob("*.py")}
    return {m: {i for i in _imports(p, m) if i in files and i != m} for m, p in files.items()}


def test_radt_never_imports_lab():
    bad = {m: sorted(i for i in deps if i.startswith("lab")) for m, deps in _graph().items() if m.startswith("radt")}
    assert not {m: d for m, d in bad.items() if d}


def test_no_import_cycles():
    g = _graph()
    # a package's __init__ re-exporting its submodules is not a cycle of logic: leave those edges out
    g = {m: {i for i in deps if not (i.startswith(m + ".") and (ROOT / m.replace(".", "/") / "__init__.py").exists())}
         for m, deps in g.items()}
    cycles, state = [], {}

    def visit(m, stack):
        state[m] = "open"
        for n in sorted(g.get(m, ())):
            if state.get(n) == "open":
                cycles.append(stack[stack.index(n):] + [n])
            elif n not in state:
                visit(n, stack + [n])
        state[m] = "done"

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)
