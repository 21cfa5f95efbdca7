"""The floors of the house, enforced (issue 9; docs/architecture.md).

The layer order is written once, as an import-linter "layers" contract in pyproject.toml
(``[tool.importlinter]``; ``lint-imports`` checks the same contract). This test parses every
module's imports with :mod:`ast` — those inside functions too — and fails on:

* a back-arrow: a module importing a floor above its own (the registry's lazy load of the
  built-in backends is a string, not an import, and stays inside the algebra floor);
* an import between independent siblings of one floor (``verify | formats | plot``);
* ``argparse`` or ``satsynth.cli`` imported outside ``satsynth/cli/``;
* a module reaching into another module's ``_private`` names (``from m import _x`` or
  ``m._x``), or importing the package facade (``satsynth/__init__.py``) from inside;
* an import cycle between modules, inside a floor too (issue 17): every import counts, those
  inside functions and under ``if TYPE_CHECKING:`` included — a cycle hidden by a deferred
  import is a concept in the wrong room.

Run as a script (``python tests/test_layers.py [TREE]``) it prints every import between floors,
the violations and the cycles.
"""
from __future__ import annotations

import ast
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500


def layers() -> list[list[str]]:
    """The floors, top first; each a list of independent siblings (pyproject.toml)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = [c for c in cfg["contracts"] if c["type"] == "layers"]
    return [[m.strip() for m in layer.split("|")] for layer in contract["layers"]]


def module_files(pkg_dir: Path) -> dict[str, Path]:
    """Dotted module name → file, for every module of the package at ``pkg_dir``."""
    out = {}
    for f in sorted(pkg_dir.rglob("*.py")):
        rel = f.relative_to(pkg_dir.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = f
    return out


@dataclass(frozen=True)
class Import:
    importer: str
    target: str          # a module of the package, or an outside top-level name
    line: int
    names: tuple[str, ...] = ()   # names taken ``from`` the target


def imports(mod: str, path: Path, mods: dict[str, Path]) -> list[Import]:
    """Every import statement of one module, with relative imports resolved."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    package = mod if is_pkg else mod.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                out.append(Import(mod, a.name, node.lineno))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            plain = []
            for a in node.names:
                sub = f"{target}.{a.name}"
                if sub in mods:             # ``from pkg import module``
                    out.append(Import(mod, sub, node.lineno))
                else:
                    plain.append(a.name)
            if plain:
                out.append(Import(mod, target, node.lineno, tuple(plain)))
    return out


def floor_of(mod: str, floors: list[list[str]]) -> tuple[int, str] | None:
    """(floor index from the top, sibling) of a module, or None outside every floor."""
    for i, sibs in enumerate(floors):
        for s in sibs:
            if mod == s or mod.startswith(s + "."):
                return i, s
    return None


def violations(pkg_dir: Path, rename=lambda m: m) -> tuple[list[str], list[tuple[str, str]]]:
    """(problems, arrows between floors) of the package at ``pkg_dir``; ``rename`` maps a
    module name to the name whose floor it belongs to (the identity for this tree)."""
    floors = layers()
    mods = module_files(pkg_dir)
    root = pkg_dir.name
    bad, arrows = [], []
    for mod, path in mods.items():
        mine = floor_of(rename(mod), floors)
        aliases = {}
        for imp in imports(mod, path, mods):
            where = f"{mod}:{imp.line}"
            top = imp.target.split(".")[0]
            if imp.target == "argparse" and not (mine and mine[1] == f"{root}.cli"):
                bad.append(f"{where}: imports argparse outside the cli floor")
            if top != root:
                continue
            if imp.target == root and imp.names and mod != root:
                bad.append(f"{where}: imports {list(imp.names)} from the package facade")
                continue
            for n in imp.names:
                if n.startswith("_") and not n.startswith("__") and imp.target != mod:
                    bad.append(f"{where}: takes the private name {n} from {imp.target}")
            if not imp.names:
                aliases[imp.target.rpartition(".")[2]] = imp.target
            theirs = floor_of(rename(imp.target), floors)
            if mine is None or theirs is None or mine[1] == theirs[1]:
                continue
            arrows.append((mine[1], theirs[1]))
            if theirs[0] < mine[0]:
                bad.append(f"{where}: {mine[1]} imports {imp.target}, a floor above it")
            elif theirs[0] == mine[0]:
                bad.append(f"{where}: {mine[1]} imports its independent sibling {imp.target}")
        # m._private on a module bound by ``import`` / ``from pkg import m``, and x._private
        # on any other object when this module does not define ``_private`` itself
        tree = ast.parse(path.read_text())
        own = _defined_names(tree)
        for node in ast.walk(tree):
            if not (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                continue
            if node.value.id in aliases:
                bad.append(f"{mod}:{node.lineno}: reaches into {aliases[node.value.id]}."
                           f"{node.attr}")
            elif node.value.id not in ("self", "cls") and node.attr not in own:
                bad.append(f"{mod}:{node.lineno}: reaches into {node.value.id}.{node.attr}, "
                           "a private name defined elsewhere")
    return bad, arrows


def _defined_names(tree: ast.AST) -> set[str]:
    """Names a module defines: functions, classes, assigned names and ``self.x`` attributes."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            out.add(node.id)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            out.add(node.attr)
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.add(node.value)            # __slots__ entries, getattr names
    return out


def module_graph(pkg_dir: Path) -> dict[str, dict[str, int]]:
    """importer → {imported module of the package: first line}, for every import statement
    (deferred and ``TYPE_CHECKING`` ones included). A name taken ``from`` a package that is not
    one of its modules is an import of the package's ``__init__``."""
    mods = module_files(pkg_dir)
    graph: dict[str, dict[str, int]] = {m: {} for m in mods}
    for mod, path in mods.items():
        for imp in imports(mod, path, mods):
            target = imp.target
            while target and target not in mods:      # ``from m import name`` → m
                target = target.rpartition(".")[0]
            if target and target != mod:
                graph[mod].setdefault(target, imp.line)
    return graph


def import_cycles(pkg_dir: Path) -> list[list[str]]:
    """The import cycles of the package: its strongly connected components of more than one
    module (Tarjan's algorithm, iterative), each sorted, in sorted order."""
    graph = module_graph(pkg_dir)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(sorted(comp))
    return sorted(out)


def describe_cycle(pkg_dir: Path, comp: list[str]) -> str:
    """One cycle with the import lines that close it (``a:12 -> b``)."""
    graph = module_graph(pkg_dir)
    arrows = [f"{a}:{line} -> {b}" for a in comp for b, line in sorted(graph[a].items())
              if b in comp]
    return "import cycle " + " <-> ".join(comp) + " (" + "; ".join(arrows) + ")"


# -- the tests ------------------------------------------------------------------------------
def test_no_import_runs_against_the_floors():
    bad, arrows = violations(ROOT / "satsynth")
    assert arrows, "no import between floors found: the checker is broken"
    assert not bad, "\n".join(bad)


def test_the_checker_catches_each_kind_of_violation(tmp_path):
    pkg = tmp_path / "satsynth"
    for d in ("model", "abstraction", "algebra", "synthesis", "verify", "formats", "cli"):
        (pkg / d).mkdir(parents=True)
        (pkg / d / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "errors.py").write_text("")
    (pkg / "plot.py").write_text("")
    (pkg / "model" / "grid.py").write_text("def f():\n    from ..algebra import sat\n")
    (pkg / "algebra" / "sat.py").write_text("from ..model import grid\nx = grid._table\n")
    (pkg / "verify" / "prove.py").write_text("import argparse\nfrom ..formats import runs\n")
    (pkg / "formats" / "runs.py").write_text("from ..abstraction import _hidden\n"
                                             "def g(alg):\n    return alg._solver\n")
    (pkg / "synthesis" / "run.py").write_text("from .. import run\n")
    bad, _ = violations(pkg)
    text = "\n".join(bad)
    assert "satsynth.model imports satsynth.algebra.sat, a floor above it" in text
    assert "reaches into satsynth.model.grid._table" in text
    assert "imports argparse outside the cli floor" in text
    assert "independent sibling satsynth.formats.runs" in text
    assert "private name _hidden" in text
    assert "from the package facade" in text
    assert "reaches into alg._solver, a private name defined elsewhere" in text


def test_no_import_cycle_between_modules():
    cycles = import_cycles(ROOT / "satsynth")
    assert len(module_graph(ROOT / "satsynth")) > 50, "no module found: the checker is broken"
    assert not cycles, "\n".join(describe_cycle(ROOT / "satsynth", c) for c in cycles)


def test_the_cycle_checker_sees_deferred_and_type_checking_imports(tmp_path):
    pkg = tmp_path / "satsynth"
    (pkg / "model").mkdir(parents=True)
    for f in ("__init__.py", "model/__init__.py"):
        (pkg / f).write_text("")
    (pkg / "model" / "expr.py").write_text("def f():\n    from .parse import g\n")
    (pkg / "model" / "parse.py").write_text("from .expr import f\n")
    (pkg / "model" / "core.py").write_text("from typing import TYPE_CHECKING\n"
                                            "if TYPE_CHECKING:\n    from .prob import B\n")
    (pkg / "model" / "prob.py").write_text("from . import core\n")
    (pkg / "model" / "a.py").write_text("from . import b\n")
    (pkg / "model" / "b.py").write_text("from .c import x\n")
    (pkg / "model" / "c.py").write_text("import satsynth.model.a\n")
    (pkg / "model" / "lone.py").write_text("from . import expr\n")
    assert import_cycles(pkg) == [["satsynth.model.a", "satsynth.model.b", "satsynth.model.c"],
                                  ["satsynth.model.core", "satsynth.model.prob"],
                                  ["satsynth.model.expr", "satsynth.model.parse"]]
    text = describe_cycle(pkg, ["satsynth.model.expr", "satsynth.model.parse"])
    assert "satsynth.model.expr:2 -> satsynth.model.parse" in text


def test_modules_are_small():
    big = {m: n for m, f in module_files(ROOT / "satsynth").items()
           if (n := len(f.read_text().splitlines())) > MAX_LINES}
    assert not big, f"modules over {MAX_LINES} lines: {big}"


if __name__ == "__main__":
    tree = Path(sys.argv[1]) / "satsynth" if len(sys.argv) > 1 else ROOT / "satsynth"
    bad, arrows = violations(tree)
    counts: dict = {}
    for a in arrows:
        counts[a] = counts.get(a, 0) + 1
    print(f"imports between floors in {tree}:")
    for (a, b), k in sorted(counts.items()):
        print(f"  {a:22s} -> {b:22s} {k}")
    cycles = import_cycles(tree)
    print(f"{len(bad)} violation(s), {len(cycles)} import cycle(s)")
    for b in bad + [describe_cycle(tree, c) for c in cycles]:
        print("  " + b)
