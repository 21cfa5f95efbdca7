"""What a new user found on a4ba6a0, one test per finding (each failed before its fix).

* ``satsynth run ... | head -1``: the reader of stdout leaving early lost the run (an internal
  error on the first write after, exit 1, no run directory). Now the work goes on, the rest of
  the output is dropped and the exit status is the run's own (:mod:`satsynth.cli.closed_stdout`).
"""
from __future__ import annotations

import os
import subprocess
import sys

from support import EXAMPLES, ROOT


def _satsynth(argv, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, "-m", "satsynth", *map(str, argv)], env=env,
                          cwd=ROOT, timeout=120, **kw)


def test_closed_stdout_keeps_the_run(tmp_path):
    """stdout is a pipe whose reader has already gone: every write fails with EPIPE."""
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        r = _satsynth(["run", EXAMPLES / "robot.toml", "--refine", "1", "--out", tmp_path / "r"],
                      stdout=write_end, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write_end)
    assert (r.returncode, r.stderr) == (0, "")
    assert (tmp_path / "r" / "manifest.json").is_file()
