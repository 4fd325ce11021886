"""The PNG figures: written, of the expected size, not blank, divergence marked, the tracking
error in mm, the sensor's reading beside the true force, labels apart (`view`: test_viewer.py)."""

from __future__ import annotations

import gc

import matplotlib.image as mpimg
import numpy as np
import pyarrow as pa
from matplotlib.colors import to_rgb
from typer.testing import CliRunner

from conftest import run_config
from twoarm_mj import cli
from twoarm_mj.analysis.metrics import POSITION_BAND, summarize
from twoarm_mj.io import figures
from twoarm_mj.io.figures import (COMPARE_SIZE, DIVERGED_COLOUR, DPI, ERROR_LABEL, FORCE_LABEL, PAPER_FIGURES, SIZE,
                                  compare_figure, run_figure, save)
from twoarm_mj.sweep.map import map_figure
from twoarm_mj.sweep.spec import axis_column

runner = CliRunner()


def _png(path):
    img = mpimg.imread(path)[..., :3]
    return img


def _red_pixels(img) -> int:
    return int(np.all(np.abs(img - np.array(to_rgb(DIVERGED_COLOUR))) < 0.05, axis=-1).sum())


def test_figures_writes_the_four_paper_figures_and_compare(tmp_path, root, monkeypatch):
    # reuse the session's runs: the figures command would otherwise simulate them again
    runs = tmp_path / "runs"
    from twoarm_mj.io.rundir import write_run

    for stem, _ in PAPER_FIGURES.values():
        write_run(run_config(stem), runs / stem)
    res = runner.invoke(cli.app, ["figures", "--out", str(tmp_path / "figs"), "--runs", str(runs),
                                  "--configs", str(root / "configs")])
    assert res.exit_code == 0, res.output
    assert res.stdout.count("reused") == 4
    for key in PAPER_FIGURES:
        img = _png(tmp_path / "figs" / f"{key}.png")
        assert img.shape[:2] == (SIZE[1] * DPI, SIZE[0] * DPI)
        assert img.std() > 0.05, f"{key}.png looks blank"
    img = _png(tmp_path / "figs" / "compare.png")
    assert img.shape[:2] == (COMPARE_SIZE[1] * DPI, COMPARE_SIZE[0] * DPI) and img.std() > 0.05
    # only the diverged run (Fig. 5) carries the divergence marker
    assert _red_pixels(_png(tmp_path / "figs" / "fig5.png")) > 500
    assert _red_pixels(_png(tmp_path / "figs" / "fig3.png")) == 0


def test_a_diverged_run_figure_names_the_time_it_diverged(tmp_path):
    result = run_config("fig5_small_gains")
    summary = summarize(result)
    fig = run_figure(result.trace, summary, result.config, "fig5")
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert f"diverged at {summary.diverged_at:.3g} s" in texts
    save(fig, tmp_path / "f.png")
    assert _png(tmp_path / "f.png").shape[:2] == (SIZE[1] * DPI, SIZE[0] * DPI)


def test_run_plot_writes_plot_png_into_the_run_folder(tmp_path, root):
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig4_underdamped.yaml"), "--out", str(tmp_path / "r"),
                                  "--set", "sim.duration=0.5", "--plot", "--no-recording"])
    assert res.exit_code == 0, res.output
    img = _png(tmp_path / "r" / "plot.png")
    assert img.shape[:2] == (SIZE[1] * DPI, SIZE[0] * DPI) and img.std() > 0.05


def test_figures_without_the_configs_folder_is_bad_input(tmp_path):
    res = runner.invoke(cli.app, ["figures", "--configs", str(tmp_path / "nowhere"), "--out", str(tmp_path / "f")])
    assert res.exit_code == 2 and "fig2_overdamped.yaml' does not exist" in res.stderr
    assert not (tmp_path / "f").exists()


def _axis(fig, ylabel: str):
    (ax,) = [ax for ax in fig.axes if ax.get_ylabel() == ylabel]
    return ax


def _lines(ax) -> dict:
    return {line.get_label(): line.get_ydata() for line in ax.get_lines() if not line.get_label().startswith("_")}


def test_the_run_figure_shows_the_position_error_in_mm():
    result = run_config("fig3_critical")
    tr, summary = result.trace, summarize(result)
    fig = run_figure(tr, summary, result.config, "fig3")
    ax = _axis(fig, ERROR_LABEL)
    assert "[mm]" in ax.get_ylabel()
    lines = _lines(ax)
    e_x, e_y = tr["leader_x"] - tr["leader_x_des"], tr["leader_y"] - tr["leader_y_des"]
    np.testing.assert_allclose(lines["e_x"], e_x * 1000.0, rtol=1e-12)
    np.testing.assert_allclose(lines["e_y"], e_y * 1000.0, rtol=1e-12)
    np.testing.assert_allclose(lines["|e|"], np.hypot(e_x, e_y) * 1000.0, rtol=1e-12)
    # the summary's tracking error (computed by metrics.py, not the figure) is the panel's peak, in mm
    assert np.isclose(lines["|e|"].max(), summary.max_tracking_error * 1000.0, rtol=1e-9)
    assert 5.0 < lines["|e|"].max() < 50.0, "Fig. 3's object leaves its path by millimetres"
    assert list(lines[f"{POSITION_BAND * 1e3:g} mm band"]) == [1.0, 1.0]
    # readable: the panel's y range is set by the millimetres, not by metres
    lo, hi = ax.get_ylim()
    assert hi - lo < 3 * lines["|e|"].max()


def test_the_force_panel_draws_the_sensor_reading_beside_the_true_force_only_with_sensing():
    noisy = run_config("noisy_sensor")
    fig = run_figure(noisy.trace, summarize(noisy), noisy.config, "noisy")
    lines = _lines(_axis(fig, FORCE_LABEL))
    assert sorted(k for k in lines if k.startswith("F_x")) == ["F_x", "F_x read"]
    assert sorted(k for k in lines if k.startswith("F_y")) == ["F_y", "F_y read"]
    np.testing.assert_array_equal(lines["F_x"], noisy.trace["force_x"])
    np.testing.assert_array_equal(lines["F_x read"], noisy.trace["force_meas_x"])
    np.testing.assert_array_equal(lines["F_y read"], noisy.trace["force_meas_y"])
    # the bias shows: late in the run the true force sits near -bias while the reading is near 0
    late = noisy.trace["time"] > 2.0
    bias = noisy.config.sensing.force_bias
    assert abs(lines["F_x"][late].mean() + bias[0]) < 0.3 and abs(lines["F_x read"][late].mean()) < 0.3
    (inset,) = _axis(fig, FORCE_LABEL).child_axes  # the zoom on where the two part
    assert inset.get_ylim()[1] - inset.get_ylim()[0] < 5.0
    assert "force sensor" in fig.get_suptitle() and "bias (0.8, -0.6, 0)" in fig.get_suptitle()

    ideal = run_config("fig3_critical")
    fig = run_figure(ideal.trace, summarize(ideal), ideal.config, "fig3")
    ax = _axis(fig, FORCE_LABEL)
    lines = _lines(ax)
    assert [k for k in lines if k.startswith("F_x")] == ["F_x"] and [k for k in lines if k.startswith("F_y")] == ["F_y"]
    assert not ax.child_axes and "force sensor" not in fig.get_suptitle()


def test_run_plot_is_titled_by_the_config(tmp_path, root, monkeypatch):
    drawn = []
    real_save = figures.save
    monkeypatch.setattr(figures, "save", lambda fig, path: (drawn.append(fig), real_save(fig, path)))
    monkeypatch.chdir(tmp_path)  # the default run folder: runs/<config stem>-<hash of the --set>/
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig4_underdamped.yaml"), "--set", "sim.duration=0.5",
                                  "--plot", "--no-recording", "--no-certificates"])
    assert res.exit_code == 0, res.output
    (fig,) = drawn
    title = fig.get_suptitle()
    assert title.splitlines()[0].startswith("fig4_underdamped") and "K_d 12" in title
    (folder,) = (tmp_path / "runs").iterdir()
    assert (folder / "plot.png").is_file()
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig4_underdamped.yaml"), "--set", "sim.duration=0.5",
                                  "--plot", "--no-recording", "--no-certificates", "--out", str(tmp_path / "mine")])
    assert res.exit_code == 0, res.output
    assert drawn[1].get_suptitle().splitlines()[0] == "fig4_underdamped sim.duration=0.5"  # not "mine"


def _overlaps(boxes) -> list:
    return [(a, b) for i, (a, ba) in enumerate(boxes) for b, bb in boxes[i + 1:]
            if ba.overlaps(bb) and a.split("|")[0] != b.split("|")[0]]


def _place(ax) -> str:
    return str([round(float(v), 6) for v in ax.get_position().bounds])


def _texts(fig) -> list:
    """(group|text, box in pixels) of every text drawn: axis labels, titles, tick labels in view,
    legends, the figure's title; an axes, its twin and its inset are one group (their texts may
    share the panel). Call after a draw (``save``), which places the labels."""
    renderer = fig.canvas.get_renderer()
    boxes = []
    for k, ax in enumerate(fig.axes):
        group = _place(ax)  # an axes and its twin: one group
        for a in [ax, *ax.child_axes]:
            texts = [a.xaxis.label, a.yaxis.label, a.title]
            for axis in (a.xaxis, a.yaxis):
                if not axis.get_visible():  # a twin's x axis
                    continue
                lo, hi = sorted(axis.get_view_interval())
                texts += [t for loc, t in zip(axis.get_majorticklocs(), axis.get_majorticklabels())
                          if lo <= loc <= hi and t.get_visible()]  # those drawn
            boxes += [(f"{group}|{k}|{t.get_text()}", t.get_window_extent(renderer)) for t in texts if t.get_text()]
        if ax.get_legend() is not None:
            boxes.append((f"legend {k}|", ax.get_legend().get_window_extent(renderer)))
    boxes += [(f"figure legend {i}|", leg.get_window_extent(renderer)) for i, leg in enumerate(fig.legends)]
    if fig.get_suptitle():
        boxes.append(("suptitle|", fig._suptitle.get_window_extent(renderer)))
    return boxes


def _outside(fig, boxes) -> list:
    """The texts not wholly inside the figure (cut off at its edge)."""
    w, h = fig.canvas.get_width_height()
    return [name for name, b in boxes if b.x0 < -0.5 or b.y0 < -0.5 or b.x1 > w + 0.5 or b.y1 > h + 0.5]


def _panels_overlapping_texts(fig, boxes) -> list:
    """(panel, text) where a text of another panel, a legend or the title lies on a panel's frame."""
    renderer = fig.canvas.get_renderer()
    frames = {_place(ax): ax.get_window_extent(renderer) for ax in fig.axes}
    return [(group, name) for group, frame in frames.items() for name, b in boxes
            if not name.startswith(group) and b.overlaps(frame)]


def _compare(tmp_path):
    runs = []
    for stem, title in PAPER_FIGURES.values():
        result = run_config(stem)
        runs.append((title, result.trace, summarize(result)))
    fig = compare_figure(runs)
    save(fig, tmp_path / "compare.png")  # draws it: the labels are placed
    return fig


def test_compare_labels_each_axis_once_and_nothing_overlaps(tmp_path):
    fig = _compare(tmp_path)
    labels = [ax.get_ylabel() for ax in fig.axes if ax.get_ylabel()]
    # forces, x, error on the first column's left; y (the motion panel's right axis) on the last column
    assert sorted(labels) == sorted([FORCE_LABEL, "object centre x [m]", ERROR_LABEL, "object centre y [m]"])
    (y_axis,) = [ax for ax in fig.axes if ax.get_ylabel() == "object centre y [m]"]
    assert y_axis.get_position().x0 > 0.7, "the right-axis label sits at the right of the last column"
    boxes = _texts(fig)
    assert len(boxes) > 100  # every tick label in view, axis label, title, legend
    assert not _overlaps(boxes)
    assert not _panels_overlapping_texts(fig, boxes)
    assert not _outside(fig, boxes)


def test_the_run_figures_texts_neither_overlap_nor_leave_the_figure(tmp_path):
    for stem in ("noisy_sensor", "fig5_small_gains"):  # three title lines and an inset; the divergence marker
        result = run_config(stem)
        fig = run_figure(result.trace, summarize(result), result.config, stem)
        save(fig, tmp_path / f"{stem}.png")
        boxes = _texts(fig)
        assert sum(name.startswith("legend") for name, _ in boxes) == 3
        assert not _overlaps(boxes), stem
        assert not _panels_overlapping_texts(fig, boxes), stem
        assert not _outside(fig, boxes), stem


def test_a_law_of_your_own_is_titled_by_its_params_and_a_long_title_wraps_inside_the_figure(tmp_path, root):
    from twoarm_mj import load_config, simulate

    cfg = load_config(root / "examples/impedance_follower.yaml", ["sim.duration=0.3"])
    result = simulate(cfg)
    fig = run_figure(result.trace, summarize(result), cfg, "impedance_follower")
    title = fig.get_suptitle()
    follower = [line for line in title.splitlines() if line.startswith("follower")][0]
    assert "ImpedanceFollower" in follower and "stiffness [1000, 1000, 100]" in title and "damping" in title
    assert "K_p" not in follower and "K_p 900, K_d 60" in title  # the leader's built-in law keeps its gains
    save(fig, tmp_path / "own.png")
    boxes = _texts(fig)
    assert not _overlaps(boxes) and not _panels_overlapping_texts(fig, boxes) and not _outside(fig, boxes)
    # a lookup table, a flag and a text as params: cut short, the panels stay clear of the title
    params = {"table": list(range(2000)), "flag": True, "note": "a; b" * 50, "more": {"x": [1, 2]}}
    odd = cfg.model_copy(update={"follower": cfg.follower.model_copy(update={"params": params})})
    fig = run_figure(result.trace, summarize(result), odd, "odd")
    assert "flag True" in fig.get_suptitle() and len(fig.get_suptitle().splitlines()) <= 5
    save(fig, tmp_path / "odd.png")
    boxes = _texts(fig)
    assert not _overlaps(boxes) and not _panels_overlapping_texts(fig, boxes) and not _outside(fig, boxes)


def test_the_overlap_checks_see_panels_packed_too_close(tmp_path):
    # the checks above are only worth something if they fail on a bad layout: pack the panels
    fig = _compare(tmp_path)
    fig.subplots_adjust(left=0.01, right=0.99, bottom=0.02, top=0.97, wspace=0.02, hspace=0.02)
    save(fig, tmp_path / "packed.png")
    boxes = _texts(fig)
    assert _overlaps(boxes) and _panels_overlapping_texts(fig, boxes) and _outside(fig, boxes)
    result = run_config("noisy_sensor")
    fig = run_figure(result.trace, summarize(result), result.config, "noisy_sensor")
    fig.subplots_adjust(hspace=0.0, top=0.99)
    save(fig, tmp_path / "packed_run.png")
    boxes = _texts(fig)
    assert _overlaps(boxes) and _panels_overlapping_texts(fig, boxes)


def _positions(fig) -> np.ndarray:
    return np.array([ax.get_position().extents for ax in fig.axes] + [[0.5, fig._suptitle.get_position()[1]] * 2])


def test_the_figures_are_laid_out_as_the_constrained_layout_would(tmp_path):
    # the panels are placed by measuring their decorations once (not by matplotlib's layout engine,
    # which measures every artist twice: half the time a figure took); they land where it would
    cases = [run_figure(r.trace, summarize(r), r.config, stem) for stem in ("noisy_sensor", "fig3_critical")
             for r in [run_config(stem)]]
    cases.append(_compare(tmp_path))
    for fig in cases:
        w, h = fig.canvas.get_width_height()
        ours = _positions(fig)
        fig.set_layout_engine("constrained")
        fig.get_layout_engine().execute(fig)
        assert np.abs((ours - _positions(fig)) * [w, h, w, h]).max() < 1.0  # pixels


def test_figures_draw_only_the_ticks_in_view_and_leave_the_collector_on(tmp_path):
    result = run_config("fig3_critical")
    fig = run_figure(result.trace, summarize(result), result.config, "fig3")
    save(fig, tmp_path / "f.png")
    assert gc.isenabled()
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            if axis.get_visible():
                lo, hi = sorted(axis.get_view_interval())
                locs = axis.get_majorticklocs()
                assert len(locs) >= 4 and all(lo - 1e-9 <= v <= hi + 1e-9 for v in locs)


def test_map_axes_carry_units_and_the_title_counts_the_points():
    n = 12
    keys = ["controller_model.object.mass", "follower.kp"]
    table = pa.table({"verdict": ["converged"] * 8 + ["bounded"] * 3 + ["diverged"],
                      "settling_time_force": [0.3] * 8 + [None] * 4,
                      axis_column(keys[0]): np.repeat([0.3, 0.5, 0.7], 4).tolist(),
                      axis_column(keys[1]): np.tile([400.0, 900.0, 1600.0, 2500.0], 3).tolist()})
    fig = map_figure(table, keys)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "controller_model.object.mass [kg]"
    assert ax.get_ylabel() == "follower.kp [1/s^2]"
    assert f"{n} points" in ax.get_title() and "8 converged, 3 bounded, 1 diverged" in ax.get_title()
    # the legend's markers are of one size, not the map's cells (which overlapped in the legend)
    sizes = {float(h.get_sizes()[0]) for h in ax.get_legend().legend_handles}
    assert len(sizes) == 1 and sizes.pop() <= 60.0
