"""Issue 2 item 8: every malformed or inconsistent spec stops cleanly — through the TOML loader
and the CLI (exit 2, one stderr line naming the field, no traceback) and through the Python
API (:class:`satsynth.errors.SpecError` with ``.field`` set)."""
from __future__ import annotations

import copy
from fractions import Fraction as Fr

import numpy as np

import pytest

from satsynth.cli import main
from satsynth.errors import SpecError
from satsynth.model.system import make_system

from support import run_cli

BASE = {
    "name": "bad",
    "parameters": {"a": 0.2},
    "region": {"lo": [0, 0], "hi": [2, 2]},
    "grid": {"eta": 0.25},
    "obstacles": [{"lo": [0.5, 0.5], "hi": [1.0, 1.0]}],
    "inputs": {"values": [[0, 0], [0.25, 0]]},
    "noise": {"lo": [-0.1, -0.1], "hi": [0.1, 0.1]},
    "target": {"lo": [1.5, 1.5], "hi": [2, 2]},
    "dynamics": {"x1": "x1 + u1", "x2": "x2 + a*u2"},
}


def _val(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    return repr(v)


def to_toml(d) -> str:
    lines = [f"{k} = {_val(v)}" for k, v in d.items() if not isinstance(v, (dict, list))
             or (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for k, v in d.items():
        if isinstance(v, dict):
            lines.append(f"[{k}]")
            lines += [f"{kk} = {_val(vv)}" for kk, vv in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for item in v:
                lines.append(f"[[{k}]]")
                lines += [f"{kk} = {_val(vv)}" for kk, vv in item.items()]
    return "\n".join(lines) + "\n"


def variant(path, value):
    """BASE with the entry at ``path`` (tuple of keys/indices) set to ``value`` (DELETE: removed)."""
    d = copy.deepcopy(BASE)
    node = d
    for k in path[:-1]:
        node = node[k]
    if value is DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


DELETE = object()

# (case id, path, value, field the message must name)
CASES = [
    ("unknown variable", ("dynamics", "x1"), "x1 + y", "dynamics.x1"),
    ("unknown variable u3", ("dynamics", "x2"), "x2 + u3", "dynamics.x2"),
    ("wrong input arity", ("inputs", "values"), [[0, 0], [0.25]], "inputs[1]"),
    ("input arity vs dynamics", ("inputs", "values"), [[0], [0.25]], "dynamics.x2"),
    ("eta zero", ("grid", "eta"), 0, "grid.eta[0]"),
    ("eta negative", ("grid", "eta"), [0.25, -0.1], "grid.eta[1]"),
    ("eta count", ("grid", "eta"), [0.25, 0.25, 0.25], "grid.eta"),
    ("target outside", ("target", "hi"), [2.5, 2], "target"),
    ("target inverted", ("target", "lo"), [1.5, 2.5], "target.lo[1]"),
    ("obstacle outside", ("obstacles", 0, "lo"), [-0.5, 0.5], "obstacles[0]"),
    ("empty inputs", ("inputs", "values"), [], "inputs"),
    ("inverted noise", ("noise", "lo"), [0.1, -0.1], "noise.lo[0]"),
    ("flat noise", ("noise", "hi"), [0.1, -0.1], "noise.lo[1]"),
    ("syntax error", ("dynamics", "x1"), "x1 +", "dynamics.x1"),
    ("syntax error 2", ("dynamics", "x2"), "x2 * (1 + u2", "dynamics.x2"),
    ("missing noise", ("noise",), DELETE, "noise"),
    ("missing target", ("target",), DELETE, "target"),
    ("missing region", ("region",), DELETE, "region"),
    ("missing grid.eta", ("grid", "eta"), DELETE, "grid.eta"),
    ("missing dynamics x2", ("dynamics", "x2"), DELETE, "dynamics.x2"),
    ("missing inputs.values", ("inputs", "values"), DELETE, "inputs.values"),
    ("missing region.hi", ("region", "hi"), DELETE, "region.hi"),
    ("wrong type eta", ("grid", "eta"), True, "grid.eta"),
    ("wrong type eta string", ("grid", "eta"), "fine", "grid.eta[0]"),
    ("wrong type noise", ("noise",), 5, "noise"),
    ("wrong type dynamics", ("dynamics", "x1"), 5, "dynamics.x1"),
    ("wrong type region.lo", ("region", "lo"), [0, True], "region.lo[1]"),
    ("wrong type name", ("name",), 3, "name"),
    ("wrong length region", ("region", "hi"), [2, 2, 2], "region.hi"),
    ("unknown field", ("colour",), "red", "colour"),
    ("unknown field in grid", ("grid", "etaa"), 0.1, "grid.etaa"),
    ("unknown field in dynamics", ("dynamics", "x3"), "x1", "dynamics.x3"),
    ("non-integer power", ("dynamics", "x1"), "x1^0.5", "dynamics.x1"),
    ("non-integer power **", ("dynamics", "x1"), "x1**u1", "dynamics.x1"),
    ("division by constant 0", ("dynamics", "x1"), "x1/(a - 0.2)", "dynamics.x1"),
    ("division by input 0", ("dynamics", "x1"), "x1 + 1/u1", "dynamics.x1"),
    ("state condition", ("dynamics", "x1"), "x1 if x1 > 0 else -x1", "dynamics.x1"),
    ("not allowed call", ("dynamics", "x1"), "abs(x1)", "dynamics.x1"),
    ("duplicate input", ("inputs", "values"), [[0, 0], [0, 0]], "inputs"),
    ("periodic index", ("region", "periodic"), [5], "region.periodic"),
    ("infinite number", ("noise", "hi"), [0.1, float("inf")], "noise.hi[1]"),
    # issue 10: degenerate specs with the real reason, a bad parameter under its own field
    ("eta larger than region", ("grid", "eta"), 5, "grid.eta[0]"),
    ("obstacle covers region", ("obstacles", 0), {"lo": [0, 0], "hi": [2, 2]}, "obstacles[0]"),
    ("target inside obstacle", ("obstacles", 0), {"lo": [1.4, 1.4], "hi": [2, 2]}, "target"),
    ("parameter divides by 0", ("parameters", "a"), "1/0", "parameters.a"),
    ("parameter sqrt of negative", ("parameters", "a"), "sqrt(-2)", "parameters.a"),
    ("bound divides by 0", ("region", "hi"), ["2/0", 2], "region.hi[0]"),
    ("huge exponent", ("dynamics", "x1"), "x1**100000000", "dynamics.x1"),
    ("undefined sqrt", ("dynamics", "x1"), "x1 + sqrt(x2 - 5)", "dynamics.x1"),
    ("overflow", ("dynamics", "x1"), "1e308*1e308*x1", "dynamics.x1"),
]


def assert_clean(rc, err, field):
    assert rc == 2, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("satsynth: error: ")
    assert lines[0][len("satsynth: error: "):].startswith(field + ":"), (field, lines[0])


def test_base_is_valid(tmp_path, capsys):
    p = tmp_path / "ok.toml"
    p.write_text(to_toml(BASE))
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o"), "-q"])
    assert rc == 0, err


@pytest.mark.parametrize("case,path,value,field", CASES, ids=[c[0] for c in CASES])
def test_toml_cli(tmp_path, capsys, case, path, value, field):
    p = tmp_path / "bad.toml"
    p.write_text(to_toml(variant(path, value)))
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert_clean(rc, err, field)
    assert not (tmp_path / "o").exists()


def _api_kwargs(d):
    kw = dict(name=d.get("name", "bad"))
    if "region" in d:
        kw["region"] = (d["region"].get("lo"), d["region"].get("hi"))
        kw["periodic"] = d["region"].get("periodic", [])
    kw["eta"] = d["grid"]["eta"] if "eta" in d.get("grid", {}) else None
    kw["inputs"] = d["inputs"]["values"] if "values" in d.get("inputs", {}) else None
    for key in ("noise", "target"):
        v = d.get(key)
        kw[key] = (v.get("lo"), v.get("hi")) if isinstance(v, dict) else v
    kw["obstacles"] = [(o["lo"], o["hi"]) for o in d.get("obstacles", [])]
    kw["dynamics"] = d.get("dynamics")
    kw["params"] = d.get("parameters")
    return kw


API_CASES = [c for c in CASES if not c[0].startswith(("missing", "unknown field", "wrong type name",
                                                         "wrong type noise", "undefined",
                                                         "overflow"))]


@pytest.mark.parametrize("case,path,value,field", API_CASES, ids=[c[0] for c in API_CASES])
def test_python_api(case, path, value, field):
    with pytest.raises(SpecError) as ei:
        make_system(**_api_kwargs(variant(path, value)))
    assert ei.value.field == field, str(ei.value)


@pytest.mark.parametrize("kwargs,field", [
    (dict(eta=None), "grid.eta"),
    (dict(noise=5), "noise"),
    (dict(noise=([-0.1, -0.1],)), "noise"),
    (dict(target=([1.5], [2])), "target.lo"),
    (dict(inputs=None), "inputs"),
    (dict(inputs=[[0, 0], "x"]), "inputs[1][0]"),
    (dict(dynamics=["x1 + u1"]), "dynamics"),
    (dict(dynamics={"x1": "x1"}), "dynamics.x2"),
    (dict(dynamics=lambda x, u: [x[0] + u[0]]), "dynamics"),
    (dict(dynamics=lambda x, u: [x[0] if x[0] > 0 else -x[0], x[1]]), "dynamics"),
    (dict(dynamics=lambda x, u: [x[0] ** 0.5, x[1]]), "dynamics"),
    (dict(dynamics=lambda x, u: [x[0] / 0, x[1]]), "dynamics"),
    (dict(dynamics=lambda x, u: [x[0] / (x[1] - x[1]), x[1]]), "dynamics"),
    (dict(params={"x1": 3}), "parameters.x1"),
    (dict(params={"sin": 3}), "parameters.sin"),
    (dict(noise_under=([-0.2, -0.1], [0.1, 0.1])), "noise_under"),
])
def test_python_api_more(kwargs, field):
    kw = _api_kwargs(BASE)
    kw.update(kwargs)
    with pytest.raises(SpecError) as ei:
        make_system(**kw)
    assert ei.value.field == field, str(ei.value)


def test_python_api_valid_function():
    kw = _api_kwargs(BASE)
    kw["dynamics"] = lambda x, u: [x[0] + u[0], x[1] + 0.2 * u[1]]
    s = make_system(**kw)
    assert s.grid.n == (8, 8)


# -- the command line ------------------------------------------------------------------------
def test_bad_eta_count(tmp_path, capsys):
    p = tmp_path / "ok.toml"
    p.write_text(to_toml(BASE))
    for eta, field in ((["0.1", "0.1", "0.1"], "--eta"), (["0"], "--eta"), (["-1", "0.1"], "--eta")):
        rc, out, err = run_cli(capsys, ["run", str(p), "--eta", *eta, "--out", str(tmp_path / "o")])
        assert_clean(rc, err, field)


def test_eta_for_finite_abstraction(capsys):
    from support import EXAMPLES
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "two-cell.toml"), "--eta", "0.1"])
    assert_clean(rc, err, "--eta")


def test_argparse_errors_return_2(capsys):
    rc, out, err = run_cli(capsys, ["run", "x.toml", "--eta", "abc"])
    assert rc == 2 and "Traceback" not in err and "--eta" in err
    rc, out, err = run_cli(capsys, ["frobnicate"])
    assert rc == 2
    rc, out, err = run_cli(capsys, ["run", "--help"])
    assert rc == 0 and "--eta" in out


def usage_error(rc, err, prog, *words):
    """argparse's usage error as one line: ``PROG: error: … (see PROG --help)``, exit 2."""
    assert rc == 2, err
    assert len(err.strip().splitlines()) == 1 and "usage:" not in err, err
    assert err.startswith(f"{prog}: error: ") and err.rstrip().endswith(f"(see {prog} --help)")
    for w in words:
        assert w in err, (w, err)


@pytest.mark.parametrize("argv,prog,words", [
    (["run"], "satsynth run", ["required", "spec"]),
    (["run", "x.toml", "--backend", "nope"], "satsynth run", ["--backend", "'nope'"]),
    (["run", "x.toml", "--bogus"], "satsynth run", ["unrecognized arguments: --bogus"]),
    (["simulate", "x.toml", "--steps", "abc"], "satsynth simulate", ["--steps", "'abc'"]),
    (["export", "x.toml"], "satsynth export", ["--what", "-o/--output"]),
    (["frobnicate"], "satsynth", ["COMMAND", "'frobnicate'"]),
    ([], "satsynth", ["COMMAND"]),
])
def test_usage_errors_are_one_line(argv, prog, words, capsys):
    rc, out, err = run_cli(capsys, argv)
    usage_error(rc, err, prog, *words)


def test_every_commands_usage_errors_are_one_line(capsys):
    from satsynth.cli.main import build_parser
    commands = build_parser().commands
    assert {"run", "check", "export", "plot", "automaton", "scots-import"} <= set(commands)
    for name in commands:
        rc, out, err = run_cli(capsys, [name, "--no-such-option"])
        usage_error(rc, err, f"satsynth {name}")


def test_nonexistent_file(tmp_path, capsys):
    p = str(tmp_path / "nope.toml")
    rc, out, err = run_cli(capsys, ["run", p])
    assert_clean(rc, err, p)


@pytest.mark.parametrize("text", ["name = \n", "[region\nlo = [0]", "a = [1, 2", "x = 'unterminated"])
def test_invalid_toml(tmp_path, capsys, text):
    p = tmp_path / "broken.toml"
    p.write_text(text)
    rc, out, err = run_cli(capsys, ["run", str(p)])
    assert_clean(rc, err, str(p))


def test_binary_file(tmp_path, capsys):
    p = tmp_path / "bin.toml"
    p.write_bytes(b"\xff\xfe\x00\x01")
    rc, out, err = run_cli(capsys, ["run", str(p)])
    assert_clean(rc, err, str(p))


@pytest.mark.parametrize("text,field", [
    ('kind = "finite"\ncells = ["q0"]\ntarget = ["q9"]\n', "abstraction.target"),
    ('kind = "finite"\ncells = ["q0", "q0"]\ntarget = []\n', "abstraction.cells"),
    ('kind = "finite"\ntarget = []\n', "cells"),
    ('kind = "finite"\ncells = ["q0"]\ntarget = []\n[[transitions]]\ncell = "q0"\n'
     'f_over = ["q1"]\n', "abstraction.f_over"),
    ('kind = "finite"\ncells = ["q0"]\ntarget = []\n[[transitions]]\ncell = "q0"\n'
     'f_over = ["q0"]\nf_under = ["sink"]\n', "abstraction.f_under"),
    ('kind = "finite"\ncells = ["q0"]\ntarget = []\n[[transitions]]\ncell = "q0"\n'
     'f_over = []\n', "abstraction.f_over"),
    ('kind = "finite"\ncells = ["q0"]\ntarget = []\ncolour = 1\n', "colour"),
    ('kind = "fancy"\n', "kind"),
    ('kind = "finite"\ncells = ["q0"]\ntarget = []\n[[transitions]]\ncell = [1]\n'
     'f_over = ["q0"]\n', "transitions[0].cell"),
])
def test_bad_finite_files(tmp_path, capsys, text, field):
    p = tmp_path / "f.toml"
    p.write_text(text)
    rc, out, err = run_cli(capsys, ["run", str(p)])
    assert_clean(rc, err, field)


def test_python_api_accepts_numpy():
    """numpy vectors and scalars are numbers and vectors (they were refused: 'expected a list
    of numbers, got array(...)', 'expected a number, got int64', inputs 'empty')."""
    kw = _api_kwargs(BASE)
    kw.update(region=(np.array([0, 0]), np.array([2.0, 2.0])), eta=np.float64(0.25),
              inputs=np.array([[0, 0], [0.25, 0]]), noise=([np.float64(-0.1), -0.1], [0.1, 0.1]),
              target=([np.int64(1), 1.5], [2, 2]))
    s = make_system(**kw)
    ref = make_system(**_api_kwargs(BASE))
    assert s.grid == ref.grid and s.inputs == ref.inputs and s.noise == ref.noise
    assert s.target == ((1, Fr(3, 2)), (2, 2))
    with pytest.raises(SpecError) as ei:
        make_system(**{**kw, "region": ([np.bool_(True), 0], [2, 2])})
    assert ei.value.field == "region.lo[0]"
    with pytest.raises(SpecError) as ei:
        make_system(**{**kw, "inputs": 5})
    assert ei.value.field == "inputs"
