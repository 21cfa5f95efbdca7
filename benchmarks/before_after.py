"""|W̲|, |W̄| and λ(W̲)/λ(W̄) per example and η on two trees — a reference commit and the
working tree — beside the paper's ratio (docs/table1.md, "Before and after exact faces").

Each row runs ``satsynth run`` (explicit backend, warm start) in its own process on each tree
and reads its summary.json; the reference tree is ``git archive``d into a temporary directory
and put first on PYTHONPATH. Times are CPU seconds (abstraction + W̄ + W̲).

    python benchmarks/before_after.py --ref ef869c3                  # every row
    python benchmarks/before_after.py --ref ef869c3 vanderpol:0.02   # some rows
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ROWS = ["vanderpol:0.02", "vanderpol:0.03", "dubins:0.1", "dubins:0.07", "dubins:0.05",
        "dubins-paper:0.1", "dubins-paper:0.07", "dubins-paper:0.05", "robot:0.1", "robot:0.05",
        "robot:0.025"]
#: the paper's λ(W̲)/λ(W̄) (Table 1; its Dubins figures are for V = 0.1, i.e. dubins-paper)
PAPER = {"vanderpol:0.02": "73.0 %", "dubins-paper:0.1": "80.0 %",
         "dubins-paper:0.07": "83.8 %", "dubins-paper:0.05": "87.2 %"}
_MAIN = "import sys; from satsynth.cli import main; sys.exit(main(sys.argv[1:]))"


def run(tree: Path | None, example: str, eta: str) -> dict:
    """One ``satsynth run`` on ``tree`` (None: the working tree); its summary.json."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree) + os.pathsep + env.get("PYTHONPATH", "")
    with tempfile.TemporaryDirectory() as d:
        cmd = [sys.executable, "-c", _MAIN, "run", str(ROOT / "examples" / f"{example}.toml"),
               "--eta", eta, "--out", d, "--quiet"]
        p = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=d)
        if p.returncode != 0:
            return {"error": p.stderr.strip()[-300:]}
        return json.loads((Path(d) / "summary.json").read_text())


def cell(s: dict) -> tuple[str, str, str]:
    """|W̲|, |W̄|, the ratio of one summary."""
    if "error" in s:
        return ("error", "", "")
    r = "n/a" if s["ratio"] is None else f"{100 * s['ratio']:.1f} %"
    return (str(s["w_under"]), str(s["w_over"]), r)


def cpu(s: dict) -> str:
    """CPU seconds of abstraction + W̄ + W̲."""
    if "error" in s:
        return "-"
    c = s["cpu_times"]
    return f"{c['abstraction'] + c['w_over'] + c['w_under']:.1f}"


def faces_table(out: list) -> list[str]:
    """The faces of the 'after' runs (summary.json abstraction.faces): asked, decided exactly,
    sent to z3, undecided, what changed, and the z3 decider's CPU seconds."""
    kinds = ("fo_layer", "fu_layer", "sink", "obstacle")
    lines = ["| example | η | faces asked | exact | z3 | undecided | changed: Fo layers | Fu layers "
             "| sink flags | obstacle | z3 CPU s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in out:
        f = r["after"].get("abstraction", {}).get("faces")
        if not f:
            continue
        tot = {c: sum(f[k][c] for k in kinds) for c in ("faces", "exact", "z3", "undecided")}
        ex, eta = r["row"].split(":")
        lines.append(f"| {ex} | {eta} | {tot['faces']} | {tot['exact']} | {tot['z3']} | "
                     f"{tot['undecided']} | " + " | ".join(str(f[k]["changed"]) for k in kinds)
                     + f" | {f['decider_cpu_seconds']:.2f} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rows", nargs="*", default=ROWS, help="EXAMPLE:ETA")
    ap.add_argument("--ref", required=True, help="the reference commit (before)")
    ap.add_argument("--json", help="also write every summary as JSON")
    args = ap.parse_args(argv)
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "ref"
        tree.mkdir()
        arch = subprocess.run(["git", "-C", str(ROOT), "archive", args.ref, "satsynth"],
                              capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=arch, check=True)
        print(f"before = {args.ref}, after = the working tree; CPU seconds (abstraction + W̄ + "
              "W̲) of `satsynth run`, explicit backend")
        print()
        print("| example | η | before: W̲ | before: W̄ | before: ratio | after: W̲ | after: W̄ "
              "| after: ratio | paper: ratio | CPU s before / after |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for row in args.rows:
            ex, eta = row.split(":")
            b, a = run(tree, ex, eta), run(None, ex, eta)
            out.append({"row": row, "before": b, "after": a})
            print(f"| {ex} | {eta} | " + " | ".join(cell(b) + cell(a))
                  + f" | {PAPER.get(row, '—')} | {cpu(b)} / {cpu(a)} |", flush=True)
    print()
    print("\n".join(faces_table(out)))
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
