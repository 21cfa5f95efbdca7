"""HOA v1 in and out: any deterministic automaton with a parity-like acceptance condition, read
into the one :class:`~.parity.ParityAutomaton` form (SPEC §11 "Automaton").

* :func:`read_hoa` (text), :func:`read_hoa_file` (a path) — the reader;
* :func:`write_hoa` — the writer (state-based ``parity max even``), which :func:`read_hoa`
  reads back to the same automaton;
* :func:`check_aps` — every proposition of an automaton is a known label.

The acceptance condition is identified by the ``Acceptance:`` formula itself, by its truth
table over the sets seen infinitely often (``acc-name:`` is informative only): ``t``, ``f``,
parity min/max × even/odd over the declared sets, Büchi ``Inf(i)``, co-Büchi ``Fin(i)`` and
generalized Büchi ``Inf(i)&Inf(j)&…``. Anything else (Rabin, Streett, generic Emerson-Lei) is
refused. The conversion (SPEC §11): an edge's marks are the state's and its own; a priority is
taken from them in the file's convention; min→max by ``pri' = M − pri`` (M even), odd→even by
``pri' = pri + 1``; transition-based marks move onto the target state, giving states
``(q, colour)`` (and a round-robin counter for generalized Büchi); a missing edge goes to a
rejecting sink (priority 1). A file that is already state-based, complete and max-even keeps
its state numbers and priorities. The syntax lives in :mod:`.hoa_syntax` (why hand-written:
there).
"""
from __future__ import annotations

import os
import stat

import numpy as np

from ...errors import SpecError
from .hoa_syntax import FIX, Cursor, RawState, acceptance_expr, label_expr, parse_body, \
    split_header, tokenize
from .parity import MAX_APS, ParityAutomaton, parity_to_hoa

#: the largest HOA file read (bytes)
MAX_FILE_BYTES = 16 * 1024 * 1024
#: the most acceptance sets a condition may declare (its truth table has 2^k rows)
MAX_ACC_SETS = 16
#: the largest transition table built (states × valuations)
MAX_TABLE = 1 << 24

_KNOWN = {"HOA", "States", "Start", "AP", "Alias", "Acceptance", "acc-name", "tool", "name",
          "properties"}


def _truth_table(tree: tuple, k: int) -> np.ndarray:
    """The formula's value for every set S ⊆ {0..k−1} of marks seen infinitely often."""
    s = np.arange(1 << k)
    if tree[0] in ("t", "f"):
        return np.full(1 << k, tree[0] == "t")
    if tree[0] == "Inf":
        return (s >> tree[1] & 1).astype(bool)
    if tree[0] == "Fin":
        return ~(s >> tree[1] & 1).astype(bool)
    a, b = _truth_table(tree[1], k), _truth_table(tree[2], k)
    return a & b if tree[0] == "&" else a | b


def _parity_table(k: int, kind_max: bool, even: bool) -> np.ndarray:
    """``parity {max|min} {even|odd} k`` as a truth table (HOA: max ∅ = −1, min ∅ = k)."""
    out = np.zeros(1 << k, dtype=bool)
    for s in range(1 << k):
        if s == 0:
            p = -1 if kind_max else k      # HOA: max(∅) = −1, min(∅) = k
        else:
            p = s.bit_length() - 1 if kind_max else (s & -s).bit_length() - 1
        out[s] = (p % 2 == 0) == even
    return out


class Acceptance:
    """An identified acceptance condition: ``kind`` (a name), the sets it reads, and how a
    step's marks give a priority (:meth:`step`, with a memory for generalized Büchi)."""

    def __init__(self, kind: str, n_sets: int, sets: tuple[int, ...] = ()):
        self.kind = kind
        self.n_sets = n_sets
        self.sets = sets

    def init_memory(self) -> int:
        """The counter's start (generalized Büchi), 0 otherwise."""
        return 0

    def step(self, memory: int, marks: frozenset[int]) -> tuple[int, int]:
        """(memory', raw priority) of a step with these marks, before :meth:`finish`."""
        k, kind = self.n_sets, self.kind
        if kind == "t":
            return 0, 0
        if kind == "f":
            return 0, 1
        if kind == "Buchi":
            return 0, 2 if self.sets[0] in marks else 1
        if kind == "co-Buchi":
            return 0, 1 if self.sets[0] in marks else 0
        if kind == "generalized-Buchi":
            c = memory
            while c < len(self.sets) and self.sets[c] in marks:
                c += 1
            return (0, 2) if c == len(self.sets) else (c, 1)
        if kind.startswith("parity max"):
            return 0, max(marks) if marks else -1
        return 0, min(marks) if marks else k

    def finish(self, raw: np.ndarray) -> np.ndarray:
        """Raw priorities of the file's convention → max-even (SPEC §11)."""
        kind = self.kind
        if not kind.startswith("parity"):
            return raw
        if kind == "parity max even":
            return raw + 2 if raw.min() < 0 else raw
        if kind.startswith("parity min"):
            top = int(raw.max())
            raw = (top + top % 2) - raw
        if kind.endswith("odd"):
            raw = raw + 1
        return raw - (int(raw.min()) // 2) * 2


def _sets_of(tree: tuple, out: list[int]) -> None:
    if tree[0] in ("Inf", "Fin"):
        out.append(tree[1])
    for c in tree[1:]:
        if isinstance(c, tuple):
            _sets_of(c, out)


def identify_acceptance(tree: tuple, n_sets: int, acc_name: str, cur: Cursor,
                        line: int | None = None) -> Acceptance:
    """The condition the formula is, by its truth table; a SpecError (at ``line``) if none
    of ours."""
    if n_sets > MAX_ACC_SETS:
        raise cur.error(line, f"{n_sets} acceptance sets, more than {MAX_ACC_SETS}")
    sets: list[int] = []
    _sets_of(tree, sets)
    if any(i >= n_sets for i in sets):
        raise cur.error(line, f"the acceptance condition uses set {max(sets)}, but declares "
                        f"{n_sets} sets", f"use sets 0..{n_sets - 1}")
    table = _truth_table(tree, n_sets)
    if table.all():
        return Acceptance("t", n_sets)
    if not table.any():
        return Acceptance("f", n_sets)
    for kind_max in (True, False):
        for even in (True, False):
            if np.array_equal(table, _parity_table(n_sets, kind_max, even)):
                name = f"parity {'max' if kind_max else 'min'} {'even' if even else 'odd'}"
                return Acceptance(name, n_sets)
    s = np.arange(1 << n_sets)
    used = tuple(i for i in range(n_sets)
                 if not np.array_equal(table[s & ~(1 << i)], table[s | (1 << i)]))
    need = sum(1 << i for i in used)
    if np.array_equal(table, (s & need) == need):
        return Acceptance("Buchi" if len(used) == 1 else "generalized-Buchi", n_sets, used)
    if len(used) == 1 and np.array_equal(table, (s & need) == 0):
        return Acceptance("co-Buchi", n_sets, used)
    what = f"acc-name: {acc_name}" if acc_name else "generic Emerson-Lei"
    raise cur.error(line, f"the acceptance condition ({what}) is not parity, Büchi, "
                    "co-Büchi or generalized Büchi")


def _header(items, where: str) -> dict:
    """The header items we read, checked; unknown upper-case headers refused (HOA: they
    change the meaning), unknown lower-case ones ignored."""
    out: dict = {"start": [], "aliases": {}, "acc_name": ""}
    seen: set[str] = set()
    for tok, cur in items:
        name = tok.text
        if name not in _KNOWN:
            if name[0].isupper():
                raise cur.error(tok, f"unknown header {name}:", FIX)
            continue
        if name in seen and name not in ("Start", "Alias", "properties"):
            raise cur.error(tok, f"header {name}: is given twice", "give it once")
        seen.add(name)
        if name == "HOA":
            ver = cur.expect("ident", what="a version")
            if ver.text != "v1":
                raise cur.error(ver, f"HOA version {ver.text}", "write HOA v1")
        elif name == "States":
            out["states"] = cur.integer("a number of states")
        elif name == "Start":
            out["start"].append(cur.integer("a start state"))
            if cur.at("punct", "&"):
                raise cur.error(tok, "Start: with '&' (alternation): not a deterministic "
                                "automaton")
        elif name == "AP":
            n = cur.integer("the number of propositions")
            if n > MAX_APS:
                raise cur.error(tok, f"{n} atomic propositions, more than {MAX_APS}",
                                "use fewer propositions")
            aps: list[str] = []
            for _ in range(n):
                if cur.peek() is None:
                    raise cur.error(tok, f"AP: declares {n} propositions but lists {len(aps)} "
                                    "names", "give one quoted name for each, or the number of "
                                    "names given")
                aps.append(cur.expect("string", what="a quoted proposition name").text)
            out["aps"] = tuple(aps)
        elif name == "Alias":
            if "aps" not in out:
                raise cur.error(tok, "Alias: before AP:", "put AP: first")
            a = cur.expect("alias", what="an alias name @...").text
            out["aliases"][a] = label_expr(cur, len(out["aps"]), out["aliases"])
        elif name == "Acceptance":
            out["n_sets"] = cur.integer("the number of acceptance sets")
            out["acc"] = acceptance_expr(cur)
            out["acc_cur"] = cur
            out["acc_line"] = tok.line
        elif name == "acc-name":
            out["acc_name"] = " ".join(t.text for t in cur.tokens[cur.pos:cur.stop])
            cur.pos = cur.stop
        elif name in ("tool", "name", "properties"):
            cur.pos = cur.stop
        extra = cur.peek()
        if extra is not None:
            raise cur.error(extra, f"unexpected {extra.text!r} in {name}:", FIX)
    for need in ("aps", "acc"):
        if need not in out:
            hdr = {"aps": "AP:", "acc": "Acceptance:"}[need]
            raise SpecError(where, f"the header has no {hdr}", f"add {hdr} (HOA v1)")
    if len(out["start"]) != 1:
        raise SpecError(where, f"{len(out['start'])} Start: states; a deterministic automaton "
                        "has exactly one", FIX)
    return out


def _tables(states: list[RawState], n: int, n_aps: int, cur: Cursor):
    """dest[q, v] (−1: no edge); per state its edges as (edge, destination, valuations),
    the missing ones as edge −1; the marks of each edge (the state's and its own). Checks
    determinism and implicit labels."""
    size = 1 << n_aps
    if n * size > MAX_TABLE:
        raise cur.error(None, f"{n} states × {size} valuations is too large a table",
                        "reduce the automaton")
    dest = np.full((n, size), -1, dtype=np.int64)
    groups: list[list[tuple[int, int, np.ndarray]]] = [[] for _ in range(n)]
    marks: list[frozenset[int]] = []
    seen: set[int] = set()
    for st in states:
        if st.index >= n:
            raise cur.error(st.line, f"state {st.index}, but States: is {n}",
                            f"number states 0..{n - 1}")
        if st.index in seen:
            raise cur.error(st.line, f"state {st.index} is defined twice",
                            "define each state once")
        seen.add(st.index)
        implicit = [e.label is None for e in st.edges]
        if any(implicit) and not all(implicit):
            raise cur.error(st.line, f"state {st.index} mixes labelled and unlabelled edges",
                            "label every edge")
        if all(implicit) and st.edges and len(st.edges) != size:
            raise cur.error(st.line, f"state {st.index} has {len(st.edges)} implicitly "
                            f"labelled edges, not 2^{n_aps} = {size}", "label every edge")
        for i, e in enumerate(st.edges):
            if e.dest >= n:
                raise cur.error(e.line, f"an edge to state {e.dest}, but States: "
                                f"is {n}", f"use states 0..{n - 1}")
            lab = np.arange(size) == i if e.label is None else e.label
            if (lab & (dest[st.index] >= 0)).any():
                raise cur.error(e.line, f"state {st.index} has two edges whose labels "
                                "overlap: a nondeterministic automaton")
            dest[st.index, lab] = e.dest
            groups[st.index].append((len(marks), e.dest, np.flatnonzero(lab)))
            marks.append((st.marks or frozenset()) | e.marks)
    for q in range(n):
        missing = np.flatnonzero(dest[q] < 0)
        if missing.size:
            groups[q].append((-1, -1, missing))
    return dest, groups, marks


def read_hoa(text: str, where: str = "spec.automaton") -> ParityAutomaton:
    """The automaton of an HOA v1 text, converted to state-based max-even (SPEC §11)."""
    if not isinstance(text, str):
        raise SpecError(where, f"the automaton is a {type(text).__name__}, not text",
                        "give the HOA text as a string")
    try:
        return _read(text, where)
    except RecursionError:
        raise SpecError(where, "an expression is nested too deeply",
                        "use fewer parentheses") from None


def _read(text: str, where: str) -> ParityAutomaton:
    tokens = tokenize(text, where)
    items, body_start = split_header(tokens, where)
    hdr = _header(items, where)
    aps, n_sets = hdr["aps"], hdr["n_sets"]
    acc = identify_acceptance(hdr["acc"], n_sets, hdr["acc_name"], hdr["acc_cur"],
                              hdr["acc_line"])
    cur = Cursor(tokens, where, body_start)
    states = parse_body(cur, len(aps), n_sets, hdr["aliases"])
    n = hdr.get("states", max([s.index + 1 for s in states]
                              + [e.dest + 1 for s in states for e in s.edges]
                              + [hdr["start"][0] + 1]))
    if hdr["start"][0] >= n:
        raise cur.error(None, f"Start: {hdr['start'][0]}, but States: is {n}",
                        f"start in 0..{n - 1}")
    dest, groups, marks = _tables(states, n, len(aps), cur)
    names = {s.index: s.name for s in states if s.name}
    state_based = not any(e.marks for s in states for e in s.edges)
    if state_based and acc.kind != "generalized-Buchi":
        return _state_based(aps, hdr["start"][0], dest, states, acc, names)
    return _product(aps, hdr["start"][0], dest.shape[1], groups, marks, acc, names)


def _state_based(aps, init, dest, states, acc, names) -> ParityAutomaton:
    """State-based marks and memoryless acceptance: the states keep their numbers."""
    n = dest.shape[0]
    smarks = {s.index: s.marks or frozenset() for s in states}
    raw = [acc.step(0, smarks.get(q, frozenset()))[1] for q in range(n)]
    pri = acc.finish(np.array(raw, dtype=np.int64))
    label = [names.get(q, f"q{q}") for q in range(n)]
    if (dest < 0).any():
        dest = np.where(dest < 0, n, dest)
        dest = np.vstack([dest, np.full((1, dest.shape[1]), n)])
        pri = np.append(pri, 1)
        label.append("sink")
    return ParityAutomaton(aps, init, dest, pri, tuple(label))


def _product(aps, init, size, groups, marks, acc, names) -> ParityAutomaton:
    """Transition-based marks (or a generalized Büchi counter): states (q, memory, colour),
    reachable from the start, numbered in breadth-first order."""
    SINK = (-1, 0, 0)
    every = np.arange(size)
    step_cache: dict[tuple[int, int], tuple[int, int]] = {}
    m0 = acc.init_memory()
    # the start is seen once: any colour will do; the least used one adds no new level
    colours = [acc.step(m0, mk)[1] for mk in marks] or [acc.step(m0, frozenset())[1]]
    start = (init, m0, min(colours))
    index: dict[tuple[int, int, int], int] = {start: 0}
    order = [start]
    rows: list[np.ndarray] = []
    i = 0
    while i < len(order):
        q, mem, _ = order[i]
        i += 1
        row = np.zeros(size, dtype=np.int64)
        for e, d, sel in groups[q] if q >= 0 else [(-1, -1, every)]:
            if e < 0:
                key = SINK
            else:
                got = step_cache.get((mem, e))
                if got is None:
                    got = step_cache[(mem, e)] = acc.step(mem, marks[e])
                key = (d, got[0], got[1])
            k = index.get(key)
            if k is None:
                k = index[key] = len(order)
                order.append(key)
            row[sel] = k
        rows.append(row)
    raw = np.array([k[2] for k in order], dtype=np.int64)
    is_sink = np.array([k[0] < 0 for k in order])
    pri = acc.finish(np.where(is_sink, raw[~is_sink].min() if (~is_sink).any() else 0, raw))
    pri = np.where(is_sink, 1, pri)
    gen = acc.kind == "generalized-Buchi"
    label = tuple("sink" if q < 0 else
                  f"{names.get(q, f'q{q}')}/" + (f"c{m}/" if gen else "") + f"{p}"
                  for (q, m, _), p in zip(order, pri.tolist()))
    return ParityAutomaton(aps, 0, np.array(rows), pri, label)


def not_a_file(path: str | os.PathLike) -> str | None:
    """Why ``path`` cannot be read as an HOA file, in words ("no such file", "is a directory",
    "is not a regular file (a FIFO, a socket or a device)"), or None for a regular file (a
    symbolic link to one included). Never opens it: a FIFO would block the reader."""
    try:
        mode = os.stat(path).st_mode
    except (OSError, ValueError):      # missing, a dangling link, a NUL in the name
        return "no such file"
    if stat.S_ISDIR(mode):
        return "is a directory"
    return None if stat.S_ISREG(mode) else "is not a regular file (a FIFO, a socket or a device)"


def read_hoa_file(path: str | os.PathLike) -> ParityAutomaton:
    """:func:`read_hoa` of a file: a regular file of at most 16 MB of UTF-8."""
    where = os.fspath(path)
    problem = not_a_file(where)
    if problem is not None:
        raise SpecError(where, problem, "give the path of an HOA file")
    if os.path.getsize(where) > MAX_FILE_BYTES:
        raise SpecError(where, f"larger than {MAX_FILE_BYTES // 2**20} MB",
                        "give a smaller automaton")
    try:
        with open(where, "rb") as fh:
            text = fh.read().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(where, f"not UTF-8 text ({exc.reason} at byte {exc.start})",
                        "save the file as UTF-8") from None
    except OSError as exc:
        raise SpecError(where, f"cannot be read ({exc.strerror})", "check the path") from None
    return read_hoa(text, where)


def write_hoa(aut: ParityAutomaton, name: str = "") -> str:
    """The automaton in HOA v1: state-based ``parity max even``, explicit labels."""
    return parity_to_hoa(aut, name)


def check_aps(aut: ParityAutomaton, known, field: str) -> None:
    """A SpecError unless every proposition of ``aut`` is in ``known`` (the [labels])."""
    for p in aut.aps:
        if p not in known:
            raise SpecError(field, f"proposition {p!r} of the automaton is missing from "
                            "[labels]", "add it to [labels] or rename it")


__all__: list[str] = ["MAX_FILE_BYTES", "check_aps", "not_a_file", "read_hoa", "read_hoa_file",
                      "write_hoa",
                      "identify_acceptance", "Acceptance"]
