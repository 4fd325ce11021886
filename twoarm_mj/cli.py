"""The ``twoarm-mj`` command line.

Exit status: 0 when the simulation ran (whatever its verdict), 2 for bad input (one line per
problem on stderr, no traceback, nothing written), 1 for an internal error (set
``TWOARM_MJ_DEBUG=1`` to see its traceback).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Callable, List, Optional

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table
from rich.text import Text

from twoarm_mj.config import config_reference, load_config
from twoarm_mj.errors import ConfigError, UserFacingError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="Two planar arms carrying one object: the leader/follower force-position testbed in MuJoCo.",
)
err = Console(stderr=True, highlight=False)
out = Console(highlight=False)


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
    except (typer.Exit, KeyboardInterrupt):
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
    out_dir: Optional[Path] = typer.Option(None, "--out", help="run folder [default: runs/<config stem>/]"),
    sets: Optional[List[str]] = typer.Option(None, "--set", help="override a key: --set follower.law=decoupled (repeatable; YAML values)"),
    no_recording: bool = typer.Option(False, "--no-recording", help="skip recording.rrd"),
    plot: bool = typer.Option(False, "--plot", help="also write plot.png (the paper's figure layout)"),
) -> None:
    """Simulate one config and write its run folder."""

    def body() -> None:
        from twoarm_mj.rundir import write_run
        from twoarm_mj.runner import Simulation

        cfg = load_config(config, sets or [])
        target = out_dir if out_dir is not None else Path("runs") / config.stem
        sim = Simulation(cfg)
        bar = _LazyProgress(f"simulating {config.name}")
        try:
            result = sim.run(progress=bar)
        finally:
            bar.close()
        summary = write_run(result, target, recording=not no_recording, plot=plot)
        _print_summary(summary, target)

    _guard(body)


@app.command()
def figures(
    out_dir: Path = typer.Option(Path("figures"), "--out", help="where the PNGs go"),
    runs_dir: Path = typer.Option(Path("runs"), "--runs", help="run folders to reuse or write"),
    configs_dir: Path = typer.Option(Path("configs"), "--configs", help="folder holding the paper's fig*.yaml"),
) -> None:
    """Write fig2.png ... fig5.png (the paper's Figs. 2-5) and compare.png, running what is missing."""

    def body() -> None:
        from twoarm_mj.figures import PAPER_FIGURES, compare_figure, run_figure, save
        from twoarm_mj.rundir import run_or_reuse

        paths = {key: configs_dir / f"{stem}.yaml" for key, (stem, _) in PAPER_FIGURES.items()}
        missing = [f"--configs: '{p}' does not exist (run from the repository root or pass --configs)"
                   for p in paths.values() if not p.is_file()]
        if missing:
            raise ConfigError(missing)
        out_dir.mkdir(parents=True, exist_ok=True)
        panels = []
        for key, (stem, title) in PAPER_FIGURES.items():
            stored, reused = run_or_reuse(load_config(paths[key]), runs_dir / stem)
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
        from twoarm_mj.viewer import open_viewer, resolve_recording, serve_web

        rrd = resolve_recording(target)
        if web:
            serve_web(rrd, port=port, bind=bind, say=typer.echo)
        else:
            open_viewer(rrd)

    _guard(body)


@app.command()
def keys() -> None:
    """List every config key with its default and unit."""
    table = Table("key", "default", "meaning [unit]", box=None)
    for key, default, desc in config_reference():
        table.add_row(Text(key), Text(default), Text(desc))
    out.print(table)


def _fmt(value, unit: str = "", digits: int = 4) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}g}{unit}"
    return f"{value}{unit}"


def _print_summary(s, target: Path) -> None:
    table = Table(show_header=False, box=None, pad_edge=False)
    table.add_column(style="bold")
    table.add_column()
    colour = {"converged": "green", "bounded": "yellow", "diverged": "red"}[s.verdict]
    table.add_row("verdict", f"[{colour}]{s.verdict}[/]")
    table.add_row("reason", Text(s.reason))
    if s.diverged_at is not None:
        table.add_row("diverged at", _fmt(s.diverged_at, " s"))
    table.add_row("steps", f"{s.steps} ({_fmt(s.simulated_time, ' s')} simulated, {_fmt(s.wall_time, ' s', 3)} wall)")
    table.add_row("law", s.law)
    table.add_row("max |F| / final |F|", f"{_fmt(s.max_force_norm, ' N')} / {_fmt(s.final_force_norm, ' N', 3)}")
    table.add_row("settling time, force", _fmt(s.settling_time_force, " s"))
    table.add_row("settling time, position", _fmt(s.settling_time_position, " s"))
    table.add_row("max tracking error", _fmt(s.max_tracking_error * 1e3, " mm"))
    table.add_row("run folder", Text(str(target)))
    out.print(table)


def main() -> None:  # pragma: no cover - console-script entry point alias
    app()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(app())
