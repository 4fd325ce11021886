"""`twoarm-mj list` and `init`: the configs, sweeps and examples that ship with twoarm-mj."""

from __future__ import annotations

import shlex
import textwrap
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
        for line in textwrap.wrap(", ".join(shown) or "none", width=88, initial_indent="  ", subsequent_indent="  "):
            out.print(line, markup=False, highlight=False, soft_wrap=True)
    out.print("e.g. twoarm-mj run fig3_critical; twoarm-mj sweep gains; twoarm-mj init DIR copies them out",
              markup=False, highlight=False)


@app.command()
def init(target: Path = typer.Argument(Path("."), help="folder to copy into (made if missing)")) -> None:
    """Copy the built-in configs/, sweeps/ and examples/ into TARGET for editing (never overwrites)."""

    def body() -> None:
        from twoarm_mj.io.bundled import init_folder

        init_folder(target, say=say)
        here = target.resolve() == Path.cwd().resolve()
        say(f"next: {'' if here else f'cd {shlex.quote(str(target))} && '}twoarm-mj run fig3_critical (the copy in configs/); "
            "twoarm-mj run examples/impedance_follower.yaml")

    guard(body)
