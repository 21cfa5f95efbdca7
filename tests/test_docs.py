"""Every documented example runs and prints what the documentation says (issue 13 §3).

Two kinds of examples in README.md and docs/*.md:

* Python sessions (``>>>`` lines with their output) run as doctests;
* terminal sessions — a fenced block whose lines start with ``$ `` — run command by command:
  ``$ satsynth ...`` through :func:`satsynth.cli.main` and ``$ python - <<'EOF' ... EOF`` as
  Python, each compared with the lines printed below it in the block.

Both compare with doctest's rules (``...`` stands for any text; runs of whitespace are equal).
``/tmp/`` in a command or its output is a fresh temporary directory. Blocks without ``$``
(commands shown for reading, like the quick start) are not run.
"""
from __future__ import annotations

import contextlib
import doctest
import io
import re
import shlex
from pathlib import Path

import pytest

from satsynth import cli

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def sessions(text: str) -> list[list[tuple[str, str, str]]]:
    """The terminal sessions of a markdown text: per fenced block with ``$`` lines, the list of
    (command, heredoc body, expected output)."""
    out = []
    for block in re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.S | re.M):
        lines = block.splitlines()
        if not any(ln.startswith("$ ") for ln in lines):
            continue
        steps: list[tuple[str, str, str]] = []
        i = 0
        while i < len(lines):
            if not lines[i].startswith("$ "):
                i += 1
                continue
            cmd = lines[i][2:]
            while cmd.endswith("\\"):
                i += 1
                cmd = cmd[:-1] + " " + lines[i].strip()
            i += 1
            body = ""
            m = re.search(r"<<\s*'?(\w+)'?\s*$", cmd)
            if m:
                end = lines.index(m.group(1), i)
                body = "\n".join(lines[i:end]) + "\n"
                cmd = cmd[:m.start()].strip()
                i = end + 1
            expect = []
            while i < len(lines) and not lines[i].startswith("$ "):
                expect.append(lines[i])
                i += 1
            steps.append((cmd, body, "\n".join(expect).strip() + "\n"))
        out.append(steps)
    return out


def run_step(cmd: str, body: str) -> str:
    """Run one documented command in this process and return what it printed."""
    buf = io.StringIO()
    argv = shlex.split(cmd)
    with contextlib.redirect_stdout(buf):
        if argv[0] == "satsynth":
            cli.main(argv[1:])
        elif argv[:2] == ["python", "-"]:
            exec(compile(body, "<doc>", "exec"), {"__name__": "__main__"})
        else:
            raise AssertionError(f"the docs test runs satsynth and python only: {cmd!r}")
    return buf.getvalue()


CASES = [(p, k) for p in DOCS for k in range(len(sessions(p.read_text())))]
_TMP: dict = {}


@pytest.mark.parametrize("path,k", CASES, ids=[f"{p.name}#{k}" for p, k in CASES])
def test_terminal_sessions_print_what_the_docs_say(path, k, tmp_path_factory, monkeypatch):
    """Sessions of one page share one /tmp/ (a later block reads what an earlier one wrote)."""
    monkeypatch.chdir(ROOT)
    tmp_path = _TMP.setdefault(path, tmp_path_factory.mktemp(path.stem))
    checker = doctest.OutputChecker()
    steps = sessions(path.read_text())[k]
    if any("--storm" in cmd for cmd, _, _ in steps):   # the optional extra (README: storm)
        pytest.importorskip("stormpy", reason="a session of check --storm needs satsynth[storm]")
    for cmd, body, expect in steps:
        sub = (lambda s: s.replace("/tmp/", f"{tmp_path}/"))
        got = run_step(sub(cmd), sub(body))
        want = sub(expect)
        if want.strip():
            assert checker.check_output(want, got, FLAGS), (
                f"{path.name}: `{cmd}` printed\n{got}\nbut the docs say\n{want}")


@pytest.mark.parametrize("path", [p for p in DOCS if ">>> " in p.read_text()],
                         ids=lambda p: p.name)
def test_python_examples_are_doctests(path, monkeypatch):
    monkeypatch.chdir(ROOT)
    res = doctest.testfile(str(path), module_relative=False, optionflags=FLAGS, verbose=False,
                           report=True, encoding="utf-8")
    assert res.attempted > 0 and res.failed == 0, f"{path.name}: {res.failed} doctest(s) failed"


def test_the_session_parser_finds_the_documented_examples():
    """The docs test can fail: it finds the worked examples (and a wrong output fails)."""
    found = {p.name: len(sessions(p.read_text())) for p in DOCS}
    assert found["sat-backend.md"] >= 1 and found["z3-verification.md"] >= 1
    steps = sessions("```\n$ satsynth --help\nthis is not the help\n```\n")[0]
    got = run_step(steps[0][0], "")
    assert not doctest.OutputChecker().check_output(steps[0][2], got, FLAGS)
