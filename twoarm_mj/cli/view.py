"""`twoarm-mj view`, `keys` and `schema`: open a recording; list the config keys; the config's JSON Schema."""

from __future__ import annotations

from pathlib import Path

import typer

from rich.table import Table
from rich.text import Text

from twoarm_mj.cli.app import app, guard
from twoarm_mj.cli.tables import out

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
    """List every config key with its default (as YAML) and unit."""
    from twoarm_mj.model.loading import config_reference

    table = Table("key", "default", "meaning [unit]", box=None)
    for key, default, desc in config_reference():
        table.add_row(Text(key), Text(default), Text(desc))
    out.print(table)


@app.command()
def schema() -> None:
    """Print the config's JSON Schema, for editors that complete and check YAML files.

    For example, with VS Code's YAML extension: twoarm-mj schema > schema.json, and a first
    line "# yaml-language-server: $schema=schema.json" in each config.
    """
    import json

    from twoarm_mj.model.config import Config

    document = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": "twoarm-mj config",
                **{k: v for k, v in Config.model_json_schema().items() if k != "title"}}
    typer.echo(json.dumps(document, indent=1))
