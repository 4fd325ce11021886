"""The ``twoarm-mj`` command line: the app, its error handling and its progress bar.

Exit status: 0 when the command did its job (whatever a run's verdict), 2 for bad input (one
line per problem on stderr, no traceback, nothing written), 130 after Ctrl-C, 1 for anything
else: a failure the user can act on (no display for ``view``) or an internal error (set
``TWOARM_MJ_DEBUG=1`` to see its traceback).
"""

from __future__ import annotations

import os
import time
from typing import Callable

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from twoarm_mj.errors import ConfigError, UserFacingError

__all__ = ["app", "err", "guard", "LazyProgress", "say"]

app = typer.Typer(
    add_completion=True,  # --install-completion / --show-completion for bash, zsh, fish and PowerShell
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # help is plain text: "[default: ...]" in it is not rich markup to drop
    context_settings={"help_option_names": ["-h", "--help"]},
    help="Two planar arms carrying one object: the leader/follower force-position testbed in MuJoCo.",
)
err = Console(stderr=True, highlight=False)


def _print_version(value: bool) -> None:
    if value:
        from twoarm_mj.io.provenance import version

        typer.echo(f"twoarm-mj {version()}")
        raise typer.Exit()


@app.callback()
def _main(version: bool = typer.Option(False, "--version", "-V", is_eager=True, callback=_print_version,
                                       help="print the version and exit")) -> None:
    """Two planar arms carrying one object: the leader/follower force-position testbed in MuJoCo."""


def _fail_input(problems: list[str]) -> None:
    for line in problems:
        typer.echo(f"error: {line}", err=True)
    raise typer.Exit(2)


def guard(fn: Callable[[], None]) -> None:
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


class LazyProgress:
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


def say(text: str) -> None:
    """A line on stderr."""
    typer.echo(text, err=True)
