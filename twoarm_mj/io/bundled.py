"""The configs, sweeps and examples that ship with twoarm-mj, by name, and ``init``'s copy of them.

A wheel carries the repository's ``configs/``, ``sweeps/`` and ``examples/`` inside the package
(``twoarm_mj/bundled/``, see ``pyproject.toml``); a checkout finds them at its top. So after a
plain ``pip install``, in an empty folder, ``twoarm-mj run fig3_critical`` runs the paper's
Fig. 3 and ``twoarm-mj sweep gains`` the gain sweep. A user's own copy wins over a built-in
name: ``fig3_critical.yaml`` or ``configs/fig3_critical.yaml`` in the current folder is theirs.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from twoarm_mj.errors import ConfigError

__all__ = ["FOLDERS", "bundled", "names", "resolve", "init_folder"]

FOLDERS = ("configs", "sweeps", "examples")
SHIPPED = (".yaml", ".py", ".ipynb")  # the kinds of file they hold
_PACKAGE = Path(__file__).resolve().parents[1]


def bundled(folder: str) -> Path:
    """The shipped ``configs/``, ``sweeps/`` or ``examples/`` folder (in the wheel, else the checkout)."""
    for root in (_PACKAGE / "bundled", _PACKAGE.parent):
        if (root / folder).is_dir():
            return root / folder
    raise FileNotFoundError(f"twoarm-mj's {folder}/ is neither in the package nor beside it")


def names(folder: str) -> list[str]:
    """The built-in names of one folder: its YAML files' stems."""
    try:
        return sorted(p.stem for p in bundled(folder).glob("*.yaml"))
    except FileNotFoundError:
        return []


def resolve(arg: Path, folder: str, what: str, say=None) -> Path:
    """The file that ``arg`` names.

    A path to a file is itself (a path with a folder in it, too: its loading reports what is
    wrong). A bare name (``fig3_critical`` or ``fig3_critical.yaml``) is, in this order,
    ``<name>.yaml`` in the current folder, ``<folder>/<name>.yaml`` there (where ``init`` puts
    its copies and ``figures`` reads them), then the built-in one; ``say``, if given, is told
    which it became. A folder named like a built-in does not shadow it (``sweep gains --out
    gains`` made one). ConfigError naming ``what`` and the built-in names when nothing matches.
    """
    stem = arg.name[:-5] if arg.name.endswith(".yaml") else arg.name
    known = stem in names(folder)
    if arg.is_file() or arg.is_symlink() and not arg.exists():
        return arg  # a file, or a dangling link (its loading says so)
    if arg.parent != Path("."):
        if not arg.exists() and known:
            raise ConfigError([f"{what}: '{arg}' does not exist; '{stem}' is also a built-in name: give it "
                               f"without a folder (twoarm-mj list names them all)"])
        return arg
    for local in (Path(f"{stem}.yaml"), Path(folder) / f"{stem}.yaml"):
        if local.is_file() or local.is_symlink() and not local.exists():  # a dangling link: reported, not skipped
            if say is not None and local != arg:
                say(f"{what.lower()}: {local}")
            return local
    if known:
        if say is not None:
            say(f"{what.lower()}: the built-in {stem} ({bundled(folder) / f'{stem}.yaml'})")
        return bundled(folder) / f"{stem}.yaml"
    if arg.exists():
        return arg  # a folder of that name: its loading says what is wrong
    raise ConfigError([f"{what}: '{arg}' does not exist and is not a built-in name; built-in: "
                       f"{', '.join(names(folder)) or 'none'}"])


def init_folder(target: Path, say=print) -> list[Path]:
    """Copy the shipped configs, sweeps and examples into ``target`` (made if missing), for editing.

    Refuses (ConfigError, before copying anything) when any of the files it would write exists:
    ``init`` never overwrites. Returns the files written.
    """
    plan = []
    for folder in FOLDERS:
        source = bundled(folder)
        for path in sorted(source.iterdir()):  # its files, not what runs left in it (sweeps/<name>/)
            if path.is_file() and path.suffix in SHIPPED:
                plan.append((path, target / folder / path.name))
    taken = [str(dst) for _, dst in plan if dst.exists() or dst.is_symlink()]
    if taken:
        raise ConfigError([f"init: {len(taken)} of the files it would write exist already, e.g. '{taken[0]}'; "
                           f"init never overwrites: choose an empty or new folder"])
    if target.exists() and not target.is_dir():
        raise ConfigError([f"init: '{target}' exists and is not a folder"])
    if not os.access(target if target.exists() else _existing_parent(target), os.W_OK):
        raise ConfigError([f"init: '{target}' is not writable"])
    for src, dst in plan:
        dst.parent.mkdir(parents=True, exist_ok=True)
        with open(src, "rb") as fin, open(dst, "xb") as fout:  # "x": a file that appeared meanwhile is kept
            shutil.copyfileobj(fin, fout)
    say(f"copied {len(plan)} files into {target}/ ({', '.join(f + '/' for f in FOLDERS)})")
    return [dst for _, dst in plan]


def _existing_parent(path: Path) -> Path:
    path = path.absolute()
    while not path.exists():
        path = path.parent
    return path
