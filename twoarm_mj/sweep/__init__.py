"""Sweeps: a base config, axes over any keys, points run in chunks on this machine's cores or on
a Dask cluster, results streamed to Parquet.

From Python (a notebook, a script)::

    from twoarm_mj.sweep import run_sweep
    table = run_sweep("sweeps/mass_error.yaml", "sweeps/mass_error")   # a pyarrow Table
    frame = table.to_pandas()                                          # with pandas installed
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["run_sweep"]


def run_sweep(sweep_file: str | Path, out: str | Path, *, engine: str = "local", address: str | None = None,
              resume: bool = False, force: bool = False, map_png: bool = True):
    """Run a sweep file into the folder ``out`` as ``twoarm-mj sweep`` does (the same checks, lock,
    chunks, ``results.parquet`` and ``map.png``) and return its results as a pyarrow Table.

    Args:
        engine: ``local`` (this machine's cores) or ``dask`` (``address``: a scheduler, or None for
            a LocalCluster).
        resume, force: as the CLI's ``--resume`` and ``--force``.
    """
    from twoarm_mj.errors import ConfigError
    from twoarm_mj.io.safety import locked
    from twoarm_mj.sweep.engines import LocalEngine
    from twoarm_mj.sweep.runner import Sweep

    if engine not in ("local", "dask"):
        raise ConfigError([f"engine: got {engine!r}; allowed: local, dask"])
    out = Path(out)
    sweep = Sweep(sweep_file, out)
    if engine == "dask":
        from twoarm_mj.sweep.dask import DaskEngine

        runner = DaskEngine(address)
    else:
        runner = LocalEngine()
    with locked(out), runner:
        sweep.prepare(resume=resume, force=force)
        table = sweep.run(runner)
        if map_png:
            from twoarm_mj.sweep.map import write_map

            write_map(table, sweep.keys, out / "map.png")
    return table
