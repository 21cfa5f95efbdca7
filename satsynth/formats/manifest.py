"""The run directory as one consistent thing: written atomically with a manifest, read only
after the manifest checks out (docs/file-formats.md, "The run directory"; issue 10).

**Writing** (:class:`RunWriter`, used by :func:`satsynth.formats.runs.save_run`): every file
goes into a fresh temporary directory *beside* the target (``.NAME.tmp-XXXX`` in the same
parent, so on the same file system); then ``manifest.json`` is written — format version, the
spec's canonical digest (:func:`satsynth.model.canonical.digest`, or :func:`abstraction_digest`
for a run of an abstraction given directly), η, the grid and the sha256 and size of every other
file —, every file and the directory are fsynced, and the directory is renamed into place. A
reader therefore sees the old run or the new one, never a mix; a crash leaves at most a hidden
temporary directory, which no reader looks at.

**An existing target** (:func:`check_target`): a missing or empty directory is simply filled.
A directory that holds a run (a manifest, or only the files of a run) is replaced only with
``force`` (``--force``): it is renamed aside, the new run renamed in, the old one deleted. A
directory holding anything else, a file, or a symbolic link is never replaced.

**Reading** (:func:`open_run`): the manifest must parse and have the documented shape; every
file it lists must exist, be a regular file and have its recorded size and sha256 (the bytes
read are the bytes checked: the loaders parse them from memory); files it does not list are
ignored. Given a spec, a run of another system is refused even on the same grid, and the spec
is returned on the run's grid (:attr:`Run.system`): a reader takes η from the run. Every
problem is a :class:`~satsynth.errors.SpecError` naming the file and what is wrong (exit 2).
"""
from __future__ import annotations

import io
import json
import re
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..abstraction.core import Abstraction
from ..errors import SpecError
from ..model import canonical
from ..model.automata.parity import ParityAutomaton
from ..model.grid import Grid
from ..model.system import System
from .identity import abstraction_digest
from .automaton_file import NAME as AUTOMATON, checked_product_sets, read_automaton
from .certificate import FILE_NAME as CERTIFICATE, load_with_partition as load_certificate
from .geometry_file import NAME as GEOMETRY, read_geometry
from .probability import check_product_probability, load_probability
from .npz import grid_from_json, grid_to_json
from .partition_npz import refuse_refined, same_partition
from .run_writer import (FORMAT, MANIFEST, RUN_FILES, VERSION, RunWriter, check_target,
                         sha256)
from .run_arrays import (load_abstraction, load_allowed, load_controller, load_partition,
                         load_product_sets,
                         load_sets)

#: the files without which a directory is no run a reader can use
REQUIRED = ("sets.npz", "controller.npz")
_HEX = re.compile(r"[0-9a-f]{64}")
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


# -- what identifies a run -------------------------------------------------------------------
def spec_identity(spec: System | Abstraction) -> dict[str, Any]:
    """The manifest's ``spec`` entry of a system or an abstraction given directly."""
    if isinstance(spec, System):
        return {"kind": "system", "digest": canonical.digest(spec), "name": spec.name,
                "fields": canonical.field_digests(spec)}
    return {"kind": "abstraction", "digest": abstraction_digest(spec),
            "name": spec.info.get("name")}


def _frac(v: Fraction) -> str:
    return f"{v.numerator}/{v.denominator}"


def manifest_meta(spec: System | Abstraction | None, grid: Grid | None) -> dict[str, Any]:
    """The manifest's description of the run (without the file list): the spec's identity, η
    (as asked, exact: ``"p/q"``; the grid reproduces from it) and the grid."""
    ident = spec_identity(spec) if spec is not None else {"kind": "unknown", "digest": None,
                                                         "name": None}
    eta = [_frac(e) for e in spec.eta] if isinstance(spec, System) else None
    return {"spec": ident, "eta": eta, "grid": grid_to_json(grid)}


# -- reading ---------------------------------------------------------------------------------------
@dataclass
class Run:
    """A verified run directory (:func:`open_run`): its manifest, the bytes of every file it
    lists (each checked against its sha256), and — when opened with a spec — that spec on the
    run's grid (:attr:`system`)."""

    path: Path
    manifest: dict[str, Any]
    data: dict[str, bytes] = field(repr=False)
    system: System | None = None
    #: the automaton of the spec it was opened with (SPEC §11), which ``automaton.hoa`` must be
    spec_automaton: ParityAutomaton | None = None

    @property
    def files(self) -> list[str]:
        """The names of the files the manifest lists."""
        return sorted(self.data)

    @property
    def eta(self) -> tuple[Fraction, ...] | None:
        """η as the run was asked for (exact), or None (a run of an abstraction)."""
        e = self.manifest.get("eta")
        return None if e is None else tuple(Fraction(v) for v in e)

    @property
    def grid(self) -> Grid | None:
        """The run's grid (None: a finite abstraction)."""
        return grid_from_json(self.manifest.get("grid"), f"{self.path / MANIFEST}:grid")

    def has(self, name: str) -> bool:
        """Whether the run lists the file ``name``."""
        return name in self.data

    def open(self, name: str) -> io.BytesIO:
        """The checked bytes of a listed file (a SpecError if the run has no such file)."""
        if name not in self.data:
            raise SpecError(str(self.path), f"the run has no {name}",
                            f"rerun the command that writes {name}")
        return io.BytesIO(self.data[name])

    def where(self, name: str) -> str:
        """``DIR/name``: how a message names one of the run's files."""
        return str(self.path / name)

    def summary(self) -> dict[str, Any]:
        """``summary.json`` as a dict."""
        try:
            d = json.loads(self.open("summary.json").read().decode())
        except (UnicodeDecodeError, ValueError) as exc:
            raise SpecError(self.where("summary.json"), f"is not JSON ({exc})",
                            "rerun `satsynth run`") from None
        if not isinstance(d, dict):
            raise SpecError(self.where("summary.json"), f"holds a {type(d).__name__}, not an "
                            "object", "rerun `satsynth run`")
        return d

    def partition(self):
        """The partition of a refined run (issue 21: sets.npz of version 2), or None; its base
        grid is the manifest's, as every other file's grid is."""
        p = load_partition(self.open("sets.npz"), where=self.where("sets.npz"))
        if p is not None:
            self._same_grid(p.base, "sets.npz")
        return p

    def sets(self) -> dict[str, np.ndarray]:
        """``sets.npz``: name → cell mask, on the run's grid (its partition's cells)."""
        masks, grid = load_sets(self.open("sets.npz"), self.where("sets.npz"))
        self._same_grid(grid, "sets.npz")
        return masks

    def controller(self):
        """``controller.npz`` as a :class:`~satsynth.synthesis.controller.Controller`."""
        c = load_controller(self.open("controller.npz"), self.where("controller.npz"))
        self._same_grid(c.grid, "controller.npz")
        same_partition(c.partition, self.partition(), self.where("controller.npz"))
        return c

    def product_sets(self) -> dict[str, np.ndarray]:
        """``sets.npz``'s product sets ``(|Q|, cells)`` (SPEC §11; ``{}``: a Büchi run)."""
        return checked_product_sets(load_product_sets(self.open("sets.npz"),
                                                      self.where("sets.npz")),
                                    self.automaton(against_spec=False), self.where("sets.npz"))

    def automaton(self, against_spec: bool = True) -> ParityAutomaton | None:
        """``automaton.hoa`` (SPEC §11), checked against ``controller.npz``, or None; opened
        with a spec, refused unless it is the spec's automaton (so every reader refuses a
        resealed one, naming the file) — but for ``check`` (``against_spec=False``), which
        reports the difference as its refutation."""
        return None if not self.has(AUTOMATON) else read_automaton(
            self.open(AUTOMATON).read(), self.where(AUTOMATON), self.controller().input_product,
            self.spec_automaton if against_spec else None)

    def abstraction(self) -> Abstraction:
        """``abstraction.npz`` (``run --save-abstraction``)."""
        a = load_abstraction(self.open("abstraction.npz"), self.where("abstraction.npz"))
        self._same_grid(a.grid, "abstraction.npz")
        return a

    def allowed(self) -> np.ndarray | None:
        """``controller.npz``'s ``allowed`` array (every input per cell), or None."""
        return load_allowed(self.open("controller.npz"), self.where("controller.npz"))

    def certificate(self):
        """``certificate.npz`` (SPEC §10): (certificate, grid, input vectors). A directory with
        a controller and no certificate (``scots-import``'s) is checked by its controller."""
        if not self.has(CERTIFICATE) and self.has("controller.npz"):
            raise SpecError(str(self.path), f"the run has no {CERTIFICATE}, only a controller "
                            "(as scots-import writes)", "give --controller "
                            f"{self.where('controller.npz')} instead of --run")
        cert, grid, inputs, part = load_certificate(self.open(CERTIFICATE),
                                                    self.where(CERTIFICATE))
        self._same_grid(grid, CERTIFICATE)
        same_partition(part, self.partition(), self.where(CERTIFICATE))
        return cert, grid, inputs

    def probability(self):
        """``probability.npz`` (SPEC §9) as a ``ProbabilityResult``."""
        if not self.has("probability.npz"):
            raise SpecError(str(self.path), "the run has no probability.npz",
                            "rerun `satsynth run SPEC --probability`")
        where = self.where("probability.npz")
        res, grid = load_probability(self.open("probability.npz"), where)
        self._same_grid(grid, "probability.npz")
        fix = "rerun `satsynth run SPEC --probability`"
        n_inputs = len(self.controller().inputs)
        if len(res.table) and int(res.table.max()) >= n_inputs:
            raise SpecError(where, f"its controller holds input {int(res.table.max())}, the run "
                            f"has {n_inputs} inputs", fix)
        w = self.sets()["w_under"]
        if w.shape == res.v_lower.shape and ((res.v_lower[w] != 1).any()
                                             or (res.table[w] != -1).any()):
            raise SpecError(where, "on W_under V must be 1 and the step-two input -1", fix)
        check_product_probability(res, self.product_sets(), n_inputs, where)
        density = (res.noise or {}).get("density")
        if self.system is not None and density not in (None, self.system.noise_model.density):
            raise SpecError(where, f"its density {density!r} is not the spec's "
                            f"{self.system.noise_model.density!r}", fix)
        return res

    def geometry(self):
        """``geometry.json`` (what the cells are), or None when the run has none."""
        if not self.has(GEOMETRY):
            return None
        geo = read_geometry(self.open(GEOMETRY), self.where(GEOMETRY))
        self._same_grid(geo.grid, GEOMETRY)
        return geo

    def _same_grid(self, grid: Grid | None, name: str) -> None:
        if grid != self.grid:
            raise SpecError(self.where(name), "its grid differs from the run's manifest (a file "
                            "from another run)", "rerun `satsynth run`")


def _read_manifest(path: Path) -> dict[str, Any]:
    mp = path / MANIFEST
    where = str(mp)
    if not mp.exists():
        raise SpecError(str(path), "is not a satsynth run directory (no manifest.json)",
                        "give a directory written by `satsynth run` (runs written before "
                        "manifests existed have none: rerun them)")
    if not mp.is_file():
        raise SpecError(where, "is not a file", "give a directory written by `satsynth run`")
    try:
        m = json.loads(mp.read_bytes().decode())
    except (UnicodeDecodeError, ValueError) as exc:
        raise SpecError(where, f"is not JSON ({exc})", "rerun `satsynth run`") from None
    if not isinstance(m, dict):
        raise SpecError(where, f"holds a {type(m).__name__}, not an object", "rerun `satsynth run`")
    if m.get("format") != FORMAT:
        raise SpecError(where, f"is a {m.get('format')!r} file, expected {FORMAT!r}",
                        "give a directory written by `satsynth run`")
    v = m.get("version")
    if isinstance(v, bool) or not isinstance(v, int) or v < 1:
        raise SpecError(where, f"version {v!r} is not a positive integer", "rerun `satsynth run`")
    if v > VERSION:
        raise SpecError(where, f"format version {v} is newer than {VERSION}", "upgrade satsynth")
    files = m.get("files")
    if not isinstance(files, dict):
        raise SpecError(where, "'files' is not an object", "rerun `satsynth run`")
    for name, entry in files.items():
        if not (isinstance(name, str) and _NAME.fullmatch(name) and name != MANIFEST):
            raise SpecError(where, f"lists the file {name!r}: not a plain file name",
                            "rerun `satsynth run`")
        if not (isinstance(entry, dict) and isinstance(entry.get("sha256"), str)
                and _HEX.fullmatch(entry["sha256"]) and isinstance(entry.get("bytes"), int)
                and not isinstance(entry.get("bytes"), bool) and entry["bytes"] >= 0):
            raise SpecError(where, f"the entry of {name} is not {{sha256, bytes}}",
                            "rerun `satsynth run`")
    for name in REQUIRED:
        if name not in files:
            raise SpecError(where, f"lists no {name}", "rerun `satsynth run`")
    spec = m.get("spec")
    if not (isinstance(spec, dict) and spec.get("kind") in ("system", "abstraction", "unknown")
            and (spec.get("digest") is None or isinstance(spec.get("digest"), str))):
        raise SpecError(where, "'spec' is not {kind, digest, name}", "rerun `satsynth run`")
    eta = m.get("eta")
    if eta is not None:
        try:
            ok = isinstance(eta, list) and all(isinstance(e, str) and Fraction(e) > 0 for e in eta)
        except (ValueError, ZeroDivisionError):
            ok = False
        if not ok:
            raise SpecError(where, "'eta' is not a list of positive rationals", "rerun `satsynth run`")
    g = grid_from_json(m.get("grid"), f"{where}:grid")
    if eta is not None and (g is None or len(eta) != g.dim):
        raise SpecError(where, "'eta' does not match the grid", "rerun `satsynth run`")
    return m


def _read_files(path: Path, manifest: dict[str, Any]) -> Iterator[tuple[str, bytes]]:
    for name, entry in sorted(manifest["files"].items()):
        p = path / name
        if not p.exists():
            raise SpecError(str(p), "is missing (the manifest lists it)", "rerun `satsynth run`")
        if p.is_symlink() or not p.is_file():
            raise SpecError(str(p), "is not a regular file", "rerun `satsynth run`")
        try:
            data = p.read_bytes()
        except OSError as exc:
            raise SpecError(str(p), f"cannot be read ({exc.strerror})", "check the permissions") from None
        if len(data) != entry["bytes"]:
            raise SpecError(str(p), f"has {len(data)} bytes, the manifest says {entry['bytes']}: "
                            "not this run's file (truncated, changed, or from another run)",
                            "rerun `satsynth run`")
        if sha256(data) != entry["sha256"]:
            raise SpecError(str(p), "its sha256 does not match the manifest: not this run's file "
                            "(changed, or from another run)", "rerun `satsynth run`")
        yield name, data


def open_run(path: Path | str, spec: System | Abstraction | None = None,
             eta: Any = None, field_: str = "--run", refined: bool = False) -> Run:
    """Open and verify the run directory ``path`` (the module docstring).

    With ``spec`` (the spec the reader was given): refuse a run of another system, and return
    the spec on the run's grid as :attr:`Run.system` (``eta``, the reader's own ``--eta``, must
    then be absent or equal to the run's). The API the ``check`` command builds on. A refined
    run (issue 21) is refused unless the reader says it reads one (``refined``).
    """
    p = Path(path)
    if not p.exists():
        raise SpecError(field_, f"{p}: no such run directory", "give a directory written by "
                        "`satsynth run`")
    if not p.is_dir():
        raise SpecError(field_, f"{p} is a file, not a run directory",
                        "give the directory `satsynth run` wrote")
    manifest = _read_manifest(p)
    run = Run(p, manifest, dict(_read_files(p, manifest)))
    if not refined and run.has("sets.npz"):
        refuse_refined(run.partition(), p, field_)
    if spec is not None:
        run.system = _match(run, spec, eta, field_)
        run.spec_automaton = getattr(getattr(spec, "omega", None), "automaton", None)
    return run


def _match(run: Run, spec: System | Abstraction, eta: Any, field_: str) -> System | None:
    """The spec on the run's grid, after checking the run is of this spec."""
    ident = run.manifest["spec"]
    if ident.get("digest") is None:
        raise SpecError(field_, f"{run.path} records no spec (imported without --spec), so it "
                        "cannot be checked against this one", "import it again with --spec")
    if not isinstance(spec, System):
        if ident.get("digest") != abstraction_digest(spec):
            raise SpecError(field_, f"{run.path} is a run of another abstraction",
                            "give the spec the run was made from")
        return None
    if ident.get("kind") != "system" or ident.get("digest") != canonical.digest(spec):
        label = ident.get("name")
        theirs = ident.get("fields")
        ours = canonical.field_digests(spec)
        differ = sorted(k for k in set(ours) | set(theirs) if ours.get(k) != theirs.get(k)) \
            if isinstance(theirs, dict) else []
        what = ("its " + ", ".join(differ) + (" differ" if len(differ) > 1 else " differs")
                if differ else "the dynamics, inputs, noise (density), region, obstacles or "
                "target differ")
        raise SpecError(field_, f"{run.path} is a run of another system"
                        + (f" ({label!r})" if label else "") + f" than the spec {spec.name!r}: "
                        + what, "give the spec the run was made from, or run this one")
    run_eta = run.eta
    if run_eta is None:
        raise SpecError(field_, f"{run.path} records no η", "rerun `satsynth run`")
    if eta:
        given = spec.with_eta(eta).eta
        if given != run_eta:
            raise SpecError("--eta", f"{[float(e) for e in given]} differs from the run's η "
                            f"{[float(e) for e in run_eta]}", "drop --eta: it is taken from the run")
    system = spec.with_eta(list(run_eta))
    if system.grid != run.grid:
        raise SpecError(field_, f"{run.path}: the grid of the manifest is not the spec's grid at "
                        "the run's η", "rerun `satsynth run`")
    return system
