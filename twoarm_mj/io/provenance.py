"""What produced a result: twoarm-mj's version and source, MuJoCo's, Python's and the platform.

:func:`code_version` identifies the code exactly: the installed version, a hash of the package's
own source files (the Python modules and the C loop), and the git commit when run from a
checkout. A sweep's ``--resume`` refuses to mix results from two codes. :func:`run_provenance`
adds what one result needs besides (the loop that ran, the config's hash, when): it goes into
``summary.json`` and, as the ``twoarm_mj`` key of the schema's metadata, into ``trace.parquet``
and ``results.parquet``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import platform
import subprocess
import sys
from pathlib import Path


__all__ = ["code_version", "provenance", "run_provenance", "parquet_metadata", "METADATA_KEY", "version"]

METADATA_KEY = "twoarm_mj"  # the Parquet schema metadata key holding the provenance (JSON)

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


def run_provenance(config_json: str, backend: str | None, **extra) -> dict:
    """provenance() plus the loop that ran, the sha256 of the fully resolved config (its JSON,
    first 16 hex digits) and a UTC timestamp; ``extra`` keys are added as they are."""
    from datetime import datetime, timezone

    return {**provenance(), "backend": backend, "config_sha256": hashlib.sha256(config_json.encode()).hexdigest()[:16],
            "created": datetime.now(timezone.utc).isoformat(timespec="seconds"), **extra}


def parquet_metadata(prov: dict) -> dict[str, str]:
    """The schema metadata of a Parquet file carrying ``prov``: ``{"twoarm_mj": JSON}``."""
    return {METADATA_KEY: json.dumps(prov, sort_keys=True)}
