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
    g = {
        m: {i for i in deps if not (i.startswith(m + ".") and (ROOT / m.replace(".", "/") / "__init__.py").exists())}
        for m, deps in g.items()
    }
    cycles, state = [], {}

    def visit(m, stack):
        state[m] = "open"
        for n in sorted(g.get(m, ())):
            if state.get(n) == "open":
                cycles.append(stack[stack.index(n) :] + [n])
            elif n not in state:
                visit(n, stack + [n])
        state[m] = "done"

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


# -- floors ----------------------------------------------------------------------------------------
# docs/ARCHITECTURE.md's floors, lowest first: a module may import its own floor and those below it,
# never one above. A module's floor is that of the longest prefix listed; a module not listed fails
# the test, so a new room is placed on purpose.
FLOORS = (
    ("base", ("radt", "radt.io", "radt.boxes", "radt.schedules")),
    ("envs", ("radt.envs",)),
    ("config", ("radt.config",)),
    ("data, model, record", ("radt.data", "radt.model", "radt.record")),
    ("policy", ("radt.policy",)),
    ("plan, runs", ("radt.plan", "radt.stitch", "radt.runs")),
    ("evaluate", ("radt.evaluate",)),
    ("train, baselines", ("radt.train", "radt.baselines")),
    ("commands", ("radt.cli", "radt.sweep", "radt.tables")),
    ("lab", ("lab",)),
)


def floor_of(module: str) -> int | None:
    best, floor = -1, None
    for i, (_, prefixes) in enumerate(FLOORS):
        for p in prefixes:
            if (module == p or module.startswith(p + ".")) and len(p) > best:
                best, floor = len(p), i
    return floor


def test_every_module_has_a_floor():
    assert not [m for m in _graph() if floor_of(m) is None]


def test_no_import_runs_up_a_floor():
    up = [
        f"{m} ({FLOORS[floor_of(m)][0]}) imports {i} ({FLOORS[floor_of(i)][0]})"
        for m, deps in _graph().items()
        for i in sorted(deps)
        if floor_of(i) > floor_of(m)
    ]
    assert not up, "imports that run up a floor:\n" + "\n".join(up)


def test_floor_check_catches_an_upward_import():
    # the check itself: evaluate importing the trainer is up a floor; train importing evaluate is not
    assert floor_of("radt.evaluate") < floor_of("radt.train") < floor_of("radt.cli") < floor_of("lab.app")
    assert floor_of("radt.data.relabel") == floor_of("radt.record.hulls") > floor_of("radt.envs.maze")


# -- one home per environment ---------------------------------------------------------------------
# An env's name as a string literal ("fetch", "maze", "cardio", or any registered one) may appear only
# in the env's own registry entry and env code (radt/envs) and in the lab's drawing of it (lab/scenes);
# everything else reads the registry (radt.envs.names(), entry(name)), so a fourth env is one file
# (tests/envs/test_fourth_env.py). Docstrings and comments may name envs: they are not checked.
# configs/, docs/, tests/, scripts/ and benchmarks/ are outside radt/ and lab/, so not checked either.
ENV_HOMES = ("radt/envs/", "lab/scenes/")
# radt/checkpoints/ holds the shipped checkpoints and their eval.json files (data, not code: no .py
# file in it is scanned). No file is excepted: the paper's per-env tables live in the env entries too.
ENV_NAME_EXCEPTIONS: set[str] = set()


def _env_names() -> set[str]:
    import radt.envs

    return {"fetch", "maze", "cardio"} | set(radt.envs.names())


def _docstrings(tree: ast.AST) -> set[int]:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if (
                isinstance(first, ast.Expr)
                and isinstance(first.value, ast.Constant)
                and isinstance(first.value.value, str)
            ):
                out.add(id(first.value))
    return out


def env_name_strings(source: str, names: set[str], where: str = "") -> list[str]:
    """`where:line: 'name'` for every string literal (f-string parts too) that is an env name."""
    tree = ast.parse(source)
    docs = _docstrings(tree)
    return [
        f"{where}:{node.lineno}: {node.value!r}"
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, str)
        and node.value in names
        and id(node) not in docs
    ]


def test_env_names_live_in_their_env_files():
    names = _env_names()
    found = []
    for d in ("radt", "lab"):
        for p in sorted((ROOT / d).rglob("*.py")):
            rel = p.relative_to(ROOT).as_posix()
            if rel.startswith(ENV_HOMES) or rel in ENV_NAME_EXCEPTIONS:
                continue
            found += env_name_strings(p.read_text(), names, rel)
    assert not found, (
        "env names outside radt/envs and lab/scenes (read radt.envs.names() / entry(name) "
        "instead):\n" + "\n".join(found)
    )


def test_env_name_check_catches_a_name():
    # the check itself: a literal is caught, in an f-string too; a docstring or a longer string is not
    source = '"""Docs may say "maze"."""\nx = "maze"\ny = f"{x == \'fetch\'}"\nz = "maze-counts"\n'
    assert [s.split(": ", 1)[1] for s in env_name_strings(source, {"maze", "fetch"})] == ["'maze'", "'fetch'"]
