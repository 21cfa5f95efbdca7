"""Bounded resources, refused up front: the memory a run will need, estimated before anything
of that size is allocated (README, "Resource guards"; issue 10).

:func:`estimate` models the peak resident memory of one run — the abstraction's per-pair arrays
(index boxes, sink flags, Φ), the per-cell masks, the fixed points' iterates (whose number
grows with the grid's diameter) and what the backend builds — from the grid's cell count and
longest side, the number of inputs and the dimension, and with a ``[spec]`` (SPEC §11) the
automaton's |Q|: a product set is one base set per automaton state, so the per-cell terms
count |Q| times — and the explicit algebra's reverse adjacencies (:func:`reverse_bytes`),
which grow with the successor cells per pair, i.e. with (noise/η)^dim and the image size, not
with cells × inputs × dim²: they are bounded instead of modelled — the algebra books every one
it builds against a ledger of :data:`~satsynth.algebra.explicit_counts.REVERSE_PER_PAIR`
successor cells per pair and builds none past it (it pulls instead), and the estimate counts
that ledger (dubins η = 0.07 had built a 28M-cell one the model had no term for: 0.78 of the
peak). The constants are measured (``benchmarks/bench_memory.py``: peak RSS of whole
``satsynth run … --out`` CLI runs, each in a fresh child, of robot, Van der Pol and Dubins on
every backend at several η, up to 640,000 cells, and product runs) and rounded up: the model
over-estimates those runs by 1.1–2.7×, never under. :func:`check_memory` compares it with the
budget — ``--memory-limit``, or the memory the machine has available (:func:`available_memory`: ``MemAvailable`` plus this
process's own resident set, capped by a cgroup limit) — and refuses with the estimate and the
finest η that fits (:func:`fitting_eta`). An estimate that was too low and ends in a
:class:`MemoryError` anyway gets the same advice (:func:`memory_advice`).
"""
from __future__ import annotations

import math
import re
import resource
from fractions import Fraction
from pathlib import Path
from typing import Sequence

from ..abstraction.relation import SORT_SLICE
from ..algebra.explicit_counts import REVERSE_FLOOR, REVERSE_PER_PAIR
from ..errors import SpecError
from ..model.system import System

#: what every run holds regardless of its size: the interpreter, numpy, z3/pysat/CUDD
#: bindings, the slab buffers of the abstraction
BASE_BYTES = 100 << 20
#: per cell: validity and target masks, every set, the controller
PER_CELL = 100
#: per cell and per cell of the grid's longest side: the fixed points' iterates (the number of
#: inner iterations grows with the grid's diameter in cells; measured ≈ 0.5–0.7 bytes)
PER_CELL_DIAMETER = 0.75
#: per (cell, input) pair and squared dimension: index boxes (int32), sink flags, Φ (float64)
#: and the explicit backend's counters
PER_PAIR_DIM2 = 60
#: per pair, on top, for the backends that build formulas (AIG nodes, clauses, solver state)
PER_PAIR_SAT = 1500
#: per cell, for the reverse adjacencies: the index pointers of the (at most) four an algebra
#: holds, int64, and the counts of the one being built
PER_CELL_REVERSE = 48
#: per booked successor cell of a reverse adjacency: its int32 entry; and per sorted key while
#: one is built (:data:`~satsynth.abstraction.relation.SORT_SLICE` at a time): the int64 key
#: and its position, run starts and repeats
PER_REVERSE_EDGE = 4
PER_SORTED_KEY = 48
_SAT_BACKENDS = ("sat", "sat-qe")
_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}


def estimate(n_cells: int, n_inputs: int, dim: int, backends: Sequence[str] = ("explicit",),
             longest: int = 1, states: int = 1) -> int:
    """Estimated peak memory (bytes) of one run on a grid of ``n_cells`` cells whose longest
    side has ``longest`` cells (the most any of ``backends`` needs: they run one after
    another). ``states``: the automaton's |Q| of a spec with ``[spec]`` (SPEC §11) — a
    product set is one base set per automaton state, so every per-cell term (the sets, the
    fixed points' iterates, the controller with memory) counts |Q| times; the abstraction's
    per-pair arrays and relations are the base's, built once."""
    pairs = n_cells * n_inputs
    extra = PER_PAIR_SAT if any(b in _SAT_BACKENDS for b in backends) else 0
    return int(BASE_BYTES + max(1, states) * n_cells * (PER_CELL + PER_CELL_DIAMETER * longest)
               + pairs * (PER_PAIR_DIM2 * dim * dim + extra) + reverse_bytes(n_cells, pairs))


def reverse_bytes(n_cells: int, pairs: int) -> int:
    """The most the explicit algebra's reverse adjacencies take (counted for every backend):
    the successor cells its ledger lets it build
    (:func:`~satsynth.algebra.explicit_counts.ledger_for` — :data:`REVERSE_PER_PAIR` per pair,
    the number that does not grow with (noise/η)^dim: a relation with more is counted without
    a reverse instead), their index pointers and one build's temporaries."""
    booked = max(REVERSE_FLOOR, REVERSE_PER_PAIR * pairs)
    return (PER_REVERSE_EDGE * booked + PER_CELL_REVERSE * n_cells
            + PER_SORTED_KEY * min(SORT_SLICE, booked))


def automaton_states(system: System) -> int:
    """|Q| of the system's automaton (SPEC §11), 1 for a Büchi target."""
    return system.omega.automaton.n_states if system.omega is not None else 1


def _sides(system: System, eta: Sequence[Fraction]) -> list[int]:
    """The grid's cells per dimension at ``eta`` without building anything (SPEC §2)."""
    return [max(1, math.ceil((b - a) / e - Fraction(1, 10 ** 9)))
            for a, b, e in zip(system.region[0], system.region[1], eta)]


def _cells(system: System, eta: Sequence[Fraction]) -> int:
    return math.prod(_sides(system, eta))


def _estimate_at(system: System, eta: Sequence[Fraction], backends: Sequence[str]) -> int:
    sides = _sides(system, eta)
    return estimate(math.prod(sides), len(system.inputs), system.dim, backends, max(sides),
                    automaton_states(system))


def estimate_system(system: System, backends: Sequence[str] = ("explicit",)) -> int:
    """:func:`estimate` for a system on its grid (with its automaton's states)."""
    return _estimate_at(system, system.eta, backends)


def parse_size(text: str, option: str = "--memory-limit") -> int:
    """A size such as ``512M``, ``4G``, ``1.5GiB`` or ``100000`` (bytes; K, M, G, T are powers
    of 1024) as bytes."""
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][0-9]+)?)\s*([kKmMgGtT]?)(?:i?[bB])?\s*",
                     str(text))
    if not m:
        raise SpecError(option, f"{text!r} is not a size", "give e.g. 512M, 4G or 2.5GiB")
    n = float(m.group(1)) * _UNITS[m.group(2).lower()]
    if not math.isfinite(n) or n < 1:
        raise SpecError(option, f"{text!r} is not a positive size", "give e.g. 512M or 4G")
    return int(n)


def _meminfo_available() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _cgroup_free() -> int | None:
    try:
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit == "max":
            return None
        used = int(Path("/sys/fs/cgroup/memory.current").read_text().strip())
        return max(0, int(limit) - used)
    except (OSError, ValueError):
        return None


def available_memory() -> int | None:
    """The memory this process can grow to, or None when unknown: the machine's available
    memory (``MemAvailable``) and, under a cgroup limit, what is left of it — each plus what
    this process already holds."""
    own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    free = [v for v in (_meminfo_available(), _cgroup_free()) if v is not None]
    return min(free) + own if free else None


def fmt_bytes(n: float) -> str:
    """``3.6 TiB``-style size."""
    units = ("B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB", "ZiB", "YiB")
    for unit in units:
        if n < 1024 or unit == units[-1]:    # past YiB: 3 digits and an exponent
            return (f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}" if n < 1024
                    else f"{n:.3g} {unit}")
        n /= 1024
    return f"{n:.1f} {units[-1]}"


def _round_up(x: float) -> Fraction:
    """x rounded up to two significant digits (a cell size to advise)."""
    if x <= 0:
        return Fraction(0)
    e = math.floor(math.log10(x)) - 1
    q = Fraction(10) ** e
    return math.ceil(Fraction(x) / q) * q


def fitting_eta(system: System, budget: int, backends: Sequence[str] = ("explicit",)
                ) -> tuple[Fraction, ...] | None:
    """The finest η (the asked one scaled by one factor, rounded up to two digits) whose run
    fits in ``budget`` by :func:`estimate`; None when not even one cell per dimension fits."""
    widths = [b - a for a, b in zip(*system.region)]

    def fits(eta) -> bool:
        return _estimate_at(system, eta, backends) <= budget

    top = max(float(w / e) for w, e in zip(widths, system.eta))
    coarsest = [min(Fraction(w), e * Fraction(top)) for w, e in zip(widths, system.eta)]
    if not fits(coarsest):
        return None
    lo, hi = 1.0, max(1.0, top)        # scale factors: hi fits
    for _ in range(80):
        mid = math.sqrt(lo * hi)
        if fits([e * Fraction(mid) for e in system.eta]):
            hi = mid
        else:
            lo = mid
    eta = tuple(min(Fraction(w), _round_up(float(e) * hi)) for w, e in zip(widths, system.eta))
    if not fits(eta):   # rounding to two digits kept it fitting: scale up until it does
        eta = tuple(min(Fraction(w), e * 2) for w, e in zip(widths, eta))
    return eta


def memory_advice(system: System, budget: int | None, backends: Sequence[str] = ("explicit",)
                  ) -> str:
    """What to do: the finest η that fits the budget, or to raise it."""
    if budget is None:
        return "give a coarser --eta, or --memory-limit"
    eta = fitting_eta(system, budget, backends)
    if eta is None:
        return f"not even one cell per dimension fits in {fmt_bytes(budget)}: raise --memory-limit"
    shown = f"{float(eta[0]):g}" if len(set(eta)) == 1 else " ".join(f"{float(e):g}" for e in eta)
    return (f"give --eta {shown} or coarser ({_cells(system, eta):,} cells), or raise "
            "--memory-limit")


def check_memory(system: System, backends: Sequence[str] = ("explicit",),
                 limit: int | None = None, field_: str = "grid.eta") -> int:
    """Refuse a run whose estimated memory exceeds the budget (``limit`` or
    :func:`available_memory`), before anything of its size is allocated. Returns the budget
    (bytes; 0 when unknown)."""
    budget = limit if limit is not None else available_memory()
    if budget is None:
        return 0
    need = estimate_system(system, backends)
    if need > budget:
        cells, q = _cells(system, system.eta), automaton_states(system)
        states = f" × {q} automaton states" if system.omega is not None else ""
        raise SpecError(field_, f"the run needs about {fmt_bytes(need)} of memory ({cells:,} "
                        f"cells × {len(system.inputs)} input(s){states}), more than the "
                        f"{fmt_bytes(budget)} {'allowed' if limit else 'available'}",
                        memory_advice(system, budget, backends))
    return budget


def trajectory_bytes(steps: int, samples: int, dim: int) -> int:
    """Memory of ``samples`` simulated trajectories of ``steps`` steps (states, inputs, cells
    and flags per step)."""
    return (steps + 1) * max(samples, 1) * (16 * dim + 22)
