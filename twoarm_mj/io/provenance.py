"""What produced a result: twoarm-mj's version and source, MuJoCo's, Python's and the platform.

:func:`code_version` identifies the code exactly: the installed version, a hash of the package's
own source files (the Python modules and the C loop), and the git commit when run from a
checkout. A sweep's ``--resume`` refuses to mix results from two codes.
"""

from __future__ import annotations

import functools
import hashlib
import platform
import subprocess
import sys
from pathlib import Path


__all__ = ["code_version", "provenance", "version"]

_PACKAGE = Path(__file__).resolve().parents[1]


def version() -> str:
    """twoarm-mj's installed version (the one source of it: the package's metadata)."""
    from importlib import metadata

    try:
        return metadata.version("twoarm-mj")
    except metadata.PackageNotFoundError:  # run from a checkout that was never installed
        return "0+unknown"


@functools.lru_cache(maxsize=None)
def code_version() -> dict:
    """{"twoarm_mj": version, "source": hash of the package's .py/.c/.h files, "git": commit or None}."""
    digest = hashlib.sha256()
    for path in sorted(p for p in _PACKAGE.rglob("*") if p.suffix in (".py", ".c", ".h", ".xml")):
        digest.update(str(path.relative_to(_PACKAGE)).encode() + b"\0" + path.read_bytes() + b"\0")
    try:
        git = subprocess.run(["git", "-C", str(_PACKAGE.parent), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=5)
        commit = git.stdout.strip() if git.returncode == 0 and (_PACKAGE.parent / ".git").exists() else None
    except (OSError, subprocess.SubprocessError):
        commit = None
    return {"twoarm_mj": version(), "source": digest.hexdigest()[:16], "git": commit}


def provenance() -> dict:
    """code_version() plus MuJoCo's version, Python's and the platform."""
    import mujoco

    return {**code_version(), "mujoco": mujoco.__version__, "python": platform.python_version(),
            "platform": f"{sys.platform}-{platform.machine()}"}
