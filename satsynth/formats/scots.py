"""SCOTS v0.2 interoperability: the state grid, sets of cells and the controller as ``.scs`` text.

SCOTS (Rungger & Zamani, HSCC 2016; v0.2 by Rungger and Kunik) stores its objects in line-based
text files (``FileHandler.hh``/``InputOutput.hh``).  The pieces used here (docs/scots-interop.md):

* a header ``#SCOTS:v0.2`` and a type line ``#TYPE:<TYPE>``;
* ``#MEMBER:<NAME>`` followed by one value line;
* ``#VECTOR:<NAME>`` / ``#BEGIN:<k>`` / k value lines / ``#END``;
* ``#MATRIX:DATA`` / ``#BEGIN:<N> <M>`` / one line ``i j_0 j_1 ...`` per winning state / ``#END``
  (with ``M = 1`` a line is ``i j``: state i with the one input j).

A **UNIFORMGRID** holds ``DIM``, ``ETA``, ``LOWER_LEFT`` and ``UPPER_RIGHT``: the *grid points*,
which SCOTS reads as cell centres (a cell is ``[x - η/2, x + η/2]``), and grid-point ids with
dimension 0 varying fastest — the same id order as satsynth's cells, so ids carry over unchanged.
A set of cells is a UNIFORMGRID followed by ``#TYPE:SET_OF_GRIDPOINTS`` and
``#VECTOR:GRIDPOINTS`` (SCOTS's ``write_to_file(grid, predicate, name)``). A controller is a
**STATICCONTROLLER**: ``#SCOTS:STATE_SPACE`` + grid, ``#SCOTS:INPUT_SPACE`` + grid of inputs,
then a **WINNINGDOMAIN** matrix.

SCOTS has no periodic dimensions, no sink and no list of arbitrary inputs: satsynth writes the
smallest uniform grid that contains every input vector (an autonomous system gets a one-point
input grid ``{0}``), and notes periodic dimensions in a trailing ``#SCOTS:satsynth-periodic:``
line that SCOTS ignores. SCOTS's own C++ reader re-aligns every grid to the origin (its grid
points are integer multiples of η): a satsynth grid whose cell centres are not multiples of η
would come back as other cells, so the writers refuse it (exit 2, naming the nearest region
that works; :mod:`.scots_grid`) unless called with ``strict=False``. Input grids are chosen so
that SCOTS always reads them back (their step divides every input value).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import numpy as np

from ..synthesis.controller import NO_INPUT, Controller
from ..errors import SpecError
from ..model.grid import Grid
from . import manifest
from .atomic import atomic_files
from .text_files import MAX_COUNT, count, flags, ints, read_lines
from .scots_grid import ScotsGrid, input_grid, require_representable
from .scots_grid import same_grid, scots_aligned  # noqa: F401  (this module's API since 0.1)

VERSION_LINE = "#SCOTS:v0.2"
PERIODIC_KEY = "#SCOTS:satsynth-periodic:"
#: the ``#TYPE:`` values this reader knows (any other is refused, never read as something else)
TYPES = ("UNIFORMGRID", "SET_OF_GRIDPOINTS", "STATICCONTROLLER", "WINNINGDOMAIN")
#: the file types that can play each role (:func:`read`'s ``role``)
ROLES = {"controller": ("STATICCONTROLLER",),
         "domain": ("SET_OF_GRIDPOINTS", "WINNINGDOMAIN"),
         "grid": ("UNIFORMGRID",),
         "any": TYPES}


# -- writing --------------------------------------------------------------------------------
def _trailer(grid: Grid) -> list[str]:
    if any(grid.periodic):
        return [PERIODIC_KEY + " ".join(str(int(p)) for p in grid.periodic)]
    return []


def _check(grid: Grid, path, warn: bool, strict: bool | None) -> None:
    """Refuse (SpecError, exit 2) a grid SCOTS would read back as other cells, unless
    ``strict=False`` (or the older ``warn=False``): satsynth itself reads any grid back exactly."""
    if (warn if strict is None else strict):
        require_representable(grid, str(path))


def write_grid(grid: Grid, path, warn: bool = True, strict: bool | None = None) -> Path:
    """The state grid as a SCOTS UNIFORMGRID file (refused if SCOTS would misread it)."""
    p = Path(path)
    _check(grid, p, warn, strict)
    lines = [VERSION_LINE, *ScotsGrid.from_grid(grid).lines(), *_trailer(grid)]
    p.write_text("\n".join(lines) + "\n")
    return p


def write_set(grid: Grid, mask, path, warn: bool = True, strict: bool | None = None) -> Path:
    """A set of cells as UNIFORMGRID + SET_OF_GRIDPOINTS (ids, dimension 0 fastest)."""
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (grid.size,):
        raise ValueError(f"mask of shape {mask.shape} for a grid of {grid.size} cells")
    ids = np.flatnonzero(mask)
    p = Path(path)
    _check(grid, p, warn, strict)
    lines = [VERSION_LINE, *ScotsGrid.from_grid(grid).lines(), "#TYPE:SET_OF_GRIDPOINTS",
             "#VECTOR:GRIDPOINTS", f"#BEGIN:{len(ids)}", *map(str, ids.tolist()), "#END",
             *_trailer(grid)]
    p.write_text("\n".join(lines) + "\n")
    return p


def write_controller(ctrl: Controller, path, warn: bool = True,
                     strict: bool | None = None) -> Path:
    """The controller as a SCOTS STATICCONTROLLER (one valid input per winning state).

    The WINNINGDOMAIN matrix is written in its ``N M`` form, M the number of input grid points,
    each winning state listing its one input's grid-point id.
    """
    if ctrl.grid is None:
        raise SpecError("controller", "a finite abstraction has no grid", "SCOTS files need a grid")
    _check(ctrl.grid, path, warn, strict)
    ig, ids = input_grid(ctrl.inputs)
    table = np.asarray(ctrl.table)
    rows = np.flatnonzero(table != NO_INPUT)
    lines = [VERSION_LINE, "#TYPE:STATICCONTROLLER", "#SCOTS:STATE_SPACE",
             *ScotsGrid.from_grid(ctrl.grid).lines(), "#SCOTS:INPUT_SPACE", *ig.lines(),
             "#TYPE:WINNINGDOMAIN", "#SCOTS:i (state) j_0 ... j_n (valid inputs)",
             "#MATRIX:DATA", f"#BEGIN:{len(table)} {ig.size}"]
    lines += [f"{i} {j} " for i, j in zip(rows.tolist(), ids[table[rows]].tolist())]
    lines += ["#END", *_trailer(ctrl.grid)]
    p = Path(path)
    p.write_text("\n".join(lines) + "\n")
    return p


def export_run(run_dir, out_dir, sets=("w_under",), warn: bool = True,
               strict: bool | None = None) -> list[Path]:
    """A verified run directory (:func:`.manifest.open_run`) → grid.scs, a SET_OF_GRIDPOINTS file
    per set, controller.scs: all checked first, then written together (no partial output);
    nothing is written when SCOTS could not read the grid back as the same cells (SpecError
    naming the nearest region that it could)."""
    run = manifest.open_run(run_dir, field_="RUNDIR")
    masks, ctrl, grid = run.sets(), run.controller(), run.grid
    if grid is None:
        raise SpecError(str(run_dir), "is a run of a finite abstraction (no grid)",
                        "SCOTS files need a uniform grid")
    names = sorted(masks) if "all" in sets else list(dict.fromkeys(sets))
    for k in (k for k in names if k not in masks or k == "controller"):
        raise SpecError("--sets", f"the run has no set {k!r}", f"choose from {sorted(masks)}")
    _check(grid, run_dir, warn, strict)
    targets = [Path(out_dir) / f"{k}.scs" for k in ("grid", *names, "controller")]
    with atomic_files(targets) as tmps:
        write_grid(grid, tmps[0], strict=False)
        for k, tmp in zip(names, tmps[1:-1]):
            write_set(grid, masks[k], tmp, strict=False)
        write_controller(ctrl, tmps[-1], strict=False)
    return targets


# -- reading --------------------------------------------------------------------------------
@dataclass
class ScotsFile:
    """What a ``.scs`` file holds: its type, the state grid, and (by type) a set or a domain."""

    path: str
    type: str
    version: str | None
    grid: ScotsGrid | None = None
    input_grid: ScotsGrid | None = None
    points: np.ndarray | None = None               # SET_OF_GRIDPOINTS ids
    domain_rows: int | None = None                  # WINNINGDOMAIN N
    domain_cols: int | None = None                  # WINNINGDOMAIN M
    domain: dict[int, list[int]] = field(default_factory=dict)   # state -> valid input ids
    periodic: tuple[bool, ...] | None = None

    def satsynth_grid(self) -> Grid:
        """The satsynth grid whose cell centres are the file's grid points."""
        if self.grid is None:
            raise SpecError(self.path, f"a {self.type} file without a state grid",
                            "give a UNIFORMGRID, SET_OF_GRIDPOINTS or STATICCONTROLLER file")
        return self.grid.to_grid(self.periodic)

    def mask(self) -> np.ndarray:
        """The set (SET_OF_GRIDPOINTS) or the winning domain, as a mask over grid ids (a bare
        grid holds no set: refused, never read as the empty set)."""
        if self.type not in ("SET_OF_GRIDPOINTS", "WINNINGDOMAIN", "STATICCONTROLLER"):
            raise SpecError(self.path, f"is a {self.type} file, which holds no set of cells",
                            "give a SET_OF_GRIDPOINTS or WINNINGDOMAIN file")
        n = self.grid.size if self.grid is not None else self.domain_rows
        if n is None:
            raise SpecError(self.path, f"a {self.type} file with neither a grid nor a domain",
                            "give a SET_OF_GRIDPOINTS, WINNINGDOMAIN or STATICCONTROLLER file")
        m = np.zeros(n, dtype=bool)
        ids = self.points if self.points is not None else np.array(sorted(self.domain), np.int64)
        if len(ids) and (ids.min() < 0 or ids.max() >= n):
            raise SpecError(self.path, f"grid-point id {int(ids.max())} outside 0..{n - 1}",
                            "check the grid and the ids")
        m[ids] = True
        return m

    def valid_inputs(self) -> list[list[int]]:
        """Per state the valid input grid-point ids (empty outside the winning domain)."""
        return [self.domain.get(i, []) for i in range(self.domain_rows or 0)]

    def input_points(self) -> np.ndarray:
        """The input grid points (a STATICCONTROLLER's INPUT_SPACE), in id order."""
        if self.input_grid is None:
            raise SpecError(self.path, f"a {self.type} file without an input space",
                            "give a STATICCONTROLLER file")
        return self.input_grid.points(np.arange(self.input_grid.size))

    def _input_map(self, inputs=None) -> tuple[list, dict[int, int]]:
        """(input vectors, used input grid-point id → input index): by matching ``inputs``."""
        if self.type != "STATICCONTROLLER":
            raise SpecError(self.path, f"is a {self.type} file, not a STATICCONTROLLER",
                            "give a controller file")
        pts = self.input_points()
        used = sorted({j for js in self.domain.values() for j in js})
        if used and used[-1] >= len(pts):
            raise SpecError(self.path, f"input id {used[-1]} is not in the input grid", "fix it")
        if inputs is None:
            if not used:   # an empty winning domain: the whole input grid, none of it used
                return [p.tolist() for p in pts], {}
            return [pts[j].tolist() for j in used], {j: k for k, j in enumerate(used)}
        index: dict[int, int] = {}
        for j in used:
            x = pts[j]
            hit = [k for k, u in enumerate(inputs) if len(u) == len(x)
                   and np.allclose([float(v) for v in u], x, rtol=0, atol=1e-9)]
            if not hit and len(inputs[0]) == 0 and len(pts) == 1:
                hit = [0]   # an autonomous system: the one-point input grid
            if not hit:
                raise SpecError(self.path, f"input grid point {x.tolist()} is not one of "
                                f"the system's inputs {inputs}", "check the input space")
            index[j] = hit[0]
        return list(inputs), index

    def allowed(self, inputs=None) -> tuple[np.ndarray, list]:
        """Every input allowed per state (bool ``[N, U]``, input vectors): SCOTS may list
        several, and a checker must consider each (docs/checking.md)."""
        in_vecs, index = self._input_map(inputs)
        if self.domain_rows is None:
            raise SpecError(self.path, "a STATICCONTROLLER without a WINNINGDOMAIN",
                            "give a complete controller file")
        out = np.zeros((self.domain_rows, len(in_vecs)), dtype=bool)
        for i, js in self.domain.items():
            out[i, [index[j] for j in js]] = True
        return out, in_vecs

    def controller(self, inputs=None, grid: Grid | None = None) -> Controller:
        """Per state the **lowest** valid input (:meth:`allowed` keeps all); ``inputs`` (the
        system's input vectors) maps the points, else the used points in id order are used."""
        allowed, in_vecs = self.allowed(inputs)
        table = np.where(allowed.any(axis=1), np.argmax(allowed, axis=1), NO_INPUT)
        return Controller(grid if grid is not None else self.satsynth_grid(), in_vecs,
                          table.astype(np.int32))


def _parse_block(lines, i, path):
    """A ``#VECTOR`` block starting at line i (the ``#VECTOR:`` line): (values, next index)."""
    if i + 1 >= len(lines) or not lines[i + 1].startswith("#BEGIN:"):
        raise SpecError(f"{path}:{i + 2}", f"{lines[i]} is not followed by #BEGIN:<size>",
                        "write #BEGIN:<number of values>")
    k = count((lines[i + 1].split(":", 1)[1].split() or [""])[0], f"{path}:{i + 2}", "#BEGIN:")
    vals = lines[i + 2:i + 2 + k]
    if len(vals) < k or any(v.startswith("#") for v in vals):
        raise SpecError(f"{path}:{i + 3}", f"{lines[i]}: expected {k} values", "fix #BEGIN or the values")
    j = i + 2 + k
    if j >= len(lines) or lines[j] != "#END":
        raise SpecError(f"{path}:{j + 1}", f"{lines[i]}: expected #END after {k} values",
                        "close the block with #END")
    return vals, j + 1


def _parse_grid(lines, i, path) -> tuple[ScotsGrid, int]:
    """A UNIFORMGRID whose ``#TYPE:UNIFORMGRID`` line is line i."""
    dim = None
    vec: dict[str, tuple[Fraction, ...]] = {}
    j = i + 1
    while j < len(lines) and len(vec) < 3:
        ln = lines[j]
        if ln == "#MEMBER:DIM":
            dim = count(lines[j + 1] if j + 1 < len(lines) else "", f"{path}:{j + 2}", "DIM", 1)
            j += 2
        elif ln.startswith("#VECTOR:") and ln[8:] in ("ETA", "LOWER_LEFT", "UPPER_RIGHT"):
            vals, j = _parse_block(lines, j, path)
            try:
                vec[ln[8:]] = tuple(Fraction(v.strip()) for v in vals)
            except ValueError:
                raise SpecError(f"{path}:{j}", f"{ln}: a value is not a number", "fix it") from None
        elif ln.startswith("#TYPE:") or ln.startswith("#SCOTS:"):
            break
        else:
            j += 1
    missing = [k for k in ("ETA", "LOWER_LEFT", "UPPER_RIGHT") if k not in vec]
    if dim is None or missing:
        raise SpecError(f"{path}:{i + 1}", "UNIFORMGRID without "
                        + ", ".join((["DIM"] if dim is None else []) + missing),
                        "a grid needs #MEMBER:DIM and the vectors ETA, LOWER_LEFT, UPPER_RIGHT")
    if any(len(v) != dim for v in vec.values()):
        raise SpecError(f"{path}:{i + 1}", f"DIM = {dim} but a vector has another length",
                        "give DIM values in ETA, LOWER_LEFT and UPPER_RIGHT")
    if any(e <= 0 for e in vec["ETA"]):
        raise SpecError(f"{path}:{i + 1}", "ETA has a non-positive entry", "give positive ETA")
    g = ScotsGrid(vec["ETA"], vec["LOWER_LEFT"], vec["UPPER_RIGHT"])
    try:
        g.n                       # validates the vectors
    except SpecError as exc:      # (named by the vector alone: say in which file and where)
        raise SpecError(f"{path}:{i + 1}", f"{exc.field}: {exc.problem}", exc.fix) from None
    if g.size > MAX_COUNT:
        raise SpecError(f"{path}:{i + 1}", f"a grid of {g.size} points is not plausible",
                        "check ETA, LOWER_LEFT and UPPER_RIGHT")
    return g, j


def read(path, role: str = "any", field_: str | None = None) -> ScotsFile:
    """Read a SCOTS v0.2 ``.scs`` file: UNIFORMGRID, SET_OF_GRIDPOINTS, STATICCONTROLLER or a
    bare WINNINGDOMAIN. A ``#TYPE:`` outside :data:`TYPES` is refused, and so is a file whose
    type cannot play ``role`` (a key of :data:`ROLES`; ``field_`` names the option that gave
    it): a grid given as a winning domain would otherwise be read as the empty set."""
    lines = read_lines(path)
    version = None
    for ln in lines:
        if ln.startswith("#SCOTS:v"):
            version = ln.split(":", 1)[1]
            break
    types = [(i, ln.split(":", 1)[1].strip()) for i, ln in enumerate(lines) if ln.startswith("#TYPE:")]
    if not types:
        raise SpecError(str(path), "has no #TYPE: line", "is it a SCOTS v0.2 .scs file?")
    for i, t in types:
        if t not in TYPES:
            raise SpecError(f"{path}:{i + 1}", f"#TYPE:{t} is not a SCOTS v0.2 file type this "
                            "reader knows", f"give a {', '.join(TYPES)} file")
    kind = types[0][1]
    if kind == "UNIFORMGRID" and len(types) > 1:
        kind = types[1][1]          # a grid followed by SET_OF_GRIDPOINTS (or a domain)
    want = ROLES[role]
    if kind not in want:
        raise SpecError(str(path), f"is a {kind} file, but {field_ or 'this role'} needs a "
                        f"{' or '.join(want)} file", f"give {field_ or 'it'} a {want[0]} file")
    f = ScotsFile(str(path), kind, version)
    for ln in (ln for ln in lines if ln.startswith(PERIODIC_KEY)):
        f.periodic = flags(ln[len(PERIODIC_KEY):], str(path), PERIODIC_KEY)
    i = 0
    section = None
    while i < len(lines):
        ln = lines[i]
        if ln in ("#SCOTS:STATE_SPACE", "#SCOTS:INPUT_SPACE"):
            section = ln[7:]
            i += 1
        elif ln == "#TYPE:UNIFORMGRID":
            g, i = _parse_grid(lines, i, path)
            if section == "INPUT_SPACE":
                f.input_grid = g
            elif f.grid is None:
                f.grid = g
            section = None
        elif ln.startswith("#VECTOR:GRIDPOINTS"):
            vals, i = _parse_block(lines, at := i, path)
            f.points = np.array(ints(vals, f"{path}:{at + 1}", "GRIDPOINTS"), dtype=np.int64)
        elif ln == "#MATRIX:DATA":
            i = _parse_domain(f, lines, i, path)
        else:
            i += 1
    if f.type == "STATICCONTROLLER" and (f.grid is None or f.input_grid is None or f.domain_rows is None):
        raise SpecError(str(path), "STATICCONTROLLER without STATE_SPACE, INPUT_SPACE or "
                        "WINNINGDOMAIN", "write all three parts")
    if f.type == "SET_OF_GRIDPOINTS" and f.points is None:
        raise SpecError(str(path), "SET_OF_GRIDPOINTS without #VECTOR:GRIDPOINTS", "add the ids")
    if f.grid is not None and f.domain_rows is not None and f.domain_rows != f.grid.size:
        raise SpecError(str(path), f"WINNINGDOMAIN has {f.domain_rows} states but the grid has "
                        f"{f.grid.size} grid points", "the #BEGIN:N M line must match the grid")
    if f.input_grid is not None and f.domain_cols not in (None, 1) and f.domain_cols != f.input_grid.size:
        raise SpecError(str(path), f"WINNINGDOMAIN has {f.domain_cols} input columns but the "
                        f"input grid has {f.input_grid.size} points", "fix #BEGIN:N M")
    if f.periodic is not None and f.grid is not None and len(f.periodic) != f.grid.dim:
        f.periodic = None
    return f


def _parse_domain(f: ScotsFile, lines, i, path) -> int:
    """SCOTS's get_WINNINGDOMAIN: ``#BEGIN:N M``, then ``i j...`` lines until ``#END``."""
    if i + 1 >= len(lines) or not lines[i + 1].startswith("#BEGIN:"):
        raise SpecError(f"{path}:{i + 2}", "#MATRIX:DATA without #BEGIN:N M", "add it")
    try:
        n, m = (int(v) for v in lines[i + 1].split(":", 1)[1].split())
    except ValueError:
        raise SpecError(f"{path}:{i + 2}", f"{lines[i + 1]!r} is not #BEGIN:N M", "fix it") from None
    if not (0 <= n <= MAX_COUNT and 1 <= m <= MAX_COUNT):
        raise SpecError(f"{path}:{i + 2}", f"{lines[i + 1]!r}: not N >= 0, M >= 1", "fix it")
    f.domain_rows, f.domain_cols = n, m
    j = i + 2
    while j < len(lines) and lines[j] != "#END":
        try:
            nums = [int(v) for v in lines[j].split()]
        except ValueError:
            raise SpecError(f"{path}:{j + 1}", f"{lines[j]!r} is not 'state input...'",
                            "one line per winning state: i j_0 j_1 ...") from None
        if not nums:
            j += 1
            continue
        s, js = nums[0], nums[1:]
        if not 0 <= s < n:
            raise SpecError(f"{path}:{j + 1}", f"state {s} outside 0..{n - 1}", "fix the id")
        if m == 1:   # vector form: exactly one input written directly
            if len(js) != 1:
                raise SpecError(f"{path}:{j + 1}", "with M = 1 a line is 'i j'", "fix the line")
        elif any(not 0 <= x < m for x in js):
            raise SpecError(f"{path}:{j + 1}", f"an input id outside 0..{m - 1}", "fix the id")
        f.domain[s] = sorted(set(f.domain.get(s, [])) | set(js))
        j += 1
    if j >= len(lines):
        raise SpecError(str(path), "WINNINGDOMAIN is not closed by #END", "add #END")
    return j + 1
