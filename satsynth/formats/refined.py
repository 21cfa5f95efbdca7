"""The run directory of a refined run (issue 21; docs/file-formats.md, "Refined runs").

``run --refine K`` writes the run directory every reader knows — ``manifest.json``,
``summary.json`` (with its ``refine`` rounds), ``sets.npz``, ``controller.npz``,
``certificate.npz``, ``geometry.json`` — through :func:`.runs.save_run`, the one writer: the
manifest and geometry are of the base grid (removed cells are never split), and the sets, the
controller and the certificate are version 2, over the partition's cells
(:mod:`.partition_npz`). Readers that do not read refined runs refuse them
(:func:`.manifest.open_run`).
"""
from __future__ import annotations

from pathlib import Path

from ..model.geometry import Geometry
from .automaton_file import NAME as AUTOMATON
from .certificate import FILE_NAME as CERTIFICATE
from .runs import save_run

#: the files a refined run's directory holds (besides manifest.json; a product run, SPEC §11,
#: has automaton.hoa instead of certificate.npz)
FILES = ("summary.json", "sets.npz", "controller.npz", "certificate.npz", "geometry.json")


def save_refined(run, out: Path, force: bool = False, field_: str | None = None) -> list[str]:
    """Write the run directory of a :class:`~satsynth.synthesis.refine.RefinedRun` (atomically,
    with its manifest); returns the names written."""
    result, p = run.result, run.partition
    result.controller.partition = p
    result.controller.grid = p.base
    result.geometry = Geometry.of_system(result.system)
    save_run(result, out, force=force, field_=field_, partition=p, summary=run.summary())
    files = [f for f in FILES if f != CERTIFICATE or result.certificate is not None]
    return (["manifest.json", *files] + ([AUTOMATON] if result.automaton is not None else [])
            + (["probability.npz"] if result.probability else []))
