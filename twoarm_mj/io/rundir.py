"""The run folder: ``trace.parquet``, ``summary.json``, ``config.yaml``, ``recording.rrd``.

Everything is written into a hidden sibling folder first and moved into place when complete,
so a failure or a kill mid-write never leaves a half-written run folder under the real name.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import load_config
from twoarm_mj.errors import ConfigError
from twoarm_mj.analysis.evaluate import evaluate
from twoarm_mj.analysis.metrics import Summary
from twoarm_mj.io.ownership import check_replaceable, read_marker, write_marker
from twoarm_mj.io.recording import write_recording
from twoarm_mj.loop import RunResult, simulate
from twoarm_mj.loop.trace import Trace

__all__ = ["write_run", "read_run", "StoredRun", "run_or_reuse", "check_target", "run_folder", "FILES"]

FILES = ("trace.parquet", "summary.json", "config.yaml", "recording.rrd")


def _json_safe(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def write_run(result: RunResult, out: str | Path, *, recording: bool = True, plot: bool = False,
              force: bool = True) -> Summary:
    """Write the run folder ``out``; an older one is replaced only once the new one is complete.

    Args:
        recording: write ``recording.rrd``.
        plot: write ``plot.png``, the run in the paper's figure layout.
        force: replace an existing ``out``; without it an existing ``out`` is an error.
    """
    out = Path(out)
    check_target(out, force=force)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    if tmp.exists() or tmp.is_symlink():  # left by a killed process of the same pid
        if tmp.is_symlink() or read_marker(tmp) is None:
            raise ConfigError([f"--out: '{tmp}' is in the way and was not written by twoarm-mj; move it"])
        shutil.rmtree(tmp)
    tmp.mkdir()
    try:
        files = [*FILES[:3], *(["recording.rrd"] if recording else []), *(["plot.png"] if plot else [])]
        write_marker(tmp, "run", files)
        evaluation = evaluate(result)
        summary = evaluation.summary
        result.trace.write_parquet(tmp / "trace.parquet")
        (tmp / "summary.json").write_text(json.dumps(_json_safe(summary.to_dict()), indent=2, allow_nan=False) + "\n")
        (tmp / "config.yaml").write_text(result.config.to_yaml())
        if recording:
            write_recording(result, evaluation, tmp / "recording.rrd")
        if plot:
            from twoarm_mj.io.figures import run_figure, save  # matplotlib only when asked

            save(run_figure(result.trace, summary, result.config, title=out.name), tmp / "plot.png")
        old = None
        if out.exists():
            check_target(out, force=force)  # again: the folder may have changed while we ran
            old = out.with_name(f".{out.name}.{os.getpid()}.old")
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)  # verified above: only what twoarm-mj wrote
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


@dataclass(frozen=True)
class StoredRun:
    """A run read back from its folder."""

    path: Path
    config: Config
    trace: Trace
    summary: Summary


def read_run(path: str | Path) -> StoredRun:
    """Read a run folder written by :func:`write_run`."""
    path = Path(path)
    try:
        summary = Summary(**json.loads((path / "summary.json").read_text()))
        return StoredRun(path, load_config(path / "config.yaml"), Trace.read_parquet(path / "trace.parquet"), summary)
    except ConfigError:
        raise
    except (OSError, ValueError, TypeError) as exc:  # missing files, another version's columns
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError([f"run folder '{path}' cannot be read ({first}); run its config again"]) from None


def run_folder(runs: Path, config: Path, sets: list[str] | tuple[str, ...] = ()) -> Path:
    """The default run folder of a config: ``runs/<stem>/``, or with ``--set`` overrides
    ``runs/<stem>-<hash>/``, a short hash of the overrides, so the config's own run stays."""
    if not sets:
        return runs / config.stem
    return runs / f"{config.stem}-{hashlib.sha256(chr(10).join(sets).encode()).hexdigest()[:8]}"


def check_target(out: Path, *, force: bool) -> None:
    """Refuse a run folder target that writing there would lose (see :mod:`twoarm_mj.io.ownership`):
    an existing run folder of twoarm-mj is replaced only with ``force``, anything else never."""
    check_replaceable(Path(out), "run", force=force)


def run_or_reuse(cfg: Config, out: str | Path, *, recording: bool = True, force: bool = False) -> tuple[StoredRun, bool]:
    """The run folder ``out`` of ``cfg``: reused if it holds exactly this config, else simulated.

    A folder that holds another run is replaced only with ``force``.

    Returns:
        (the run, whether it was reused).
    """
    out = Path(out)
    try:
        stored = read_run(out)
        if stored.config == cfg and (not recording or (out / "recording.rrd").is_file()):
            return stored, True
    except ConfigError:
        pass  # missing, partial or from another version: simulate afresh
    try:
        check_target(out, force=force)
    except ConfigError as exc:
        if force or read_marker(out) is None:
            raise
        raise ConfigError([f"'{out}' holds another run than this config's; pass --force to replace it"]) from exc
    write_run(simulate(cfg), out, recording=recording, force=force)
    return read_run(out), False
