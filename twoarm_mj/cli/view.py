"""`twoarm-mj view` and `keys`: open a recording; list the config keys."""

from __future__ import annotations

from pathlib import Path

import typer

from twoarm_mj.cli.app import app, guard
from rich.table import Table
from rich.text import Text

from twoarm_mj.cli.tables import out
from twoarm_mj.model.loading import config_reference

@app.command()
def view(
    target: Path = typer.Argument(..., help="a run folder or a .rrd file"),
    web: bool = typer.Option(False, "--web", help="serve the web viewer instead of opening a window"),
    port: int = typer.Option(9090, "--port", help="web viewer port (--web); its gRPC data server uses PORT + 1, "
                                                "so both must be free"),
    bind: str = typer.Option("127.0.0.1", "--bind", help="address to serve on (--web): 127.0.0.1 keeps it to this "
                                                       "machine; 0.0.0.0 or :: serves every interface, without "
                                                       "authentication"),
) -> None:
    """Open a run's recording in the rerun viewer (or serve it to a browser with --web until Ctrl-C)."""

    def body() -> None:
        from twoarm_mj.io.viewer import open_viewer, resolve_recording, serve_web

        rrd = resolve_recording(target)
        if web:
            try:
                serve_web(rrd, port=port, bind=bind, say=typer.echo, warn=lambda line: typer.echo(line, err=True))
            except KeyboardInterrupt:  # Ctrl-C or SIGTERM; serve_web has stopped the server
                typer.echo("stopped: the web viewer is no longer served", err=True)
                raise typer.Exit(130) from None
        else:
            open_viewer(rrd)

    guard(body)


@app.command()
def keys() -> None:
    """List every config key with its default and unit."""
    table = Table("key", "default", "meaning [unit]", box=None)
    for key, default, desc in config_reference():
        table.add_row(Text(key), Text(default), Text(desc))
    out.print(table)
