"""Issue 19, class A (and D5): where outputs may be written.

* A1 — a target that is not a regular file is never renamed over: a FIFO or a character device
  is written directly, a socket is refused; a write that fails (ENOSPC) is exit 2 "cannot write
  PATH: reason". The device nodes are made here with ``os.mknod`` (the same major/minor as
  /dev/null and /dev/full), so that a regression replaces a node of the test's own, never the
  system's /dev/null.
* A2 — no output of any command lands in a run directory (the one read, or any other).
"""
from __future__ import annotations

import errno
import hashlib
import os
import socket
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from satsynth.cli import main

from support import EXAMPLES, TWO_D

LINE = str(EXAMPLES / "line.toml")


def _device(path: Path, minor: int) -> Path:
    """A character device node of the memory driver (minor 3: null, 7: full)."""
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, minor))
    except (PermissionError, OSError) as exc:
        pytest.skip(f"cannot make a device node here ({exc})")
    return path


def _is_char(path: Path) -> bool:
    return stat.S_ISCHR(os.lstat(path).st_mode)


class _Reader:
    """Read a FIFO in a thread without ever blocking for good: opened non-blocking, read until
    the writer that came closes it (or a deadline)."""

    def __init__(self, fifo: Path, seconds: float = 60):
        self.fd = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)
        self.data = bytearray()
        self.deadline = time.monotonic() + seconds
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        got = False
        while time.monotonic() < self.deadline:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:      # a writer is there, nothing written yet
                time.sleep(0.01)
                continue
            if chunk:
                self.data += chunk
                got = True
            elif got:                    # the writer closed it
                break
            else:                        # no writer yet
                time.sleep(0.01)
        os.close(self.fd)

    def join(self) -> bytes:
        self.thread.join(timeout=max(0.0, self.deadline - time.monotonic()) + 1)
        return bytes(self.data)


def test_fifo_output_is_written_directly(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = _Reader(fifo)
    assert main(["export", LINE, "--what", "w_under", "-o", str(fifo)]) == 0
    data = reader.join()
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode), "the FIFO was replaced"
    assert data.startswith(b"c ") or b"p cnf" in data


def test_fifo_figure_and_npz(tmp_path):
    spec = tmp_path / "plane.toml"
    spec.write_text(TWO_D)
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = _Reader(fifo)
    assert main(["plot", str(spec), "-o", str(fifo), "-q"]) == 0
    assert reader.join().startswith(b"\x89PNG")
    assert not (tmp_path / "pipe.png").exists()
    reader = _Reader(fifo)
    assert main(["simulate", LINE, "--steps", "3", "--out", str(fifo), "-q"]) == 0
    (tmp_path / "got.npz").write_bytes(reader.join())
    assert set(np.load(tmp_path / "got.npz").files) == {"states", "inputs", "status"}
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)


def test_null_device_is_written_not_replaced(tmp_path):
    null = _device(tmp_path / "null", 3)
    assert main(["export", LINE, "--what", "w_under", "-o", str(null),
                 "--varmap", str(tmp_path / "v.json")]) == 0
    assert _is_char(null)
    assert (tmp_path / "v.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]   # no temporary left


def test_full_device_is_exit_2_cannot_write(tmp_path, capsys):
    full = _device(tmp_path / "full", 7)
    assert main(["export", LINE, "--what", "w_under", "-o", str(tmp_path / "f.cnf"),
                 "--varmap", str(full)]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and str(full) in err and "No space left" in err
    assert "internal" not in err
    assert _is_char(full)
    assert not (tmp_path / "f.cnf").exists()     # both or neither
    assert main(["simulate", LINE, "--steps", "3", "--out", str(full), "-q"]) == 2
    assert "cannot write" in capsys.readouterr().err and _is_char(full)


@pytest.mark.parametrize("full_is", ["-o", "--varmap"])
def test_failed_write_names_the_one_that_failed(tmp_path, capsys, full_is):
    """Of several outputs written together, the message names the one that could not be
    written, not "one of A, B" (the error of a write to an open file carries no name)."""
    full = _device(tmp_path / "full", 7)
    other = tmp_path / ("f.cnf" if full_is == "--varmap" else "v.json")
    out, vm = (full, other) if full_is == "-o" else (other, full)
    assert main(["export", LINE, "--what", "w_under", "-o", str(out), "--varmap", str(vm)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"satsynth: error: cannot write {full}: No space left on device — free some " \
        "space, or write elsewhere", err
    assert not other.exists()


def test_failed_write_names_one_of_many(tmp_path, capsys):
    """scots-export writes one file per set: the full device among them is the one named."""
    spec = tmp_path / "aligned.toml"     # line.toml on a grid SCOTS can read back
    spec.write_text((EXAMPLES / "line.toml").read_text().replace("lo = [0]\nhi = [1.2]",
                                                                 "lo = [-0.05]\nhi = [1.25]"))
    assert main(["run", str(spec), "--out", str(tmp_path / "R"), "-q"]) == 0
    out = tmp_path / "scs"
    out.mkdir()
    full = _device(out / "w_under.scs", 7)
    assert main(["scots-export", str(tmp_path / "R"), "-o", str(out), "--sets", "all"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"satsynth: error: cannot write {full}: ") and "one of" not in err, err
    assert sorted(p.name for p in out.iterdir()) == ["w_under.scs"]


def test_plot_to_full_device_adds_no_suffix(tmp_path, capsys):
    spec = tmp_path / "plane.toml"
    spec.write_text(TWO_D)
    full = _device(tmp_path / "full", 7)
    assert main(["plot", str(spec), "-o", str(full), "-q"]) == 2
    assert "cannot write" in capsys.readouterr().err
    assert not (tmp_path / "full.png").exists() and _is_char(full)


@pytest.mark.parametrize("name", ["/dev/fd/1", "/proc/self/fd/1"])
def test_plot_to_stdout_redirected_to_a_file(tmp_path, name):
    """``plot -o /dev/stdout > fig.png`` (here its other names, which a failure cannot turn
    into a file under /dev: /dev/fd is /proc's): the PNG lands in fig.png, whole — no ``.png``
    added, the file not renamed over, and the command's messages on stderr, not in the
    figure; ``simulate --out`` the same way gives a readable npz."""
    spec = tmp_path / "plane.toml"
    spec.write_text(TWO_D)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    fig = tmp_path / "fig.png"
    with open(fig, "wb") as fh:
        r = subprocess.run([sys.executable, "-m", "satsynth", "plot", str(spec), "-o", name],
                           stdout=fh, stderr=subprocess.PIPE, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    data = fig.read_bytes()
    assert data.startswith(b"\x89PNG\r\n\x1a\n") and data.endswith(b"IEND\xaeB`\x82"), data[:80]
    assert f"wrote {name}" in r.stderr
    sim = tmp_path / "sim.npz"
    with open(sim, "wb") as fh:
        r = subprocess.run([sys.executable, "-m", "satsynth", "simulate", str(spec), "--x0",
                            "0.3,0.3", "--steps", "2", "--out", name], stdout=fh,
                           stderr=subprocess.PIPE, text=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    with np.load(sim) as z:
        assert z["states"].shape == (3, 1, 2)


def test_plot_to_stdout_pipe(tmp_path):
    """``plot -o /dev/stdout | viewer``: the pipe gets the PNG and nothing else."""
    spec = tmp_path / "plane.toml"
    spec.write_text(TWO_D)
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    r = subprocess.run([sys.executable, "-m", "satsynth", "plot", str(spec), "-o", "/dev/stdout"],
                       capture_output=True, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith(b"\x89PNG") and r.stdout.endswith(b"IEND\xaeB`\x82")
    assert b"wrote /dev/stdout" in r.stderr


def test_socket_output_refused(tmp_path, capsys):
    path = tmp_path / "sock"
    s = socket.socket(socket.AF_UNIX)
    try:
        s.bind(str(path))
        assert main(["export", LINE, "--what", "w_under", "-o", str(path)]) == 2
        err = capsys.readouterr().err
        assert "-o:" in err and "socket" in err
        assert stat.S_ISSOCK(os.lstat(path).st_mode)
    finally:
        s.close()


def test_run_write_failure_is_exit_2(tmp_path, monkeypatch, capsys):
    """D5: a run directory that cannot be written (disk full) is exit 2, not an internal
    error (the run writer's own writes, outside the atomic file writer)."""
    from satsynth.formats import run_writer

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device", str(tmp_path / "r"))
    monkeypatch.setattr(run_writer, "_fsync", full)
    assert main(["run", LINE, "--out", str(tmp_path / "r"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "cannot write" in err and "No space left" in err and "internal" not in err
    assert not (tmp_path / "r").exists()


#: a root without the capabilities that let it ignore permissions (a read-only directory is then
#: read-only to it): ``os.access`` and a plain root say yes to every write
NO_DAC = ["setpriv", "--inh-caps=-dac_override,-dac_read_search,-fowner",
          "--bounding-set=-dac_override,-dac_read_search,-fowner"]


def _as_plain_user(argv: list[str]) -> subprocess.CompletedProcess:
    root = Path(__file__).resolve().parents[1]
    env = {**os.environ, "PYTHONPATH": str(root)}
    prefix = NO_DAC if os.geteuid() == 0 else []
    if prefix and subprocess.run(prefix + ["true"], capture_output=True).returncode != 0:
        pytest.skip("setpriv cannot drop capabilities here")
    return subprocess.run(prefix + [sys.executable, "-m", "satsynth", *argv], env=env,
                          capture_output=True, text=True, timeout=300)


def test_read_only_directory(tmp_path):
    """A directory that cannot be written (mode 0555, for a root without CAP_DAC_OVERRIDE):
    exit 2 naming the option, before any work; nothing created."""
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    for argv in (["export", LINE, "--what", "w_under", "-o", str(ro / "x.cnf")],
                 ["run", LINE, "--out", str(ro / "run"), "-q"],
                 ["simulate", LINE, "--steps", "2", "--out", str(ro / "deep" / "t.npz"), "-q"]):
        r = _as_plain_user(argv)
        assert r.returncode == 2, r.stderr
        assert ("-o:" in r.stderr or "--out:" in r.stderr) and "Traceback" not in r.stderr
    assert list(ro.iterdir()) == []


# -- A2: outputs aimed into run directories ------------------------------------------------------
def _digest(d: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir())}


@pytest.fixture(scope="module")
def line_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("a2")
    assert main(["run", LINE, "--out", str(base / "R"), "-q"]) == 0
    return base / "R"


A2_CASES = [
    ["simulate", LINE, "--run", "{R}", "--steps", "2", "--out", "{R}/controller.npz", "-q"],
    ["simulate", LINE, "--steps", "2", "--out", "{R}/new.npz", "-q"],
    ["export", LINE, "--what", "w_under", "-o", "{R}/sets.npz"],
    ["export", LINE, "--what", "w_under", "-o", "{T}/x.cnf", "--varmap", "{R}/manifest.json"],
    ["abstraction-export", LINE, "-o", "{R}/a.json"],
    ["crosscheck", LINE, "--out", "{R}"],
    ["crosscheck", LINE, "--out", "{R}/sub"],
    ["run", LINE, "--out", "{R}/sub", "-q"],
    ["scots-export", "{R}", "-o", "{R}/scs"],
    ["verify-reach", LINE, "--sample", "1", "--jobs", "1", "--checkpoint", "{R}/c.jsonl", "-q"],
    ["check", LINE, "--run", "{R}", "--no-z3", "--checkpoint", "{R}/own.jsonl"],
    ["simulate", LINE, "--steps", "2", "--out", "{T}/link.npz", "-q"],   # a link into R
]


@pytest.mark.parametrize("argv", A2_CASES, ids=[" ".join(a[:1] + a[-3:]) for a in A2_CASES])
def test_no_output_into_a_run_directory(line_run, tmp_path, argv, capsys):
    os.symlink(line_run / "sets.npz", tmp_path / "link.npz")
    before = _digest(line_run)
    args = [a.replace("{R}", str(line_run)).replace("{T}", str(tmp_path)) for a in argv]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "run directory" in err and "Traceback" not in err, err
    assert _digest(line_run) == before
    assert main(["simulate", LINE, "--run", str(line_run), "--steps", "1", "-q"]) == 0


def test_no_output_into_a_damaged_run(line_run, tmp_path, capsys):
    """A run whose manifest is truncated is still a run (found by SATSYNTH_FUZZ=10000: beside
    a file that is not a run's, a damaged manifest made the directory a plain one)."""
    import shutil
    r = tmp_path / "R"
    shutil.copytree(line_run, r)
    (r / "notes.txt").write_text("mine")
    (r / "manifest.json").write_bytes((r / "manifest.json").read_bytes()[:20])
    before = _digest(r)
    assert main(["abstraction-export", LINE, "-o", str(r / "out.json")]) == 2
    assert "run directory" in capsys.readouterr().err
    assert _digest(r) == before
    (r / "manifest.json").unlink()        # a manifest that is a directory, or none at all
    (r / "manifest.json").mkdir()
    assert main(["abstraction-export", LINE, "-o", str(r / "out.json")]) == 2
    (r / "manifest.json").rmdir()
    assert main(["abstraction-export", LINE, "-o", str(r / "out.json")]) == 2
    assert "run directory" in capsys.readouterr().err and not (r / "out.json").exists()
    plain = tmp_path / "plain"            # one file of a run's name is not a run
    plain.mkdir()
    (plain / "sets.npz").write_bytes(b"mine")
    assert main(["abstraction-export", LINE, "-o", str(plain / "out.json")]) == 0


# -- E6: an npz array's shape is checked on its header, before it is decompressed ----------------
def _huge_member_archive(src: Path, dst: Path, key: str, cells: int) -> None:
    """``src`` with its array ``key`` replaced by ``cells`` zero bools (written in chunks: a
    few hundred kB of deflated zeros that decompress to ``cells`` bytes)."""
    import zipfile
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zout:
        for name in zin.namelist():
            if name != f"{key}.npy":
                zout.writestr(name, zin.read(name))
        with zout.open(f"{key}.npy", "w", force_zip64=True) as fh:
            np.lib.format.write_array_header_1_0(
                fh, {"descr": "|b1", "fortran_order": False, "shape": (cells,)})
            chunk = bytes(1 << 22)
            for _ in range(cells // len(chunk)):
                fh.write(chunk)


def test_npz_shape_checked_before_reading(line_run, tmp_path, capsys):
    import tracemalloc
    bad = tmp_path / "certificate.npz"
    _huge_member_archive(line_run / "certificate.npz", bad, "w_under", 300 << 20)
    tracemalloc.start()
    try:
        rc = main(["check", LINE, "--certificate", str(bad), "--no-z3"])
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    err = capsys.readouterr().err
    assert rc == 2 and "w_under" in err and "shape" in err, err
    assert peak < 50 << 20, f"{peak >> 20} MiB read before the refusal"


def test_npz_too_large_for_memory(line_run, tmp_path, capsys, monkeypatch):
    """An array whose header asks for more than the memory available is refused unread (a
    grid-less file: only the memory bounds it)."""
    from satsynth.formats import npz
    from satsynth.formats.npz import array_header, npz_array, open_npz
    monkeypatch.setattr(npz.resources, "available_memory", lambda: 1 << 20)
    arch = open_npz(line_run / "sets.npz")
    key = [k for k in arch.files if k != "meta"][0]
    shape, _ = array_header(arch, key, "sets.npz")
    assert npz_array(arch, key, "sets.npz").shape == shape
    bad = tmp_path / "sets.npz"
    _huge_member_archive(line_run / "sets.npz", bad, key, 8 << 20)
    with pytest.raises(Exception) as e:
        npz_array(open_npz(bad), key, "sets.npz")
    assert "available" in str(e.value)
