"""The ``twoarm-mj`` command line.

Exit status: 0 when the command did its job (whatever a run's verdict), 2 for bad input (one
line per problem on stderr, no traceback, nothing written), 130 after Ctrl-C, 1 for anything
else: a failure the user can act on (no display for ``view``) or an internal error (set
``TWOARM_MJ_DEBUG=1`` to see its traceback).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Callable, List, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text

from twoarm_mj.model.loading import config_reference, load_config
from twoarm_mj.errors import ConfigError, UserFacingError
from twoarm_mj.cli.tables import out, print_constants, print_stability, print_summary

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Two planar arms carrying one object: the leader/follower force-position testbed in MuJoCo.",
)
err = Console(stderr=True, highlight=False)


def _fail_input(problems: list[str]) -> None:
    for line in problems:
        typer.echo(f"error: {line}", err=True)
    raise typer.Exit(2)


def _guard(fn: Callable[[], None]) -> None:
    """Run a command body, mapping bad input to exit 2 and anything unexpected to exit 1."""
    try:
        fn()
    except ConfigError as exc:
        _fail_input(exc.problems)
    except UserFacingError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(1) from None
    except KeyboardInterrupt:  # outside a simulation loop, which handles its own
        typer.echo("interrupted: nothing written", err=True)
        raise typer.Exit(130) from None
    except typer.Exit:
        raise
    except Exception as exc:  # noqa: BLE001 - the CLI's last line of defence
        if os.environ.get("TWOARM_MJ_DEBUG"):
            raise
        typer.echo(f"internal error: {type(exc).__name__}: {exc} (TWOARM_MJ_DEBUG=1 shows the traceback)",
                   err=True)
        raise typer.Exit(1) from None


class _LazyProgress:
    """A progress bar on stderr that appears only once a run has taken more than a moment."""

    def __init__(self, label: str, delay: float = 0.5):
        self.label, self.delay, self.t0, self.bar, self.task = label, delay, time.perf_counter(), None, None

    def __call__(self, done: int, total: int) -> None:
        if self.bar is None:
            if time.perf_counter() - self.t0 < self.delay or done >= total:
                return
            self.bar = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                                TimeRemainingColumn(), console=err, transient=True)
            self.bar.start()
            self.task = self.bar.add_task(self.label, total=total)
        self.bar.update(self.task, completed=done)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


@app.command()
def run(
    config: Path = typer.Argument(..., help="YAML config, e.g. configs/fig3_critical.yaml"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help=(
        "run folder [default: runs/<config stem>/, or runs/<config stem>-<hash of the --set overrides>/]")),
    sets: Optional[List[str]] = typer.Option(None, "--set", help="override a key: --set follower.law=decoupled (repeatable; YAML values)"),
    no_recording: bool = typer.Option(False, "--no-recording", help="skip recording.rrd"),
    plot: bool = typer.Option(False, "--plot", help="also write plot.png (the paper's figure layout)"),
    force: bool = typer.Option(False, "--force", help="replace an existing run folder"),
) -> None:
    """Simulate one config and write its run folder (Ctrl-C stops it and keeps what ran)."""

    def body() -> None:
        from twoarm_mj.io.rundir import check_target, run_folder, write_run
        from twoarm_mj.loop import Simulation

        cfg = load_config(config, sets or [])
        target = out_dir if out_dir is not None else run_folder(Path("runs"), config, sets or [])
        check_target(target, force=force)  # before simulating: refuse early, write nothing
        sim = Simulation(cfg)
        bar = _LazyProgress(f"simulating {config.name}")
        try:
            result = sim.run(progress=bar)
        finally:
            bar.close()
        summary = write_run(result, target, recording=not no_recording, plot=plot, force=force)
        print_summary(summary, target)
        if result.interrupted:
            typer.echo(f"interrupted: the {summary.steps} steps done are saved in {target}", err=True)
            raise typer.Exit(130)

    _guard(body)


@app.command()
def figures(
    out_dir: Path = typer.Option(Path("figures"), "--out", help="where the PNGs go"),
    runs_dir: Path = typer.Option(Path("runs"), "--runs", help="run folders to reuse or write"),
    configs_dir: Path = typer.Option(Path("configs"), "--configs", help="folder holding the paper's fig*.yaml"),
    sets: Optional[List[str]] = typer.Option(None, "--set", help=(
        "override a key of all four configs, e.g. a law of your own (repeatable)")),
    force: bool = typer.Option(False, "--force", help="replace run folders that hold other runs"),
) -> None:
    """Write fig2.png ... fig5.png (the paper's Figs. 2-5) and compare.png, running what is missing."""

    def body() -> None:
        from twoarm_mj.io.figures import PAPER_FIGURES, compare_figure, run_figure, save
        from twoarm_mj.io.ownership import check_overwritable, write_marker
        from twoarm_mj.io.rundir import run_or_reuse, run_folder

        paths = {key: configs_dir / f"{stem}.yaml" for key, (stem, _) in PAPER_FIGURES.items()}
        missing = [f"--configs: '{p}' does not exist (run from the repository root or pass --configs)"
                   for p in paths.values() if not p.is_file()]
        if missing:
            raise ConfigError(missing)
        names = [f"{key}.png" for key in PAPER_FIGURES] + ["compare.png"]
        check_overwritable(out_dir, "figures", names)  # before any simulation
        out_dir.mkdir(parents=True, exist_ok=True)
        write_marker(out_dir, "figures", names)
        panels = []
        for key, (stem, title) in PAPER_FIGURES.items():
            stored, reused = run_or_reuse(load_config(paths[key], sets or []),
                                          run_folder(runs_dir, paths[key], sets or []), force=force)
            save(run_figure(stored.trace, stored.summary, stored.config, title), out_dir / f"{key}.png")
            panels.append((title, stored.trace, stored.summary))
            out.print(f"{key}.png  {stem}: {stored.summary.verdict} "
                      f"({'reused' if reused else 'simulated'} {stored.path})", markup=False, highlight=False)
        save(compare_figure(panels), out_dir / "compare.png")
        out.print(f"compare.png; figures in {out_dir}/", markup=False)

    _guard(body)


@app.command()
def view(
    target: Path = typer.Argument(..., help="a run folder or a .rrd file"),
    web: bool = typer.Option(False, "--web", help="serve the web viewer instead of opening a window"),
    port: int = typer.Option(9090, "--port", help="web viewer port (--web)"),
    bind: str = typer.Option("127.0.0.1", "--bind", help="address to serve on (--web); 0.0.0.0 for all"),
) -> None:
    """Open a run's recording in the rerun viewer (or serve it to a browser with --web)."""

    def body() -> None:
        from twoarm_mj.io.viewer import open_viewer, resolve_recording, serve_web

        rrd = resolve_recording(target)
        if web:
            serve_web(rrd, port=port, bind=bind, say=typer.echo)
        else:
            open_viewer(rrd)

    _guard(body)


@app.command()
def analyze(
    target: Path = typer.Argument(..., help="a config (.yaml) or a run folder"),
    runs_dir: Path = typer.Option(Path("runs"), "--runs", help="where a config's run is reused or written"),
    sets: Optional[List[str]] = typer.Option(None, "--set", help="override a key of the config (repeatable)"),
    force: bool = typer.Option(False, "--force", help="replace a run folder that holds another run"),
) -> None:
    """The stability test of Section 5 for a run: constants, condition, prediction, physics."""

    def body() -> None:
        from twoarm_mj.analysis.evaluate import evaluate
        from twoarm_mj.analysis.lyapunov import gain_constants
        from twoarm_mj.io.rundir import read_run, run_folder, run_or_reuse
        from twoarm_mj.laws import builtin_laws
        from twoarm_mj.loop.result import RunResult

        if target.is_dir():
            stored = read_run(target)
        else:
            cfg = load_config(target, sets or [])
            if builtin_laws(cfg):  # the constants of the test, from the gains alone, before any simulation
                print_constants(gain_constants([*cfg.leader.kd, *cfg.follower.kd], [*cfg.leader.kp, *cfg.follower.kp]))
            stored, reused = run_or_reuse(cfg, run_folder(runs_dir, target, sets or []), force=force)
            out.print(f"run: {'reused' if reused else 'simulated'} {stored.path}", markup=False, highlight=False)
        stab = stored.summary.stability
        if stab is None:  # a run folder from before the analysis existed
            result = RunResult(stored.config, stored.trace, None, stored.summary.wall_time)
            stab = evaluate(result).stability.to_dict()
        if target.is_dir() and stab.get("applies") is not False:
            from twoarm_mj.analysis.lyapunov import GainConstants

            print_constants(GainConstants(**{k: stab[k] for k in GainConstants.__dataclass_fields__}))
        if stab.get("applies") is False:
            print_summary(stored.summary, stored.path)
        print_stability(stab)

    _guard(body)


@app.command()
def sweep(
    sweep_file: Path = typer.Argument(..., help="sweep YAML: a base config and its axes"),
    out_dir: Optional[Path] = typer.Option(None, "--out", help="sweep folder [default: sweeps/<sweep stem>/]"),
    engine: str = typer.Option("local", "--engine", help="local (this machine) or dask"),
    address: Optional[str] = typer.Option(None, "--address", help="Dask scheduler tcp://HOST:PORT (default: a LocalCluster)"),
    resume: bool = typer.Option(False, "--resume", help="continue an interrupted sweep in its folder"),
) -> None:
    """Run a sweep in batches; write results.parquet and map.png."""

    def body() -> None:
        from twoarm_mj.sweep.engines import local_engine
        from twoarm_mj.sweep.runner import Sweep
        from twoarm_mj.sweep.map import write_map

        if engine not in ("local", "dask"):
            raise ConfigError([f"--engine: got {engine!r}; allowed: local, dask"])
        if address is not None and engine != "dask":
            raise ConfigError(["--address: only with --engine dask"])
        target = out_dir if out_dir is not None else Path("sweeps") / sweep_file.stem
        sw = Sweep(sweep_file, target)
        sw.prepare(resume=resume)
        todo = sum(len(sw.chunks[c]) for c in sw.pending())
        if engine == "dask":
            from twoarm_mj.sweep.dask import dask_engine

            run_engine = dask_engine(address)
        else:
            run_engine = local_engine()
        t0 = time.perf_counter()
        bar = Progress(TextColumn("sweep"), BarColumn(), TextColumn("{task.completed}/{task.total} points"),
                       TextColumn("{task.fields[rate]}"), TimeRemainingColumn(), console=err, transient=True)
        task = bar.add_task("sweep", total=len(sw.points), completed=len(sw.points) - todo, rate="")
        try:
            with bar:
                def advance(n: int) -> None:
                    done = bar.tasks[0].completed + n - (len(sw.points) - todo)
                    bar.update(task, advance=n, rate=f"{done / (time.perf_counter() - t0):.1f} points/s")

                table = sw.run(run_engine, progress=advance)
        except KeyboardInterrupt:
            left = sum(len(sw.chunks[c]) for c in sw.pending())
            typer.echo(f"interrupted: {len(sw.points) - left} of {len(sw.points)} points kept in {target}; "
                       f"`twoarm-mj sweep {sweep_file} --out {target} --resume` continues", err=True)
            raise typer.Exit(130) from None
        wall = time.perf_counter() - t0
        write_map(table, sw.keys, target / "map.png")
        verdicts = table.column("verdict").to_pylist()
        rate = f"{todo / wall:.1f} points/s" if todo else "nothing left to run"
        out.print(f"{len(verdicts)} points ({', '.join(f'{verdicts.count(v)} {v}' for v in ('converged', 'bounded', 'diverged'))}); "
                  f"{todo} run in {wall:.1f} s, {rate}", markup=False, highlight=False)
        out.print(f"results: {target / 'results.parquet'}  map: {target / 'map.png'}", markup=False, highlight=False)

    _guard(body)


@app.command()
def keys() -> None:
    """List every config key with its default and unit."""
    table = Table("key", "default", "meaning [unit]", box=None)
    for key, default, desc in config_reference():
        table.add_row(Text(key), Text(default), Text(desc))
    out.print(table)

