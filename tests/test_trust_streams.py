"""The fuzz finding of issue 19 (one case grew to 24 GB): an input path naming a stream that
never ends — ``/dev/zero``, the ``/dev/full``-like node the fuzz makes, an endless FIFO — was
read "to the end" by every reader, until the machine killed the process. Now each is read up
to ``MAX_STREAM_BYTES`` and refused, exit 2, naming the file and the limit
(:mod:`satsynth.model.input_files`); a stream that ends is read as a file is; and a gzip file
that decompresses past what memory can parse is refused too (a few MB of gzip hold GBs).
A second finding of the capped hunt: ``plot --run R --eta E`` built the spec's grid at E
(never estimated: the run's grid is what is drawn) before it compared E with the run's η.

The endless cases run in a child process under a small address-space cap (1.5 GB): before the
fix each stopped on the cap with "out of memory" (or, without the cap, grew until killed).
"""
from __future__ import annotations

import gzip
import os
import resource
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from satsynth.cli import main
from satsynth.errors import SpecError
from satsynth.formats import abstraction_json
from satsynth.model.input_files import MAX_STREAM_BYTES, read_input

from support import EXAMPLES, TWO_D

ROOT = Path(__file__).resolve().parents[1]
CAP = 1536 << 20        # the child's address space: far below what an endless read reaches
LIMIT = f"{MAX_STREAM_BYTES >> 20} MiB"


def _capped(argv: list[str]) -> subprocess.CompletedProcess:
    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (CAP, CAP))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "satsynth", *argv], capture_output=True,
                          text=True, timeout=120, preexec_fn=cap, env=env, cwd=ROOT)


def _refused(r: subprocess.CompletedProcess, path: str) -> None:
    err = r.stderr.strip()
    assert r.returncode == 2, (r.returncode, err[-400:])
    assert len(err.splitlines()) == 1 and err.startswith("satsynth: error: "), err[-400:]
    assert err.startswith(f"satsynth: error: {path}: is not a regular file and gave more than "
                          f"{LIMIT}"), err


@pytest.mark.parametrize("argv", [["run", "{}"], ["scots-import", "{}", "-o", "{out}"],
                                  ["abstraction-run", "{}"], ["plot", "{}"]])
def test_endless_device_is_refused(tmp_path, argv):
    """``/dev/zero`` (read, never written) as the spec, a SCOTS file, an abstraction file."""
    r = _capped([a.format("/dev/zero", out=tmp_path / "o") for a in argv])
    _refused(r, "/dev/zero")
    assert not (tmp_path / "o").exists()


def _fifo_writer(path: Path, data: bytes | None, stop: threading.Event) -> threading.Thread:
    """Write ``data`` into the FIFO ``path`` (None: zeros until ``stop``, or the reader goes)."""
    def run() -> None:
        try:
            with open(path, "wb") as fh:
                if data is not None:
                    fh.write(data)
                    return
                block = bytes(1 << 20)
                while not stop.is_set():
                    fh.write(block)
        except (BrokenPipeError, OSError):
            pass
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


def test_endless_fifo_is_refused(tmp_path):
    fifo = tmp_path / "endless"
    os.mkfifo(fifo)
    stop = threading.Event()
    t = _fifo_writer(fifo, None, stop)
    try:
        _refused(_capped(["abstraction-run", str(fifo)]), str(fifo))
    finally:
        stop.set()
        t.join(timeout=10)


@pytest.mark.parametrize("command", ["run", "export"])
def test_a_stream_that_ends_is_read(tmp_path, capsys, command):
    """A spec through a FIFO (as ``/dev/stdin`` from a pipe): read once, and used — export's
    output guard (``paths.spec_inputs``) read it first and left the loader an empty pipe
    ("region: missing")."""
    fifo = tmp_path / "spec.fifo"
    os.mkfifo(fifo)
    t = _fifo_writer(fifo, (EXAMPLES / "line.toml").read_bytes(), threading.Event())
    out = tmp_path / "r"
    argv = ["run", str(fifo), "--out", str(out), "-q"] if command == "run" else \
        ["export", str(fifo), "--what", "w_over", "-o", str(out)]
    rc = main(argv)
    t.join(timeout=10)
    assert rc == 0, capsys.readouterr().err
    assert (out / "manifest.json").is_file() if command == "run" else \
        out.read_text().startswith("c ")


def test_read_input_limit_exact(tmp_path):
    """At most MAX_STREAM_BYTES from a stream: exactly that many are read, one more refused."""
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    t = _fifo_writer(fifo, b"x" * MAX_STREAM_BYTES, threading.Event())
    assert len(read_input(fifo)) == MAX_STREAM_BYTES
    t.join(timeout=10)
    t = _fifo_writer(fifo, b"x" * (MAX_STREAM_BYTES + 1), threading.Event())
    with pytest.raises(SpecError, match=LIMIT):
        read_input(fifo, "--field")
    t.join(timeout=10)


def test_gzip_bomb_is_refused(tmp_path, monkeypatch):
    """A .json.gz whose text exceeds available memory / JSON_OBJECT_FACTOR: refused while
    decompressing, naming the file; the same text uncompressed too; a small one loads."""
    budget = 16 << 20
    monkeypatch.setattr(abstraction_json, "available_memory", lambda: budget)
    limit = budget // abstraction_json.JSON_OBJECT_FACTOR
    bomb = tmp_path / "a.json.gz"
    bomb.write_bytes(gzip.compress(b" " * (4 * limit) + b"{}"))
    assert bomb.stat().st_size < limit // 100
    with pytest.raises(SpecError, match="more than 1.0 MiB of JSON text") as exc:
        abstraction_json.load(bomb)
    assert exc.value.field == str(bomb)
    plain = tmp_path / "a.json"
    plain.write_bytes(b" " * (limit + 1) + b"{}")
    with pytest.raises(SpecError, match="JSON text"):
        abstraction_json.load(plain)
    small = tmp_path / "small.json.gz"
    assert main(["abstraction-export", str(EXAMPLES / "line.toml"), "-o", str(small)]) == 0
    assert abstraction_json.load(small).n_cells > 0


def test_plot_run_with_a_fine_eta_allocates_nothing(tmp_path):
    """``plot --run R --eta 2e-5``: refused as an η other than the run's, before the spec's
    grid at that η (10^10 cells) is built — under the cap, which it met before."""
    spec = tmp_path / "plane.toml"
    spec.write_text(TWO_D)
    assert main(["run", str(spec), "--out", str(tmp_path / "R"), "-q"]) == 0
    r = _capped(["plot", str(spec), "--eta", "2e-5", "--run", str(tmp_path / "R"),
                 "-o", str(tmp_path / "f.png")])
    err = r.stderr.strip()
    assert r.returncode == 2 and len(err.splitlines()) == 1, err[-400:]
    assert err.startswith("satsynth: error: --eta: ") and "the run's" in err, err
    assert not (tmp_path / "f.png").exists()
