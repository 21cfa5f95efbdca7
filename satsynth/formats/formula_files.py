"""Formula files: DIMACS CNF, ASCII AIGER and SMT-LIB2 writers (and readers for the round trip).

Every formula of the SAT backend is a literal of an :class:`~satsynth.algebra.aig.AIG`; these
functions write it in the three formats other tools read (pysat/any SAT solver, the AIGER tools,
z3/cvc5), with the variable numbering of :class:`satsynth.algebra.encoding.Encoding`. The
readers exist so that tests and users can check an export round-trips exactly.
"""
from __future__ import annotations

from typing import Sequence

from ..algebra.aig import AIG, FALSE, TRUE, neg, to_cnf
from ..errors import SpecError


def write_dimacs(path, aig: AIG, root: int, n_vars: int, names: Sequence[str] = (),
                 comments: Sequence[str] = ()) -> dict:
    """DIMACS CNF of ``root`` (Tseitin, :func:`~satsynth.algebra.aig.to_cnf`); variables 1..n_vars are
    declared first (``c ind`` line) and named in ``c var`` comments."""
    total, clauses = to_cnf(aig, root, n_vars)
    with open(path, "w") as f:
        for c in comments:
            f.write(f"c {c}\n")
        for i, name in enumerate(names):
            f.write(f"c var {i + 1} {name}\n")
        f.write("c ind " + " ".join(str(i) for i in range(1, n_vars + 1)) + " 0\n")
        f.write(f"p cnf {total} {len(clauses)}\n")
        for cl in clauses:
            f.write(" ".join(map(str, cl)) + " 0\n")
    return {"variables": total, "clauses": len(clauses), "projection_vars": n_vars}


def read_dimacs(path) -> tuple[int, list[list[int]]]:
    """(variable count, clauses) of a DIMACS CNF file."""
    clauses, n = [], 0
    with open(path) as f:
        for line in f:
            t = line.split()
            if not t or t[0] == "c":
                continue
            if t[0] == "p":
                n = int(t[2])
                continue
            try:
                lits = [int(x) for x in t]
            except ValueError:
                raise SpecError(str(path), f"not a DIMACS clause: {line.strip()!r}",
                                "give a DIMACS CNF file") from None
            if not lits or lits[-1] != 0:
                raise SpecError(str(path), f"a clause does not end in 0: {line.strip()!r}",
                                "give a DIMACS CNF file (one clause per line)")
            clauses.append(lits[:-1])
    return n, clauses


def write_aiger(path, aig: AIG, roots: Sequence[int], n_vars: int,
                names: Sequence[str] = (), out_names: Sequence[str] = ()) -> dict:
    """ASCII AIGER (aag): inputs are variables 1..n_vars (AIGER input i = variable i+1), the
    roots are outputs, the gates of their cone in topological order."""
    order = aig.cone(roots)
    idx = {}
    for v in range(1, n_vars + 1):
        node = aig.var_node.get(v)
        if node is not None:
            idx[node] = v
    for i, n in enumerate(order):
        idx[n] = n_vars + 1 + i

    def alit(lit):
        n = lit >> 1
        if n == 0:
            return lit & 1
        if n in aig.input_var and n not in idx:
            raise ValueError(f"variable {aig.input_var[n]} outside 1..{n_vars}")
        return 2 * idx[n] + (lit & 1)

    M = n_vars + len(order)
    with open(path, "w") as f:
        f.write(f"aag {M} {n_vars} 0 {len(roots)} {len(order)}\n")
        for v in range(1, n_vars + 1):
            f.write(f"{2 * v}\n")
        for r in roots:
            f.write(f"{alit(r)}\n")
        for n in order:
            a, b = alit(aig.left[n]), alit(aig.right[n])
            if a < b:
                a, b = b, a
            f.write(f"{2 * idx[n]} {a} {b}\n")
        for i, name in enumerate(names):
            f.write(f"i{i} {name}\n")
        for i, name in enumerate(out_names):
            f.write(f"o{i} {name}\n")
        f.write("c\nwritten by satsynth\n")
    return {"inputs": n_vars, "ands": len(order), "outputs": len(roots)}


def read_aiger(path, aig: AIG | None = None) -> tuple[AIG, list[int], list[str]]:
    """Read an ASCII AIGER file (combinational: no latches). AIGER input i becomes variable
    i+1 of the returned AIG. Returns (aig, output literals, input names)."""
    aig = aig or AIG()
    with open(path) as f:
        lines = f.read().split("\n")
    head = lines[0].split()
    if not head or head[0] != "aag" or len(head) < 6:
        raise SpecError(str(path), "is not an ASCII AIGER file (no 'aag M I L O A' header)",
                        "give an .aag file")
    M, I, L, O, A = map(int, head[1:6])
    if L:
        raise SpecError(str(path), "has latches", "give a combinational AIGER file")
    mp = {0: FALSE, 1: TRUE}
    pos = 1
    inputs = []
    for i in range(I):
        x = int(lines[pos]); pos += 1
        inputs.append(x)
        mp[x] = aig.var(i + 1)
        mp[x + 1] = neg(mp[x])
    outs = [int(lines[pos + i]) for i in range(O)]
    pos += O
    gates = []
    for i in range(A):
        lhs, a, b = map(int, lines[pos + i].split())
        gates.append((lhs, a, b))
    pos += A
    pending = {lhs: (a, b) for lhs, a, b in gates}

    def resolve(x):
        # iterative resolution of a literal (gates may be listed in any order)
        stack = [x & ~1]
        while stack:
            y = stack[-1]
            if y in mp:
                stack.pop()
                continue
            a, b = pending[y]
            need = [z & ~1 for z in (a, b) if (z & ~1) not in mp]
            if need:
                stack.extend(need)
                continue
            g = aig.AND(mp[a], mp[b])
            mp[y], mp[y + 1] = g, neg(g)
            stack.pop()
        return mp[x]

    for lhs, _, _ in gates:
        resolve(lhs)
    names = [""] * I
    for line in lines[pos:]:
        if line == "c":
            break
        if line.startswith("i"):
            k, _, name = line[1:].partition(" ")
            if k.isdigit() and int(k) < I:
                names[int(k)] = name
    return aig, [resolve(o) for o in outs], names


def to_smt2(aig: AIG, root: int, names: dict[int, str], comments: Sequence[str] = ()) -> str:
    """SMT-LIB2 text: one Bool constant per variable, one ``define-fun`` per gate (shared, so the
    text stays linear in the AIG), and an assertion of the root."""
    out = [f"; {c}" for c in comments]
    out.append("(set-logic QF_UF)")
    sup = aig.support([root])
    for v in sup:
        out.append(f"(declare-const {names.get(v, f'v{v}')} Bool)")

    def term(lit):
        n = lit >> 1
        if n == 0:
            t = "false"
        elif n in aig.input_var:
            t = names.get(aig.input_var[n], f"v{aig.input_var[n]}")
        else:
            t = f"g{n}"
        return f"(not {t})" if lit & 1 else t

    for n in aig.cone([root]):
        out.append(f"(define-fun g{n} () Bool (and {term(aig.left[n])} {term(aig.right[n])}))")
    out.append(f"(assert {term(root)})")
    out.append("(check-sat)")
    return "\n".join(out) + "\n"
