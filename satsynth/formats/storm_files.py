"""DRN and PRISM explicit files of the closed-loop MDP and the interval MDP (issue 22; SPEC §9,
§10; docs/file-formats.md, "Storm and PRISM files").

* **DRN** (Storm's explicit format, ``stormpy.build_model_from_drn``): a header comment naming
  every state's cell, ``@type: MDP``, ``@nr_states``, ``@nr_choices``, then per state its labels
  and per action its entries. The closed loop's probabilities are **exact fractions** ``c/k``
  (Storm's DRN parser reads them, in the float and the ``Rational`` value type); an interval
  MDP's are ``[lo, hi]`` with each bound the shortest decimal that reads back as the same double
  (exactly the bound satsynth computed).
* **PRISM explicit** (``prism -importtrans M.tra -importlabels M.lab -importstates M.sta``;
  PRISM's importer reads no comments, so the names are in ``.sta`` and the sidecar):
  ``STEM.tra`` (``s a t p`` rows, decimals with 17 significant digits: PRISM reads doubles),
  ``STEM.lab``, ``STEM.sta`` (the variables ``cell`` and, on a grid, ``i1..in``; −1 for the
  special states). ``-o`` is the stem or the ``.tra`` path.

Both write the JSON sidecar ``STEM.json`` (format ``"satsynth-storm-states"``): per state its
name, cell, grid index and centre, and the labels. Every file of one export is written
atomically, together or not at all.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..synthesis.explicit_models import ExplicitModel
from .atomic import atomic_files

FORMATS = ("drn", "prism")
SIDECAR_FORMAT = "satsynth-storm-states"


def output_paths(out: Path | str, fmt: str) -> list[Path]:
    """The files an export of ``fmt`` to ``out`` writes (the sidecar last)."""
    p = Path(out)
    if fmt == "drn":
        return [p, p.with_suffix(".json")]
    stem = p.with_suffix("") if p.suffix == ".tra" else p
    return [Path(f"{stem}.tra"), Path(f"{stem}.lab"), Path(f"{stem}.sta"),
            Path(f"{stem}.json")]


def _fracs(num: np.ndarray, den: np.ndarray) -> list[str]:
    g = np.gcd(num, den)
    n, d = (num // g).tolist(), (den // g).tolist()
    return [str(a) if b == 1 else f"{a}/{b}" for a, b in zip(n, d)]


def _entry_texts(m: ExplicitModel, decimals: bool) -> list[str]:
    if m.num is not None and m.den is not None:
        if decimals:
            return [f"{v:.17g}" for v in (m.num / m.den).tolist()]
        return _fracs(m.num, m.den)
    if m.lo is None or m.hi is None:
        return []
    return [f"[{x!r}, {y!r}]" for x, y in zip(m.lo.tolist(), m.hi.tolist())]


def _header(m: ExplicitModel, spec_name: str, comment: str) -> list[str]:
    product = "product_states" in m.info
    what = ("closed-loop MDP of a product run, nature as the scheduler and the resolver "
            "(SPEC §10, §11)" if product and m.kind == "closed-loop" else
            "closed-loop MDP, nature as the scheduler (SPEC §10)" if m.kind == "closed-loop"
            else f"interval MDP of step two{' on the product' if product else ''} (SPEC §9"
            f"{', §11' if product else ''}), {m.info.get('mode', 'plain')} model"
            + (", the run's controller" if m.info.get("controlled") else ""))
    lines = [f"{comment} satsynth {what}: {spec_name}",
             f"{comment} {m.n_states} states, {m.n_choices} choices, {m.n_transitions} "
             "transitions; state names → cells:"]
    if product:
        lines.insert(2, f"{comment} {m.info['product_states']} product states (cell, automaton "
                     f"state), {m.info['reading_states']} reading states"
                     + (f"; the parity condition: {m.info['parity_ltl']}"
                        if "parity_ltl" in m.info else
                        "; a reading state's action: nature picks the resolution"))
    lines += [f"{comment}   {s} = {name}" for s, name in enumerate(m.names)]
    return lines


def _state_labels(m: ExplicitModel) -> list[list[str]]:
    out: list[list[str]] = [[] for _ in range(m.n_states)]
    for name in sorted(m.labels, key=lambda k: (k != "init", k)):
        for s in np.flatnonzero(m.labels[name]):
            out[int(s)].append(name)
    return out


def sidecar(m: ExplicitModel, spec_name: str, fmt: str) -> dict:
    """The JSON sidecar: what each state is."""
    states = [m.describe(s) for s in range(m.n_states)]
    for s, st in enumerate(states):
        st.setdefault("name", m.names[s])
    return {"format": SIDECAR_FORMAT, "version": 1, "spec": spec_name, "kind": m.kind,
            "file_format": fmt, "states": states, "n_choices": m.n_choices,
            "n_transitions": m.n_transitions,
            "labels": {k: np.flatnonzero(v).tolist() for k, v in m.labels.items()},
            "values": ("exact fractions" if m.num is not None and fmt == "drn" else
                       "decimals, 17 significant digits" if m.num is not None else
                       "intervals [lo, hi], each bound a double written exactly"),
            **m.info}


def drn_text(m: ExplicitModel, spec_name: str = "") -> str:
    """The DRN text of ``m`` (module docstring)."""
    vals = _entry_texts(m, decimals=False)
    labels = _state_labels(m)
    out = _header(m, spec_name, "//")
    out += ["@type: MDP", "@parameters", "", "@reward_models", "", "@nr_states",
            str(m.n_states), "@nr_choices", str(m.n_choices), "@model"]
    cols = m.cols.tolist()
    groups, row_ptr = m.groups.tolist(), m.row_ptr.tolist()
    for s in range(m.n_states):
        out.append(f"state {s}" + "".join(f" {x}" for x in labels[s]))
        for r in range(groups[s], groups[s + 1]):
            out.append(f"\taction {m.actions[r]}")
            out.extend([f"\t\t{cols[e]} : {vals[e]}" for e in range(row_ptr[r], row_ptr[r + 1])])
    return "\n".join(out) + "\n"


def prism_texts(m: ExplicitModel, spec_name: str = "") -> tuple[str, str, str]:
    """(.tra, .lab, .sta) of ``m`` in PRISM's explicit format (module docstring)."""
    vals = _entry_texts(m, decimals=True)
    cols = m.cols.tolist()
    tra = [f"{m.n_states} {m.n_choices} {m.n_transitions}"]
    for s in range(m.n_states):
        for k, r in enumerate(range(int(m.groups[s]), int(m.groups[s + 1]))):
            for e in range(int(m.row_ptr[r]), int(m.row_ptr[r + 1])):
                tra.append(f"{s} {k} {cols[e]} {vals[e]} {m.actions[r]}")
    names = sorted(m.labels, key=lambda k: (k != "init", k))
    lab = [" ".join(f'{i}="{n}"' for i, n in enumerate(names))]
    for s in range(m.n_states):
        have = [str(i) for i, n in enumerate(names) if m.labels[n][s]]
        if have:
            lab.append(f"{s}: " + " ".join(have))
    space = m.space
    dim = space.abstraction.grid.dim if space is not None and \
        space.abstraction.grid is not None else 0
    has_q = space is not None and hasattr(space, "qs")      # a product: the automaton state
    sta = ["(" + ",".join(["cell"] + [f"i{d + 1}" for d in range(dim)]
                          + (["q"] if has_q else [])) + ")"]
    for s in range(m.n_states):
        c = int(m.cells[s])
        d = m.describe(s)
        idx = list(d.get("index", [-1] * dim)) + ([d.get("q", -1)] if has_q else [])
        sta.append(f"{s}:(" + ",".join(str(v) for v in [c] + idx) + ")")
    return ("\n".join(tra) + "\n", "\n".join(lab) + "\n", "\n".join(sta) + "\n")


def write(m: ExplicitModel, out: Path | str, fmt: str, spec_name: str = "") -> list[Path]:
    """Write ``m`` as ``fmt`` (``drn`` or ``prism``) with its sidecar, atomically; the paths."""
    paths = output_paths(out, fmt)
    texts = [drn_text(m, spec_name)] if fmt == "drn" else list(prism_texts(m, spec_name))
    texts.append(json.dumps(sidecar(m, spec_name, fmt), indent=1, default=str))
    with atomic_files(paths) as tmps:
        for t, text in zip(tmps, texts):
            Path(t).write_text(text, encoding="utf-8")
    return paths


__all__ = ["FORMATS", "output_paths", "drn_text", "prism_texts", "sidecar", "write"]
