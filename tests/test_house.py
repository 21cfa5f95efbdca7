"""House rules of the package that a reader relies on (issue 9 §3–§4).

* Every module, public class and public function says what it is. Public means: not starting
  with ``_``, defined at the top level of a module; methods are left to their class's docstring
  (and to the set-algebra protocol, which documents every operator once).
* No ``assert`` statement: a check a user relies on raises ``SpecError``, ``SolverError`` or
  ``InternalError``, so that it still holds under ``python -O``.
"""
from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "satsynth"


def undocumented() -> list[str]:
    out = []
    for f in sorted(PKG.rglob("*.py")):
        tree = ast.parse(f.read_text())
        rel = f.relative_to(PKG.parent)
        if not ast.get_docstring(tree):
            out.append(f"{rel}: module")
        for node in tree.body:
            if (isinstance(node, (ast.FunctionDef, ast.ClassDef))
                    and not node.name.startswith("_") and not ast.get_docstring(node)):
                out.append(f"{rel}:{node.lineno} {node.name}")
    return out


def test_every_public_name_has_a_docstring():
    missing = undocumented()
    assert not missing, "undocumented:\n" + "\n".join(missing)


def test_no_assert_statements():
    found = []
    for f in sorted(PKG.rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Assert):
                found.append(f"{f.relative_to(PKG.parent)}:{node.lineno}")
    assert not found, "assert statements (raise SpecError/SolverError/InternalError):\n" + \
        "\n".join(found)
