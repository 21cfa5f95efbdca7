"""Issue 10 §5: a standing fuzz test of the command line. Valid specs and run directories are
mutated — keys dropped, duplicated, retyped and misspelt; numbers made NaN, ±inf, 0, negative or
huge; bounds swapped; expressions broken; files truncated, replaced by garbage or by a
directory — and given to every command with mutated arguments and output paths that are files,
directories, missing or nested under a file; and (issue 19) special and read-only output paths
(a FIFO with a reader, a null and a full character device of the case's own, a socket, a
directory of mode 0555; as an input, a zero device that never ends), outputs aimed into the
run directory (its files, the directory, a link into it), periodic specs with noise wider than half the period (period 2, widths up to
3), and SCOTS files of the wrong type for their role (a grid or a set as the controller or the
winning domain).

Nothing is overwritten: the run directory's files keep their bytes (but for a run written
there with ``--force``) and a special output keeps its kind.

Every outcome must be exit 0 or exit 2 — never exit 1 (but for ``check``, whose exit 1 is its
verdict "refuted" or "not certified"), never a traceback or an "internal error",
never a warning leaking from numpy — and nothing may be written outside the case's own
temporary directory. ``SATSYNTH_FUZZ=N`` sets the number of cases (default
:data:`DEFAULT_CASES`, the same cases every run; the issue's long run is ``SATSYNTH_FUZZ=10000``,
random cases); ``SATSYNTH_FUZZ_LOG=FILE`` appends one JSON line per case (command, exit code)
after it ran; ``SATSYNTH_FUZZ_PRE=FILE`` appends one *before* it runs, flushed to disk (the spec's
text, the damage done to the run, the command): the case a kill (OOM, a hang) interrupts is the
file's last line, and :func:`replay` rebuilds it alone. Run under a memory cap
(``ulimit -v 8000000``), a case that meets it fails: no case may end "out of memory" (a
:class:`MemoryError` the up-front estimate missed; the 24 GB finding of issue 19 was an input
that never ends, read whole: :mod:`satsynth.model.input_files`).

Issue 19 adds three properties (``CASES // 20`` cases each): exact-number literals (held
exactly, or refused naming the field and the literal), wide periodic noise (``run`` then
``check --run`` certify), and SCOTS files of every type in every role (exit 2 exactly when the
type cannot play it).
"""
from __future__ import annotations

import copy
import hashlib
import io
import json
import os
import re
import resource
import shutil
import socket
import stat
import tempfile
import threading
import time
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from satsynth.cli import main

DEFAULT_CASES = 300
CASES = int(os.environ.get("SATSYNTH_FUZZ", DEFAULT_CASES))
ROOT = Path(__file__).resolve().parents[1]

BASE = {
    "name": "fuzz",
    "parameters": {"a": 0.2, "tau": "a/3"},   # (a/2 puts sup f on a Fu line: z3 faces)
    "region": {"lo": [-0.125, -0.125], "hi": [2.125, 2.125]},   # SCOTS-aligned (scots-export)
    "grid": {"eta": 0.25},
    "obstacles": [{"lo": [0.5, 0.5], "hi": [1.0, 1.0]}],
    "inputs": {"values": [[0, 0], [0.25, 0]]},
    "noise": {"lo": [-0.1, -0.1], "hi": [0.1, 0.1]},
    "target": {"lo": [1.5, 1.5], "hi": [2, 2]},
    "dynamics": {"x1": "x1 + u1 + tau*sin(x2)", "x2": "x2 + a*u2 + 0.01*sqrt(x1 + 1)"},
}
FINITE = {"kind": "finite", "cells": ["q0", "q1"], "target": ["q1"],
          "transitions": [{"cell": "q0", "f_over": ["q0", "q1"], "f_under": ["q0", "q1"]},
                          {"cell": "q1", "f_over": ["q1"], "f_under": ["q1"]}]}

#: a periodic dimension of period 2 whose noise is up to 3 wide (issue 19 B1: wider than half
#: the period, than the period itself)
PERIODIC = {
    "name": "fuzz-periodic",
    "region": {"lo": [0, 0], "hi": [2, 2], "periodic": [0]},
    "grid": {"eta": 0.25},
    "inputs": {"values": [[0], [0.25]]},
    "noise": {"lo": [-0.75, -0.05], "hi": [0.75, 0.05]},
    "target": {"lo": [0, 1.5], "hi": [2, 2]},
    "dynamics": {"x1": "x1 + u1", "x2": "x2 + 0.1*sin(x1)"},
}
PERIODIC_WIDTHS = [0.5, 1, 1.5, 1.75, 2, 2.5, 3]

NUMBERS = [float("nan"), float("inf"), float("-inf"), 0, 0.0, -1, -0.25, 1e308, -1e308, 1e-308,
           10 ** 30, 3, 0.1, "pi", "1/0", "-pi/2", True, "x1", "", [1, 2]]
TEXTS = ["x1 +", "x1 ** 1000000", "sqrt(-1)", "x1/0", "abs(x1)", "x1 if x1 > 0 else 1",
         "__import__('os')", "x1^0.5", "1e308*1e308*x1", "x1 + sqrt(x2 - 5)", "x9", "(((x1",
         "x1 + 1/(x2 - 1)", "exp(1000*x1)", "x1**-1", "u1 * u2 / (u1 - u1)", "x1\x00", "é"]
NAMES = ["../../escape", "/tmp/fuzz-abs-escape", "a/b", ".hidden", "..", "ok-name", "", "x" * 200,
         "Van der Pol", "\n"]


# -- building TOML by hand (duplicate keys need text) ------------------------------------------
def _val(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        return {"nan": "nan", "inf": "inf", "-inf": "-inf"}.get(repr(v), repr(v))
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {_val(x)}" for k, x in v.items()) + "}"
    return repr(v)


def _tables(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def to_toml(d: dict, dup: str | None = None) -> str:
    """``d`` as TOML (``dup``: a key written twice, which TOML forbids)."""
    lines = []
    for k, v in d.items():
        if not isinstance(v, dict) and not _tables(v):
            lines.append(f"{json.dumps(k)} = {_val(v)}")
            if k == dup:
                lines.append(f"{json.dumps(k)} = {_val(v)}")
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"[{json.dumps(k)}]")
            for kk, vv in v.items():
                lines.append(f"{json.dumps(kk)} = {_val(vv)}")
                if kk == dup:
                    lines.append(f"{json.dumps(kk)} = {_val(vv)}")
        elif _tables(v):
            for item in v:
                lines.append(f"[[{json.dumps(k)}]]")
                lines += [f"{json.dumps(kk)} = {_val(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def _paths(d, prefix=()):
    """Every (path, value) of the document, tables and lists descended."""
    out = []
    items = d.items() if isinstance(d, dict) else enumerate(d)
    for k, v in items:
        out.append((prefix + (k,), v))
        if isinstance(v, (dict, list)):
            out += _paths(v, prefix + (k,))
    return out


def _set(d, path, value):
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is _DROP:
        del node[path[-1]]
    else:
        node[path[-1]] = value


_DROP = object()


@st.composite
def spec_text(draw) -> str:
    """A valid spec with 0–3 mutations, as TOML text."""
    d = copy.deepcopy(draw(st.sampled_from([BASE, BASE, BASE, FINITE, PERIODIC])))
    if d.get("name") == PERIODIC["name"]:
        w = draw(st.sampled_from(PERIODIC_WIDTHS))
        d["noise"]["lo"][0], d["noise"]["hi"][0] = -w / 2, w / 2
        if draw(st.booleans()):
            d["region"] = {"lo": [0], "hi": [2], "periodic": [0]}
            d["noise"] = {"lo": [-w / 2], "hi": [w / 2]}
            d["target"] = {"lo": [0.5], "hi": [1]}
            d["inputs"] = {"values": [[]]}
            d["dynamics"] = {"x1": "x1"}
    dup = None
    for _ in range(draw(st.sampled_from([0, 0, 0, 1, 1, 2, 3]))):
        paths = _paths(d)
        if not paths:
            break
        path, value = draw(st.sampled_from(paths))
        op = draw(st.sampled_from(["drop", "retype", "number", "swap", "expr", "misspell", "dup",
                                   "name", "list"]))
        try:
            if op == "drop":
                _set(d, path, _DROP)
            elif op == "retype":
                _set(d, path, draw(st.sampled_from([5, "text", [1], {"k": 1}, True, [], 2.5])))
            elif op == "number":
                _set(d, path, draw(st.sampled_from(NUMBERS)))
            elif op == "swap" and isinstance(value, dict) and {"lo", "hi"} <= set(value):
                value["lo"], value["hi"] = value["hi"], value["lo"]
            elif op == "expr":
                _set(d, path, draw(st.sampled_from(TEXTS)) if draw(st.booleans())
                     else str(value)[:-1] + draw(st.sampled_from(list("+-*/()^,. x1"))))
            elif op == "misspell" and len(path) >= 1 and isinstance(path[-1], str):
                node = d
                for k in path[:-1]:
                    node = node[k]
                node[path[-1] + draw(st.sampled_from(["s", "_", "x"]))] = node.pop(path[-1])
            elif op == "dup" and isinstance(path[-1], str):
                dup = path[-1]
            elif op == "name":
                d["name"] = draw(st.sampled_from(NAMES))
            elif op == "list" and isinstance(value, list):
                _set(d, path, value + value[:1] if draw(st.booleans()) else value[:-1])
        except (KeyError, IndexError, TypeError):
            pass
    return to_toml(d, dup)


# -- the command lines ---------------------------------------------------------------------------
#: half of the draws are valid, so that the mutated cases reach the deep end of each command
ETAS = [None] * 7 + ["0.5", "0.25", "0.4 0.5"] * 2 + ["0", "-1", "nan", "inf", "1e-9", "3",
                                                       "0.25 0.25 0.25", "x"]
OUTS = ["new"] * 6 + ["nested/deeper", "file", "dir", "fulldir", "underfile", "spec", "run",
                      # issue 19: special and read-only paths, outputs aimed into the run
                      "fifo", "nullnode", "fullnode", "socket", "rodir", "inrun", "runfile",
                      "runmanifest", "runlink",
                      # the 24 GB finding: as an input, a device that never ends (/dev/zero's)
                      "zeronode"]
#: character devices made in a case (their minor numbers): /dev/null's, /dev/full's (reads
#: zeros for ever, as an input; writes fail), /dev/zero's (reads zeros for ever)
DEVICES = {"nullnode": 3, "fullnode": 7, "zeronode": 5}
GOOD = 4      # of five draws of a yes/no option, this many take the valid side


def _sometimes(draw, good, bad):
    return draw(st.sampled_from([good] * GOOD + [bad]))


def _out_path(case: Path, kind: str, spec: Path) -> str:
    if kind == "file":
        (case / "afile").write_text("x")
        return str(case / "afile")
    if kind == "dir":
        (case / "adir").mkdir(exist_ok=True)
        return str(case / "adir")
    if kind == "fulldir":
        (case / "full").mkdir(exist_ok=True)
        (case / "full" / "keep.txt").write_text("mine")
        return str(case / "full")
    if kind == "underfile":
        (case / "blocker").write_text("x")
        return str(case / "blocker" / "out")
    if kind == "spec":
        return str(spec)
    if kind == "run":
        return str(case / "run")
    if kind == "fifo":
        if not (case / "fifo").exists():
            os.mkfifo(case / "fifo")
            _READERS.append(_FifoReader(case / "fifo"))
        return str(case / "fifo")
    if kind in DEVICES:   # the case's own devices, never the system's
        node = case / kind
        if not node.exists():
            try:
                os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, DEVICES[kind]))
            except OSError:
                return str(case / "new")
        return str(node)
    if kind == "socket":
        sock = case / "sock"
        if not sock.exists():
            s = socket.socket(socket.AF_UNIX)
            s.bind(str(sock))
            s.close()
        return str(sock)
    if kind == "rodir":
        (case / "ro").mkdir(exist_ok=True)
        os.chmod(case / "ro", 0o555)
        return str(case / "ro" / "out")
    if kind == "inrun":
        return str(case / "run" / "out")
    if kind == "runfile":
        return str(case / "run" / "sets.npz")
    if kind == "runmanifest":
        return str(case / "run" / "manifest.json")
    if kind == "runlink":
        if not (case / "link").is_symlink():
            os.symlink(case / "run" / "controller.npz", case / "link")
        return str(case / "link")
    return str(case / kind)


class _FifoReader:
    """Drains a FIFO in a thread, never blocking for good: opened non-blocking (so the command
    writing it never waits for a reader), read until its writer closes it or the case ends."""

    def __init__(self, fifo: Path):
        self.fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        got = False
        while not self.stop.is_set():
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                time.sleep(0.005)
                continue
            if chunk:
                got = True
            elif got:
                got = False          # one writer done; another may come
            else:
                time.sleep(0.005)
        os.close(self.fd)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=5)


_READERS: list[_FifoReader] = []


RUN_FILES = ["sets.npz", "controller.npz", "summary.json", "manifest.json", "a.json",
             "a.json.gz", "scs/controller.scs", "scs/w_under.scs", "certificate.npz",
             "geometry.json"]


def _damage_run(run: Path, how: str, which: int) -> None:
    if how == "none":
        return
    target = run / RUN_FILES[which % len(RUN_FILES)]
    if how == "truncate" and target.is_file():
        target.write_bytes(target.read_bytes()[: len(target.read_bytes()) // 3])
    elif how == "garbage":
        target.write_bytes(b"\x00\xffgarbage" * 7)
    elif how == "dir":
        target.unlink()
        target.mkdir()
    elif how == "missing":
        target.unlink()


@st.composite
def command(draw, case: Path, spec: Path, run: Path) -> list[str]:
    cmd = draw(st.sampled_from(["run", "run", "run", "simulate", "plot", "export", "verify-reach",
                                "crosscheck", "abstraction-export", "abstraction-run",
                                "scots-export", "scots-import", "check", "check"]))
    eta = draw(st.sampled_from(ETAS))
    eta_args = ["--eta", *eta.split()] if eta else []
    out = _out_path(case, draw(st.sampled_from(OUTS)), spec)
    # as an input, a FIFO nobody writes is read forever (as `cat FIFO` is): inputs never are one
    inp = str(case / "new") if out == str(case / "fifo") else out
    extra: list[str] = []
    if draw(st.booleans()):
        extra += ["--memory-limit", draw(st.sampled_from(["64M", "8G", "8G", "1K", "abc"]))]
    if cmd == "run":
        argv = ["run", str(spec), *eta_args, "-q"]
        if draw(st.booleans()):
            argv += ["--out", out]
        argv += draw(st.sampled_from([[], ["--force"], ["--cold"], ["--tighten"],
                                      ["--tighten-where", "all"], ["--backend", "bdd"],
                                      ["--save-abstraction"], ["--probability"],
                                      ["--probability", "--tolerance", "0"],
                                      ["--probability", "--max-iterations", "-1"]]))
    elif cmd in ("simulate", "plot"):
        argv = [cmd, str(spec), *eta_args, "--steps", _sometimes(draw, "3", draw(st.sampled_from(
                ["0", "-1", "x"]))), "--seed", _sometimes(draw, "7", "-1")]
        if draw(st.booleans()):
            argv += ["--run", str(run)]
        if draw(st.booleans()):
            argv += ["--x0", _sometimes(draw, "0.3,0.3", draw(st.sampled_from(
                ["nan,0", "1", "a,b", "1e308,1", "inf,0", "5,5"])))]
        argv += (["--out", out] if cmd == "simulate" else ["-o", out + ".png", "--trajectories",
                                                             "1"]) if draw(st.booleans()) else []
        if draw(st.integers(0, 3)) == 0:   # step two: `simulate --probability`, `plot --probability`
            argv += ["--probability"] + (["--states", "2", "--runs", "2", "--horizon", "5"]
                                         if cmd == "simulate" else [])
    elif cmd == "check":   # #14's checker on the valid run's files (or damaged ones)
        argv = ["check", str(spec), *eta_args, "--no-dask", "--jobs", "1", "--timeout", "2"]
        argv += draw(st.sampled_from([["--run", str(run)], ["--run", str(run)],
                                      ["--certificate", str(run / "certificate.npz")],
                                      ["--scots", str(run / "scs" / "controller.scs")],
                                      ["--controller", str(run / "controller.npz")],
                                      ["--certificate", str(spec)], ["--run", inp], [],
                                      # issue 19: SCOTS files of the wrong type for their role
                                      ["--scots", str(run / "scs" / "grid.scs")],
                                      ["--scots", str(run / "scs" / "w_under.scs")],
                                      ["--scots", str(run / "scs" / "controller.scs"),
                                       "--scots-domain", str(run / "scs" / "grid.scs")],
                                      ["--scots", str(run / "scs" / "controller.scs"),
                                       "--scots-domain", str(run / "scs" / "controller.scs")],
                                      ["--scots", str(run / "scs" / "controller.scs"),
                                       "--scots-domain", str(run / "scs" / "w_under.scs")]]))
        if draw(st.integers(0, 3)) == 0:   # an output of check: the checkpoint
            argv += ["--checkpoint", _out_path(case, draw(st.sampled_from(OUTS)), spec)]
        argv += draw(st.sampled_from([["--no-z3"], ["--no-z3"], ["--json"], []]))
    elif cmd == "export":
        argv = ["export", str(spec), *eta_args, "--what", draw(st.sampled_from(["w_over", "f_under",
                "controller"])), "-o", out]
        if draw(st.booleans()):
            argv += ["--varmap", _out_path(case, draw(st.sampled_from(OUTS)), spec)]
    elif cmd == "verify-reach":
        argv = ["verify-reach", str(spec), *eta_args, "--sample", "2", "--jobs", "1",
                "--timeout", _sometimes(draw, "2", draw(st.sampled_from(["0", "nan"]))), "-q"]
    elif cmd == "crosscheck":
        argv = ["crosscheck", str(spec), *eta_args, "--backends",
                _sometimes(draw, "explicit,bdd", "banana")]
    elif cmd == "abstraction-export":
        argv = ["abstraction-export", str(spec), *eta_args, "-o",
                out + draw(st.sampled_from([".json", ".json.gz", ""]))]
    elif cmd == "abstraction-run":
        src = draw(st.sampled_from([str(run / "a.json")] * 4 + [str(run / "a.json.gz")] * 2
                                   + [str(spec), str(run / "summary.json"), str(run), inp]))
        argv = ["abstraction-run", src] + (["--out", out] if draw(st.booleans()) else [])
    elif cmd == "scots-export":
        argv = ["scots-export", str(run), "-o", out, "--sets",
                draw(st.sampled_from(["w_under", "all", "w_under,w_over", "banana", "",
                                      "controller"]))]
    else:
        src = draw(st.sampled_from([str(run / "scs" / "controller.scs")] * 3
                                   + [str(run / "scs" / "w_under.scs"), str(run / "scs" / "grid.scs"),
                                      str(run / "sets.npz"), str(spec), str(run), inp]))
        argv = ["scots-import", src, "-o", out] + (["--spec", str(spec)] if draw(st.booleans())
                                                   else [])
    if extra and cmd not in ("scots-export", "abstraction-run"):
        argv += extra
    return argv


def _digests(d: Path) -> dict:
    """Every file under ``d`` (links not followed) → its sha256; a special file → its kind."""
    out = {}
    for p in sorted(d.rglob("*")):
        try:
            st_ = os.lstat(p)
        except OSError:
            continue
        if p.name == "check-checkpoint.jsonl":   # (check --run's own file: written there)
            continue
        if stat.S_ISREG(st_.st_mode):
            out[str(p.relative_to(d))] = hashlib.sha256(p.read_bytes()).hexdigest()
        elif not stat.S_ISDIR(st_.st_mode):
            out[str(p.relative_to(d))] = stat.S_IFMT(st_.st_mode)
    return out


def _snapshot(dirs) -> dict:
    out = {}
    for d in dirs:
        try:
            out[str(d)] = sorted(p.name for p in Path(d).iterdir())
        except OSError:
            out[str(d)] = None
    return out


@pytest.fixture(scope="module")
def valid_run(tmp_path_factory):
    return _make_valid_run(tmp_path_factory.mktemp("fuzzrun"))


def _make_valid_run(base: Path) -> Path:
    spec = base / "fuzz.toml"
    spec.write_text(to_toml(BASE))
    assert main(["run", str(spec), "--out", str(base / "run"), "-q"]) == 0
    # inputs of the other readers, kept beside the run (not listed in its manifest: ignored);
    # written outside it and moved in (no command writes into a run directory: issue 19 A2)
    assert main(["scots-export", str(base / "run"), "-o", str(base / "scs"),
                 "--sets", "all"]) == 0
    shutil.move(base / "scs", base / "run" / "scs")
    for name in ("a.json", "a.json.gz"):
        assert main(["abstraction-export", str(spec), "-o", str(base / name)]) == 0
        shutil.move(base / name, base / "run" / name)
    return base / "run"


@pytest.fixture(scope="module")
def cases_dir(tmp_path_factory):
    """The parent of every case's directory: watched for anything written beside a case."""
    return tmp_path_factory.mktemp("fuzzcases")


ESCAPE = Path("/tmp/fuzz-abs-escape")


def _pre_log(case: Path, spec: Path, damage: tuple[str, int], argv: list[str]) -> None:
    """``SATSYNTH_FUZZ_PRE``: the case about to run, one JSON line flushed and synced first (a
    case that kills the process leaves its line last)."""
    pre = os.environ.get("SATSYNTH_FUZZ_PRE")
    if not pre:
        return
    line = json.dumps({"spec": spec.read_text(), "damage": list(damage),
                       "argv": [a.replace(str(case), "CASE") for a in argv]})
    with open(pre, "a") as fh:
        fh.write(line + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def replay(line: str, case: Path, run: Path) -> list[str]:
    """Rebuild the case of a ``SATSYNTH_FUZZ_PRE`` line in the empty directory ``case`` from the
    valid ``run`` (the module fixture's): its spec, its damaged run copy and its output paths (a
    FIFO, a device node, a socket: made as :func:`_out_path` makes them). Returns the argv."""
    rec = json.loads(line)
    (case / "spec.toml").write_text(rec["spec"])
    shutil.copytree(run, case / "run")
    _damage_run(case / "run", rec["damage"][0], rec["damage"][1])
    argv = [a.replace("CASE", str(case)) for a in rec["argv"]]
    kinds = {"afile": "file", "adir": "dir", "full": "fulldir", "blocker": "underfile",
             "fifo": "fifo", **{k: k for k in DEVICES}, "sock": "socket",
             "ro": "rodir", "link": "runlink"}
    for a in argv:
        if a.startswith(str(case) + "/"):
            first = Path(a).relative_to(case).parts[0]
            first = first[:-4] if first.endswith(".png") else first
            if first in kinds:
                _out_path(case, kinds[first], case / "spec.toml")
    return argv


@settings(max_examples=CASES, deadline=None, derandomize=CASES == DEFAULT_CASES,
          suppress_health_check=list(HealthCheck), database=None)
@given(data=st.data())
def test_fuzz_cli(valid_run, cases_dir, data):
    case = Path(tempfile.mkdtemp(prefix="case-", dir=cases_dir))
    watched = [cases_dir, cases_dir.parent, ROOT, ROOT / "examples", ROOT / "tests"]
    before = _snapshot(watched)
    before[str(cases_dir)] = [n for n in before[str(cases_dir)] if n != case.name]
    cwd = os.getcwd()
    try:
        spec = case / "spec.toml"
        spec.write_text(data.draw(spec_text(), label="spec"))
        run = case / "run"
        shutil.copytree(valid_run, run)
        damage = (data.draw(st.sampled_from(["none"] * 6 + ["truncate", "garbage", "dir",
                                                           "missing"]), label="damage"),
                  data.draw(st.integers(0, len(RUN_FILES) - 1), label="which file"))
        _damage_run(run, *damage)
        argv = data.draw(command(case, spec, run), label="argv")
        _pre_log(case, spec, damage, argv)
        cpu0 = time.process_time()
        run_before = _digests(run)
        specials = {p.name: stat.S_IFMT(os.lstat(p).st_mode) for p in case.iterdir()
                    if not stat.S_ISREG(os.lstat(p).st_mode) and not p.is_dir()}
        os.chdir(case)
        out, err = io.StringIO(), io.StringIO()
        with warnings.catch_warnings(record=True) as caught, redirect_stdout(out), \
                redirect_stderr(err):
            warnings.simplefilter("always")
            rc = main(argv)
        err_text = err.getvalue()
        verdict = argv[0] == "check" and rc == 1 and any(
            v in out.getvalue() for v in ("REFUTED", "NOT CERTIFIED", '"verdict": "refuted"',
                                          '"verdict": "not certified"'))
        # verify-reach's exit 1 is its verdict too: a box z3 could not prove (unknown, SPEC §8)
        verdict = verdict or (argv[0] == "verify-reach" and rc == 1
                              and "NOT all boxes proved" in out.getvalue())
        assert rc in (0, 2) or verdict, (argv, rc, err_text)   # check: exit 1 is its verdict
        assert "Traceback" not in err_text and "internal error" not in err_text, (argv, err_text)
        assert "out of memory" not in err_text, (argv, err_text)   # (the estimate missed it)
        if rc == 2:   # one message (argparse's usage errors: "satsynth CMD: error: ...")
            last = err_text.strip().splitlines()[-1]
            assert last.startswith("satsynth") and ": error: " in last, err_text
        log = os.environ.get("SATSYNTH_FUZZ_LOG")
        if log:
            with open(log, "a") as fh:
                fh.write(json.dumps({"argv": argv[:1] + [a.replace(str(case), "CASE") for a in
                                                         argv[1:]], "rc": rc,
                                     "error": err_text.strip().splitlines()[-1][:160]
                                     if rc and err_text.strip() else "",
                                     "cpu_s": round(time.process_time() - cpu0, 3),
                                     "maxrss_kb": resource.getrusage(resource.RUSAGE_SELF)
                                     .ru_maxrss}) + "\n")
        leaked = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
        assert not leaked, (argv, leaked)
        # nothing overwritten: the run (unless a run was written there with --force), and every
        # special file keeps its kind (issue 19 A1, A2)
        if not ("--force" in argv and str(run) in argv):
            assert _digests(run) == run_before, (argv, rc, "the run directory changed")
        for name, kind in specials.items():
            assert stat.S_IFMT(os.lstat(case / name).st_mode) == kind, (argv, name, "replaced")
    finally:
        for r in _READERS:
            r.close()
        _READERS.clear()
        if (case / "ro").exists():
            os.chmod(case / "ro", 0o755)
        os.chdir(cwd)
        after = _snapshot(watched)
        shutil.rmtree(case, ignore_errors=True)
    after[str(cases_dir)] = [n for n in after[str(cases_dir)] if n != case.name]
    assert after == before, "something was written outside the case directory"
    assert not ESCAPE.exists(), "a spec name wrote outside the case directory"


# -- issue 19, classes B and C: exact literals, wide periodic noise, SCOTS roles ----------------
#: number literals as written (TOML text): exact, or refused naming the field — never rounded
LITERALS = ["1.6000000000000000000000001", "1e-400", "-1e-400", "0.1", "1e400", "-1e400",
            "1e-5000", "0.30000000000000000000001", "2.5e-3", "1_000.5", "inf", "nan"]
UNHOLDABLE = {"1e400", "-1e400", "1e-5000", "inf", "nan"}
TRUST_CASES = max(4, CASES // 20)


def _raw_toml(d: dict) -> str:
    """``d`` as TOML, each string ``"@@text@@"`` written as the bare literal ``text``."""
    text = to_toml(d)
    for tok in set(re.findall(r'"@@[^"]*@@"', text)):
        text = text.replace(tok, tok[3:-3])
    return text


@settings(max_examples=TRUST_CASES, deadline=None, derandomize=CASES == DEFAULT_CASES,
          suppress_health_check=list(HealthCheck), database=None)
@given(data=st.data())
def test_fuzz_exact_literals(tmp_path_factory, data):
    from decimal import Decimal
    from fractions import Fraction

    from satsynth.abstraction import load
    from satsynth.errors import SpecError
    d = copy.deepcopy(BASE)
    lit = data.draw(st.sampled_from(LITERALS), label="literal")
    where = data.draw(st.sampled_from([("noise", "lo", 0), ("noise", "hi", 1), ("target", "lo", 0),
                                       ("grid", "eta", None),
                                       ("parameters", "a", None), ("dynamics", "x1", None)]),
                      label="field")
    table, key, i = where
    if table == "dynamics":
        d[table][key] = f"x1 + u1 + {lit}"
    elif i is None:
        d[table][key] = f"@@{lit}@@"
    else:
        d[table][key][i] = f"@@{lit}@@"
    p = tmp_path_factory.mktemp("lit") / "spec.toml"
    p.write_text(_raw_toml(d))
    try:
        s = load(p)
    except SpecError as exc:   # one that cannot be held: refused naming the field and literal
        if lit in UNHOLDABLE:
            assert exc.field.startswith(table) and lit.lstrip("-") in str(exc), (lit, where, exc)
        return                 # (else a consequence: e.g. a noise box made flat)
    assert lit not in UNHOLDABLE, (lit, where)
    want = Fraction(Decimal(lit))
    if table == "noise":
        assert s.noise[0 if key == "lo" else 1][i] == want
    elif table == "target":
        assert s.target[0][i] == want


@settings(max_examples=TRUST_CASES, deadline=None, derandomize=CASES == DEFAULT_CASES,
          suppress_health_check=list(HealthCheck), database=None)
@given(h=st.sampled_from(["0.45", "0.5", "0.55", "0.875", "0.9", "1", "1.1", "1.5", "2.5"]),
       eta=st.sampled_from(["0.25", "0.4", "0.5", "1"]), shift=st.sampled_from(["0", "0.3"]))
def test_fuzz_wide_periodic_noise(tmp_path_factory, h, eta, shift):
    """On a periodic dimension of period 2 any noise width: run, then check --run, agree."""
    d = tmp_path_factory.mktemp("circle")
    p = d / "c.toml"
    p.write_text(f'name = "c"\n[region]\nlo = [0]\nhi = [2]\nperiodic = [0]\n[grid]\neta = {eta}\n'
                 f'[inputs]\nvalues = [[0]]\n[noise]\nlo = [-{h}]\nhi = [{h}]\n[target]\n'
                 f'lo = [0.5]\nhi = [1.0]\n[dynamics]\nx1 = "x1 + u1 + {shift}"\n')
    with redirect_stdout(io.StringIO()), redirect_stderr(io.StringIO()):
        assert main(["run", str(p), "--out", str(d / "r"), "-q"]) == 0
        out = io.StringIO()
        with redirect_stdout(out):
            rc = main(["check", str(p), "--run", str(d / "r"), "--no-dask", "--jobs", "1", "-q",
                       "--allow-empty"])
    assert rc == 0, (h, eta, shift, out.getvalue())


@settings(max_examples=TRUST_CASES, deadline=None, derandomize=CASES == DEFAULT_CASES,
          suppress_health_check=list(HealthCheck), database=None)
@given(data=st.data())
def test_fuzz_scots_roles(valid_run, tmp_path_factory, data):
    """Every SCOTS file given in every role: exit 2 exactly when its #TYPE cannot play it."""
    scs = valid_run / "scs"
    d = tmp_path_factory.mktemp("roles")
    banana = d / "banana.scs"
    banana.write_text((scs / "w_under.scs").read_text().replace("SET_OF_GRIDPOINTS", "BANANA"))
    files = {"grid": scs / "grid.scs", "set": scs / "w_under.scs",
             "controller": scs / "controller.scs", "banana": banana}
    kind = data.draw(st.sampled_from(sorted(files)), label="file")
    role = data.draw(st.sampled_from(["--scots", "--scots-domain", "scots-import"]), label="role")
    spec = d / "fuzz.toml"
    spec.write_text(to_toml(BASE))
    if role == "scots-import":
        argv = ["scots-import", str(files[kind]), "-o", str(d / "out")]
        fits = kind != "banana"
    elif role == "--scots":
        argv = ["check", str(spec), "--scots", str(files[kind]), "--no-z3"]
        fits = kind == "controller"
    else:
        argv = ["check", str(spec), "--scots", str(files["controller"]), "--scots-domain",
                str(files[kind]), "--no-z3"]
        fits = kind == "set"
    err = io.StringIO()
    with redirect_stdout(io.StringIO()), redirect_stderr(err):
        rc = main(argv)
    if fits:
        assert rc in (0, 1), (argv, rc, err.getvalue())
    else:
        assert rc == 2 and len(err.getvalue().strip().splitlines()) == 1, (argv, err.getvalue())


if __name__ == "__main__":   # PYTHONPATH=. python tests/test_fuzz.py PRE.jsonl [LINE]: one case
    import sys
    lines = Path(sys.argv[1]).read_text().splitlines()
    pick = lines[int(sys.argv[2]) if len(sys.argv) > 2 else -1]
    with tempfile.TemporaryDirectory() as top:
        one = Path(top) / "case"
        one.mkdir()
        with redirect_stdout(io.StringIO()):
            good = _make_valid_run(Path(top))
        args = replay(pick, one, good)
        print("satsynth", *args, file=sys.stderr)
        os.chdir(one)
        code = main(args)
        for r in _READERS:
            r.close()
        if (one / "ro").exists():
            os.chmod(one / "ro", 0o755)
        print("exit", code, file=sys.stderr)
