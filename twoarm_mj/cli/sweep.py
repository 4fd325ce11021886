"""`twoarm-mj sweep`: a sweep file's points in chunks, on this machine or a Dask cluster."""

from __future__ import annotations

import enum
import time
from pathlib import Path
from typing import Optional

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from twoarm_mj.cli.app import app, err, guard, say
from twoarm_mj.cli.tables import out
from twoarm_mj.errors import ConfigError


class Engine(str, enum.Enum):
    """Where a sweep's points run."""

    local = "local"
    dask = "dask"


@app.command()
def sweep(
    sweep_arg: Path = typer.Argument(..., metavar="SWEEP", help=(
        "sweep YAML (a base config and its axes), or a built-in name: gains (see `twoarm-mj list`)")),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="sweep folder [default: sweeps/<sweep stem>/]"),
    engine: Engine = typer.Option(Engine.local, "--engine", help="local (this machine's cores) or dask (a cluster)"),
    address: Optional[str] = typer.Option(None, "--address", help="Dask scheduler tcp://HOST:PORT (default: a LocalCluster)"),
    resume: bool = typer.Option(False, "--resume", help="continue an interrupted sweep in its folder"),
    force: bool = typer.Option(False, "--force", help=(
        "start afresh in a sweep folder twoarm-mj wrote, removing its results (never anything else)")),
    worker_timeout: float = typer.Option(60.0, "--worker-timeout", min=1.0, help=(
        "--engine dask: give up when no worker is left for this long, or the scheduler cannot be reached [s]")),
) -> None:
    """Run a sweep in chunks; write results.parquet and map.png."""

    def body() -> None:
        from twoarm_mj.io.safety import Interrupts, locked
        from twoarm_mj.sweep.engines import LocalEngine
        from twoarm_mj.sweep.map import write_map
        from twoarm_mj.sweep.runner import Sweep

        if address is not None and engine is not Engine.dask:
            raise ConfigError(["--address: only with --engine dask"])
        if resume and force:
            raise ConfigError(["--resume and --force: give one (continue the sweep, or start it afresh)"])
        from twoarm_mj.io.bundled import resolve

        sweep_file = resolve(sweep_arg, "sweeps", "SWEEP", say)
        target = out_dir if out_dir is not None else Path("sweeps") / sweep_file.stem
        sw = Sweep(sweep_file, target)  # every point validated before anything is written
        if engine is Engine.dask:
            from twoarm_mj.sweep.dask import DaskEngine

            runner = DaskEngine(address, worker_timeout=worker_timeout)
        else:
            runner = LocalEngine()
        with Interrupts(say, "stopping after the chunks under way; the finished ones are kept") as interrupts, \
                locked(target), runner:  # connected (or refused) before the folder is made
            sw.prepare(resume=resume, force=force)
            before = sw.simulated()
            t0 = time.perf_counter()
            # a refinement's total is known a round at a time: its bar (and ETA) is the round's
            refining = sw.spec.refine is not None
            bar = Progress(TextColumn("refine" if refining else "sweep"), BarColumn(),
                           TextColumn("{task.completed}/{task.total} points"),
                           TextColumn("{task.fields[rate]}"), TimeRemainingColumn(), console=err, transient=True)
            task = bar.add_task("sweep", total=before if refining else len(sw.points), completed=before, rate="")
            try:
                with bar:
                    def advance(n: int) -> None:
                        done = bar.tasks[0].completed + n - before
                        bar.update(task, advance=n, rate=f"{done / (time.perf_counter() - t0):.1f} points/s")

                    table = sw.run(runner, progress=advance, planned=lambda total: bar.update(task, total=total),
                                   stop_requested=lambda: interrupts.requested)
            except KeyboardInterrupt:
                table = None
            if table is None:
                typer.echo(f"interrupted: {sw.simulated()} of {len(sw.points)} points kept in {target}; "
                           f"`twoarm-mj sweep {sweep_arg} --out {target} --resume` continues", err=True)
                raise typer.Exit(130)
            wall = time.perf_counter() - t0
            write_map(table, sw.keys, target / "map.png")
        verdicts = table.column("verdict").to_pylist()
        ran = sw.simulated() - before
        rate = f"{ran / wall:.1f} points/s" if ran else "nothing left to run"
        counts = ", ".join(f"{verdicts.count(v)} {v}" for v in ("converged", "bounded", "diverged"))
        refined = "refined map of " if sw.spec.refine is not None else ""
        simulated = f", {sw.simulated()} simulated ({100 * sw.simulated() / len(verdicts):.0f} %)" if refined else ""
        out.print(f"{refined}{len(verdicts)} points ({counts}{simulated}); {ran} run in {wall:.1f} s, {rate}",
                  markup=False, highlight=False)
        out.print(f"results: {target / 'results.parquet'}  map: {target / 'map.png'}", markup=False, highlight=False)

    guard(body)
