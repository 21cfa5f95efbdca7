"""A stochastic control system s⁺ = f(s, u) + w (SPEC §1) and its validation.

Build one in Python with :func:`make_system` (dynamics as a function ``f(x, u)`` traced into
expressions, or as expression strings) or from a TOML file with :func:`satsynth.load` (:mod:`satsynth.model.spec`).
Either way every field is checked here and a bad one raises :class:`SpecError` naming it.
"""
from __future__ import annotations

import itertools
import math
import sys
from dataclasses import dataclass, field, replace
from fractions import Fraction
from functools import cached_property
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from . import expr as E
from . import parse as P
from ..errors import SpecError
from .automata.hoa import check_aps
from .automata.parity import ParityAutomaton
from .grid import Grid
from .literals import exact_decimal, show_number
from .noise import NoiseModel, make_noise, uniform

Box = tuple[tuple[Fraction, ...], tuple[Fraction, ...]]


@dataclass(frozen=True)
class OmegaSpec:
    """An ω-regular specification (SPEC §11): the deterministic parity automaton and the labels
    of its atomic propositions, sorted by name. On a system a label is a tuple of closed boxes
    inside the region (as given, of positive volume; on a periodic dimension the pieces of
    :func:`wrap_label_box`, seam points included); on a finite abstraction a tuple of the
    names of the cells where the proposition holds. ``origin`` says how the automaton was given
    (``automaton = "FILE"`` or ``ltl = "..."``): a description, not part of the identity."""

    automaton: ParityAutomaton
    labels: tuple[tuple[str, tuple], ...]
    origin: str = field(default="", compare=False)

    def label_map(self) -> dict[str, tuple]:
        """proposition → its boxes (a system) or cell names (a finite abstraction)."""
        return dict(self.labels)


@dataclass(frozen=True)
class System:
    """Everything the abstraction needs, with exact rational geometry.

    ``dynamics[k]`` is the list of n expressions of ``f(·, inputs[k])`` over ``x1..xn`` (inputs
    and parameters already substituted).
    """

    name: str
    region: Box
    eta: tuple[Fraction, ...]
    periodic: tuple[bool, ...]
    obstacles: tuple[Box, ...]
    inputs: tuple[tuple[Fraction, ...], ...]
    noise: Box
    noise_under: Box
    target: Box | None
    dynamics: tuple[tuple[E.Expr, ...], ...]
    source: Mapping[str, Any] = field(default_factory=dict, compare=False)
    density: NoiseModel | None = None     # the noise density on D (SPEC §9); None: uniform
    #: the ω-regular specification of ``[labels]``/``[spec]`` (SPEC §11); None: Büchi on target
    omega: OmegaSpec | None = None

    @property
    def noise_model(self) -> NoiseModel:
        """The declared noise density on D (``uniform`` unless ``[noise] density`` says)."""
        return self.density if self.density is not None else uniform(self.noise)

    @property
    def dim(self) -> int:
        return len(self.eta)

    @property
    def state_names(self) -> list[str]:
        return [f"x{i + 1}" for i in range(self.dim)]

    @cached_property
    def grid(self) -> Grid:
        return Grid.from_eta(self.region[0], self.region[1], self.eta, self.periodic)

    def with_eta(self, eta: Sequence[Any]) -> "System":
        """The same system on another grid (``--eta``); one value applies to every dimension."""
        eta = [exact_decimal(e, "--eta") if isinstance(e, str) else
               E.decimal_fraction(e, "--eta") for e in eta]   # the option's text: exact
        if len(eta) == 1:
            eta = eta * self.dim
        if len(eta) != self.dim:
            raise SpecError("--eta", f"{len(eta)} values for a {self.dim}-dimensional state",
                            f"give one value or {self.dim}")
        for d, e in enumerate(eta):
            if e <= 0:
                raise SpecError("--eta", f"η = {float(e)} is not positive", "give a positive size")
        _eta_fits(eta, self.region, "--eta")
        new = replace(self, eta=tuple(eta))
        new.__dict__.pop("grid", None)
        return new

    # -- derived cell sets (SPEC §2) -------------------------------------------------------
    def removed_mask(self) -> np.ndarray:
        """Cells whose interior meets an obstacle: not states, they belong to φ."""
        g = self.grid
        m = np.zeros(g.size, dtype=bool)
        for lo, hi in self.obstacles:
            ranges = [g.overlap_exact(a, b, d)[:2] for d, (a, b) in enumerate(zip(lo, hi))]
            m |= g.box_mask(ranges)
        return m

    def valid_mask(self) -> np.ndarray:
        return ~self.removed_mask()

    def target_masks(self) -> tuple[np.ndarray, np.ndarray]:
        """(B̲, B̄): cells whose closure lies inside B, cells whose closure meets B (both
        empty without a target: an ω-regular spec, SPEC §11)."""
        g = self.grid
        if self.target is None:
            empty = np.zeros(g.size, dtype=bool)
            return empty, empty.copy()
        lo, hi = self.target
        under = g.box_mask([g.inside_exact(a, b, d) for d, (a, b) in enumerate(zip(lo, hi))])
        # a closure meets B across a periodic seam too (lo ≡ hi): the same pieces as a label's
        over = np.zeros(g.size, dtype=bool)
        for plo, phi in wrap_label_box(self.target, self.region, self.periodic):
            over |= g.box_mask([g.meet_closed_exact(a, b, d)
                                for d, (a, b) in enumerate(zip(plo, phi))])
        valid = self.valid_mask()
        return under & valid, over & valid

    def f_float(self, k: int, states: np.ndarray) -> np.ndarray:
        """f(s, inputs[k]) in floats for an array of states ``(..., n)``."""
        s = np.asarray(states, dtype=float)
        env = {f"x{i + 1}": s[..., i] for i in range(self.dim)}
        out = [np.broadcast_to(np.asarray(E.evaluate(e, env, E.FloatOps), dtype=float),
                               s.shape[:-1]) for e in self.dynamics[k]]
        return np.stack(out, axis=-1)


def _box(value: Any, n: int, field_: str, params: Mapping[str, Fraction]) -> Box:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise SpecError(field_, f"expected [lo, hi] (two lists of {n} numbers), got {value!r}",
                        f"write {field_} = {{ lo = [...], hi = [...] }}") from None
    lo = _vector(lo, n, f"{field_}.lo", params)
    hi = _vector(hi, n, f"{field_}.hi", params)
    for d, (a, b) in enumerate(zip(lo, hi)):   # (issue 19 E2: ±1e308 is finite, 2e308 is not)
        if abs(b - a) > _FLOAT_MAX:
            raise SpecError(f"{field_}", f"its width in dimension {d}, {float(b):g} − "
                            f"({float(a):g}), overflows a double (at most {float(_FLOAT_MAX):.4g})",
                            "give a narrower box")
    return lo, hi


_FLOAT_MAX = Fraction(sys.float_info.max)


def _vector(value: Any, n: int | None, field_: str, params: Mapping[str, Fraction]
            ) -> tuple[Fraction, ...]:
    if isinstance(value, np.ndarray):     # the Python API: numpy vectors are vectors
        value = value.tolist() if value.ndim else [value.item()]
    if isinstance(value, (str, int, float, Fraction, np.number)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, (list, tuple)):
        raise SpecError(field_, f"expected a list of numbers, got {value!r}", "write [a, b, ...]")
    out = tuple(P.eval_constant(v, f"{field_}[{i}]", params) for i, v in enumerate(value))
    if n is not None and len(out) != n:
        raise SpecError(field_, f"has {len(out)} entries, expected {n}",
                        f"give one entry per state dimension ({n})")
    return out


#: more cells than this (2^62) is not a grid any memory holds: refused before any estimate
MAX_PLAUSIBLE_CELLS = 1 << 62


def _eta_fits(eta: Sequence[Fraction], region: Box, field_: str) -> None:
    """Refuse a cell size larger than the working region (one cell that sticks out of it is
    no grid: SPEC §2)."""
    for d, (e, a, b) in enumerate(zip(eta, region[0], region[1])):
        if e > b - a:
            where = field_ if field_ == "--eta" else f"{field_}[{d}]"
            raise SpecError(where, f"η = {float(e):g} is larger than the working region in "
                            f"dimension {d} (width {float(b - a):g})",
                            f"give a cell size of at most {float(b - a):g}")
    cells = 1
    for e, a, b in zip(eta, region[0], region[1]):
        cells *= max(1, int((b - a) / e))
    if cells > MAX_PLAUSIBLE_CELLS:   # (exact η: 1e-400 is no longer 0) — before any estimate
        where = field_
        raise SpecError(where, f"η = [{', '.join(show_number(e) for e in eta)}] gives about 10^"
                        f"{len(str(cells)) - 1} cells, more than any computer holds",
                        "give a coarser cell size")


def _contains(outer: Box, inner: Box) -> bool:
    """Whether the closed box ``outer`` contains the closed box ``inner``."""
    return all(oa <= ia and ib <= ob for oa, ob, ia, ib in
               zip(outer[0], outer[1], inner[0], inner[1]))


def _inside(box: Box, region: Box, field_: str, what: str):
    for d, (a, b, ra, rb) in enumerate(zip(box[0], box[1], region[0], region[1])):
        if a > b:
            raise SpecError(f"{field_}.lo[{d}]", f"lo = {float(a)} is above hi = {float(b)}",
                            "give lo <= hi")
        if a < ra or b > rb:
            where = "reaches outside" if a < rb and b > ra else "is outside"
            raise SpecError(field_, f"the {what} [{float(a)}, {float(b)}] in dimension {d} "
                            f"{where} the working region [{float(ra)}, {float(rb)}]",
                            f"keep the {what} within [{float(ra)}, {float(rb)}] in dimension "
                            f"{d}, or enlarge region")


#: the most state dimensions: the abstraction puts each on its own array axis, and numpy's
#: broadcasting (``np.broadcast_shapes``, its legacy iterators) handles at most 32
MAX_DIM = 32


def make_system(*, region, eta, inputs, noise, target, dynamics, obstacles=(), periodic=(),
                noise_under=None, params: Mapping[str, Any] | None = None, name: str = "system",
                source: Mapping[str, Any] | None = None, density: str = "uniform",
                sigma=None, labels: Mapping[str, Any] | None = None,
                automaton: ParityAutomaton | None = None, spec_origin: str = "") -> System:
    """Validate and build a :class:`System` (the Python API).

    ``region``, ``noise``, ``target`` and each obstacle are ``(lo, hi)`` pairs of vectors;
    ``eta`` is one number or one per dimension; ``inputs`` a list of input vectors (an
    autonomous system has one, e.g. ``[[]]`` or ``[[0]]``); ``periodic`` lists the dimensions
    (0-based) that wrap; ``dynamics`` is either a function ``f(x, u)`` returning n expressions
    (``x`` symbolic, ``u`` a tuple of floats) or a list of n expression strings over
    ``x1..xn``, ``u1..um`` and ``params``. ``density`` (``"uniform"`` or
    ``"truncated-normal"``) and ``sigma`` (one σ per dimension, truncated-normal only) declare
    the noise density on ``noise`` for the quantitative step (SPEC §9). ``labels`` (name →
    one box ``(lo, hi)`` / ``{"lo", "hi"}`` or a list of them) and ``automaton`` give an
    ω-regular specification instead of the target (SPEC §11; exactly one of ``target`` and
    ``automaton``).
    """
    if params is not None and not isinstance(params, Mapping):
        raise SpecError("parameters", f"expected a table of names and numbers, got {params!r}",
                        "write [parameters] with lines such as tau = 0.1")
    evaluated: dict[str, Fraction] = {}
    for k, v in (params or {}).items():   # in order: a parameter may use those above it
        k = str(k)
        if k in E.FUNCTIONS or k in E.NAMED_CONSTANTS or k.startswith(("x", "u")) and k[1:].isdigit():
            raise SpecError(f"parameters.{k}", "this name is reserved", "rename the parameter")
        evaluated[k] = P.eval_constant(v, f"parameters.{k}", evaluated)
    params = evaluated
    region = _box(region, None or _len_of(region, "region"), "region", params)
    n = len(region[0])
    if n > MAX_DIM:   # (issue 19 D2)
        raise SpecError("region", f"{n} state dimensions: satsynth handles at most {MAX_DIM} "
                        "(each dimension is an array axis, and numpy broadcasts at most "
                        f"{MAX_DIM})", f"give at most {MAX_DIM} dimensions")
    for d, (a, b) in enumerate(zip(*region)):
        if b <= a:
            raise SpecError(f"region.hi[{d}]", f"hi = {float(b)} is not above lo = {float(a)}",
                            "give lo < hi in every dimension")
    eta_v = _vector(eta, None, "grid.eta", params)
    if len(eta_v) == 1:
        eta_v = eta_v * n
    if len(eta_v) != n:
        raise SpecError("grid.eta", f"has {len(eta_v)} entries for a {n}-dimensional state",
                        f"give one value or {n}")
    for d, e in enumerate(eta_v):
        if e <= 0:
            raise SpecError(f"grid.eta[{d}]", f"η = {float(e)} is not positive",
                            "give a positive cell size")
    _eta_fits(eta_v, region, "grid.eta")
    per = [False] * n
    for p in periodic:
        if isinstance(p, bool) or not isinstance(p, int) or not 0 <= p < n:
            raise SpecError("region.periodic", f"{p!r} is not a dimension index 0..{n - 1}",
                            "list the 0-based indices of the dimensions that wrap")
        per[p] = True
    obstacles_b = []
    for i, ob in enumerate(obstacles):
        box = _box(ob, n, f"obstacles[{i}]", params)
        if _contains(box, region):
            raise SpecError(f"obstacles[{i}]", "the obstacle covers the whole working region: "
                            "no state is left", "shrink the obstacle or enlarge region")
        _inside(box, region, f"obstacles[{i}]", "obstacle")
        obstacles_b.append(box)
    if isinstance(inputs, np.ndarray):
        inputs = list(inputs)
    if not isinstance(inputs, (list, tuple)):
        raise SpecError("inputs", f"expected a list of input vectors, got {inputs!r}",
                        "give a list such as [[0.2, 0], [0, 0.2]] (or [[]] when autonomous)")
    if len(inputs) == 0:
        raise SpecError("inputs", "the input list is empty",
                        "give at least one input vector (an autonomous system has one, e.g. [[]])")
    ins = [_vector(u, None, f"inputs[{i}]", params) for i, u in enumerate(inputs)]
    m = len(ins[0])
    for i, u in enumerate(ins):
        if len(u) != m:
            raise SpecError(f"inputs[{i}]", f"has {len(u)} components, inputs[0] has {m}",
                            "give every input vector the same arity")
    if len(set(ins)) != len(ins):
        raise SpecError("inputs", "an input vector is listed twice", "remove the duplicate")
    noise_b = _box(noise, n, "noise", params)
    for d, (a, b) in enumerate(zip(*noise_b)):
        if a >= b:
            raise SpecError(f"noise.lo[{d}]", f"the noise box is inverted or flat: [{float(a)}, "
                            f"{float(b)}]", "give lo < hi (the noise density is positive on D)")
    if noise_under is None:
        nu = noise_b
    else:
        nu = _box(noise_under, n, "noise_under", params)
        for d in range(n):
            if not (noise_b[0][d] <= nu[0][d] <= nu[1][d] <= noise_b[1][d]):
                raise SpecError("noise_under", f"dimension {d} is not inside the noise box",
                                "give a sub-box of noise on which the density is positive")
    noise_m = make_noise(noise_b, density, sigma,
                         convert=lambda v, f: P.eval_constant(v, f, params))
    omega = _omega(labels, automaton, spec_origin, target, n, region, params, per)
    target_b = None if target is None else _box(target, n, "target", params)
    if target_b is not None:
        _inside(target_b, region, "target", "target")
        for d, (a, b) in enumerate(zip(*target_b)):
            if a == b:   # a null set: noise with a density visits it with probability 0, and
                # no cell lies inside it at any η (B̲ is empty however fine the grid)
                raise SpecError(f"target.lo[{d}]/target.hi[{d}]", f"the target has zero width "
                                f"in dimension {d} (lo = hi = {show_number(a)}): a box of zero "
                                "volume is never visited almost surely, at any --eta",
                                "give the box positive width in every dimension")
    for i, ob in enumerate(obstacles_b if target_b is not None else ()):
        # a target of positive volume inside an obstacle: only its boundary, a null set that
        # noise with a density reaches with probability 0, is not the sink
        if target_b is not None and _contains(ob, target_b) and \
                all(a < b for a, b in zip(*target_b)):
            raise SpecError("target", f"the target lies inside obstacles[{i}]: it is part of "
                            "the sink and can never be visited", "move the target or the obstacle")

    names = [f"x{i + 1}" for i in range(n)]
    unames = [f"u{j + 1}" for j in range(m)]
    if callable(dynamics):
        dyn = [tuple(P.trace(dynamics, n, u)) for u in ins]
        for traced in dyn:
            for i, f_i in enumerate(traced):
                extra = E.variables(f_i) - set(names)
                if extra:
                    raise SpecError(f"dynamics.x{i + 1}", f"unknown variables {sorted(extra)}",
                                    f"use x1..x{n}")
    else:
        if isinstance(dynamics, Mapping):
            missing = [x for x in names if x not in dynamics]
            if missing:
                raise SpecError(f"dynamics.{missing[0]}", "missing",
                                f"give one expression for each of {names}")
            unknown = [k for k in dynamics if k not in names]
            if unknown:
                raise SpecError(f"dynamics.{unknown[0]}", "is not a state variable",
                                f"the state variables are {names}")
            texts = [dynamics[x] for x in names]
        else:
            texts = list(dynamics)
            if len(texts) != n:
                raise SpecError("dynamics", f"{len(texts)} expressions for {n} state variables",
                                "give one expression per state dimension")
        parsed = [P.parse(t, names + unames + list(params), f"dynamics.x{i + 1}")
                  for i, t in enumerate(texts)]
        dyn = []
        for k_in, u in enumerate(ins):
            env: dict[str, Any] = dict(params)
            env.update({f"u{j + 1}": u[j] for j in range(m)})
            fs: list[E.Expr] = []
            for i, parsed_i in enumerate(parsed):
                try:
                    s = E.substitute(parsed_i, env)
                except SpecError as exc:
                    raise SpecError(f"dynamics.x{i + 1}", f"{exc.problem} for input {k_in} "
                                    f"{[float(v) for v in u]}", exc.fix) from None
                extra = E.variables(s) - set(names)
                if extra:
                    raise SpecError(f"dynamics.x{i + 1}", f"unknown variables {sorted(extra)}",
                                    f"use {names + unames} or declare parameters")
                if any(nd.op == "if" for nd in E.postorder(s)):
                    raise SpecError(f"dynamics.x{i + 1}", "a condition depends on the state",
                                    "branch only on inputs and parameters")
                fs.append(s)
            dyn.append(tuple(fs))
    return System(name=name, region=region, eta=tuple(eta_v), periodic=tuple(per),
                  obstacles=tuple(obstacles_b), inputs=tuple(ins), noise=noise_b,
                  noise_under=nu, target=target_b, dynamics=tuple(dyn),
                  source=dict(source or {}),
                  density=None if noise_m.density == "uniform" else noise_m, omega=omega)


def _label_boxes(name: str, value: Any, n: int, region: Box,
                 params: Mapping[str, Fraction], periodic: Sequence[bool]) -> tuple[Box, ...]:
    """One ``[labels]`` entry: a box or a list of boxes, each exact, of positive volume and
    inside the region (SPEC §11 "Labels") — on a periodic dimension in any period and across
    the seam, each box then taken as its pieces inside the region (:func:`wrap_label_box`)."""
    where = f"labels.{name}"
    items = value if isinstance(value, (list, tuple)) and value and \
        all(isinstance(v, Mapping) for v in value) else [value]
    if isinstance(value, (list, tuple)) and not value:
        raise SpecError(where, "an empty list of boxes",
                        f"give {where} = {{ lo = [...], hi = [...] }} or a list of such boxes")
    boxes = []
    for k, item in enumerate(items):
        w = where if len(items) == 1 else f"{where}[{k}]"
        if isinstance(item, Mapping):
            extra = [key for key in item if key not in ("lo", "hi")]
            if extra or "lo" not in item or "hi" not in item:
                raise SpecError(w, f"a box needs exactly lo and hi (got {sorted(item)})",
                                f"write {where} = {{ lo = [...], hi = [...] }}")
            item = (item["lo"], item["hi"])
        box = _box(item, n, w, params)
        # inside the region; a periodic dimension wraps, so any interval is (lo <= hi still)
        bounds = tuple(tuple(box[k][d] if periodic[d] else region[k][d] for d in range(n))
                       for k in (0, 1))
        _inside(box, (bounds[0], bounds[1]), w, "label box")
        flat = [d for d, (a, b) in enumerate(zip(*box)) if not a < b]
        if flat:
            raise SpecError(w, f"the box has zero volume (lo = hi in dimension {flat[0]}): no "
                            "state of positive probability carries it",
                            "give lo < hi in every dimension")
        boxes.extend(wrap_label_box(box, region, periodic))
    return tuple(boxes)


def wrap_label_box(box: Box, region: Box, periodic: Sequence[bool]) -> list[Box]:
    """A closed label box as closed boxes inside the region whose union is the same set of
    states (SPEC §11 "Labels"; docs/spec-format.md), exactly: on a periodic dimension with
    period ``[lo, hi)`` an interval ``[a, b]`` means every angle ``≡ t (mod hi − lo)`` for some
    ``t ∈ [a, b]`` — shifted into the period, split in two where it crosses the seam, the whole
    period if ``b − a ≥ hi − lo``; and since ``lo`` and ``hi`` are one point of the circle, a
    piece holding one of them gets the other as a point piece ``[hi, hi]`` / ``[lo, lo]``, so
    that the cells on both sides of the seam, whose closures share it, may carry the label
    (a cell's closure decides). Non-periodic dimensions are kept as they are."""
    per_dim: list[list[tuple[Fraction, Fraction]]] = []
    for d, (a, b) in enumerate(zip(*box)):
        lo, hi = region[0][d], region[1][d]
        if not periodic[d]:
            per_dim.append([(a, b)])
            continue
        span = hi - lo
        if b - a >= span:
            per_dim.append([(lo, hi)])
            continue
        k = math.floor((a - lo) / span)
        a2, b2 = a - k * span, b - k * span                    # lo <= a2 < hi
        pieces = [(a2, b2)] if b2 <= hi else [(a2, hi), (lo, b2 - span)]
        ends = {e for piece in pieces for e in piece}
        if lo in ends and hi not in ends:
            pieces.append((hi, hi))
        if hi in ends and lo not in ends:
            pieces.append((lo, lo))
        per_dim.append(pieces)
    return [(tuple(p[0] for p in combo), tuple(p[1] for p in combo))
            for combo in itertools.product(*per_dim)]


def _omega(labels, automaton, origin: str, target, n: int, region: Box,
           params: Mapping[str, Fraction], periodic: Sequence[bool]) -> OmegaSpec | None:
    """The ω-regular part of a system (SPEC §11), checked: [spec] xor [target], every
    proposition of the automaton labelled."""
    if automaton is None:
        if target is None:
            raise SpecError("target", "missing", "add a [target] table (the Büchi target) or "
                            "a [spec] table with automaton = \"FILE.hoa\" or ltl = \"...\"")
        if labels:
            raise SpecError("labels", "[labels] without [spec]: nothing reads them",
                            "add a [spec] table, or drop [labels]")
        return None
    if target is not None:
        raise SpecError("spec", "both [spec] and [target] are given",
                        "drop [target] (write the target as a label, e.g. GF b) or drop [spec]")
    if labels is not None and not isinstance(labels, Mapping):
        raise SpecError("labels", f"expected a table, got {type(labels).__name__}",
                        "write [labels] with lines such as a = { lo = [...], hi = [...] }")
    got = {str(k): _label_boxes(str(k), v, n, region, params, periodic)
           for k, v in (labels or {}).items()}
    check_aps(automaton, got, "labels")
    return OmegaSpec(automaton, tuple(sorted(got.items())), origin)


def _len_of(box, field_):
    try:
        lo, hi = box
        lo = [lo] if isinstance(lo, (int, float, str, Fraction)) else lo
        return len(lo)
    except (TypeError, ValueError):
        raise SpecError(field_, f"expected [lo, hi], got {box!r}",
                        f"write {field_} = {{ lo = [...], hi = [...] }}") from None
