"""``geometry.json`` of a run directory: what the run's cells are — grid, removed cells, target
and obstacle boxes, inputs, state names (:class:`~satsynth.model.geometry.Geometry`;
docs/file-formats.md). Figures and ``satsynth.load_run`` read it."""
from __future__ import annotations

import json
from pathlib import Path

from ..errors import SpecError
from ..model.geometry import Geometry

NAME = "geometry.json"


def write_geometry(result, out_dir) -> None:
    """Write ``out_dir/geometry.json`` when the result has a geometry (one line in save_run)."""
    geo = getattr(result, "geometry", None)
    if geo is not None:
        (Path(out_dir) / NAME).write_text(json.dumps(geo.to_json()))


def read_geometry(path) -> Geometry:
    """Read ``geometry.json`` (a missing or damaged one is a SpecError naming the file)."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(p), "no such file", "rerun `satsynth run` to write it")
    try:
        d = json.loads(p.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(str(p), f"cannot be read ({type(exc).__name__})",
                        "rerun `satsynth run`") from None
    return Geometry.from_json(d, str(p))
