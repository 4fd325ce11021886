"""The PNG figures: written, of the expected size, not blank, divergence marked (`view`: test_viewer.py)."""

from __future__ import annotations

import matplotlib.image as mpimg
import numpy as np
from matplotlib.colors import to_rgb
from typer.testing import CliRunner

from conftest import run_config
from twoarm_mj import cli
from twoarm_mj.io.figures import COMPARE_SIZE, DIVERGED_COLOUR, DPI, PAPER_FIGURES, SIZE, run_figure, save
from twoarm_mj.analysis.metrics import summarize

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
    assert _png(tmp_path / "f.png").shape[:2] == (600, 800)


def test_run_plot_writes_plot_png_into_the_run_folder(tmp_path, root):
    res = runner.invoke(cli.app, ["run", str(root / "configs/fig4_underdamped.yaml"), "--out", str(tmp_path / "r"),
                                  "--set", "sim.duration=0.5", "--plot", "--no-recording"])
    assert res.exit_code == 0, res.output
    img = _png(tmp_path / "r" / "plot.png")
    assert img.shape[:2] == (600, 800) and img.std() > 0.05


def test_figures_without_the_configs_folder_is_bad_input(tmp_path):
    res = runner.invoke(cli.app, ["figures", "--configs", str(tmp_path / "nowhere"), "--out", str(tmp_path / "f")])
    assert res.exit_code == 2 and "fig2_overdamped.yaml' does not exist" in res.stderr
    assert not (tmp_path / "f").exists()
