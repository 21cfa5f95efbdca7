"""Bit-for-bit behaviour check: run every example through the CLI on two trees and compare.

A refactor must not change any set, controller, exported file or summary key. This script runs
a fixed list of CLI cases (every example, every backend where it is small enough, every export
format, SCOTS and JSON interop, simulation, crosscheck, z3 proofs and tightening) once with the
working tree and once with a reference commit (checked out into a temporary git worktree), and
compares a digest of everything each case wrote:

* ``.npz`` archives: every array's dtype, shape and bytes, and the JSON ``meta`` entry;
* ``.json`` files: the document with wall/CPU times and memory removed (they are measurements,
  not results); a run's ``manifest.json`` with the names of its files, not their hashes (each file is
  digested on its own; the hashes of ``summary.json`` and ``abstraction.npz`` cover times);
* other files (DIMACS, AIGER, SMT-LIB2, ``.scs``, PNG): their bytes;
* stdout: with timings (``0.12s``, ``3.4 ms``) and the crosscheck phase-time table blanked.

Usage::

    python benchmarks/digests.py --ref 39a2793            # compare the working tree with it
    python benchmarks/digests.py --ref 39a2793 --full     # also VdP at η = 0.02 (the example)
    python benchmarks/digests.py --write digests.json     # only record the working tree's

Exit 0 when every case has the same digest on both trees.
"""
from __future__ import annotations

import argparse
import hashlib
import io
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
EX = ROOT / "examples"
DATA = ROOT / "tests" / "data"

_MAIN = "import sys; from satsynth.cli import main; sys.exit(main(sys.argv[1:]))"
_VOLATILE = ("seconds", "times", "time", "memory", "wall")


def cases(full: bool) -> list[tuple[str, list[list[str]]]]:
    """(name, [argv, ...]) — the argv lists run in order in one fresh directory; ``{ex}`` is
    the examples folder, ``{data}`` the test data folder."""
    out: list[tuple[str, list[list[str]]]] = []
    for ex in ("two-cell", "two-cell-no-epsilon"):
        for b in ("explicit", "sat", "sat-qe", "bdd"):
            out.append((f"run {ex} {b}", [["run", f"{{ex}}/{ex}.toml", "--backend", b, "--out",
                                           "r", "--all-sets", "--save-abstraction"]]))
    grid_runs = [("robot", "0.1", ("explicit", "sat", "bdd")),
                 ("robot", "0.25", ("sat-qe",)),
                 ("robot", "0.05", ("explicit", "sat")),
                 ("vanderpol", "0.25", ("explicit", "sat", "bdd")),
                 ("vanderpol", "0.05", ("explicit",)),
                 ("dubins", "0.2", ("explicit", "bdd")),
                 ("dubins", "0.1", ("explicit",)),
                 ("dubins-paper", "0.2", ("explicit", "sat"))]
    if full:
        grid_runs.append(("vanderpol", "0.02", ("explicit",)))
    for ex, eta, backends in grid_runs:
        for b in backends:
            out.append((f"run {ex} {eta} {b}", [["run", f"{{ex}}/{ex}.toml", "--eta", eta,
                                                 "--backend", b, "--out", "r", "--all-sets",
                                                 "--save-abstraction"]]))
    out.append(("run robot 0.1 cold", [["run", "{ex}/robot.toml", "--eta", "0.1", "--cold",
                                        "--out", "r"]]))
    for ex, eta in (("robot", "0.1"), ("two-cell", None), ("dubins", "0.2")):
        e = ["--eta", eta] if eta else []
        for what in ("w_under", "w_over", "l_over", "controller", "f_over", "f_under"):
            for fmt in ("dimacs", "aiger", "smt2"):
                out.append((f"export {ex} {what} {fmt}",
                            [["export", f"{{ex}}/{ex}.toml", *e, "--what", what, "--format",
                              fmt, "-o", "f.out", "--varmap", "vm.json"]]))
    out.append(("scots robot", [["run", "{ex}/robot.toml", "--eta", "0.1", "--out", "r", "-q"],
                                ["scots-export", "r", "-o", "s", "--sets", "all"],
                                ["scots-import", "s/controller.scs", "-o", "i",
                                 "--spec", "{ex}/robot.toml", "--eta", "0.1"]]))
    for f in ("scots_controller.scs", "scots_controller_vector.scs", "scots_target.scs"):
        out.append((f"scots-import {f}", [["scots-import", f"{{data}}/{f}", "-o", "i"]]))
    out.append(("abstraction json robot", [
        ["abstraction-export", "{ex}/robot.toml", "--eta", "0.1", "-o", "a.json"],
        ["abstraction-run", "a.json", "--backend", "sat", "--out", "r"]]))
    out.append(("abstraction json two-cell", [
        ["abstraction-export", "{ex}/two-cell.toml", "-o", "a.json"],
        ["abstraction-run", "a.json", "--out", "r"]]))
    out.append(("simulate robot", [
        ["run", "{ex}/robot.toml", "--eta", "0.1", "--out", "r", "-q"],
        ["simulate", "{ex}/robot.toml", "--eta", "0.1", "--run", "r", "--samples", "4",
         "--steps", "60", "--seed", "3", "--out", "t.npz"],
        ["simulate", "{ex}/robot.toml", "--eta", "0.1", "--x0", "0.3,0.3", "--x0", "1.5,0.2",
         "--steps", "30"]]))
    out.append(("plot robot", [["plot", "{ex}/robot.toml", "--eta", "0.1", "--trajectories",
                                "2", "-o", "p.png"]]))
    out.append(("plot dubins", [["plot", "{ex}/dubins.toml", "--eta", "0.2", "--dims", "0,2",
                                 "-o", "p.png"]]))
    out.append(("crosscheck robot", [["crosscheck", "{ex}/robot.toml", "--eta", "0.1",
                                      "--backends", "explicit,bdd,sat"]]))
    out.append(("crosscheck two-cell", [["crosscheck", "{ex}/two-cell.toml", "--backends",
                                         "explicit,bdd,sat,sat-qe"]]))
    out.append(("verify-reach robot", [["verify-reach", "{ex}/robot.toml", "--eta", "0.1",
                                        "--sample", "12", "--jobs", "1", "-q"]]))
    out.append(("verify-reach vanderpol", [["verify-reach", "{ex}/vanderpol.toml", "--eta",
                                            "0.25", "--sample", "12", "--jobs", "1", "-q"]]))
    out.append(("verify-reach dubins", [["verify-reach", "{ex}/dubins.toml", "--eta", "0.4",
                                         "--sample", "6", "--jobs", "1", "-q"]]))
    out.append(("verify-reach vanderpol pool", [["verify-reach", "{ex}/vanderpol.toml", "--eta",
                                                 "0.25", "--sample", "12", "--jobs", "2",
                                                 "-q"]]))
    out.append(("verify-reach mutate", [["verify-reach", "{ex}/vanderpol.toml", "--eta", "0.25",
                                         "--sample", "6", "--jobs", "1", "--mutate", "x2:hi",
                                         "-q"]]))
    out.append(("run vanderpol tighten", [["run", "{ex}/vanderpol.toml", "--eta", "0.5",
                                           "--tighten", "--jobs", "1", "--out", "r", "-q",
                                           "--save-abstraction"]]))
    out.append(("run robot verify-reach", [["run", "{ex}/robot.toml", "--eta", "0.2",
                                            "--verify-reach", "--jobs", "1", "--out", "r",
                                            "-q"]]))
    out.append(("bad inputs", [["run", "{ex}/nope.toml"], ["run", "{ex}/robot.toml", "--eta",
                                                           "-1"],
                               ["export", "{ex}/robot.toml", "--what", "banana", "-o", "x"]]))
    return out


def _strip(obj):
    if isinstance(obj, dict):
        return {k: _strip(v) for k, v in obj.items()
                if not any(w in k.lower() for w in _VOLATILE)}
    if isinstance(obj, list):
        return [_strip(v) for v in obj]
    return obj


def _file_digest(p: Path) -> str:
    h = hashlib.sha256()
    if p.suffix == ".npz":
        with np.load(p, allow_pickle=False) as z:
            for k in sorted(z.files):
                a = z[k]
                if k == "meta":
                    h.update(json.dumps(_strip(json.loads(str(a))), sort_keys=True).encode())
                else:
                    h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
                    h.update(np.ascontiguousarray(a).tobytes())
    elif p.name == "manifest.json":   # a run's manifest: the files it lists, not their hashes
        # (each listed file is digested on its own, measurements removed; the hashes of
        # summary.json and of abstraction.npz, whose meta holds the abstraction's seconds,
        # change from one run to the next of the same tree)
        d = json.loads(p.read_text())
        d["files"] = sorted(d.get("files", {}))
        h.update(json.dumps(_strip(d), sort_keys=True).encode())
    elif p.suffix == ".json":
        h.update(json.dumps(_strip(json.loads(p.read_text())), sort_keys=True).encode())
    else:
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


_TIME = re.compile(r"\d+(\.\d+)?(e[-+]?\d+)?\s*(ms|s|MB|GB)\b")


def _stdout_digest(text: str) -> str:
    lines, skip = [], False
    for line in text.splitlines():
        if line.startswith("phase (s)"):
            skip = True
        if skip:
            if not line.strip():
                skip = False
            continue
        lines.append(_TIME.sub("<t>", line))
    return hashlib.sha256("\n".join(lines).encode()).hexdigest()[:16]


def run_case(tree: Path | None, argvs: list[list[str]]) -> dict:
    """Run one case in a fresh directory with the package from ``tree`` (None: as installed);
    the digest of its exit codes, stdout and files."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    env["MPLBACKEND"] = "Agg"
    with tempfile.TemporaryDirectory() as d:
        record = []
        for argv in argvs:
            argv = [a.replace("{ex}", str(EX)).replace("{data}", str(DATA)) for a in argv]
            p = subprocess.run([sys.executable, "-c", _MAIN, *argv], cwd=d, env=env,
                               capture_output=True, text=True)
            record.append({"rc": p.returncode, "stdout": _stdout_digest(p.stdout)})
        files = {}
        for f in sorted(Path(d).rglob("*")):
            if f.is_file():
                files[str(f.relative_to(d))] = _file_digest(f)
        return {"steps": record, "files": files}


def collect(tree: Path | None, full: bool, only: str | None) -> dict:
    out = {}
    for name, argvs in cases(full):
        if only and not re.search(only, name):
            continue
        t0 = time.perf_counter()
        out[name] = run_case(tree, argvs)
        print(f"  {name}: {time.perf_counter() - t0:.1f}s", file=sys.stderr)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ref", help="reference commit to compare against")
    ap.add_argument("--write", metavar="FILE", help="write the working tree's digests as JSON")
    ap.add_argument("--against", metavar="FILE", help="compare with digests written earlier")
    ap.add_argument("--full", action="store_true", help="include VdP at η = 0.02")
    ap.add_argument("--only", metavar="REGEX", help="only the cases whose name matches")
    args = ap.parse_args(argv)
    print("working tree:", file=sys.stderr)
    mine = collect(ROOT, args.full, args.only)
    if args.write:
        Path(args.write).write_text(json.dumps(mine, indent=1, sort_keys=True))
    ref = None
    if args.against:
        ref = json.loads(Path(args.against).read_text())
    elif args.ref:
        wt = Path(tempfile.mkdtemp(prefix="satsynth-ref-"))
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(wt),
                        args.ref], check=True, capture_output=True)
        try:
            print(f"reference {args.ref}:", file=sys.stderr)
            ref = collect(wt, args.full, args.only)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(wt)],
                           capture_output=True)
            shutil.rmtree(wt, ignore_errors=True)
    if ref is None:
        return 0
    rows, bad = [], 0
    for name in mine:
        if name not in ref:
            rows.append((name, "new case"))
            continue
        same = mine[name] == ref[name]
        bad += not same
        why = "same" if same else _diff(ref[name], mine[name])
        rows.append((name, why))
    w = max(len(r[0]) for r in rows)
    buf = io.StringIO()
    for name, why in rows:
        print(f"{name.ljust(w)}  {why}", file=buf)
    print(buf.getvalue(), end="")
    print(f"{len(rows) - bad} of {len(rows)} cases identical")
    return 1 if bad else 0


def _diff(a: dict, b: dict) -> str:
    out = []
    for i, (x, y) in enumerate(zip(a["steps"], b["steps"])):
        if x != y:
            out.append(f"step {i}: rc {x['rc']}->{y['rc']}" if x["rc"] != y["rc"]
                       else f"step {i}: stdout")
    for f in sorted(set(a["files"]) | set(b["files"])):
        if a["files"].get(f) != b["files"].get(f):
            out.append(f"file {f}")
    return "DIFFERENT: " + ", ".join(out)


if __name__ == "__main__":
    sys.exit(main())
