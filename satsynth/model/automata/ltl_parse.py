"""The built-in LTL fragment: the formula's text into a tree, and the tree into its conjuncts.

Syntax (Spot's, restricted): propositions are identifiers (``[A-Za-z_][A-Za-z0-9_]*``, or a
"quoted name"); ``true``/``false`` (or ``1``/``0``); ``!`` (``~``), ``&`` (``&&``, ``/\\``),
``|`` (``||``, ``\\/``), ``->`` (``=>``), ``<->`` (``<=>``), parentheses; ``G`` (``[]``) and
``F`` (``<>``). An identifier made only of the letters F, G, X is a chain of operators
(``GF p``); ``X``, ``U``, ``R``, ``W``, ``M`` and ``^`` are recognised in order to refuse them.
Precedence, loosest first: ``->``/``<->`` (right-associative), ``|``, ``&``, the unary ones.

A tree is a tuple: ``("ap", name)``, ``("const", bool)``, ``("!", a)``, ``("&", a, b)``,
``("|", a, b)``, ``("->", a, b)``, ``("<->", a, b)``, ``("G", a)``, ``("F", a)``.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field

from ...errors import SpecError

FIELD = "spec.ltl"
FIX = ("give an HOA file instead (e.g. from ltl2tgba -D -P, or autfilt --deterministic "
       "--parity=max-even)")

_TOKEN = re.compile(r"""\s*(?:
    (?P<op><->|<=>|->|=>|\[\]|<>|&&|\|\||/\\|\\/|[!~&|()^])
  | (?P<name>[A-Za-z_][A-Za-z0-9_]*)
  | (?P<quoted>"[^"]*")
  | (?P<num>[0-9]+)
  )""", re.VERBOSE)
_CANON = {"<=>": "<->", "=>": "->", "[]": "G", "<>": "F", "&&": "&", "||": "|", "/\\": "&",
          "\\/": "|", "~": "!"}
_NAMED = {"X": "X (next)", "U": "U (until)", "R": "R (release)", "W": "W (weak until)",
          "M": "M (strong release)"}


def _tokens(text: str) -> list[str]:
    out: list[str] = []
    pos = 0
    text = text.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None or m.end() == pos:
            raise SpecError(FIELD, f"unexpected {text[pos:].strip()[:10]!r} in the formula",
                            "write e.g. GF a & G !b")
        pos = m.end()
        if m.group("op"):
            out.append(_CANON.get(m.group("op"), m.group("op")))
        elif m.group("name"):
            name = m.group("name")
            if set(name) <= set("FGX"):
                out.extend(name)
            elif name in _NAMED:
                out.append(name)
            else:
                out.append("ap:" + name)
        elif m.group("quoted"):
            out.append("ap:" + m.group("quoted")[1:-1])
        else:
            if m.group("num") not in ("0", "1"):
                raise SpecError(FIELD, f"the number {m.group('num')} in the formula",
                                "use true/false (or 1/0)")
            out.append("ap:" + ("true" if m.group("num") == "1" else "false"))
    return out


class _Parser:
    def __init__(self, toks: list[str]):
        self.toks = toks
        self.i = 0

    def peek(self) -> str | None:
        return self.toks[self.i] if self.i < len(self.toks) else None

    def take(self) -> str:
        if self.i >= len(self.toks):
            raise SpecError(FIELD, "the formula ends too early", "complete it")
        self.i += 1
        return self.toks[self.i - 1]

    def impl(self) -> tuple:
        left = self.disj()
        if self.peek() in ("->", "<->"):
            op = self.take()
            return (op, left, self.impl())
        return left

    def disj(self) -> tuple:
        val = self.conj()
        while self.peek() == "|":
            self.take()
            val = ("|", val, self.conj())
        return val

    def conj(self) -> tuple:
        val = self.unary()
        while self.peek() in ("&", "U", "R", "W", "M", "^"):
            op = self.take()
            if op != "&":
                what = _NAMED.get(op, "^ (exclusive or)")
                raise SpecError(FIELD, f"the operator {what} is outside the built-in fragment",
                                FIX)
            val = ("&", val, self.unary())
        return val

    def unary(self) -> tuple:
        tok = self.take()
        if tok in ("!", "G", "F"):
            return (tok, self.unary())
        if tok == "X":
            raise SpecError(FIELD, "the operator X (next) is outside the built-in fragment", FIX)
        if tok == "(":
            val = self.impl()
            if self.peek() != ")":
                raise SpecError(FIELD, "a parenthesis is not closed", "close it")
            self.take()
            return val
        if tok.startswith("ap:"):
            name = tok[3:]
            return ("const", name == "true") if name in ("true", "false") else ("ap", name)
        raise SpecError(FIELD, f"unexpected {tok!r} in the formula", "write e.g. GF a & G !b")


def parse(text: str) -> tuple:
    """The tree of an LTL formula (syntax: the module docstring)."""
    if not isinstance(text, str) or not text.strip():
        raise SpecError(FIELD, "the formula is empty", "write e.g. GF a & G !b")
    p = _Parser(_tokens(text))
    try:
        tree = p.impl()
        show(tree), is_prop(tree)      # the later passes recurse as deeply
    except RecursionError:
        raise SpecError(FIELD, "the formula is nested too deeply", "use fewer parentheses") \
            from None
    if p.peek() is not None:
        raise SpecError(FIELD, f"unexpected {p.peek()!r} after the formula", "check the syntax")
    return tree


def is_prop(t: tuple) -> bool:
    """Whether ``t`` has no temporal operator."""
    if t[0] in ("ap", "const"):
        return True
    if t[0] in ("G", "F"):
        return False
    return all(is_prop(c) for c in t[1:])


def aps_of(t: tuple, out: list[str]) -> list[str]:
    """The propositions of ``t`` in order of first appearance (appended to ``out``)."""
    if t[0] == "ap":
        if t[1] not in out:
            out.append(t[1])
    elif t[0] != "const":
        for c in t[1:]:
            aps_of(c, out)
    return out


def show(t: tuple) -> str:
    """The tree as text (for messages and state names)."""
    if t[0] == "ap":
        return t[1]
    if t[0] == "const":
        return "true" if t[1] else "false"
    if len(t) == 2:
        return t[0] + (show(t[1]) if t[1][0] in ("ap", "const", "!", "G", "F")
                       else f"({show(t[1])})")
    return f"({show(t[1])} {t[0]} {show(t[2])})"


@dataclass
class Conjuncts:
    """A formula of the fragment, sorted into its kinds of conjuncts (each ``p`` a
    propositional tree): ``G p``, ``GF p``, ``FG p``, ``F(p1 & F(p2 & …))`` (a list p1, p2,
    …), ``GF p -> GF q`` (a pair)."""

    safety: list[tuple] = field(default_factory=list)
    recur: list[tuple] = field(default_factory=list)
    persist: list[tuple] = field(default_factory=list)
    reach: list[list[tuple]] = field(default_factory=list)
    response: list[tuple[tuple, tuple]] = field(default_factory=list)


def _flatten_and(t: tuple) -> list[tuple]:
    return _flatten_and(t[1]) + _flatten_and(t[2]) if t[0] == "&" else [t]


def _sequence(body: tuple) -> list[tuple]:
    """``F body`` as a sequence p1, p2, … (``F(p1 & F(p2 & …))``)."""
    if is_prop(body):
        return [body]
    parts = _flatten_and(body)
    later = [c for c in parts if not is_prop(c)]
    now = [c for c in parts if is_prop(c)]
    if len(later) != 1 or later[0][0] != "F":
        raise SpecError(FIELD, f"F({show(body)}) is outside the built-in fragment (inside F "
                        "only a proposition, FG p, or 'p & F(...)')", FIX)
    p: tuple = ("const", True)
    for c in now:
        p = c if p == ("const", True) else ("&", p, c)
    return [p] + _sequence(later[0][1])


def _gf(t: tuple) -> tuple | None:
    return t[1][1] if t[0] == "G" and t[1][0] == "F" and is_prop(t[1][1]) else None


def classify(tree: tuple) -> Conjuncts:
    """The conjuncts of a formula of the fragment; a SpecError naming what is outside it."""
    out = Conjuncts()
    for c in _flatten_and(tree):
        if c[0] == "const":
            if not c[1]:
                out.safety.append(c)
            continue
        if is_prop(c):
            raise SpecError(FIELD, f"the proposition {show(c)} outside G or F (it would "
                            "constrain only the first step) is outside the built-in fragment",
                            "write G(...) or F(...), or " + FIX)
        kind = c[0]
        if kind == "G" and is_prop(c[1]):
            out.safety.append(c[1])
        elif _gf(c) is not None:
            out.recur.append(c[1][1])
        elif kind == "G":
            raise SpecError(FIELD, f"{show(c)}: inside G only a proposition or F p is in the "
                            "built-in fragment", FIX)
        elif kind == "F" and c[1][0] == "G":
            if not is_prop(c[1][1]):
                raise SpecError(FIELD, f"{show(c)}: inside FG only a proposition is in the "
                                "built-in fragment", FIX)
            out.persist.append(c[1][1])
        elif kind == "F":
            out.reach.append(_sequence(c[1]))
        elif kind == "->" and _gf(c[1]) is not None and _gf(c[2]) is not None:
            out.response.append((c[1][1][1], c[2][1][1]))
        elif kind == "->":
            raise SpecError(FIELD, f"the implication {show(c)}: of temporal formulas only "
                            "GF p -> GF q is in the built-in fragment", FIX)
        elif kind == "|":
            raise SpecError(FIELD, f"the disjunction {show(c)} of temporal formulas is outside "
                            "the built-in fragment", FIX)
        elif kind == "!":
            raise SpecError(FIELD, f"the negation {show(c)} of a temporal formula is outside "
                            "the built-in fragment (push it inside: !F p is G !p)", FIX)
        else:
            raise SpecError(FIELD, f"{show(c)} ({kind} of temporal formulas) is outside the "
                            "built-in fragment", FIX)
    return out
