"""Issue 19, classes D and E: bad input that was an internal error (exit 1) or a misleading
message — each now exit 2 with one line naming the field and the fix."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from satsynth.cli import main

from support import EXAMPLES

LINE = str(EXAMPLES / "line.toml")


def _spec(tmp_path: Path, n: int = 2, dynamics=None, region=None, name="s.toml") -> Path:
    lo, hi = region or ([0] * n, [2] * n)
    dyn = dynamics or [f"x{i + 1}" for i in range(n)]
    text = (f'name = "t"\n[region]\nlo = {list(lo)}\nhi = {list(hi)}\n[grid]\neta = 0.5\n'
            f'[inputs]\nvalues = [[]]\n[noise]\nlo = {[-0.01] * n}\nhi = {[0.01] * n}\n'
            f'[target]\nlo = {[0] * n}\nhi = {[1] * n}\n[dynamics]\n'
            + "".join(f'x{i + 1} = "{e}"\n' for i, e in enumerate(dyn)))
    p = tmp_path / name
    p.write_text(text)
    return p


def _one_error(capsys, *words) -> str:
    err = capsys.readouterr().err
    assert err.startswith("satsynth: error: ") and len(err.strip().splitlines()) == 1, err
    assert "internal error" not in err and "Traceback" not in err
    for w in words:
        assert w in err, (w, err)
    return err


@pytest.mark.parametrize("n", [33, 65])
def test_too_many_dimensions(tmp_path, capsys, n):
    """D2: more state dimensions than numpy broadcasts is refused at load, naming the limit."""
    spec = _spec(tmp_path, n)
    assert main(["run", str(spec), "--out", str(tmp_path / "r"), "-q"]) == 2
    _one_error(capsys, "region:", "at most 32")
    assert not (tmp_path / "r").exists()


def test_spec_is_a_directory(tmp_path, capsys):
    """D3."""
    (tmp_path / "d").mkdir()
    for argv in (["run", str(tmp_path / "d")], ["export", str(tmp_path / "d"), "--what",
                                                "w_under", "-o", str(tmp_path / "x.cnf")]):
        assert main(argv) == 2
        _one_error(capsys, "is a directory")


def test_check_run_read_only_directory(tmp_path):
    """D4: ``check --run`` of a run directory it cannot write (the default checkpoint lives
    there) checks without a checkpoint and says so (run as root without CAP_DAC_OVERRIDE)."""
    run = tmp_path / "R"
    assert main(["run", LINE, "--out", str(run), "-q"]) == 0
    os.chmod(run, 0o555)
    prefix = ["setpriv", "--inh-caps=-dac_override,-dac_read_search,-fowner",
              "--bounding-set=-dac_override,-dac_read_search,-fowner"] if os.geteuid() == 0 \
        else []
    if prefix and subprocess.run(prefix + ["true"], capture_output=True).returncode != 0:
        pytest.skip("setpriv cannot drop capabilities here")
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    r = subprocess.run(prefix + [sys.executable, "-m", "satsynth", "check", LINE, "--run",
                                 str(run), "--no-dask", "--jobs", "1"],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "--checkpoint" in r.stderr and "Traceback" not in r.stderr
    assert "check-checkpoint.jsonl" not in os.listdir(run)


@pytest.mark.parametrize("argv,option", [
    (["run", LINE, "--eta", "inf"], "--eta"),
    (["run", LINE, "--timeout", "nan", "--verify-reach"], "--timeout"),
    (["run", LINE, "--probability", "--tolerance=-inf"], "--tolerance"),
    (["check", LINE, "--run", "R", "--timeout", "inf"], "--timeout"),
    (["verify-reach", LINE, "--timeout", "inf"], "--timeout"),
    (["scots-import", "x.scs", "-o", "o", "--eta", "nan"], "--eta"),
])
def test_non_finite_numeric_option(tmp_path, capsys, argv, option):
    """D6: every numeric option at ±inf or NaN is exit 2 naming it (argparse's float takes
    them)."""
    os.chdir(tmp_path)
    assert main(argv) == 2
    _one_error(capsys, f"{option}:")
    assert list(tmp_path.iterdir()) == []


def test_slice_beyond_float_range(tmp_path, capsys):
    """D6: ``--slice x3=1e400`` (an OverflowError)."""
    spec = _spec(tmp_path, 3)
    assert main(["plot", str(spec), "--slice", "x3=1e400", "-o", str(tmp_path / "p.png")]) == 2
    _one_error(capsys, "--slice:", "x3")
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("address", ["banana", "udp://1.2.3.4:5", "tcp://host", "tcp://h:0",
                                     "tcp://h:70000", "tcp://h:8786/x", ""])
def test_scheduler_address_refused(capsys, address):
    """D7: an address no Dask scheduler has is exit 2 with the accepted forms."""
    assert main(["check", LINE, "--controller", "c.npz", "--scheduler", address]) == 2
    _one_error(capsys, "--scheduler:", "tcp://HOST:PORT")


def test_scheduler_forms_accepted():
    from satsynth.verify.runners import check_scheduler
    for a in ("tcp://127.0.0.1:8786", "localhost:8786", "tls://h.example:1", "[::1]:8786",
              "tcp://[::1]:8786", "ws://h:80"):
        check_scheduler(a)


def test_literal_beyond_float_range(tmp_path, capsys):
    """E1: the field (dynamics.x1) and the literal as written, not "value: inf"."""
    spec = _spec(tmp_path, 1, dynamics=["x1 + 1e309"])
    assert main(["run", str(spec), "-q", "--out", str(tmp_path / "r")]) == 2
    err = _one_error(capsys, "dynamics.x1:", "1e309")
    assert "inf" not in err


def test_region_width_overflow(tmp_path, capsys):
    """E2: a ±1e308 region names the region and the overflow of its width."""
    spec = _spec(tmp_path, 2, region=([-1e308, 0], [1e308, 2]))
    assert main(["run", str(spec), "-q", "--out", str(tmp_path / "r")]) == 2
    _one_error(capsys, "region:", "width", "overflows")


def test_integer_literal_digit_limit(tmp_path, capsys):
    """E3: Python's int-digit limit, not "syntax error at column 0"."""
    spec = _spec(tmp_path, 1, dynamics=["x1 + " + "9" * 5000])
    assert main(["run", str(spec), "-q", "--out", str(tmp_path / "r")]) == 2
    err = _one_error(capsys, "dynamics.x1:", "digits")
    assert "syntax error" not in err


@pytest.mark.parametrize("cmd", [["check", LINE, "--controller", "c.npz"],
                                 ["verify-reach", LINE]])
def test_negative_batch_refused(capsys, cmd):
    """E5: ``--batch -4`` was silently 1."""
    assert main(cmd + ["--batch", "-4"]) == 2
    _one_error(capsys, "--batch:")
