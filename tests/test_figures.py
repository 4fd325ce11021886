"""The PNG figures: written, of the expected size, not blank, divergence marked; and `view`."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
import urllib.request

import matplotlib.image as mpimg
import numpy as np
from matplotlib.colors import to_rgb
from typer.testing import CliRunner

from conftest import run_config
from twoarm_mj import cli
from twoarm_mj.io.figures import COMPARE_SIZE, DIVERGED_COLOUR, DPI, PAPER_FIGURES, SIZE, run_figure, save
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.analysis.metrics import summarize
from twoarm_mj.io.recording import write_recording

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


def test_view_without_a_display_says_so_in_one_line_and_offers_web(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr("sys.platform", "linux")
    rrd = tmp_path / "recording.rrd"
    rrd.write_bytes(b"")
    res = runner.invoke(cli.app, ["view", str(tmp_path)])
    assert res.exit_code == 1
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0] and "--web" in lines[0]


def test_view_of_something_that_is_not_a_recording_is_bad_input(tmp_path):
    res = runner.invoke(cli.app, ["view", str(tmp_path)])
    assert res.exit_code == 2 and "has no recording.rrd" in res.stderr


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_view_web_serves_the_recording_on_localhost_and_prints_the_address(tmp_path):
    result = run_config("fig3_critical")
    rrd = tmp_path / "recording.rrd"
    write_recording(result, evaluate(result), rrd)
    port = _free_port()
    proc = subprocess.Popen([sys.executable, "-m", "twoarm_mj", "view", str(tmp_path), "--web", "--port", str(port)],
                            stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert f"http://127.0.0.1:{port}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{port + 1}%2Fproxy" in line
        deadline = time.monotonic() + 20
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=2) as page:
                    assert page.status == 200
                    break
            except OSError:
                assert time.monotonic() < deadline, "the web viewer never answered"
                time.sleep(0.2)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
