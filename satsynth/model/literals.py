"""Numbers as they are written: the exact rational of a decimal literal's text, never through a
double (docs/spec-format.md, "Numbers are exact"; issue 19), and a rational shown in a message.

:func:`exact_decimal` is the one path of every number a user types: TOML floats
(:func:`satsynth.model.spec.read_toml`), expression literals (:func:`satsynth.model.parse.parse`),
``--eta`` (:func:`satsynth.cli.common.exact_number`) and ``--slice`` values
(:mod:`satsynth.plot.view`). :mod:`satsynth.model.expr` re-exports both functions.
"""
from __future__ import annotations

import math
import sys
from decimal import Decimal, InvalidOperation, localcontext
from fractions import Fraction

from ..errors import SpecError

#: the most digits (significant digits plus the exponent's size) of an exact decimal literal
MAX_LITERAL_DIGITS = 1000
_DOUBLE_MAX = Fraction(sys.float_info.max)


def exact_decimal(text: str, field: str = "value") -> Fraction:
    """The exact rational a decimal literal's **text** denotes (``"1e-400"`` is 10⁻⁴⁰⁰, not the
    double 0; ``"1.6000000000000000000000001"`` is not 8/5; ``"0.1"`` is 1/10 as before): the
    path of every number a user writes — TOML floats (:func:`satsynth.model.spec.read_toml`),
    expression literals (:func:`satsynth.model.parse.parse`), ``--eta`` and ``--slice``. Never
    rounded: a literal that is not finite, needs more than :data:`MAX_LITERAL_DIGITS` digits, or
    lies beyond the largest double (the float parts could not hold it) is a SpecError naming
    ``field`` and the literal."""
    t = str(text).strip()
    try:
        d = Decimal(t)
    except (InvalidOperation, ValueError):
        raise SpecError(field, f"{t!r} is not a number", "write a decimal number, e.g. 0.1 "
                        "or 1e-3") from None
    if not d.is_finite():
        raise SpecError(field, f"{t!r} is not a finite number", "write a finite number")
    _, digits, exp = d.as_tuple()
    if len(digits) + abs(int(exp)) > MAX_LITERAL_DIGITS:
        raise SpecError(field, f"the literal {t[:40]}{'...' if len(t) > 40 else ''} needs more "
                        f"than {MAX_LITERAL_DIGITS} digits to be held exactly",
                        "write a number with fewer digits (or 0)")
    q = Fraction(d)
    if abs(q) > _DOUBLE_MAX:
        raise SpecError(field, f"the literal {t} is beyond the largest double "
                        f"({sys.float_info.max:.6g}), which the float evaluation cannot hold",
                        "write a number of magnitude at most 1.7e308")
    return q


def show_number(q: Fraction, digits: int = 6) -> str:
    """A rational in a message, to ``digits`` significant digits — in decimal, so that a value
    below the smallest double (10⁻⁴⁰⁰) is not shown as 0."""
    with localcontext() as ctx:
        ctx.prec = digits
        d = Decimal(q.numerator) / Decimal(q.denominator)
    return f"{d:g}" if d != 0 else "0"


def floor_text(v: float, digits: int = 4) -> str:
    """A lower bound in text, rounded *down* at ``digits`` decimals (exactly, from the double),
    so that what is printed never reads higher than the bound: 0.49999999999999156 is 0.4999,
    not 0.5000."""
    scale = 10 ** digits
    return f"{math.floor(Fraction(v) * scale) / scale:.{digits}f}"
