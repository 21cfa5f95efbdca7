"""``automaton.hoa`` in a run directory (docs/file-formats.md; SPEC §11): the deterministic,
complete, state-based max-even parity automaton the product run used, in HOA v1, written with
:func:`~satsynth.model.automata.hoa.write_hoa` and read back with its reader; the run's product
arrays must agree with it in |Q|.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..model.automata.hoa import read_hoa, write_hoa
from ..model.automata.parity import ParityAutomaton, same_automaton

#: the file's name in a run directory
NAME = "automaton.hoa"


def write_automaton(aut: ParityAutomaton, path: Path, name: str = "") -> None:
    """Write ``aut`` as HOA v1 (state-based ``parity max even``) to ``path``."""
    Path(path).write_text(write_hoa(aut, name))


def read_automaton(data: bytes, where: str, input_product: np.ndarray | None = None,
                   spec: ParityAutomaton | None = None) -> ParityAutomaton:
    """The automaton of ``automaton.hoa``'s bytes (a SpecError naming ``where`` otherwise),
    checked against the controller's ``input_product`` (|Q| rows) when given, and, given the
    spec's automaton, refused unless it is that one (SPEC §11: a resealed file is not)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError(where, "is not UTF-8 text", "rerun `satsynth run`") from None
    aut = read_hoa(text, where)
    check_states(aut, {"controller.npz's input_product": input_product}, where)
    differs = None if spec is None else same_automaton(aut, spec)
    if differs is not None:
        raise SpecError(where, f"is not the spec's automaton: {differs}",
                        "give the spec the run was made from, or rerun `satsynth run`")
    return aut


def checked_product_sets(got: dict[str, np.ndarray], aut: ParityAutomaton | None,
                         where: str) -> dict[str, np.ndarray]:
    """The product sets of ``sets.npz``, refused without an automaton or of another |Q|."""
    if got and aut is None:
        raise SpecError(where, f"holds product sets but the run has no {NAME}",
                        "rerun `satsynth run`")
    if aut is not None:
        check_states(aut, dict(got), where)
    return got


def check_states(aut: ParityAutomaton, arrays: dict[str, np.ndarray | None], where: str) -> None:
    """Every product array (``(|Q|, cells)``; None: absent) has the automaton's |Q| rows."""
    for k, v in arrays.items():
        if v is not None and v.shape[0] != aut.n_states:
            raise SpecError(where, f"{k} has {v.shape[0]} automaton states, {NAME} has "
                            f"{aut.n_states}", "rerun `satsynth run` (files of different runs)")


__all__ = ["NAME", "check_states", "checked_product_sets", "read_automaton", "write_automaton"]
