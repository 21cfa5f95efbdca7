"""``geometry.json`` of a run directory: what the run's cells are — grid, removed cells, target
and obstacle boxes, inputs, state names (:class:`~satsynth.model.geometry.Geometry`;
docs/file-formats.md). Figures and ``satsynth.load_run`` read it."""
from __future__ import annotations

import json
from pathlib import Path
from typing import IO

from ..errors import SpecError
from ..model.geometry import Geometry
from ..model.input_files import read_input

NAME = "geometry.json"


def write_geometry(result, out_dir) -> None:
    """Write ``out_dir/geometry.json`` when the result has a geometry (one line in save_run)."""
    geo = getattr(result, "geometry", None)
    if geo is not None:
        (Path(out_dir) / NAME).write_text(json.dumps(geo.to_json()))


def read_geometry(path: str | Path | IO[bytes], where: str | None = None) -> Geometry:
    """Read ``geometry.json`` (a path, or a run directory's checked bytes with ``where`` naming
    it); a missing or damaged one is a SpecError naming the file."""
    name = where or str(getattr(path, "name", path))
    try:
        if isinstance(path, (str, Path)):
            if not Path(path).exists():
                raise SpecError(name, "no such file", "rerun `satsynth run` to write it")
            raw = read_input(path, name)
        else:
            raw = path.read()
        d = json.loads(raw.decode())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(name, f"cannot be read ({type(exc).__name__})",
                        "rerun `satsynth run`") from None
    return Geometry.from_json(d, name)
