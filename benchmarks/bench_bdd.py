"""The BDD backend on one example, phase by phase, with CUDD's own figures (issue 20).

    python benchmarks/bench_bdd.py vanderpol:0.05 vanderpol:0.02
    python benchmarks/bench_bdd.py vanderpol:0.02 --option order=blocks --option lfp=false
    python benchmarks/bench_bdd.py vanderpol:0.02 --whole          # `satsynth run`, a child

Per case, in one process: the abstraction (not part of the backend's figures), then the
phases of ``synthesis.pipeline.synthesize`` on the BDD backend (benchmarks/bench_backends.py's
``run_phases``: setup — the relations and the target sets —, W̄, W̲ warm-started, the
controller, the worst-case Büchi set, L̄), each in **CPU seconds** (``time.process_time``),
and CUDD's statistics of the run's manager: relation nodes, peak nodes (``peak_nodes``: the
most nodes, dead ones included, the unique table held), peak live nodes, reorderings and the
time CUDD spent in them (``reordering_time``), the sifting after the build. ``--yardstick
explicit`` also runs the explicit backend and checks every set and the controller against it.
``--whole`` instead times ``python -m satsynth run SPEC --eta η --backend bdd`` in a child
process: its user + system CPU (``resource.getrusage(RUSAGE_CHILDREN)``) and wall seconds,
and from its summary.json the CPU seconds per phase and the same CUDD figures.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

from bench_backends import run_phases, system_of  # noqa: E402
from satsynth.abstraction import abstract  # noqa: E402

CUDD = ("relation_nodes", "peak_nodes", "peak_live_nodes", "n_reorderings",
        "reordering_seconds", "sift_seconds", "order", "reorder")


def _value(text: str):
    low = text.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return float(text) if "." in text else int(text)
    except ValueError:
        return text


def phases(spec: str, options: dict, yardstick: str | None) -> list[str]:
    """The report of one in-process run (module docstring)."""
    c = time.process_time()
    a = abstract(system_of(spec))
    t_abs = time.process_time() - c
    cpu, _counts, masks, ctrl, stats = run_phases(a, "bdd", options)
    rows = [f"{spec}: {int(a.valid.sum()):,} cells × {a.n_inputs} inputs, options {options} — "
            f"CPU seconds (time.process_time); load {os.getloadavg()[0]:.1f}",
            f"abstraction {t_abs:.2f}"]
    rows += [f"{k} {v:.2f}" for k, v in cpu.items()]
    rows.append(f"setup + W̄ + W̲ + controller {sum(cpu[k] for k in list(cpu)[:4]):.2f}; "
                f"all phases {sum(cpu.values()):.2f}")
    rows += [f"{k}: {stats[k]}" for k in CUDD if k in stats]
    if yardstick:
        _y, _, ymasks, yctrl, _ = run_phases(a, yardstick)
        agree = all(np.array_equal(ymasks[k], masks[k]) for k in ymasks) \
            and np.array_equal(yctrl, ctrl)
        rows.append(f"agree with {yardstick} (W̄, W̲, worst case, L̄, controller): "
                    f"{'yes' if agree else 'NO'}")
    return rows


def whole(spec: str, timeout: float) -> list[str]:
    """``satsynth run`` of the case in a child process: CPU (user + sys) and wall seconds."""
    name, _, eta = spec.partition(":")
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "satsynth", "run", str(ROOT / "examples" / f"{name}.toml"),
               "--backend", "bdd", "--out", str(Path(out) / "run"), "-q"]
        if eta:
            cmd += ["--eta", eta]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        w = time.perf_counter()
        try:
            rc: int | str = subprocess.run(cmd, cwd=ROOT, timeout=timeout).returncode
        except subprocess.TimeoutExpired:
            rc = f"timed out after {timeout:.0f} s"
        wall = time.perf_counter() - w
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        summary = Path(out) / "run" / "summary.json"
        got = json.loads(summary.read_text()) if summary.exists() else {}
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    rows = [f"{spec}: satsynth run --backend bdd: exit {rc}, CPU {cpu:.1f} s (user + sys), "
            f"wall {wall:.1f} s, peak RSS {after.ru_maxrss / 1024:.0f} MB, "
            f"load {os.getloadavg()[0]:.1f}"]
    if got:
        rows.append("phases, CPU s (summary.json cpu_times): " + ", ".join(
            f"{k} {v:.2f}" for k, v in got.get("cpu_times", {}).items()))
        st = got.get("backend_stats", {})
        rows += [f"{k}: {st[k]}" for k in CUDD if k in st]
    return rows


def main(argv=None) -> int:
    """Parse the arguments and print each case's report."""
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("cases", nargs="+", help="EXAMPLE:ETA, e.g. vanderpol:0.02")
    p.add_argument("--option", action="append", default=[], metavar="KEY=VALUE",
                   help="a BDD backend option (docs/bdd-backend.md), e.g. order=blocks")
    p.add_argument("--yardstick", default=None, help="also run this backend and compare")
    p.add_argument("--whole", action="store_true", help="time `satsynth run` in a child")
    p.add_argument("--timeout", type=float, default=900.0, help="seconds for --whole")
    args = p.parse_args(argv)
    options = {}
    for kv in args.option:
        key, sep, val = kv.partition("=")
        if not sep:
            p.error(f"--option {kv!r}: write KEY=VALUE, e.g. order=blocks")
        options[key] = _value(val)
    for spec in args.cases:
        rows = whole(spec, args.timeout) if args.whole else phases(spec, options, args.yardstick)
        print("\n".join(rows), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
