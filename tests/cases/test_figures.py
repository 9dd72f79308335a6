"""The case figures' conventions (issue 16): legends off the data, regions without seams, a
closed-loop window that holds every set drawn, x1/x2 axis names, PNG/PDF/SVG output.

The closed loop is of a system that is not in the repository: a cart with friction and an
uncertain actuator gain (0.8..1.2), sampled at 0.2 s, position measured.
"""

from __future__ import annotations

import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.colors import to_rgba  # noqa: E402

import tubempc as tm  # noqa: E402
from tubempc.cases import figures  # noqa: E402
from tubempc.errors import DimensionError  # noqa: E402
from tubempc.sets import Polytope  # noqa: E402
from tubempc.sim import LPVPlant  # noqa: E402
from tubempc.sim.scenarios import RandomUniform  # noqa: E402
from tubempc.systems import LPVSystem  # noqa: E402

START = np.array([-1.0, 0.3])


def _cart() -> LPVSystem:
    A = np.array([[1.0, 0.2], [0.0, 0.96]])
    B = [np.array([[0.02 * g], [0.2 * g]]) for g in (0.8, 1.2)]
    return LPVSystem([A, A], B, np.array([[1.0, 0.0]]), X=Polytope.box([-4, -2], [4, 2]),
                     U=Polytope.box([-1], [1]), W=Polytope.box([-0.01, -0.01], [0.01, 0.01]),
                     V=Polytope.box([-0.01], [0.01]))


@pytest.fixture(scope="module")
def cart_loop():
    system = _cart()
    design = tm.OfflineTubeMPC.design(system, np.eye(2), [[0.1]], horizon=5, stages=2,
                                      initial_error=Polytope.box([-0.05, -0.05], [0.05, 0.05]),
                                      starts=[START], quality=False)
    result = tm.simulate(LPVPlant(system), design.controller(START),
                         START + np.array([0.03, -0.02]), START, 30, RandomUniform(system),
                         rng=np.random.default_rng(3))
    assert result.all_hold, result.violations()
    return design, result


def _extents(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    ax = fig.axes[0]
    return (ax.get_legend().get_window_extent(renderer), ax.get_window_extent(renderer),
            fig.bbox)


def _assert_legend_off_the_axes(fig) -> None:
    legend, axes, page = _extents(fig)
    assert not legend.overlaps(axes), f"legend {legend} overlaps the axes {axes}"
    assert (page.x0 - 0.5 <= legend.x0 and legend.x1 <= page.x1 + 0.5
            and page.y0 - 0.5 <= legend.y0 and legend.y1 <= page.y1 + 0.5), \
        f"legend {legend} is cut off by the figure {page}"


def _check_axis_names(ax) -> None:
    """x1 and x2 (mathtext x_1, x_2 render as x with a subscript 1, 2), never x_0."""
    for label, index in ((ax.get_xlabel(), "1"), (ax.get_ylabel(), "2")):
        assert re.search(r"x_?\{?" + index, label), label
        assert not re.search(r"x_?\{?0", label), label


def test_nested_sets_legend_is_off_the_data_and_axes_say_x1_x2():
    # Fig. 4.1/4.3: the largest set fills the whole data area, so no corner of the axes is
    # free; the legend must sit outside them.
    sets = [Polytope.box([-1, -1], [1, 1]) * s for s in (1.0, 0.7, 0.4)]
    fig = figures.draw_nested_sets(sets, title="nested", symbol=r"\tilde{S}")
    try:
        _assert_legend_off_the_axes(fig)
        _check_axis_names(fig.axes[0])
        assert len(fig.axes[0].get_legend().get_texts()) == 3
    finally:
        plt.close(fig)


def test_trajectory_window_holds_every_set_drawn(cart_loop):
    design, result = cart_loop
    fig = figures.draw_trajectory(result, design, title="cart")
    try:
        ax = fig.axes[0]
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        last = design.stages[-1]
        drawn = [design.terminal_set, design.terminal_set + last.control_tube,
                 design.terminal_set + last.control_tube + last.estimation_tube]
        for k in range(result.n_steps):
            st = design.stages[int(result.stage[k]) - 1]
            drawn += [st.control_tube + result.xbar[k], st.estimation_tube + result.xhat[k]]
        V = np.vstack([np.asarray(P.vertices) for P in drawn] + [result.x, result.xhat])
        # strictly inside: the margin is a fraction of the extent, so a set cannot touch it
        assert (V[:, 0] > x0).all() and (V[:, 0] < x1).all(), (V[:, 0].min(), V[:, 0].max(),
                                                                x0, x1)
        assert (V[:, 1] > y0).all() and (V[:, 1] < y1).all(), (V[:, 1].min(), V[:, 1].max(),
                                                                y0, y1)
        _assert_legend_off_the_axes(fig)
        _check_axis_names(ax)
    finally:
        plt.close(fig)
    # a given window is a least window: widened to the sets, never cutting them
    small = ((START[0] - 0.01, START[0] + 0.01), (START[1] - 0.01, START[1] + 0.01))
    (wx0, wx1), (wy0, wy1) = figures.trajectory_window(result, design, small)
    assert wx0 < V[:, 0].min() and wx1 > V[:, 0].max()
    assert wy0 < V[:, 1].min() and wy1 > V[:, 1].max()
    large = ((-10.0, 10.0), (-5.0, 5.0))
    assert figures.trajectory_window(result, design, large) == large


def test_window_reaches_a_nearby_constraint_face():
    # x1 <= 3 lies 0.2 beyond a window ending at 2.8 of extent 4: brought in, with a band
    # beyond; x2 >= -50 is far away and left out.
    w = figures._reach_constraint(((-1.2, 2.8), (-1.0, 1.0)), np.array([-50.0, -50.0]),
                                  np.array([3.0, 1.5]))
    assert w[0][1] > 3.0 and w[0][0] == -1.2
    assert w[1][1] > 1.5 and w[1][0] == -1.0


def _fan(n: int = 48, radius: float = 1.0) -> list[Polytope]:
    """A disc cut into n thin triangles meeting at its centre (a fan of critical regions)."""
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    rim = radius * np.column_stack([np.cos(t), np.sin(t)])
    return [Polytope.from_vertices(np.vstack([[0.0, 0.0], rim[i], rim[i + 1]]))
            for i in range(n)]


def _interior_pixels(fig, colour: str, inner: float) -> np.ndarray:
    """RGB of every pixel whose centre lies within ``inner`` of the disc's centre."""
    fig.axes[0].grid(False)
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].astype(int)
    h, w = img.shape[:2]
    to_data = fig.axes[0].transData.inverted()
    rows, cols = np.mgrid[0:h, 0:w]
    centres = np.column_stack([cols.ravel() + 0.5, (h - rows.ravel()) - 0.5])
    r = np.linalg.norm(to_data.transform(centres), axis=1)
    assert (r < inner).sum() > 5000, "too few pixels inside the disc to judge"
    return img.reshape(-1, 3)[r < inner]


def test_domain_regions_meet_without_seams():
    colour = "tab:blue"
    fig = figures.draw_domains([("fan", _fan(), colour, np.pi)], title="fan",
                               window=((-1.2, 1.2), (-1.2, 1.2)))
    try:
        pixels = _interior_pixels(fig, colour, inner=0.95)
        _assert_legend_off_the_axes(fig)
    finally:
        plt.close(fig)
    expected = np.round(np.array(to_rgba(colour)[:3]) * 255).astype(int)
    worst = np.abs(pixels - expected).max()
    assert worst <= 2, (f"a seam: a pixel inside the union differs from the face colour by "
                        f"{worst}/255 ({int((np.abs(pixels - expected).max(axis=1) > 2).sum())}"
                        " pixels)")


def test_seams_show_with_a_hairline_edge(monkeypatch):
    # the check above can fail: with the edge width used before (0.2 pt) the fan shows seams
    monkeypatch.setattr(figures, "_SEAMLESS_EDGE", 0.2)
    fig = figures.draw_domains([("fan", _fan(), "tab:blue", np.pi)], title="fan",
                               window=((-1.2, 1.2), (-1.2, 1.2)))
    try:
        pixels = _interior_pixels(fig, "tab:blue", inner=0.95)
    finally:
        plt.close(fig)
    expected = np.round(np.array(to_rgba("tab:blue")[:3]) * 255).astype(int)
    assert np.abs(pixels - expected).max() > 2


@pytest.mark.parametrize(("fmt", "magic"), [("png", b"\x89PNG\r\n\x1a\n"), ("pdf", b"%PDF-"),
                                            ("svg", b"<?xml")])
def test_figures_written_in_each_format(tmp_path, fmt, magic):
    sets = [Polytope.box([-1, -1], [1, 1]), Polytope.box([-0.5, -0.2], [0.5, 0.2])]
    with figures.figure_format(fmt):
        path = figures.nested_sets_figure(sets, tmp_path / "fig-a.png", title="a",
                                          symbol="S")
        gains = figures.gain_norm_figure([1.0, 2.0], tmp_path / "fig-b.png", title="b")
    assert path == tmp_path / f"fig-a.{fmt}" and gains == tmp_path / f"fig-b.{fmt}"
    for p in (path, gains):
        data = p.read_bytes()
        assert data.startswith(magic) and len(data) > 5_000, (p, len(data))
    assert sorted(q.suffix for q in tmp_path.iterdir()) == [f".{fmt}"] * 2
    # outside the block, PNG again
    assert figures.gain_norm_figure([1.0], tmp_path / "c.png", title="c").suffix == ".png"


def test_vector_figures_are_reproducible(tmp_path):
    sets = [Polytope.box([-1, -1], [1, 1])]
    with figures.figure_format("svg"):
        a = figures.nested_sets_figure(sets, tmp_path / "a.png", title="a", symbol="S")
        b = figures.nested_sets_figure(sets, tmp_path / "b.png", title="a", symbol="S")
    assert a.read_bytes() == b.read_bytes()


def test_unknown_format_is_a_typed_error():
    with pytest.raises(DimensionError, match="png, pdf, svg.*'eps'"), \
            figures.figure_format("eps"):
        pass


def test_reproduce_command_writes_the_chosen_format(tmp_path, monkeypatch):
    from tubempc import cli
    from tubempc.cases import case_1_2

    def fake_reproduce(out_dir, progress=None):  # the real case takes ~15 s; the CLI is tested
        return {"fig": figures.gain_norm_figure([1.0, 1.5], out_dir / "fig-x.png", title="x")}

    monkeypatch.setattr(case_1_2, "reproduce", fake_reproduce)
    out = tmp_path / "out"
    assert cli.main(["reproduce", "case-1.2", "--out", str(out), "--format", "pdf"]) == 0
    assert (out / "fig-x.pdf").read_bytes().startswith(b"%PDF-")
    assert not (out / "fig-x.png").exists()
    with pytest.raises(SystemExit):
        cli.main(["reproduce", "case-1.2", "--out", str(tmp_path / "o2"), "--format", "eps"])


def test_time_series_legends_are_off_the_panels(tmp_path, monkeypatch):
    drawn = []

    def keep(fig, path):
        drawn.append(fig)
        return path

    monkeypatch.setattr(figures, "_save", keep)
    t = np.linspace(0.0, 10.0, 60)
    runs = [(f"run {s}", np.column_stack([np.sin(t) + 0.1 * s, np.cos(t)])) for s in range(4)]
    figures.time_series_figure(t, runs, tmp_path / "ts.png", title="ts", time_label="t",
                               panels=[{"ylabel": "T (K)", "setpoint": 0.0,
                                        "limits": (-1.0, 1.0)},
                                       {"ylabel": "u", "hlines": [(0.9, "certified")]}])
    (fig,) = drawn
    try:
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        boxes = [ax.get_window_extent(renderer) for ax in fig.axes]
        for ax in fig.axes:
            legend = ax.get_legend().get_window_extent(renderer)
            assert not any(legend.overlaps(b) for b in boxes), (legend, boxes)
            assert legend.x1 <= fig.bbox.x1 + 0.5
    finally:
        plt.close(fig)
