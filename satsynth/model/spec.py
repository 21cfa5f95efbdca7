"""The declarative TOML format of a system or of a finite abstraction (docs/spec-format.md).

A *system* file (``kind = "system"``, the default)::

    name = "vanderpol"
    [parameters]
    tau = 0.1
    [region]
    lo = [-5, -5]
    hi = [5, 5]
    periodic = []            # 0-based indices (or names x1..xn) of the dimensions that wrap
    [grid]
    eta = 0.02               # one number or one per dimension
    refine = 2               # optional: rounds of multi-resolution refinement (run --refine)
    [[obstacles]]            # optional, any number
    lo = [0.6, 0.6]
    hi = [1.2, 1.0]
    [inputs]
    values = [[]]            # the finite input set U, one vector each; [[]] when autonomous
    [noise]                  # the support D of the noise density
    lo = [-0.02, -0.02]
    hi = [0.02, 0.02]
    density = "uniform"      # optional (SPEC §9): "uniform" or "truncated-normal"
    # sigma = [0.01, 0.01]   # truncated-normal only: one σ per dimension
    [target]                 # the Büchi target box B
    lo = [-1.2, -2.9]
    hi = [-0.9, -2.0]
    [dynamics]               # f(x, u) over x1..xn, u1..um, parameters, pi
    x1 = "x1 + tau*x2"
    x2 = "x2 + tau*(-x1 + (1 - x1^2)*x2)"

A *finite* file (``kind = "finite"``) gives the abstraction directly::

    kind = "finite"
    cells = ["q0", "q1"]
    inputs = ["a"]           # optional, default one input "u0"
    target = ["q1"]
    [[transitions]]
    cell = "q0"
    input = "a"              # optional with a single input
    f_over = ["q0", "q1"]    # "sink" names φ
    f_under = ["q0", "q1"]
    p_lo = [0.2, 0.5]        # optional (SPEC §9): probability bounds, one per f_over entry
    p_hi = [0.5, 0.8]

Every problem raises :class:`SpecError` naming the field. This module only reads and checks
the document: a system file becomes a :class:`System`; a finite file becomes a
:class:`FiniteSpec` (names and successor lists, still unchecked against each other), which
:func:`satsynth.abstraction.finite.from_spec` turns into an abstraction —
:func:`satsynth.load` does both.
"""
from __future__ import annotations

import difflib
import os
import sys
import tomllib
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from ..errors import SpecError
from . import parse as P
from .automata.hoa import check_aps, not_a_file, read_hoa_file
from .automata.ltl import translate
from .automata.parity import ParityAutomaton
from .input_files import read_input_text
from .literals import exact_decimal
from .system import OmegaSpec, System, make_system

SYSTEM_KEYS = {"name", "kind", "description", "parameters", "region", "grid", "obstacles",
               "inputs", "noise", "noise_under", "target", "dynamics", "labels", "spec"}
FINITE_KEYS = {"name", "kind", "description", "cells", "inputs", "target", "target_over",
               "removed", "transitions", "labels", "spec"}


def _unknown(keys, allowed, where):
    for k in keys:
        if k not in allowed:
            close = difflib.get_close_matches(k, sorted(allowed), n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"allowed: {sorted(allowed)}"
            raise SpecError(f"{where}{k}", "unknown field", hint)


def _table(data: dict, key: str, required=True) -> dict:
    if key not in data:
        if required:
            raise SpecError(key, "missing", f"add a [{key}] table (see docs/spec-format.md)")
        return {}
    v = data[key]
    if not isinstance(v, dict):
        raise SpecError(key, f"expected a table, got {type(v).__name__}",
                        f"write it as [{key}] with its fields below")
    return v


def _box(data: dict, key: str, required=True):
    t = _table(data, key, required)
    if not t:
        return None
    allowed = {"lo", "hi", "periodic"} if key == "region" else \
        {"lo", "hi", "density", "sigma"} if key == "noise" else {"lo", "hi"}
    _unknown(t.keys(), allowed, f"{key}.")
    for side in ("lo", "hi"):
        if side not in t:
            raise SpecError(f"{key}.{side}", "missing", f"give {key}.lo and {key}.hi")
    return t["lo"], t["hi"]


class _FloatText(str):
    """The text of a TOML float, as ``tomllib`` hands it to ``parse_float``; :func:`_exact`
    turns it into the exact rational it denotes (never through a double)."""


def _exact(v: Any, where: str) -> Any:
    """The document with every TOML float replaced by its exact :class:`Fraction`
    (:func:`~.expr.exact_decimal`; a literal it cannot hold is a SpecError naming the field)."""
    if isinstance(v, _FloatText):
        return exact_decimal(str(v), where or "value")
    if isinstance(v, dict):
        return {k: _exact(x, f"{where}.{k}" if where else str(k)) for k, x in v.items()}
    if isinstance(v, list):
        return [_exact(x, f"{where}[{i}]") for i, x in enumerate(v)]
    return v


def read_toml(path: str | Path) -> dict:
    """The TOML document at ``path`` (a missing, binary or malformed file is a SpecError).
    Every float is the exact rational of its text (``1e-400`` is not 0; docs/spec-format.md)."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "give the path of a .toml spec")
    try:
        return _exact(tomllib.loads(read_input_text(p, str(path)), parse_float=_FloatText), "")
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(str(path), f"is not valid TOML: {exc}", "fix the TOML syntax") from None
    except UnicodeDecodeError:
        raise SpecError(str(path), "is not a text file", "give a .toml spec") from None
    except SpecError:
        raise
    except ValueError as exc:   # tomllib's int() of an integer literal over the digit limit
        if "digits" not in str(exc):
            raise
        raise SpecError(str(path), "holds an integer literal with more digits than Python converts "
                        f"({sys.get_int_max_str_digits()}, sys.get_int_max_str_digits)",
                        "write it with fewer digits") from None
    except IsADirectoryError:   # (issue 19 D3)
        raise SpecError(str(path), "is a directory, not a spec file",
                        "give the path of a .toml spec") from None
    except OSError as exc:
        raise SpecError(str(path), f"cannot be read ({exc.strerror})",
                        "give the path of a readable .toml spec") from None


def read_spec_table(data: dict, base_dir: str | Path | None) -> tuple[ParityAutomaton, str] | None:
    """The automaton of a document's ``[spec]`` table (SPEC §11), or None without one: exactly
    one of ``automaton = "FILE.hoa"`` (relative to the spec file's directory, read with
    :func:`~satsynth.model.automata.hoa.read_hoa_file`) and ``ltl = "..."`` (the built-in
    fragment, :func:`~satsynth.model.automata.ltl.translate`). Returns (automaton, origin)."""
    if "spec" not in data:
        return None
    t = _table(data, "spec")
    _unknown(t.keys(), {"automaton", "ltl"}, "spec.")
    given = [k for k in ("automaton", "ltl") if k in t]
    if len(given) != 1:
        raise SpecError("spec", "needs exactly one of automaton and ltl" + (
            f" (both are given)" if len(given) == 2 else ""),
            'write automaton = "FILE.hoa" or ltl = "GF a & GF b"')
    key = given[0]
    v = t[key]
    if not isinstance(v, str) or not v.strip():
        raise SpecError(f"spec.{key}", f"expected a non-empty string, got {v!r}",
                        'write automaton = "FILE.hoa"' if key == "automaton"
                        else 'write ltl = "GF a & GF b"')
    if key == "ltl":
        return translate(v), f"ltl = {v!r}"
    path = automaton_path(v, base_dir)
    return read_hoa_file(path), f"automaton = {v!r}"


def automaton_path(v: str, base_dir: str | Path | None) -> Path:
    """The HOA file ``[spec] automaton = v`` names (SPEC §11; docs/spec-format.md): in a spec
    file, a path relative to the file's directory that stays inside it (a spec names its own
    automaton, next to it or below — never ``/etc/...`` or ``../../...``, which a shared spec
    could use to make satsynth read any file); from Python (no ``base_dir``) the caller's own
    path. It must be a regular file: a directory or a FIFO is said to be one, not missing."""
    path = Path(v)
    if base_dir is not None:
        parts = Path(os.path.normpath(v)).parts
        fix = ("put the HOA file next to the spec (or in a folder below it) and give its path "
               "relative to the spec")
        if path.is_absolute():
            raise SpecError("spec.automaton", f"{v!r} is an absolute path, and a spec file "
                            "names its automaton by a path relative to its own directory", fix)
        if parts and parts[0] == "..":
            raise SpecError("spec.automaton", f"{v!r} is outside the spec file's directory "
                            f"{Path(base_dir)}", fix)
        path = Path(base_dir) / path
    problem = not_a_file(path)
    if problem is not None:
        raise SpecError("spec.automaton", f"{path}: {problem}",
                        "give the path of an HOA file, relative to the spec file")
    return path


def _finite_omega(data: dict, cells: list[str], base_dir) -> OmegaSpec | None:
    """A finite file's ``[labels]`` (cell → the propositions holding there) and ``[spec]``."""
    got = read_spec_table(data, base_dir)
    labels = _table(data, "labels", required=False)
    if got is None:
        if labels:
            raise SpecError("labels", "[labels] without [spec]: nothing reads them",
                            "add a [spec] table, or drop [labels]")
        return None
    aut, origin = got
    holds: dict[str, list[str]] = {}
    for cell, props in labels.items():
        if cell not in cells:
            close = difflib.get_close_matches(cell, cells, n=1)
            raise SpecError(f"labels.{cell}", "is not a cell",
                            f"did you mean {close[0]!r}?" if close else f"use one of {cells}")
        if not isinstance(props, list) or not all(isinstance(p, str) for p in props):
            raise SpecError(f"labels.{cell}", f"expected a list of proposition names, got "
                            f"{props!r}", f'write {cell} = ["p"]')
        for p in props:
            holds.setdefault(p, []).append(cell)
    check_aps(aut, holds, "labels")
    return OmegaSpec(aut, tuple(sorted((p, tuple(cs)) for p, cs in holds.items())), origin)


@dataclass(frozen=True)
class FiniteSpec:
    """A ``kind = "finite"`` document (SPEC §6.1): cell and input names, the successor lists of
    Fo and Fu per ``(cell, input)`` (the name ``"sink"`` or ``"phi"`` stands for φ), the target
    cells and the removed ones. :func:`satsynth.abstraction.finite.from_spec` checks it against
    itself and builds the abstraction."""

    name: str
    cells: list[str]
    inputs: list[str]
    f_over: dict[tuple[str, str], list[str]]
    f_under: dict[tuple[str, str], list[str]]
    target: list[str]
    target_over: list[str] | None = None
    removed: list[str] = field(default_factory=list)
    p_lo: dict[tuple[str, str], list[Fraction]] = field(default_factory=dict)
    p_hi: dict[tuple[str, str], list[Fraction]] = field(default_factory=dict)
    #: ``[labels]`` and ``[spec]`` (SPEC §11); None: Büchi on the target
    omega: OmegaSpec | None = None


def read(path: str | Path) -> System | FiniteSpec:
    """Read a spec file: a :class:`System`, or a :class:`FiniteSpec` for ``kind = "finite"``."""
    data = read_toml(path)
    return from_dict(data, default_name=Path(path).stem, base_dir=Path(path).parent)


def from_dict(data: dict, default_name: str = "system",
              base_dir: str | Path | None = None) -> System | FiniteSpec:
    """A parsed TOML document (a dict) as a :class:`System` or a :class:`FiniteSpec`;
    ``base_dir`` is where ``[spec] automaton`` paths are relative to (default: the current
    directory)."""
    kind = data.get("kind", "system")
    if kind == "finite":
        return _finite(data, default_name, base_dir)
    if kind != "system":
        raise SpecError("kind", f"unknown kind {kind!r}", 'use "system" or "finite"')
    _unknown(data.keys(), SYSTEM_KEYS, "")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise SpecError("name", "expected a string", 'write name = "..."')
    params = _table(data, "parameters", required=False)
    region = _box(data, "region")
    periodic = _table(data, "region").get("periodic", [])
    if not isinstance(periodic, list):
        raise SpecError("region.periodic", "expected a list", "write periodic = [2] or []")
    per = []
    for p in periodic:
        if isinstance(p, str) and p.startswith("x") and p[1:].isdigit():
            per.append(int(p[1:]) - 1)
        else:
            per.append(p)
    grid = _table(data, "grid")
    _unknown(grid.keys(), {"eta", "refine"}, "grid.")
    if "refine" in grid and (isinstance(grid["refine"], bool) or not isinstance(grid["refine"], int)
                             or grid["refine"] < 0):
        raise SpecError("grid.refine", f"{grid['refine']!r} is not a number of rounds ≥ 0",
                        "give e.g. refine = 2 (issue 21: run refines that many rounds)")
    if "eta" not in grid:
        raise SpecError("grid.eta", "missing", "give the cell size, e.g. eta = 0.1")
    inputs_t = _table(data, "inputs")
    _unknown(inputs_t.keys(), {"values"}, "inputs.")
    if "values" not in inputs_t:
        raise SpecError("inputs.values", "missing",
                        "list the input vectors, e.g. values = [[0.2, 0], [0, 0.2]] or [[]]")
    values = inputs_t["values"]
    if not isinstance(values, list):
        raise SpecError("inputs.values", "expected a list of input vectors", "write [[...], ...]")
    obstacles = data.get("obstacles", [])
    if not isinstance(obstacles, list):
        raise SpecError("obstacles", "expected a list of boxes", "write [[obstacles]] tables")
    obs = []
    for i, o in enumerate(obstacles):
        if not isinstance(o, dict):
            raise SpecError(f"obstacles[{i}]", "expected a table", "write [[obstacles]] lo/hi")
        _unknown(o.keys(), {"lo", "hi", "name"}, f"obstacles[{i}].")
        if "lo" not in o or "hi" not in o:
            raise SpecError(f"obstacles[{i}]", "needs lo and hi", "give both corners")
        obs.append((o["lo"], o["hi"]))
    dyn = _table(data, "dynamics")
    noise_t = _table(data, "noise")
    got = read_spec_table(data, base_dir)
    if got is not None and "target" in data:
        raise SpecError("spec", "both [spec] and [target] are given",
                        "drop [target] (write the target as a label, e.g. GF b) or drop [spec]")
    labels = _table(data, "labels", required=False)
    if got is None and "target" not in data:
        raise SpecError("target", "missing", "add a [target] table (the Büchi target) or a "
                        '[spec] table with automaton = "FILE.hoa" or ltl = "..." '
                        "(see docs/spec-format.md)")
    return make_system(region=region, eta=grid["eta"], inputs=values, noise=_box(data, "noise"),
                       density=noise_t.get("density", "uniform"), sigma=noise_t.get("sigma"),
                       target=_box(data, "target", required=got is None), dynamics=dyn,
                       obstacles=obs, periodic=per,
                       noise_under=_box(data, "noise_under", required=False),
                       params=params, name=name, source=data, labels=labels,
                       automaton=got[0] if got else None, spec_origin=got[1] if got else "")


def _names(data, key, required=True) -> list[str]:
    v = data.get(key)
    if v is None:
        if required:
            raise SpecError(key, "missing", f"list the {key}, e.g. {key} = [\"q0\", \"q1\"]")
        return []
    if not isinstance(v, list) or not all(isinstance(c, str) for c in v):
        raise SpecError(key, "expected a list of names (strings)", f'write {key} = ["q0", ...]')
    return v


def _finite(data: dict, default_name: str, base_dir=None) -> FiniteSpec:
    _unknown(data.keys(), FINITE_KEYS, "")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise SpecError("name", "expected a string", 'write name = "..."')
    cells = _names(data, "cells")
    if not cells:
        raise SpecError("cells", "is empty", "list at least one cell")
    inputs = _names(data, "inputs", required=False) or ["u0"]
    trans = data.get("transitions", [])
    if not isinstance(trans, list):
        raise SpecError("transitions", "expected a list of tables", "write [[transitions]]")
    f_over: dict[tuple[str, str], list[str]] = {}
    f_under: dict[tuple[str, str], list[str]] = {}
    p_lo: dict[tuple[str, str], list[Fraction]] = {}
    p_hi: dict[tuple[str, str], list[Fraction]] = {}
    for i, t in enumerate(trans):
        if not isinstance(t, dict):
            raise SpecError(f"transitions[{i}]", "expected a table", "write [[transitions]]")
        _unknown(t.keys(), {"cell", "input", "f_over", "f_under", "p_lo", "p_hi"},
                 f"transitions[{i}].")
        if "cell" not in t:
            raise SpecError(f"transitions[{i}].cell", "missing", "name the source cell")
        if "input" not in t and len(inputs) > 1:
            raise SpecError(f"transitions[{i}].input", "missing", f"name one of {inputs}")
        for k in ("cell", "input"):
            if k in t and not isinstance(t[k], str):
                raise SpecError(f"transitions[{i}].{k}", f"expected a name, got {t[k]!r}",
                                f'write {k} = "q0"')
        key = (t["cell"], t.get("input", inputs[0]))
        if key in f_over:
            raise SpecError(f"transitions[{i}]", f"pair {key} given twice", "merge the entries")
        for rel, store in (("f_over", f_over), ("f_under", f_under)):
            v = t.get(rel, [])
            if not isinstance(v, list) or not all(isinstance(c, str) for c in v):
                raise SpecError(f"transitions[{i}].{rel}", "expected a list of cell names",
                                '["q0", "sink"]')
            store[key] = v
        if ("p_lo" in t) != ("p_hi" in t):
            raise SpecError(f"transitions[{i}].{'p_hi' if 'p_lo' in t else 'p_lo'}", "missing",
                            "give both p_lo and p_hi, one entry per f_over successor")
        for bound, dst in (("p_lo", p_lo), ("p_hi", p_hi)):
            if bound in t:
                v = t[bound]
                if not isinstance(v, list) or len(v) != len(f_over[key]):
                    raise SpecError(f"transitions[{i}].{bound}", f"expected a list of "
                                    f"{len(f_over[key])} probabilities (one per f_over entry)",
                                    "align p_lo and p_hi with f_over")
                dst[key] = [P.eval_constant(x, f"transitions[{i}].{bound}[{j}]")
                            for j, x in enumerate(v)]
    target_over = data.get("target_over")
    if target_over is not None:
        target_over = _names(data, "target_over")
    omega = _finite_omega(data, cells, base_dir)
    if omega is not None and ("target" in data or target_over is not None):
        raise SpecError("spec", "both [spec] and a target are given",
                        "drop target (write it as a label) or drop [spec]")
    return FiniteSpec(name, cells, inputs, f_over, f_under,
                      _names(data, "target", required=omega is None), target_over,
                      _names(data, "removed", required=False), p_lo, p_hi, omega)
