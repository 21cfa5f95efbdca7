"""``satsynth automaton SPEC.toml``: the parity automaton a spec's ``[spec]`` table gives (SPEC
§11), printed as HOA v1 — states, priorities, edges — in the deterministic, complete,
state-based max-even form every backend reads (what a run writes as ``automaton.hoa``)."""
from __future__ import annotations

import sys

from ..errors import SpecError
from ..model.automata.hoa import write_hoa
from .common import load_spec


def cmd_automaton(args) -> int:
    """Print the automaton of ``args.spec`` as HOA (exit 2 for a spec without ``[spec]``)."""
    spec = load_spec(args, memory=False)
    omega = spec.omega
    if omega is None:
        raise SpecError("spec", f"{args.spec} has no [spec] table (a [target] spec is Büchi, "
                        "SPEC §4)", 'add [spec] with automaton = "FILE.hoa" or ltl = "..."')
    name = spec.name if hasattr(spec, "name") else str(spec.info.get("name", ""))
    sys.stdout.write(write_hoa(omega.automaton, f"{name}: {omega.origin}"))
    return 0


def register(sub) -> None:
    """The ``automaton`` command."""
    p = sub.add_parser("automaton", help="print the parity automaton of a spec as HOA",
                       description="Print the automaton of the spec's [spec] table (SPEC §11) "
                       "as HOA v1: state-based parity max even, complete, deterministic.")
    p.add_argument("spec", help="a spec file (.toml) with [labels] and [spec]")
    p.set_defaults(func=cmd_automaton)
