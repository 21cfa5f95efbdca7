"""What a run's cells *are*, without the dynamics: grid or cell names, removed cells, target and
obstacle boxes, input vectors, state names (SPEC §1–§2).

A figure, a notebook summary or another tool reading a run directory needs this and nothing
else: :class:`Geometry` is that record, built from a :class:`~satsynth.model.system.System`
(:meth:`Geometry.of_system`) or from an abstraction's own data (:meth:`Geometry.of_cells`), and
written to a run directory as ``geometry.json`` (docs/file-formats.md) with exact rational
bounds as ``"p/q"`` strings.
"""
from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Sequence

import numpy as np

from ..errors import SpecError
from .grid import Grid

FORMAT = "satsynth-geometry"
VERSION = 1
Box = tuple[tuple[Fraction, ...], tuple[Fraction, ...]]


@dataclass(frozen=True, eq=False)
class Geometry:
    """The cells of a run and the boxes that made them (no dynamics).

    ``removed`` marks the grid cells that are not states (they belong to φ, SPEC §2);
    ``target`` and ``obstacles`` are the spec's boxes (``None`` / empty when only cells are
    known, e.g. an abstraction read from JSON); ``grid`` is ``None`` for a finite abstraction,
    whose cells are ``cell_names``.
    """

    name: str
    grid: Grid | None
    removed: np.ndarray
    inputs: list
    state_names: tuple[str, ...] = ()
    target: Box | None = None
    obstacles: tuple[Box, ...] = ()
    noise: Box | None = None
    cell_names: tuple[str, ...] | None = None

    @property
    def valid(self) -> np.ndarray:
        """The cells that are states (not removed)."""
        return ~self.removed

    @property
    def n_cells(self) -> int:
        return int(len(self.removed))

    @staticmethod
    def of_system(system, valid: np.ndarray | None = None) -> "Geometry":
        """The geometry of a :class:`~satsynth.model.system.System` (its grid, boxes, inputs);
        ``valid``, when known (the abstraction's), saves recomputing the removed cells."""
        removed = system.removed_mask() if valid is None else ~np.asarray(valid, dtype=bool)
        return Geometry(system.name, system.grid, removed,
                        [[float(v) for v in u] for u in system.inputs],
                        tuple(system.state_names), system.target, tuple(system.obstacles),
                        system.noise)

    @staticmethod
    def of_cells(name: str, grid: Grid | None, valid: np.ndarray, inputs,
                 cell_names: Sequence[str] | None = None) -> "Geometry":
        """What an abstraction alone says: its grid (or cell names), its valid cells, inputs."""
        dim = grid.dim if grid is not None else 0
        return Geometry(name, grid, ~np.asarray(valid, dtype=bool), list(inputs or []),
                        tuple(f"x{d + 1}" for d in range(dim)),
                        cell_names=tuple(cell_names) if cell_names is not None else None)

    def require_grid(self, what: str = "plot") -> Grid:
        """The grid; a finite abstraction (no grid) is a SpecError for ``what``."""
        if self.grid is None:
            raise SpecError(what, "a finite abstraction has no grid (no geometry to draw)",
                            "give a system spec")
        return self.grid

    def dim_index(self, name: str, field: str = "--slice") -> int:
        """The 0-based index of a state variable given by its spec name (``x1`` … ``xn``)."""
        if name in self.state_names:
            return self.state_names.index(name)
        raise SpecError(field, f"unknown state variable {name!r}",
                        f"use one of {list(self.state_names)}")

    # -- JSON ------------------------------------------------------------------------------
    def to_json(self) -> dict:
        """The ``geometry.json`` document (exact bounds as ``"p/q"``; removed cells as runs)."""
        def box(b):
            return None if b is None else {"lo": [str(v) for v in b[0]], "hi": [str(v) for v in b[1]]}
        g = self.grid
        return {"format": FORMAT, "version": VERSION, "name": self.name,
                "grid": None if g is None else {
                    "lo": [str(v) for v in g.lo], "hi": [str(v) for v in g.hi], "n": list(g.n),
                    "periodic": list(g.periodic),
                    "eta": [str(v) for v in g.eta]},
                "n_cells": self.n_cells, "state_names": list(self.state_names),
                "cell_names": None if self.cell_names is None else list(self.cell_names),
                "inputs": self.inputs, "target": box(self.target),
                "obstacles": [box(o) for o in self.obstacles], "noise": box(self.noise),
                "removed_runs": _runs(self.removed)}

    @staticmethod
    def from_json(d: dict, where: str = "geometry.json") -> "Geometry":
        """Read :meth:`to_json`'s document back (a wrong or damaged one is a SpecError)."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise SpecError(where, f"is not a {FORMAT} document", "give a file written by satsynth")
        if int(d.get("version", 0)) > VERSION:
            raise SpecError(where, f"version {d['version']} is newer than {VERSION}",
                            "upgrade satsynth")
        try:
            g = d["grid"]
            grid = None if g is None else Grid(
                tuple(Fraction(v) for v in g["lo"]), tuple(Fraction(v) for v in g["hi"]),
                tuple(int(v) for v in g["n"]), tuple(bool(v) for v in g["periodic"]))
            n = int(d["n_cells"])
            removed = np.zeros(n, dtype=bool)
            for a, b in d["removed_runs"]:
                removed[int(a):int(b)] = True

            def box(b: Any) -> Box | None:
                if b is None:
                    return None
                return (tuple(Fraction(v) for v in b["lo"]), tuple(Fraction(v) for v in b["hi"]))
            obstacles = tuple(o for o in (box(b) for b in d["obstacles"]) if o is not None)
            names = d.get("cell_names")
            return Geometry(str(d["name"]), grid, removed, list(d["inputs"]),
                            tuple(d["state_names"]), box(d["target"]), obstacles, box(d["noise"]),
                            tuple(names) if names is not None else None)
        except (KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
            raise SpecError(where, f"is damaged ({type(exc).__name__}: {exc})",
                            "rerun `satsynth run` to rewrite it") from None


def _runs(mask: np.ndarray) -> list[list[int]]:
    """The True stretches of a mask as ``[start, stop)`` pairs (compact for obstacle boxes)."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    edges = np.flatnonzero(m[1:] != m[:-1])
    return [[int(a), int(b)] for a, b in zip(edges[::2], edges[1::2])]
