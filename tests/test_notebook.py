"""examples/quickstart.ipynb, executed headless as a reader would run it, cell by cell."""

from __future__ import annotations

import shutil

import pyarrow.parquet as pq
import pytest

from conftest import ROOT

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("rerun_notebook")
pytest.importorskip("pandas")


def test_the_quickstart_notebook_runs_and_shows_the_run_its_figures_its_recording_and_a_sweep(tmp_path):
    shutil.copy(ROOT / "examples" / "quickstart.ipynb", tmp_path)
    nb = nbformat.read(tmp_path / "quickstart.ipynb", as_version=4)
    assert not any(cell.get("outputs") for cell in nb.cells if cell.cell_type == "code"), "shipped without outputs"
    nbclient.NotebookClient(nb, timeout=240, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
                            ).execute()
    code = [cell for cell in nb.cells if cell.cell_type == "code"]
    assert not [o for c in code for o in c.outputs if o.output_type == "error"]

    def data(cell, mime):
        return [o["data"][mime] for o in cell.outputs if "data" in o and mime in o["data"]]

    printed = "".join(o.get("text", "") for o in code[0].outputs)
    assert printed.startswith("converged: force settles in 0.36") and "native loop" in printed
    assert "force_x" in data(code[1], "text/html")[0]  # the trace as a DataFrame
    assert data(code[2], "image/png"), "plot.png inline"
    assert data(code[3], "application/vnd.jupyter.widget-view+json"), "rerun's viewer widget inline"
    table = data(code[4], "text/html")[0]
    assert "follower_kp" in table and "converged" in table and "diverged" in table
    assert data(code[5], "image/png"), "map.png inline"
    results = pq.read_table(tmp_path / "sweeps" / "quickstart" / "results.parquet")
    assert results.num_rows == 16
