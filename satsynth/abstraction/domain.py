"""f is defined where it is used: the domain conditions of the dynamics on the working region
(SPEC §3, "f must be defined on the whole working region"), and the specs that leave nothing to
synthesise (no state, no reachable target).

:func:`check` runs before any Φ is computed (:func:`satsynth.abstraction.abstract` calls it).
For every input u, every component f_i and every **closed** cell of the working region (the
cells that are states; a removed cell is the sink), each partial operation of f_i must be
defined on the whole cell:

* ``sqrt(a)``: ``a ≥ 0``;
* ``a / b``: ``b`` bounded away from 0 (``b ≠ 0`` on the closed cell: b is continuous there and
  the cell compact, so ``|b|`` has a positive minimum);
* ``a ** k`` with ``k < 0``: ``a ≠ 0`` (it is ``1 / a^|k|``);

and the interval enclosure of f_i on the cell must be finite (no overflow to ±inf, no NaN): a
box with an infinite or NaN bound is never accepted. Fractional powers do not exist in the
language (the parser refuses them; ``sqrt`` is the one root), so these are all its partial
operations.

How a condition is decided — soundly, never by a tolerance:

1. the natural interval extension of the argument over the cell (rounded outward), for every
   cell of a slab at once; this settles almost every cell of a sensible spec;
2. on a cell it leaves open, the *monotone extremes*: where the argument's interval gradient
   has a fixed sign in every variable, its minimum and maximum over the cell lie at two known
   corners, evaluated **exactly** in rationals (an argument with sin, cos, exp or sqrt:
   enclosed by intervals at the corner point). This decides a cell whose extreme touches the
   domain's boundary exactly (``sqrt(x2 - 0.1)`` on ``x2 ≥ 0.1``), which rounded intervals
   never can;
3. the cells still open are bisected (rational midpoints, :data:`REFINE_DEPTH` levels, at most
   :data:`REFINE_MAX_BOXES` boxes at a level) and (1)–(2) applied to the pieces.

A condition that fails — or that cannot be shown — stops the run with a
:class:`~satsynth.errors.SpecError` naming the component, the operation, the cell (id and
bounds), the input and, when one is known, a point where the condition fails.
"""
from __future__ import annotations

from fractions import Fraction
from typing import Sequence

import numpy as np

from ..errors import SpecError
from ..model import expr as E
from ..model.grid import Grid
from ..model.interval import Interval, IntervalOps, fraction_bounds
from ..model.system import System
from .index_boxes import slab_vars

#: bisection levels of a cell the first two tests leave open
REFINE_DEPTH = 8
#: at most this many boxes are refined at one level (beyond: the condition is not shown)
REFINE_MAX_BOXES = 20_000
#: elements of a slab's broadcast arrays (the natural test runs slab by slab)
_SLAB_ELEMENTS = 1 << 18
_TRANSCENDENTAL = ("sin", "cos", "exp", "sqrt")


# -- the partial operations ----------------------------------------------------------------------
def partial_operations(e: E.Expr) -> list[tuple[E.Expr, str, E.Expr]]:
    """``(node, kind, argument)`` for every partial operation of ``e``, innermost first:
    kind ``"sqrt"`` (argument ≥ 0), ``"div"`` (denominator ≠ 0) or ``"pow"`` (a negative power:
    base ≠ 0)."""
    out = []
    for node in E.postorder(e):
        if node.op == "sqrt":
            out.append((node, "sqrt", node.args[0]))
        elif node.op == "div":
            out.append((node, "div", node.args[1]))
        elif node.op == "pow" and node.value < 0:
            out.append((node, "pow", node.args[0]))
    return out


def _holds(kind: str, iv: Interval) -> np.ndarray:
    """Where the condition is proved by the enclosure ``iv`` of the argument."""
    with np.errstate(invalid="ignore"):
        if kind == "sqrt":
            return iv.lo >= 0
        return (iv.lo > 0) | (iv.hi < 0)


def _fails(kind: str, iv: Interval) -> np.ndarray:
    """Where the enclosure shows the condition false on the *whole* box."""
    with np.errstate(invalid="ignore"):
        if kind == "sqrt":
            return iv.hi < 0
        return (iv.lo == 0) & (iv.hi == 0)


def _need(kind: str) -> str:
    return "≥ 0" if kind == "sqrt" else "≠ 0"


class _Exact(E.NumberOps):
    """Exact rational interpretation of a transcendental-free expression (a corner value)."""

    const = staticmethod(lambda v: Fraction(v))


def _rational(e: E.Expr) -> bool:
    return not any(n.op in _TRANSCENDENTAL for n in E.postorder(e))


def _exact_value(e: E.Expr, names: Sequence[str], point: Sequence[Fraction]) -> Fraction | None:
    """``e(point)`` exactly, or None where an inner division is by 0."""
    try:
        return E.evaluate(e, dict(zip(names, point)), _Exact)
    except ZeroDivisionError:
        return None


def _float_env(names, lo, hi) -> dict:
    return {x: Interval(lo[..., j], hi[..., j]) for j, x in enumerate(names)}


def _outward(qs: Sequence[Fraction]) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = zip(*(fraction_bounds(q) for q in qs))
    return np.array(lo, dtype=float), np.array(hi, dtype=float)


# -- refining the cells the natural test leaves open -------------------------------------------
class _Failure(Exception):
    """A condition that fails (``witness``: a point, or None) or cannot be shown on a box."""

    def __init__(self, box: int, witness: str | None, shown_false: bool):
        super().__init__(witness)
        self.box, self.witness, self.shown_false = box, witness, shown_false


def _fmt_point(names, point) -> str:
    return "(" + ", ".join(f"{x} = {float(p)!r}" for x, p in zip(names, point)) + ")"


def _refine(arg: E.Expr, kind: str, names: list[str],
            boxes: list[tuple[list[Fraction], list[Fraction]]]) -> None:
    """Decide the condition on every rational box (steps 2–3 of the module docstring); raise
    :class:`_Failure` with the index of the first box (of ``boxes``) on which it fails or is
    not shown."""
    used = [j for j, x in enumerate(names) if x in E.variables(arg)]
    grads = {j: E.diff(arg, names[j]) for j in used}
    exact = _rational(arg)
    # (box, origin) pairs: origin is the index of the original box a piece came from
    level: list[tuple[list[Fraction], list[Fraction], int]] = [(lo, hi, i)
                                                                for i, (lo, hi) in enumerate(boxes)]
    for depth in range(REFINE_DEPTH + 1):
        if not level:
            return
        if len(level) > REFINE_MAX_BOXES:
            raise _Failure(min(o for _, _, o in level), None, False)
        lo_f = np.array([_outward(lo)[0] for lo, _, _ in level])
        hi_f = np.array([_outward(hi)[1] for _, hi, _ in level])
        env = _float_env(names, lo_f, hi_f)
        memo: dict = {}
        iv = E.evaluate(arg, env, IntervalOps, memo)
        ok = np.broadcast_to(_holds(kind, iv), (len(level),))
        bad = np.broadcast_to(_fails(kind, iv), (len(level),))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            part = None if depth == 0 else (
                f"it is {'negative' if kind == 'sqrt' else '0'} on the part "
                + " × ".join(f"[{float(a):.6g}, {float(b):.6g}]"
                             for a, b in zip(level[i][0], level[i][1])) + " of the cell")
            raise _Failure(level[i][2], part, True)
        g = {j: E.evaluate(grads[j], env, IntervalOps, memo) for j in used}
        inc = {j: np.broadcast_to(g[j].lo >= 0, (len(level),)) for j in used}
        dec = {j: np.broadcast_to(g[j].hi <= 0, (len(level),)) for j in used}
        nxt = []
        failures: list[tuple[int, str | None, bool]] = []
        for b, (lo, hi, origin) in enumerate(level):
            if ok[b]:
                continue
            fixed = [j for j in used if inc[j][b] or dec[j][b]]
            if len(fixed) == len(used):
                verdict = _at_corners(arg, kind, names, lo, hi, used, inc, dec, b, exact)
                if verdict is True:
                    continue
                if isinstance(verdict, str):     # shown false, with a witness
                    failures.append((origin, verdict, True))
                    continue
            if depth == REFINE_DEPTH:
                failures.append((origin, None, False))
                continue
            free = [j for j in used if j not in fixed] or used
            d = max(free, key=lambda j: hi[j] - lo[j])
            mid = (lo[d] + hi[d]) / 2
            l2, h2 = list(lo), list(hi)
            h2[d] = mid
            nxt.append((l2, h2, origin))
            l3, h3 = list(lo), list(hi)
            l3[d] = mid
            nxt.append((l3, h3, origin))
        if failures:
            origin, witness, shown = min(failures, key=lambda f: (f[0], not f[2]))
            raise _Failure(origin, witness, shown)
        level = nxt


def _at_corners(arg, kind, names, lo, hi, used, inc, dec, b, exact) -> bool | str | None:
    """The monotone-extremes test on one box: True (holds), a witness text (fails), or None
    (not decided). The argument is monotone in every variable it uses, so its minimum is at
    the corner with each variable at its low end where increasing, high end where
    decreasing (and the maximum at the opposite corner)."""
    pmin = [lo[j] if (j in inc and inc[j][b]) else hi[j] if j in used else lo[j]
            for j in range(len(names))]
    pmax = [hi[j] if (j in inc and inc[j][b]) else lo[j] if j in used else lo[j]
            for j in range(len(names))]
    vals: list[tuple[Fraction | None, Fraction | None]] = []
    for p in (pmin, pmax):
        if exact:
            v = _exact_value(arg, names, p)
            if v is None:
                return None
            vals.append((v, v))
        else:
            plo, phi_ = _outward(p)
            iv = E.evaluate(arg, _float_env(names, plo, phi_), IntervalOps)
            vals.append((Fraction(float(iv.lo)) if np.isfinite(iv.lo) else None,
                         Fraction(float(iv.hi)) if np.isfinite(iv.hi) else None))
    (mn_lo, mn_hi), (mx_lo, mx_hi) = vals
    if kind == "sqrt":
        if mn_lo is not None and mn_lo >= 0:
            return True
        if mn_hi is not None and mn_hi < 0:
            return f"its value at {_fmt_point(names, pmin)} is {float(mn_hi):.6g} < 0"
        return None
    if (mn_lo is not None and mn_lo > 0) or (mx_hi is not None and mx_hi < 0):
        return True
    if mn_hi is not None and mx_lo is not None and mn_hi <= 0 <= mx_lo:
        if mn_hi == 0 and exact:
            return f"it is 0 at {_fmt_point(names, pmin)}"
        if mx_lo == 0 and exact:
            return f"it is 0 at {_fmt_point(names, pmax)}"
        return (f"it changes sign between {_fmt_point(names, pmin)} and "
                f"{_fmt_point(names, pmax)}, so it is 0 in between")
    return None


# -- the check -----------------------------------------------------------------------------------
def _cell_text(grid: Grid, cell: int) -> str:
    idx = grid.unflat(np.array([cell]))[0]
    parts = [f"[{float(grid.line(d, int(i))):.6g}, {float(grid.line(d, int(i) + 1)):.6g}]"
             for d, i in enumerate(idx)]
    return f"cell {cell} ({' × '.join(parts)})"


def _input_text(system: System, k: int) -> str:
    u = system.inputs[k]
    if len(system.inputs) == 1 and not u:
        return "the (only) input"
    return f"input {k} {[float(v) for v in u]}"


def _rational_box(grid: Grid, cell: int) -> tuple[list[Fraction], list[Fraction]]:
    idx = grid.unflat(np.array([cell]))[0]
    return ([grid.line(d, int(i)) for d, i in enumerate(idx)],
            [grid.line(d, int(i) + 1) for d, i in enumerate(idx)])


def check_nondegenerate(system: System, valid: np.ndarray | None = None,
                        b_over: np.ndarray | None = None) -> None:
    """Refuse a spec that leaves nothing to synthesise, with the real reason: the obstacles
    remove every cell, or every cell that meets the target is removed (SPEC §2)."""
    valid = system.valid_mask() if valid is None else valid
    if not valid.any():
        raise SpecError("obstacles", f"the obstacles remove every cell of the working region "
                        f"(grid {list(system.grid.n)}): no state is left",
                        "shrink or remove an obstacle")
    if system.target is None:     # an ω-regular spec (SPEC §11): labels, no target
        return
    if b_over is None:
        b_over = system.target_masks()[1]
    if not (b_over & valid).any():
        raise SpecError("target", "every cell that meets the target lies in an obstacle: the "
                        "target can never be visited", "move the target or the obstacles")


def check(system: System, valid: np.ndarray | None = None) -> None:
    """Refuse a degenerate spec (:func:`check_nondegenerate`) and dynamics that are not defined
    — or not finite — on every closed state cell for every input (the module docstring). The
    one call :func:`satsynth.abstraction.abstract` makes before any Φ."""
    grid = system.grid
    valid = system.valid_mask() if valid is None else valid
    check_nondegenerate(system, valid)
    names = system.state_names
    row = grid.size // grid.n[-1]
    rows = max(1, _SLAB_ELEMENTS // row)
    for k, fs in enumerate(system.dynamics):
        ops = [partial_operations(f) for f in fs]
        for r0 in range(0, grid.n[-1], rows):
            r1 = min(grid.n[-1], r0 + rows)
            shape = (r1 - r0,) + tuple(reversed(grid.n))[1:]
            v_slab = valid[r0 * row:r1 * row].reshape(shape)
            if not v_slab.any():
                continue
            lo, hi = slab_vars(grid, r0, r1)
            env = {x: Interval(lo[j], hi[j]) for j, x in enumerate(names)}
            memo: dict = {}
            with np.errstate(all="ignore"):
                values = [E.evaluate(f, env, IntervalOps, memo) for f in fs]
            for i, f in enumerate(fs):
                for node, kind, arg in ops[i]:
                    iv = memo[arg]
                    open_ = v_slab & ~np.broadcast_to(_holds(kind, iv), shape)
                    if open_.any():
                        cells = r0 * row + np.flatnonzero(open_)
                        _decide_cells(system, k, i, f, node, kind, arg, cells)
            for i, (f, v) in enumerate(zip(fs, values)):
                with np.errstate(invalid="ignore"):
                    fin = np.isfinite(v.lo) & np.isfinite(v.hi)
                bad = v_slab & ~np.broadcast_to(fin, shape)
                if bad.any():
                    cell = int(r0 * row + np.flatnonzero(bad)[0])
                    j = np.unravel_index(cell - r0 * row, shape)
                    b_lo = float(np.broadcast_to(v.lo, shape)[j])
                    b_hi = float(np.broadcast_to(v.hi, shape)[j])
                    raise SpecError(f"dynamics.x{i + 1}", f"{_short(f)} is not finite on "
                                    f"{_cell_text(grid, cell)} for {_input_text(system, k)}: "
                                    f"its enclosure is [{b_lo:g}, {b_hi:g}] (it overflows "
                                    "double precision, or a denominator comes too close to 0)",
                                    "f must be finite on the whole working region (SPEC §3): "
                                    "rescale the dynamics or shrink the region")


def _short(e: E.Expr, limit: int = 120) -> str:
    t = E.to_text(e)
    return t if len(t) <= limit else t[:limit] + "..."


def _decide_cells(system: System, k: int, i: int, f: E.Expr, node: E.Expr, kind: str,
                  arg: E.Expr, cells: np.ndarray) -> None:
    """Refine the open cells of one condition; raise the SpecError for the first that fails."""
    grid = system.grid
    names = system.state_names
    for start in range(0, len(cells), REFINE_MAX_BOXES):
        chunk = cells[start:start + REFINE_MAX_BOXES]
        boxes = [_rational_box(grid, int(c)) for c in chunk]
        try:
            _refine(arg, kind, names, boxes)
        except _Failure as exc:
            cell = int(chunk[exc.box])
            what = {"sqrt": f"the argument of {_short(node)}",
                    "div": f"the denominator of {_short(node)}",
                    "pow": f"the base of {_short(node)}"}[kind]
            if exc.shown_false:
                how = f"{what} must be {_need(kind)}, but " + (
                    exc.witness or f"it is {'negative' if kind == 'sqrt' else '0'} on the whole cell")
            else:
                how = (f"{what} cannot be shown {_need(kind)} on the whole cell (interval "
                       "arithmetic, exact values at monotone extremes and bisection did not "
                       "decide it)")
            raise SpecError(f"dynamics.x{i + 1}", f"{_short(f)} is not defined on "
                            f"{_cell_text(grid, cell)} for {_input_text(system, k)}: {how}",
                            "f must be defined on the whole working region (SPEC §3): change "
                            "the dynamics, the region or the obstacles") from None


__all__ = ["check", "check_nondegenerate", "partial_operations", "REFINE_DEPTH",
           "REFINE_MAX_BOXES"]
