"""The syntax of HOA v1 (https://adl.github.io/hoaf/): tokens, label and acceptance expressions,
and a file split into its header items and its body.

Hand-written (a tokenizer and a recursive-descent parser) rather than a dependency: the one
candidate on PyPI, ``hoa-utils-redux``, brings three packages (lark, click, interegular) for a
grammar whose comment rule is not nested and stops at the first ``*/``, whose acceptance
alternatives ``a | b`` and ``a & b`` are one ambiguous rule resolved by rule priorities, and which
gives errors as lark exceptions without our field/problem/fix; the format is small enough that
~250 lines read it exactly, with line numbers in every error. Every error is a
:class:`~satsynth.errors.SpecError`. This module knows nothing of what an automaton means: see
:mod:`.hoa`.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ...errors import SpecError

FIX = "convert it: autfilt --deterministic --parity=max-even FILE"

_TOKEN = re.compile(r"""
    (?P<ws>[ \t\r\n]+)
  | (?P<comment>/\*)
  | (?P<string>"(?:\\.|[^\\"])*")
  | (?P<marker>--(?:BODY|END|ABORT)--)
  | (?P<header>[A-Za-z_][0-9A-Za-z_-]*:)
  | (?P<ident>[A-Za-z_][0-9A-Za-z_-]*)
  | (?P<int>[0-9]+)
  | (?P<alias>@[0-9A-Za-z_-]+)
  | (?P<punct>[!&|()\[\]{}])
  | (?P<bad>.)
""", re.VERBOSE | re.DOTALL)


class Token(NamedTuple):
    """One token: its kind (``header``, ``ident``, ``int``, ``string``, ``alias``, ``punct``,
    ``marker``), its text (a header without its colon, a string without quotes) and line."""

    kind: str
    text: str
    line: int


def tokenize(text: str, where: str) -> list[Token]:
    """The tokens of ``text``, comments (nested, as HOA allows) and white space dropped."""
    out: list[Token] = []
    append = out.append
    pos, line = 0, 1
    while True:
        for m in _TOKEN.finditer(text, pos):
            kind = m.lastgroup
            tok = m.group()
            if kind == "ws":
                line += tok.count("\n")
            elif kind == "comment":
                pos = _comment_end(text, m.start(), where, line)
                line += text.count("\n", m.start(), pos)
                break
            elif kind == "string":
                append(Token(kind, re.sub(r"\\(.)", r"\1", tok[1:-1], flags=re.DOTALL), line))
                line += tok.count("\n")
            elif kind == "header":
                append(Token(kind, tok[:-1], line))
            elif kind == "bad":
                raise SpecError(f"{where}, line {line}", f"unexpected character {tok!r}",
                                "write HOA v1 (https://adl.github.io/hoaf/)")
            else:
                append(Token(kind or "", tok, line))
        else:
            return out


def _comment_end(text: str, start: int, where: str, line: int) -> int:
    """The position after the comment (nested) that begins at ``start``."""
    depth, end = 1, start + 2
    while depth:
        opens, closes = text.find("/*", end), text.find("*/", end)
        if closes < 0:
            raise SpecError(f"{where}, line {line}", "a comment /* is never closed",
                            "close it with */")
        if 0 <= opens < closes:
            depth, end = depth + 1, opens + 2
        else:
            depth, end = depth - 1, closes + 2
    return end


class Cursor:
    """A position in a token list, with the file name for errors."""

    def __init__(self, tokens: list[Token], where: str, start: int = 0, stop: int | None = None):
        self.tokens = tokens
        self.where = where
        self.pos = start
        self.stop = len(tokens) if stop is None else stop

    def peek(self) -> Token | None:
        """The next token, or None at the end."""
        return self.tokens[self.pos] if self.pos < self.stop else None

    def take(self) -> Token:
        """The next token, consumed; an error at the end."""
        tok = self.peek()
        if tok is None:
            last = self.tokens[self.stop - 1].line if self.stop else 1
            what = "the input" if self.stop == len(self.tokens) else "the header item"
            raise SpecError(f"{self.where}, line {last}", f"{what} ends too early",
                            "complete it (HOA v1)")
        self.pos += 1
        return tok

    def at(self, kind: str, text: str | None = None) -> bool:
        """Whether the next token is of this kind (and text)."""
        tok = self.peek()
        return tok is not None and tok.kind == kind and (text is None or tok.text == text)

    def expect(self, kind: str, text: str | None = None, what: str = "") -> Token:
        """The next token, which must be of this kind (and text)."""
        tok = self.take()
        if tok.kind != kind or (text is not None and tok.text != text):
            raise self.error(tok, f"expected {what or text or kind}, found {tok.text!r}")
        return tok

    def error(self, at: Token | int | None, problem: str, fix: str = FIX) -> SpecError:
        """A SpecError at a token's line (or a line number; None: the last line)."""
        if isinstance(at, Token):
            line = at.line
        elif isinstance(at, int):
            line = at
        else:
            line = self.tokens[-1].line if self.tokens else 1
        return SpecError(f"{self.where}, line {line}", problem, fix)

    def integer(self, what: str) -> int:
        """A non-negative integer."""
        return int(self.expect("int", what=what).text)


# ---- label expressions: evaluated at once over all valuations (a bool array of 2^|AP|) ----

def label_expr(cur: Cursor, n_aps: int, aliases: dict[str, np.ndarray]) -> np.ndarray:
    """``or`` of ``and`` of ``!``-atoms; an atom is an AP index, ``t``, ``f``, ``@alias`` or a
    parenthesised expression. The value is the label's truth over all 2^n_aps valuations."""
    val = _and(cur, n_aps, aliases)
    while cur.at("punct", "|"):
        cur.take()
        val = val | _and(cur, n_aps, aliases)
    return val


def _and(cur: Cursor, n_aps: int, aliases: dict[str, np.ndarray]) -> np.ndarray:
    val = _atom(cur, n_aps, aliases)
    while cur.at("punct", "&"):
        cur.take()
        val = val & _atom(cur, n_aps, aliases)
    return val


def _atom(cur: Cursor, n_aps: int, aliases: dict[str, np.ndarray]) -> np.ndarray:
    tok = cur.take()
    size = 1 << n_aps
    if tok.kind == "punct" and tok.text == "!":
        return ~_atom(cur, n_aps, aliases)
    if tok.kind == "punct" and tok.text == "(":
        val = label_expr(cur, n_aps, aliases)
        cur.expect("punct", ")")
        return val
    if tok.kind == "ident" and tok.text in ("t", "f"):
        return np.full(size, tok.text == "t")
    if tok.kind == "int":
        k = int(tok.text)
        if k >= n_aps:
            raise cur.error(tok, f"atomic proposition {k} in a label, but AP: declares "
                            f"{n_aps}", f"use indices 0..{n_aps - 1}")
        return (np.arange(size) >> k & 1).astype(bool)
    if tok.kind == "alias":
        if tok.text not in aliases:
            raise cur.error(tok, f"alias {tok.text} is not defined", "define it with Alias:")
        return aliases[tok.text]
    raise cur.error(tok, f"malformed label expression at {tok.text!r}",
                    "write labels like [0&!1] (HOA v1)")


# ---- acceptance formulas: a tree of ("Inf", k), ("Fin", k), ("t",), ("f",), ("&"|"|", a, b) ----

def acceptance_expr(cur: Cursor) -> tuple:
    """An acceptance formula as a small tree (``&`` binds tighter than ``|``)."""
    val = _acc_and(cur)
    while cur.at("punct", "|"):
        cur.take()
        val = ("|", val, _acc_and(cur))
    return val


def _acc_and(cur: Cursor) -> tuple:
    val = _acc_atom(cur)
    while cur.at("punct", "&"):
        cur.take()
        val = ("&", val, _acc_atom(cur))
    return val


def _acc_atom(cur: Cursor) -> tuple:
    tok = cur.take()
    if tok.kind == "punct" and tok.text == "(":
        val = acceptance_expr(cur)
        cur.expect("punct", ")")
        return val
    if tok.kind == "ident" and tok.text in ("t", "f"):
        return (tok.text,)
    if tok.kind == "ident" and tok.text in ("Inf", "Fin"):
        cur.expect("punct", "(")
        if cur.at("punct", "!"):
            raise cur.error(tok, f"{tok.text}(!k) in the acceptance condition is a generic "
                            "Emerson-Lei condition, not supported")
        k = cur.integer("an acceptance set number")
        cur.expect("punct", ")")
        return (tok.text, k)
    raise cur.error(tok, f"malformed acceptance condition at {tok.text!r}",
                    "write e.g. Acceptance: 2 Fin(1) & Inf(0)")


# ---- the file: header items, then the body ----

@dataclass
class Edge:
    """One edge: its label's truth over all valuations (None: implicit), destination, marks."""

    label: np.ndarray | None
    dest: int
    marks: frozenset[int]
    line: int


@dataclass
class RawState:
    """One ``State:`` of the body: number, name, state marks (None: none given), edges."""

    index: int
    name: str | None
    marks: frozenset[int] | None
    line: int
    edges: list[Edge] = field(default_factory=list)


def split_header(tokens: list[Token], where: str) -> tuple[list[tuple[Token, Cursor]], int]:
    """The header items (a header token and a cursor over its values) and the index of the
    token after ``--BODY--``."""
    if not tokens or tokens[0].kind != "header" or tokens[0].text != "HOA":
        raise SpecError(f"{where}, line {tokens[0].line if tokens else 1}",
                        "not an HOA file: it must begin with 'HOA: v1'",
                        "give an automaton in HOA v1 (e.g. from autfilt)")
    items: list[tuple[Token, Cursor]] = []
    i = 0
    while i < len(tokens) and tokens[i].kind == "header":
        j = i + 1
        while j < len(tokens) and tokens[j].kind not in ("header", "marker"):
            j += 1
        items.append((tokens[i], Cursor(tokens, where, i + 1, j)))
        i = j
    if i >= len(tokens) or tokens[i].text != "--BODY--":
        tok = tokens[i] if i < len(tokens) else tokens[-1]
        raise SpecError(f"{where}, line {tok.line}", "the header does not end with --BODY--",
                        "write the header, then --BODY--, the states, --END--")
    return items, i + 1


def acc_marks(cur: Cursor, n_sets: int) -> frozenset[int]:
    """``{i j ...}``: acceptance sets, each < n_sets."""
    cur.expect("punct", "{")
    marks = set()
    while not cur.at("punct", "}"):
        tok = cur.peek()
        k = cur.integer("an acceptance set number or }")
        if k >= n_sets:
            raise cur.error(tok, f"acceptance set {k}, but Acceptance: declares {n_sets}",
                            f"use sets 0..{n_sets - 1}")
        marks.add(k)
    cur.take()
    return frozenset(marks)


def _cached_label(cur: Cursor, n_aps: int, aliases: dict[str, np.ndarray],
                  cache: dict[tuple[str, ...], np.ndarray]) -> np.ndarray:
    """``[label]`` at the cursor; a label seen before (same tokens) is not parsed again."""
    toks, start = cur.tokens, cur.pos + 1
    end = start
    while end < cur.stop and toks[end].text != "]" and toks[end].kind != "marker":
        end += 1
    key = tuple(t.text for t in toks[start:end])
    val = cache.get(key)
    if val is None or end >= cur.stop:
        cur.take()
        val = label_expr(cur, n_aps, aliases)
        cur.expect("punct", "]")
        cache[key] = val
    else:
        cur.pos = end + 1
    return val


def parse_body(cur: Cursor, n_aps: int, n_sets: int, aliases: dict[str, np.ndarray]
               ) -> list[RawState]:
    """The states of the body up to ``--END--``, which must end the input."""
    states: list[RawState] = []
    cache: dict[tuple[str, ...], np.ndarray] = {}
    while not cur.at("marker"):
        tok = cur.expect("header", "State", "State: or --END--")
        if cur.at("punct", "["):
            raise cur.error(cur.peek(), "state labels (State: [...]) are not supported")
        index = cur.integer("a state number")
        name = cur.take().text if cur.at("string") else None
        marks = acc_marks(cur, n_sets) if cur.at("punct", "{") else None
        st = RawState(index, name, marks, tok.line)
        while not cur.at("marker") and not cur.at("header"):
            line = cur.take().line
            cur.pos -= 1
            label = None
            if cur.at("punct", "["):
                label = _cached_label(cur, n_aps, aliases, cache)
            dest = cur.integer("a destination state")
            if cur.at("punct", "&"):
                raise cur.error(cur.peek(), "a universal branch (destination 'a&b'): an "
                                "alternating automaton, not a deterministic one")
            emarks = acc_marks(cur, n_sets) if cur.at("punct", "{") else frozenset()
            st.edges.append(Edge(label, dest, emarks, line))
        states.append(st)
    end = cur.take()
    if end.text != "--END--":
        raise cur.error(end, f"{end.text} in the body", "give a complete automaton")
    if cur.peek() is not None:
        raise cur.error(cur.peek(), "text after --END-- (several automata in one file?)",
                        "give one automaton per file")
    return states
