"""Regenerate the README's figures (docs/figures/*.png): one of each kind, small PNGs.

    python docs/make_figures.py            # from the repository root

* ``sets.png`` — robot (SPEC §6.4): W̲, W̄∖W̲, the obstacle, the target, two trajectories;
* ``sets-projection.png`` — dubins at η = 0.1 summarised over the heading x3: each (x1, x2)
  column shaded by the fraction of its cells in each set;
* ``controller.png`` — robot's controller as a categorical map, with arrows;
* ``probability.png`` — the spiral example's lower bound V on P(◇W̲) (SPEC §9, step two) as a
  heat map, W̲ outlined, the target on top.

The PNGs are drawn at 70 dpi (756 px wide) to stay small; ``satsynth plot`` draws at 120 dpi
(1296 px). The script and its outputs are committed together: rerun it after a change to the
figures and commit what it writes.
"""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

import satsynth
from satsynth.plot import parse_view, write_figure
from satsynth.synthesis.controller import simulate

ROOT = Path(__file__).resolve().parents[1]
DPI = 70


def main(argv=None) -> list[Path]:
    """Write the figures into ``--out`` (default docs/figures); returns their paths."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    written = []

    robot_spec = satsynth.load(ROOT / "examples" / "robot.toml")
    robot = satsynth.run(robot_spec, extras=False)
    geo = robot.geometry
    states, _, status = simulate(robot_spec, robot.controller,
                                 np.array([[0.25, 0.25], [0.15, 1.85]]), 60, seed=3)
    written.append(write_figure(out / "sets.png", "sets", geo, parse_view(geo), dpi=DPI,
                                sets=robot.sets, backend=robot.backend, states=states,
                                status=status))
    written.append(write_figure(out / "controller.png", "controller", geo, parse_view(geo),
                                dpi=DPI, controller=robot.controller, backend=robot.backend,
                                arrows=True))

    dubins = satsynth.run(satsynth.load(ROOT / "examples" / "dubins.toml"), extras=False)
    dg = dubins.geometry
    written.append(write_figure(out / "sets-projection.png", "sets", dg, parse_view(dg),
                                dpi=DPI, sets=dubins.sets, backend=dubins.backend))

    spiral = satsynth.run(satsynth.load(ROOT / "examples" / "spiral.toml"), extras=False,
                          probability=True)
    sg = spiral.geometry
    written.append(write_figure(out / "probability.png", "probability", sg, parse_view(sg),
                                dpi=DPI, sets=spiral.sets, probability=spiral.probability.v_lower,
                                backend=spiral.backend))
    for p in written:
        print(f"wrote {p} ({p.stat().st_size // 1024} KB)")
    return written


if __name__ == "__main__":
    main()
