"""`twoarm-mj list` and `init`: the configs, sweeps and examples that ship with twoarm-mj."""

from __future__ import annotations

from pathlib import Path

import typer

from twoarm_mj.cli.app import app, guard, say
from twoarm_mj.cli.tables import out


@app.command(name="list")
def list_shipped() -> None:
    """List the built-in configs and sweeps (run them by name) and the examples."""
    from twoarm_mj.io.bundled import FOLDERS, bundled, names

    for folder in FOLDERS:
        shown = names(folder)
        out.print(f"{folder} ({bundled(folder)}):", markup=False, highlight=False)
        out.print("  " + (", ".join(shown) or "none"), markup=False, highlight=False)
    out.print("e.g. twoarm-mj run fig3_critical; twoarm-mj sweep gains; twoarm-mj init DIR copies them out",
              markup=False, highlight=False)


@app.command()
def init(target: Path = typer.Argument(Path("."), help="folder to copy into (made if missing)")) -> None:
    """Copy the built-in configs/, sweeps/ and examples/ into TARGET for editing (never overwrites)."""

    def body() -> None:
        from twoarm_mj.io.bundled import init_folder

        init_folder(target, say=say)
        say(f"next: cd {target} && twoarm-mj run examples/impedance_follower.yaml")

    guard(body)
