"""Adaptive stability maps (sweep/refine.py): the boundary of the full grid, from a fraction of it."""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from typer.testing import CliRunner

from twoarm_mj import cli
from twoarm_mj.sweep.refine import plan


def _refine(shape, start, truth):
    known = {}
    while True:
        todo, verdicts = plan(shape, start, known)
        if verdicts is not None:
            return verdicts, known
        assert todo and not set(todo) & set(known)
        known.update({p: truth[p] for p in todo})


def _boundary(grid: np.ndarray) -> np.ndarray:
    """The points next to a verdict change (4-neighbours)."""
    near = np.zeros(grid.shape, bool)
    near[1:] |= grid[1:] != grid[:-1]
    near[:-1] |= grid[1:] != grid[:-1]
    near[:, 1:] |= grid[:, 1:] != grid[:, :-1]
    near[:, :-1] |= grid[:, 1:] != grid[:, :-1]
    return near


@pytest.mark.parametrize("shape, start, region", [
    ((32, 32), 8, lambda x, y: (x - 12) ** 2 + (y - 18) ** 2 < 60),
    ((40, 25), 8, lambda x, y: y > 0.4 * x + 3),
    ((17, 33), 4, lambda x, y: (x > 5) & (y < 20)),
])
def test_the_refinement_reproduces_smooth_regions_exactly_from_a_part_of_the_grid(shape, start, region):
    nx, ny = shape
    x, y = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    grid = np.where(region(x, y), "in", "out")
    verdicts, simulated = _refine(shape, start, dict(enumerate(grid.ravel())))
    got = np.array([verdicts[i] for i in range(nx * ny)]).reshape(shape)
    assert (got == grid).all()
    assert len(simulated) < 0.5 * nx * ny
    assert all(simulated[p] == grid.ravel()[p] for p in simulated)


def test_an_island_smaller_than_a_coarse_cell_is_missed_as_documented():
    grid = np.full((33, 33), "out")
    grid[10:12, 10:12] = "in"  # strictly inside one 8 x 8 coarse cell, touching none of its corners
    verdicts, _ = _refine(grid.shape, 8, dict(enumerate(grid.ravel())))
    assert set(verdicts.values()) == {"out"}


def test_on_the_gain_sweep_the_refined_map_has_the_full_grids_boundary_with_a_quarter_of_the_runs(tmp_path, root):
    """sweeps/gains.yaml's two axes, 32 x 32 (Euler and 1.5-s runs, to keep the test quick). The
    full grid is run once; the refinement is replayed on its verdicts (a point's verdict is the
    same however it is reached: sweeps are deterministic), and the CLI's own refined sweep is
    the resume test's below."""
    base = {"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=1.5"], "integrator": "Euler",
            "grid": yaml.safe_load((root / "sweeps/gains.yaml").read_text())["grid"], "chunk": 256,
            "certificates": False}
    (tmp_path / "full.yaml").write_text(yaml.safe_dump(base))
    res = CliRunner().invoke(cli.app, ["sweep", str(tmp_path / "full.yaml"), "--out", str(tmp_path / "full")])
    assert res.exit_code == 0, res.output
    full = np.array(pq.read_table(tmp_path / "full" / "results.parquet").column("verdict").to_pylist())
    verdicts, simulated = _refine((32, 32), 8, dict(enumerate(full)))
    got = np.array([verdicts[i] for i in range(1024)]).reshape(32, 32)
    near = _boundary(full.reshape(32, 32))
    assert near.sum() > 50 and (got[near] == full.reshape(32, 32)[near]).all()
    assert len(simulated) <= 0.25 * 1024, len(simulated)


@pytest.mark.parametrize("engine", ["local", "dask"])
def test_a_refinement_interrupted_resumes_to_the_same_map(tmp_path, root, engine):
    from twoarm_mj.sweep.engines import LocalEngine
    from twoarm_mj.sweep.runner import Sweep

    if engine == "dask":
        pytest.importorskip("dask.distributed")
        from twoarm_mj.sweep.dask import DaskEngine
    spec = {"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.6"],
            "grid": {"follower.kp": {"linspace": [100, 1300, 9]}, "follower.kd": {"linspace": [5, 120, 9]}},
            "chunk": 4, "certificates": False, "refine": {"start": 4}}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    make = (lambda: DaskEngine(None, workers=1)) if engine == "dask" else LocalEngine
    once = Sweep(tmp_path / "s.yaml", tmp_path / "once")
    done, totals = [], []
    with make() as e:
        once.prepare(resume=False)
        whole = once.run(e, progress=done.append, planned=totals.append)
    # the progress bar's total is known a round at a time: the 3 x 3 coarse grid first
    assert totals[0] == 9 and totals == sorted(set(totals)) and totals[-1] == sum(done) == once.simulated() < 81
    twice = Sweep(tmp_path / "s.yaml", tmp_path / "twice")
    calls = []
    with make() as e:
        twice.prepare(resume=False)
        assert twice.run(e, stop_requested=lambda: calls.append(1) or len(calls) >= 2) is None
        kept = twice.simulated()
        assert 0 < kept < once.simulated()
        again = Sweep(tmp_path / "s.yaml", tmp_path / "twice")
        again.prepare(resume=True)
        resumed = again.run(e)
    assert resumed.column("verdict").to_pylist() == whole.column("verdict").to_pylist()
    assert again.simulated() == once.simulated() == pq.read_table(tmp_path / "twice" / "results.parquet").num_rows
    known = dict(zip(*(pq.read_table(tmp_path / "once" / "results.parquet").column(c).to_pylist()
                       for c in ("point", "verdict"))))
    assert plan((9, 9), 4, known)[1] == dict(enumerate(whole.column("verdict").to_pylist()))


def test_the_cli_writes_the_refined_map_and_refuses_a_refinement_without_two_axes(tmp_path, root):
    spec = {"base": str(root / "configs/fig3_critical.yaml"), "set": ["sim.duration=0.6"],
            "grid": {"follower.kp": {"linspace": [100, 1300, 9]}, "follower.kd": {"linspace": [5, 120, 9]}},
            "certificates": False, "refine": {"start": 4}}
    (tmp_path / "s.yaml").write_text(yaml.safe_dump(spec, sort_keys=False))
    res = CliRunner().invoke(cli.app, ["sweep", str(tmp_path / "s.yaml"), "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert "refined map of 81 points" in res.output and (tmp_path / "o" / "map.png").is_file()
    refined = pq.read_table(tmp_path / "o" / "refined.parquet")
    assert refined.column_names[:3] == ["point", "follower_kp", "follower_kd"] and refined.num_rows == 81
    (tmp_path / "one.yaml").write_text(yaml.safe_dump({**spec, "grid": {"follower.kp": [100, 200]}}, sort_keys=False))
    bad = CliRunner().invoke(cli.app, ["sweep", str(tmp_path / "one.yaml"), "--out", str(tmp_path / "o1")])
    assert bad.exit_code == 2 and "refine needs a grid of exactly two axes" in bad.output
    assert not (tmp_path / "o1").exists()
