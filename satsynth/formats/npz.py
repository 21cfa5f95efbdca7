"""Checked reading and writing of satsynth's npz archives: the floor beneath every file format
of a run (docs/file-formats.md).

Every satsynth data file is a numpy ``.npz`` archive with a JSON ``meta`` entry (format name
and version, the grid with exact rational bounds as ``"p/q"`` strings, the cell-id convention)
plus plain arrays, so any tool can read it with numpy alone. This module holds what all of
them share: the grid's JSON form (:func:`grid_to_json`, :func:`grid_from_json`), opening an
archive (:func:`open_npz`), its meta entry (:func:`npz_meta`), one array of a dtype and shape
(:func:`typed_array`), writing (:func:`savez`) and the index-box convention of relations
(:func:`check_box_relation`). The per-file formats sit on top of it — :mod:`.run_arrays`
(sets, controller, abstraction), :mod:`.certificate`, :mod:`.probability` — and
:mod:`.runs` composes them into a run directory.

Every reader checks what it reads and raises a :class:`~satsynth.errors.SpecError` naming the
file and what is wrong (exit 2): a truncated, corrupt or foreign file is bad input, never an
internal error or a silently wrong answer.
"""
from __future__ import annotations

import json
import math
import zipfile
import zlib
from fractions import Fraction
from pathlib import Path
from typing import IO

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid
from ..synthesis import resources

VERSION = 1
CELL_ORDER = "flat id = i0 + n0*(i1 + n1*(i2 + ...)): dimension 0 varies fastest"
#: a grid read from a file may have at most this many cells (a corrupt size is refused before
#: anything of that size is allocated)
MAX_GRID_CELLS = 1 << 40

Source = str | Path | IO[bytes]


def grid_to_json(g: Grid | None):
    """A grid as JSON: exact rational bounds as ``"p/q"`` strings, cell counts, periodic flags, the
    cell-id convention."""
    if g is None:
        return None
    return {"lo": [str(v) for v in g.lo], "hi": [str(v) for v in g.hi], "n": list(g.n),
            "periodic": list(g.periodic), "cell_order": CELL_ORDER}


def grid_from_json(d, where: str = "grid") -> Grid | None:
    """The grid of :func:`grid_to_json` (None stays None: a finite abstraction), every field
    checked (``where`` names it in a message)."""
    if d is None:
        return None
    fix = "give a file written by satsynth"
    if not isinstance(d, dict):
        raise SpecError(where, f"expected an object, got {type(d).__name__}", fix)
    try:
        lo = [Fraction(v) for v in d["lo"]]
        hi = [Fraction(v) for v in d["hi"]]
        n = d["n"]
        per = d["periodic"]
    except KeyError as exc:
        raise SpecError(where, f"has no {exc.args[0]!r}", fix) from None
    except (TypeError, ValueError, ZeroDivisionError):
        raise SpecError(where, "lo/hi are not lists of rationals", fix) from None
    if not (isinstance(n, list) and isinstance(per, list)):
        raise SpecError(where, "n and periodic are not lists", fix)
    if not (len(lo) == len(hi) == len(n) == len(per) >= 1):
        raise SpecError(where, "lo, hi, n and periodic have different lengths", fix)
    if any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in n):
        raise SpecError(where, f"cell counts {n} are not positive integers", fix)
    if any(not isinstance(p, bool) for p in per):
        raise SpecError(where, "periodic is not a list of booleans", fix)
    if any(b <= a for a, b in zip(lo, hi)):
        raise SpecError(where, "a dimension has hi <= lo", fix)
    if int(np.prod([float(k) for k in n])) > MAX_GRID_CELLS:
        raise SpecError(where, f"{n} cells is not a plausible grid", fix)
    return Grid(tuple(lo), tuple(hi), tuple(n), tuple(per))


def source_name(path: Source, where: str | None) -> str:
    """How a message names a file read from ``path`` (``where`` if given)."""
    return where or str(getattr(path, "name", path))


def open_npz(path: Source, where: str | None = None):
    """An npz archive (a path or a file object), or a SpecError saying why not."""
    name = source_name(path, where)
    if isinstance(path, (str, Path)):
        p = Path(path)
        if not p.exists():
            raise SpecError(name, "no such file", "check the path")
        if p.is_dir():
            raise SpecError(name, "is a directory, expected a .npz file", "give the file")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:  # corrupt, truncated, not a zip: bad input
        raise SpecError(name, f"cannot be read as .npz ({type(exc).__name__}: {exc})",
                        "give a file written by satsynth (it may be truncated or corrupt)") from None


def array_header(arch, key: str, where: str) -> tuple[tuple[int, ...], np.dtype]:
    """(shape, dtype) of the array ``key`` from its ``.npy`` header alone — the few bytes at
    the front of the zip member, decompressed without the data (issue 19 E6)."""
    zf = getattr(arch, "zip", None)
    names = zf.namelist() if zf is not None else []
    member = f"{key}.npy" if f"{key}.npy" in names else key
    if zf is None or member not in names:
        raise SpecError(where, f"has no array {key!r}", "give a complete file written by satsynth")
    try:
        with zf.open(member) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version == (2, 0):
                shape, _, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"npy format version {version}")
    except (zipfile.BadZipFile, zlib.error, ValueError, EOFError, OSError, KeyError) as exc:
        raise SpecError(where, f"array {key!r} is corrupt ({type(exc).__name__}: {exc})",
                        "give a file written by satsynth (it may be truncated)") from None
    return tuple(int(k) for k in shape), dtype


def _fits_memory(key: str, shape: tuple[int, ...], dtype: np.dtype, where: str) -> None:
    """Refuse, before reading it, an array larger than the memory available."""
    need = math.prod(shape) * max(1, dtype.itemsize)
    budget = resources.available_memory()
    if budget is not None and need > budget:
        raise SpecError(where, f"array {key!r} of shape {shape} would need "
                        f"{resources.fmt_bytes(need)}, more than the "
                        f"{resources.fmt_bytes(budget)} available",
                        "give a file written by satsynth (of a grid that fits in memory)")


def npz_array(arch, key: str, where: str, shape: tuple | None = None) -> np.ndarray:
    """One array of an archive (decompressed here: a corrupt member is bad input). Its header
    is read first: an array of another ``shape`` than the one expected, or too large for the
    memory available, is refused before any of it is decompressed."""
    if key not in arch.files:
        raise SpecError(where, f"has no array {key!r}", "give a complete file written by satsynth")
    got, dtype = array_header(arch, key, where)
    if shape is not None and got != tuple(shape):
        what = (f" (too {'short' if got[0] < shape[0] else 'long'})"
                if len(got) == len(shape) == 1 else "")
        raise SpecError(where, f"array {key!r} has shape {got}, expected {tuple(shape)}{what}",
                        "give a file written by satsynth (of this run's grid)")
    _fits_memory(key, got, dtype, where)
    try:
        return arch[key]
    except (zipfile.BadZipFile, zlib.error, ValueError, EOFError, OSError, KeyError) as exc:
        raise SpecError(where, f"array {key!r} is corrupt ({type(exc).__name__}: {exc})",
                        "give a file written by satsynth (it may be truncated)") from None


def typed_array(arch, key: str, where: str, kind: str, shape: tuple) -> np.ndarray:
    """An array of dtype kind (``"b"`` bool, ``"i"`` integer, ``"f"`` float) and ``shape``,
    both checked on its header before it is read."""
    if key in arch.files:
        _, dtype = array_header(arch, key, where)
        if dtype.kind not in ("iu" if kind == "i" else kind):
            raise SpecError(where, f"array {key!r} has dtype {dtype}, expected "
                            f"{ {'b': 'bool', 'i': 'an integer type', 'f': 'float'}[kind] }",
                            "give a file written by satsynth")
    a = npz_array(arch, key, where, shape)
    ok = a.dtype.kind in ("iu" if kind == "i" else kind)
    if not ok:
        raise SpecError(where, f"array {key!r} has dtype {a.dtype}, expected "
                        f"{ {'b': 'bool', 'i': 'an integer type', 'f': 'float'}[kind] }",
                        "give a file written by satsynth")
    if a.shape != shape:
        raise SpecError(where, f"array {key!r} has shape {a.shape}, expected {shape}",
                        "give a file written by satsynth (of this run's grid)")
    return a


def npz_meta(arch, fmt: str, where: str, newest: int = VERSION) -> dict:
    """The checked JSON ``meta`` entry of an archive of format ``fmt`` (version ≤ ``newest``,
    ours; a reader of the refined runs' version 2 says so, :mod:`.partition_npz`)."""
    if "meta" not in arch.files:
        raise SpecError(where, "is not a satsynth file (no meta entry)",
                        "give a file written by satsynth")
    raw = npz_array(arch, "meta", where)
    try:
        meta = json.loads(str(raw[()]) if raw.shape == () else "")
    except ValueError:
        raise SpecError(where, "its meta entry is not JSON", "give a file written by satsynth") from None
    if not isinstance(meta, dict):
        raise SpecError(where, "its meta entry is not a JSON object", "give a file written by satsynth")
    if meta.get("format") != fmt:
        raise SpecError(where, f"is a {meta.get('format')!r} file, expected {fmt!r}",
                        "give the right file")
    v = meta.get("version", 0)
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(where, f"format version {v!r} is not an integer", "give a satsynth file")
    if v > newest:
        raise SpecError(where, f"format version {v} is newer than {newest}", "upgrade satsynth")
    return meta


def savez(path, **arrays) -> None:
    """``np.savez_compressed`` to exactly ``path`` (numpy would append ``.npz`` to a name
    without it)."""
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


# -- relations -------------------------------------------------------------------------------
def check_box_relation(grid: Grid, n_pairs: int, lo: np.ndarray, hi: np.ndarray,
                       where: str) -> None:
    """Index boxes ``(P, dim)`` inside the grid by the box convention (docs/file-formats.md):
    ``lo`` in ``[0, n)``; ``hi - lo < n``; ``hi < n`` on a non-periodic dimension."""
    if lo.shape != (n_pairs, grid.dim) or hi.shape != (n_pairs, grid.dim):
        raise SpecError(where, f"boxes of shape {lo.shape}/{hi.shape}, expected "
                        f"{(n_pairs, grid.dim)}", "one box per pair and dimension")
    n = np.array(grid.n)
    ne = (hi >= lo).all(axis=1)
    bad = ne & ((lo < 0).any(axis=1) | (lo >= n).any(axis=1) | (hi - lo >= n).any(axis=1)
                | ((hi >= n) & ~np.array(grid.periodic)).any(axis=1))
    if bad.any():
        p = int(np.flatnonzero(bad)[0])
        raise SpecError(where, f"pair {p}: box {lo[p].tolist()}..{hi[p].tolist()} is outside "
                        f"the grid {grid.n}", "see the box convention")


__all__ = ["CELL_ORDER", "MAX_GRID_CELLS", "VERSION", "Source", "check_box_relation",
           "array_header", "grid_from_json", "grid_to_json", "npz_array", "npz_meta", "open_npz", "savez",
           "source_name", "typed_array"]
