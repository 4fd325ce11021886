"""What twoarm-mj may replace: only what it wrote, as a marker file beside it says.

Every folder the tool writes (a run folder, a figures folder, a sweep folder) holds ``MARKER``,
a small JSON file naming the tool, the kind of folder and the files the tool wrote in it.
``--force`` replaces a folder only when its marker is of the expected kind and every entry in
it is one the marker lists; a file is overwritten only when the marker of its folder lists it.
Anything else (a user's folder, a file, a symbolic link, a run folder the user added notes to)
is refused, with the path and what to do, and is never deleted, moved or hidden.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable

from twoarm_mj.errors import ConfigError

__all__ = ["MARKER", "write_marker", "read_marker", "check_replaceable", "check_overwritable"]

MARKER = ".twoarm-mj"


def write_marker(folder: Path, kind: str, files: Iterable[str]) -> None:
    """Record that twoarm-mj wrote ``files`` in ``folder``, a folder of ``kind`` (added to the
    files an existing marker of that kind lists)."""
    files = set(files)
    old = read_marker(folder)
    if old is not None and old.get("kind") == kind:
        files |= set(old["files"])
    text = json.dumps({"tool": "twoarm-mj", "kind": kind, "files": sorted(files)}, indent=1) + "\n"
    tmp = folder / f"{MARKER}.tmp"
    tmp.write_text(text)
    tmp.replace(folder / MARKER)


def read_marker(folder: Path) -> dict | None:
    """The marker of ``folder`` ({"kind": ..., "files": [...]}) or None if it has none."""
    path = folder / MARKER
    if path.is_symlink() or not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not (isinstance(data, dict) and data.get("tool") == "twoarm-mj" and isinstance(data.get("files"), list)):
        return None
    return data


def _refuse_link_or_file(path: Path, option: str) -> None:
    if path.is_symlink():
        raise ConfigError([f"{option}: '{path}' is a symbolic link; twoarm-mj writes only into a real folder "
                           "it creates, choose another path"])
    if path.exists() and not path.is_dir():
        raise ConfigError([f"{option}: '{path}' is a file, not a folder twoarm-mj wrote; it is never replaced, "
                           "even with --force: choose another path"])


def check_replaceable(path: Path, kind: str, *, force: bool, option: str = "--out") -> None:
    """Refuse, before any work, a target folder that writing a ``kind`` folder there would lose.

    Allowed: a path that does not exist, an empty folder, and (with ``force``) a folder whose
    marker is of ``kind`` and which holds only what the marker lists.
    """
    _refuse_link_or_file(path, option)
    if not path.exists():
        return
    entries = sorted(p.name for p in path.iterdir())
    if not entries:
        return
    marker = read_marker(path)
    if marker is None or marker.get("kind") != kind:
        raise ConfigError([f"{option}: '{path}' is not a {kind} folder written by twoarm-mj (it has no {MARKER} "
                           f"marker of a {kind}); it is never replaced, even with --force: choose another path"])
    foreign = [e for e in entries if e != MARKER and e not in marker["files"]]
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise ConfigError([f"{option}: '{path}' holds files twoarm-mj did not write ({shown}); it is never "
                           "replaced, even with --force: move them out or choose another path"])
    if not force:
        raise ConfigError([f"{option}: '{path}' already holds a {kind}; pass --force to replace it, "
                           "or choose another path"])


def check_overwritable(folder: Path, kind: str, names: Iterable[str], *, option: str = "--out") -> None:
    """Refuse writing ``names`` into ``folder`` where that would overwrite a file twoarm-mj did not write."""
    _refuse_link_or_file(folder, option)
    if not folder.exists():
        return
    marker = read_marker(folder)
    ours = set(marker["files"]) if marker is not None and marker.get("kind") == kind else set()
    taken = [n for n in names if (folder / n).exists() or (folder / n).is_symlink()]
    foreign = [n for n in taken if n not in ours or (folder / n).is_symlink() or not (folder / n).is_file()]
    if foreign:
        raise ConfigError([f"{option}: '{folder}' already holds {', '.join(foreign)}, not written by twoarm-mj; "
                           "they are never overwritten: choose another folder"])
