"""The figures, tested by their content (issue 13 §1): the image arrays against the sets, the
colours' pixel fractions at a known DPI against the set sizes, the artists, the legend labels
and its place, the title, the size and the file types — never by bytes."""
from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from satsynth import cli
from satsynth.errors import SpecError
from satsynth.model.geometry import Geometry
from satsynth.model.grid import Grid
from satsynth.plot import draw, figure as F, parse_view, write_figure
from satsynth.synthesis.controller import Controller, simulate

from support import EXAMPLES, example_run


def render(kind, geo, view, **kw):
    """Draw on a standard figure, render it with Agg; (fig, ax, RGB pixels of the axes)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    fig = F.new_figure()
    assert fig.dpi == 120 and tuple(fig.get_size_inches()) == (10.8, 6.6)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    draw(ax, kind, geo, view, **kw)
    canvas.draw()
    rgba = np.asarray(canvas.buffer_rgba())
    bb = ax.get_window_extent()
    h = rgba.shape[0]
    # the axes' interior, one pixel in from its frame, rows counted from the top
    x0, x1 = int(np.ceil(bb.x0)) + 1, int(np.floor(bb.x1)) - 1
    y0, y1 = h - int(np.floor(bb.y1)) + 1, h - int(np.ceil(bb.y0)) - 1
    return fig, ax, rgba[y0:y1, x0:x1, :3].astype(int)


def share(pix, colour) -> float:
    """Fraction of pixels of exactly this colour (±1 per channel: 8-bit rounding)."""
    c = np.round(np.array(colour) * 255).astype(int)
    return float((np.abs(pix - c) <= 1).all(axis=-1).mean())


@pytest.fixture(scope="module")
def robot():
    s, r = example_run("robot")
    return s, r, Geometry.of_system(s)


# -- the sets (the paper's Fig. 3) --------------------------------------------------------------
def test_pixel_fractions_are_the_set_sizes(robot):
    """2-D robot at the standard DPI: the share of the axes in grey is |W̲|/N, in blue
    |W̄∖W̲|/N, in black the removed cells' share (N = 400 grid cells)."""
    s, r, geo = robot
    fig, ax, pix = render("sets", geo, parse_view(geo), sets=r.sets, backend="explicit")
    N = s.grid.size
    wu, wo = r.sets["w_under"], r.sets["w_over"]
    assert (int(wu.sum()), int((wo & ~wu).sum()), int(geo.removed.sum())) == (372, 4, 24)
    tol = 0.006          # the target's outline covers about 0.4 % of the pixels
    assert share(pix, F.W_UNDER) == pytest.approx(372 / N, abs=tol)
    assert share(pix, F.W_BAND) == pytest.approx(4 / N, abs=0.002)
    assert share(pix, F.REMOVED) == pytest.approx(24 / N, abs=0.002)
    assert share(pix, F.WHITE) < 0.002          # every cell is in W̄ or removed


def test_projection_shades_columns_by_fraction_not_any():
    """A 3-D grid: a column with 1 of its 5 cells in W̲ is 1/5 grey, not grey (the old plot
    drew it as W̲); the image is exactly white + f·(colour − white) per column, and the grey
    weight over all pixels is |W̲|/N."""
    g = Grid((Fraction(0),) * 3, (Fraction(4), Fraction(3), Fraction(5)), (4, 3, 5),
             (False, False, True))
    geo = Geometry("toy", g, np.zeros(g.size, bool), [[]], ("x1", "x2", "x3"))
    rng = np.random.default_rng(3)
    wu = rng.random(g.size) < 0.3
    wo = wu | (rng.random(g.size) < 0.3)
    wu_g = g.to_grid(wu)
    wu_g[0, 0, :] = [True, False, False, False, False]     # the "any heading" column
    wu = g.from_grid(wu_g)
    wo |= wu
    view = parse_view(geo)
    assert view.dims == (0, 1) and view.projected == (2,)
    fig, ax, pix = render("sets", geo, view, sets={"w_under": wu, "w_over": wo})
    img = ax.images[0].get_array()                         # [n_x2, n_x1, 3]
    f_wu = g.to_grid(wu).mean(axis=2)
    f_band = g.to_grid(wo & ~wu).mean(axis=2)
    white, grey, blue = (np.array(c) for c in (F.WHITE, F.W_UNDER, F.W_BAND))
    want = white + f_wu[..., None] * (grey - white) + f_band[..., None] * (blue - white)
    assert np.allclose(img, want.transpose(1, 0, 2))
    assert f_wu[0, 0] == pytest.approx(0.2) and not np.allclose(img[0, 0], grey)
    # unmix every pixel into (W̲, W̄∖W̲) weights: their mean is the sets' share of the grid
    A = np.stack([grey - white, blue - white], axis=1)
    coef, *_ = np.linalg.lstsq(A, (pix / 255.0 - white).reshape(-1, 3).T, rcond=None)
    assert coef[0].mean() == pytest.approx(wu.sum() / g.size, abs=0.01)
    assert coef[1].mean() == pytest.approx((wo & ~wu).sum() / g.size, abs=0.01)
    assert "shade = fraction" in ax.get_legend().get_title().get_text()


def test_slice_draws_one_layer_exactly(dubins_fine):
    s, r = dubins_fine
    geo = Geometry.of_system(s)
    view = parse_view(geo, "x3=0.3")
    k = int(s.grid.unflat(s.grid.cell_of(np.array([[0.05, 0.05, 0.3]]))[0])[2])
    assert view.fixed == {2: k} and view.projected == ()
    fig = F.new_figure()
    ax = fig.add_subplot()
    draw(ax, "sets", geo, view, sets=r.sets)
    img = ax.images[0].get_array()
    layer_wu = s.grid.to_grid(r.sets["w_under"])[:, :, k].T
    layer_band = s.grid.to_grid(r.sets["w_over"] & ~r.sets["w_under"])[:, :, k].T
    assert layer_wu.any() and layer_band.any()
    assert np.allclose(img[layer_wu], F.W_UNDER) and np.allclose(img[layer_band], F.W_BAND)
    assert f"slice x3 ∈ [{float(s.grid.line(2, k)):.4g}" in ax.get_title()
    # the same option picks the drawn dimensions by name: x1 fixed, (x2, x3) drawn
    v2 = parse_view(geo, "x1=1.5")
    assert v2.dims == (1, 2) and v2.fixed == {0: 15}


@pytest.mark.parametrize("text,field", [("x4=1", "--slice"), ("x1=0.5,x2=1", "--slice"),
                                        ("x3=nope", "--slice"), ("x1=9", "--slice"),
                                        ("x3,x3", "--slice")])
def test_bad_slices_are_spec_errors(dubins_fine, text, field):
    geo = Geometry.of_system(dubins_fine[0])
    with pytest.raises(SpecError, match=field):
        parse_view(geo, text)


def test_layout_legend_title_trajectories(robot):
    """Legend right of the axes (never over the target), an entry and start/end markers for
    the trajectories, η and the backend in an 11 pt title."""
    s, r, geo = robot
    x0 = np.array([[0.3, 0.3], [1.95, 0.05]])          # the second starts outside W̲
    states, _, status = simulate(s, r.controller, x0, 30, seed=2)
    assert list(status) == ["ok", "no-input"]
    fig, ax, _ = render("sets", geo, parse_view(geo), sets=r.sets, backend="explicit",
                        states=states, status=status)
    leg = ax.get_legend()
    labels = [t.get_text() for t in leg.get_texts()]
    assert labels[:2] == [r"$\underline{W}$: almost-sure winning (under-approx.)",
                          r"$\overline{W}\setminus\underline{W}$: undecided"]
    for want in ("target B", "closed-loop trajectories (2)", "start", "end of the run",
                 "stopped: no input here (outside W_under)", "removed cells (obstacles)"):
        assert want in labels
    assert leg.get_window_extent().x0 >= ax.get_window_extent().x1      # outside, to the right
    t = ax.title
    assert "η = 0.1" in t.get_text() and "backend explicit" in t.get_text()
    assert t.get_fontsize() == 11
    markers = [ln.get_marker() for ln in ax.lines]
    assert markers.count("o") == 2 and "s" in markers and "X" in markers


@pytest.mark.parametrize("suffix,magic", [(".png", b"\x89PNG"), (".svg", b"<?xml"),
                                          (".pdf", b"%PDF")])
def test_file_type_by_suffix_and_size(robot, tmp_path, suffix, magic):
    s, r, geo = robot
    p = write_figure(tmp_path / f"f{suffix}", "sets", geo, parse_view(geo), sets=r.sets)
    data = p.read_bytes()
    assert data.startswith(magic)
    if suffix == ".png":
        width = int.from_bytes(data[16:20], "big")
        assert width >= 1200
    with pytest.raises(SpecError, match="-o"):
        write_figure(tmp_path / "f.jpg", "sets", geo, parse_view(geo), sets=r.sets)


# -- the controller -----------------------------------------------------------------------------
def test_controller_is_a_categorical_map(robot):
    s, r, geo = robot
    fig = F.new_figure()
    ax = fig.add_subplot()
    draw(ax, "controller", geo, parse_view(geo), controller=r.controller, arrows=True)
    from satsynth.plot.controller import input_colours
    cols = input_colours(len(s.inputs))
    img = ax.images[0].get_array()
    table = s.grid.to_grid(r.controller.table).T
    for u in range(len(s.inputs)):
        if (table == u).any():
            assert np.allclose(img[table == u], cols[u])
    assert np.allclose(img[(table == -1) & s.grid.to_grid(geo.valid).T], F.WHITE)
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    used = sorted(set(r.controller.table[r.controller.table >= 0].tolist()))
    vec = {0: "(0, 0)", 1: "(0.2, 0)", 2: "(-0.2, 0)", 3: "(0, 0.2)", 4: "(0, -0.2)"}
    assert labels[:len(used)] == [f"u{u} = {vec[u]}" for u in used]
    assert "no input (outside $\\underline{W}$)" in labels
    q = [c for c in ax.collections if type(c).__name__ == "Quiver"]
    moving = int(((r.controller.table > 0)).sum())     # u0 = (0, 0) gets a dot, not an arrow
    assert len(q) == 1 and q[0].N == moving


def test_controller_with_step_two_table(robot):
    """A controller carrying #12's ``reach_table`` is drawn lighter outside W̲."""
    s, r, geo = robot
    c = Controller(r.controller.grid, r.controller.inputs, r.controller.table.copy())
    reach = np.where(r.controller.table < 0, 1, r.controller.table).astype(np.int32)
    c.reach_table = reach  # type: ignore[attr-defined]
    fig = F.new_figure()
    ax = fig.add_subplot()
    draw(ax, "controller", geo, parse_view(geo), controller=c)
    img = ax.images[0].get_array()
    outside = (s.grid.to_grid(r.controller.table).T == -1) & s.grid.to_grid(geo.valid).T
    from satsynth.plot.controller import input_colours, tint
    assert outside.any() and np.allclose(img[outside], tint(input_colours(5)[1]))
    assert any("step-two" in t.get_text() for t in ax.get_legend().get_texts())


# -- the probability bound (its data comes from issue 12; here a synthetic V) ------------------
def test_probability_heat_map_on_a_synthetic_array(robot):
    s, r, geo = robot
    g = s.grid
    xs = g.cell_center(np.arange(g.size))
    v = np.clip(xs[:, 0] / 2.0, 0, 1)                  # V rises with x1
    v[r.sets["w_under"]] = 1.0
    V = g.to_grid(v)                                   # shaped like the grid
    fig = F.new_figure()
    ax = fig.add_subplot()
    im = draw(ax, "probability", geo, parse_view(geo), sets=r.sets, probability=V)
    arr = im.get_array()
    assert np.ma.is_masked(arr) and arr.mask.T.sum() == geo.removed.sum()
    ok = ~arr.mask
    assert np.allclose(arr.data[ok], V.T[ok])
    assert im.get_clim() == (0.0, 1.0) and len(fig.axes) == 2       # the colour bar
    assert "lower bound" in fig.axes[1].get_ylabel()
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels[0].startswith(r"$\underline{W}$") and "target B" in labels
    assert any(type(c).__name__ == "LineCollection" for c in ax.collections)   # W̲ outline
    with pytest.raises(SpecError, match="probability"):
        draw(ax, "probability", geo, parse_view(geo), sets=r.sets, probability=V * 2)


def test_probability_projection_is_the_column_minimum():
    g = Grid((Fraction(0),) * 3, (Fraction(2),) * 3, (2, 2, 4), (False,) * 3)
    geo = Geometry("toy", g, np.zeros(g.size, bool), [[]], ("x1", "x2", "x3"))
    v = np.linspace(0, 1, g.size)
    from satsynth.plot.probability import column_minimum
    got = column_minimum(geo, v, parse_view(geo))
    assert np.allclose(got, g.to_grid(v).min(axis=2))


# -- RunResult.plot and the CLI -----------------------------------------------------------------
def test_run_result_plot_on_a_given_axis(robot):
    s, r, geo = robot
    fig = F.new_figure()
    ax = fig.add_subplot()
    assert r.plot(ax=ax) is ax and ax.images
    ax2 = fig.add_subplot(2, 2, 4)
    r.plot(ax=ax2, kind="controller")
    with pytest.raises(SpecError, match="probability"):
        r.plot(ax=ax2, kind="probability")
    with pytest.raises(SpecError, match="kind"):
        r.plot(ax=ax2, kind="nope")


def test_cli_plot_kinds(tmp_path, capsys):
    run = tmp_path / "run"
    assert cli.main(["run", str(EXAMPLES / "robot.toml"), "--out", str(run), "-q"]) == 0
    spec = str(EXAMPLES / "robot.toml")
    assert cli.main(["plot", spec, "--run", str(run), "--controller", "--arrows",
                     "-o", str(tmp_path / "c.svg")]) == 0
    assert (tmp_path / "c.svg").read_bytes().startswith(b"<?xml")
    assert cli.main(["plot", spec, "--run", str(run), "--probability",
                     "-o", str(tmp_path / "p.png")]) == 2
    assert "probability.npz" in capsys.readouterr().err
    np.savez(run / "probability.npz", v_lower=np.linspace(0, 1, 400))   # not the run's file
    assert cli.main(["plot", spec, "--run", str(run), "--probability",
                     "-o", str(tmp_path / "p.png")]) == 2
    assert "the run has no probability.npz" in capsys.readouterr().err   # (not in its manifest)
    run2 = tmp_path / "run2"
    assert cli.main(["run", spec, "--probability", "--out", str(run2), "-q"]) == 0
    assert cli.main(["plot", spec, "--run", str(run2), "--probability",
                     "-o", str(tmp_path / "p.png")]) == 0
    assert cli.main(["plot", spec, "--run", str(run), "-o", str(tmp_path / "x.gif")]) == 2
    assert "end the name in .png, .svg or .pdf" in capsys.readouterr().err
    assert cli.main(["plot", str(EXAMPLES / "dubins.toml"), "--eta", "0.25", "--slice", "x4=1",
                     "-o", str(tmp_path / "d.png")]) == 2
    assert "unknown state variable 'x4'" in capsys.readouterr().err
    assert cli.main(["plot", str(EXAMPLES / "dubins.toml"), "--eta", "0.25", "--dims", "x1,x3",
                     "--slice", "x2=1.5", "-o", str(tmp_path / "d.png")]) == 0


def test_readme_figures_are_made_by_the_script(tmp_path):
    """docs/make_figures.py writes the README's PNGs (committed with it): same files, same
    pixel size, small."""
    import importlib.util
    from support import ROOT
    spec = importlib.util.spec_from_file_location("make_figures", ROOT / "docs" / "make_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    made = mod.main(["--out", str(tmp_path)])
    assert sorted(p.name for p in made) == ["controller.png", "probability.png",
                                            "sets-projection.png", "sets.png"]
    for p in made:
        committed = ROOT / "docs" / "figures" / p.name
        head, new = committed.read_bytes()[16:24], p.read_bytes()[16:24]
        assert head == new                                   # width and height
        assert int.from_bytes(new[:4], "big") == 756 and committed.stat().st_size < 100_000
