"""The run folder: ``trace.parquet``, ``summary.json``, ``config.yaml``, ``recording.rrd``.

A :class:`RunFolder` is opened before a run: it refuses a target it may not write (a file, a
symbolic link, a folder twoarm-mj did not write, '.', an unwritable parent, too little disk
space for the run), takes the target's lock for the whole command, resolves what killed writers
left beside it, and makes a hidden temporary folder into which the run's trace streams as the
run goes. :meth:`RunFolder.finish` writes the rest there and swaps it into place in one atomic
step, so a failure, a kill or a Ctrl-C never leaves a half-written run folder under the real
name, and never leaves neither the old nor the new one.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twoarm_mj.analysis.evaluate import MAX_SAMPLES, evaluate
from twoarm_mj.analysis.metrics import Summary
from twoarm_mj.errors import ConfigError
from twoarm_mj.io.provenance import parquet_metadata, run_provenance
from twoarm_mj.io.ownership import check_replaceable, read_marker, write_marker
from twoarm_mj.io.safety import check_writable_target, clean_leftovers, locked, swap_into_place
from twoarm_mj.loop import RunResult, Simulation
from twoarm_mj.loop.simulation import backend_for
from twoarm_mj.loop.trace import Trace, TraceWriter
from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import load_config

__all__ = ["RunFolder", "write_run", "read_run", "StoredRun", "reusable", "run_or_reuse", "check_target", "run_folder",
           "FILES", "BYTES_PER_ROW"]

FILES = ("trace.parquet", "summary.json", "config.yaml", "recording.rrd")
BYTES_PER_ROW = 420  # trace.parquet per control step (49 float64 columns and the step); a recorded row is about as much


def _say(text: str) -> None:
    print(text, file=sys.stderr)


def _json_safe(value):
    if isinstance(value, np.generic):  # a numpy scalar that slipped through: its Python value
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    return value


def _provenance(cfg: Config, backend: str | None) -> dict:
    return run_provenance(cfg.model_dump_json(), backend)


def check_target(out: Path, *, force: bool) -> None:
    """Refuse a run folder target that writing there would lose (see :mod:`twoarm_mj.io.ownership`):
    an existing run folder of twoarm-mj is replaced only with ``force``, anything else never."""
    check_replaceable(Path(out), "run", force=force)


class RunFolder:
    """The run folder ``out`` being written (a context manager; see the module docstring).

    Args:
        force: replace a run folder twoarm-mj wrote there before.
        recording, plot: also write ``recording.rrd``, ``plot.png``.
        certificates: compute the stability certificates for summary.json.
        steps: the run's control steps, to check the disk space it needs before it starts.
    """

    def __init__(self, out: str | Path, *, force: bool, recording: bool = True, plot: bool = False,
                 steps: int | None = None, say=_say, certificates: bool = True, title: str | None = None):
        self.out, self.force, self.recording, self.plot, self.steps, self.say = Path(out), force, recording, plot, \
            steps, say
        self.certificates, self.title = certificates, title
        self._prov: dict | None = None  # set by trace_writer: one provenance for the trace and the summary
        self.tmp: Path | None = None
        self._lock = None

    def __enter__(self) -> "RunFolder":
        check_writable_target(self.out)
        self.tmp = self.out.with_name(f".{self.out.name}.{os.getpid()}.tmp")
        check_target(self.out, force=self.force)  # before the lock: a plain refusal needs no lock
        self._lock = locked(self.out)
        self._lock.__enter__()
        try:
            clean_leftovers(self.out, "run", self.say)
            check_target(self.out, force=self.force)
            if self.steps is not None:
                self._check_space()
            if self.tmp.exists() or self.tmp.is_symlink():
                raise ConfigError([f"--out: '{self.tmp}' is in the way and was not written by twoarm-mj; move it"])
            self.tmp.mkdir()
            files = [*FILES[:3], *(["recording.rrd"] if self.recording else []), *(["plot.png"] if self.plot else [])]
            write_marker(self.tmp, "run", files)
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self

    def _check_space(self) -> None:
        rows = self.steps * (1 + (min(self.steps, MAX_SAMPLES) / self.steps if self.recording else 0))
        need = int(rows * BYTES_PER_ROW) + 20 * 2**20
        free = shutil.disk_usage(self.out.parent).free
        if need > free:
            raise ConfigError([f"--out: the run's {self.steps} control steps need about {need / 2**30:.3g} GiB in "
                               f"'{self.out.parent}', which has {free / 2**30:.3g} GiB free; shorten sim.duration, "
                               "lengthen sim.control_period, or choose another --out"])

    def trace_writer(self, cfg: Config) -> TraceWriter:
        """Where the run of ``cfg`` streams its rows: the temporary folder's trace.parquet."""
        self._prov = _provenance(cfg, backend_for(cfg))
        return TraceWriter(self.tmp / "trace.parquet", metadata=parquet_metadata(self._prov))

    def finish(self, result: RunResult) -> Summary:
        """Write the run's files and swap the folder into place; returns the summary."""
        tmp = self.tmp
        evaluation = evaluate(result, certificates=self.certificates)
        summary = evaluation.summary
        prov = self._prov or _provenance(result.config, result.backend)
        if result.trace.path is None or result.trace.path.resolve() != (tmp / "trace.parquet").resolve():
            result.trace.write_parquet(tmp / "trace.parquet", metadata=parquet_metadata(prov))
        record = {**summary.to_dict(), "provenance": prov}
        (tmp / "summary.json").write_text(json.dumps(_json_safe(record), indent=2, allow_nan=False) + "\n")
        (tmp / "config.yaml").write_text(result.config.to_yaml())
        if self.recording:
            from twoarm_mj.io.recording import write_recording  # rerun only when asked

            write_recording(result, evaluation, tmp / "recording.rrd")
        if self.plot:
            from twoarm_mj.io.figures import run_figure, save  # matplotlib only when asked

            save(run_figure(result.trace, summary, result.config, title=self.title or self.out.name), tmp / "plot.png")
        check_target(self.out, force=self.force)  # again: the folder may have changed while we ran
        old = self.out.with_name(f".{self.out.name}.{os.getpid()}.old")
        swap_into_place(tmp, self.out, old)
        if old.exists():
            shutil.rmtree(old, ignore_errors=True)  # checked above: only what twoarm-mj wrote
        return summary

    def __exit__(self, *exc) -> None:
        try:
            if self.tmp is not None and self.tmp.is_dir() and not self.tmp.is_symlink() and \
                    read_marker(self.tmp) is not None:
                shutil.rmtree(self.tmp, ignore_errors=True)  # not finished: the old folder stays
        finally:
            if self._lock is not None:
                self._lock.__exit__(None, None, None)
                self._lock = None


def write_run(result: RunResult, out: str | Path, *, recording: bool = True, plot: bool = False,
              force: bool = True) -> Summary:
    """Write the run folder ``out`` of a finished ``result``; an older one is replaced only once
    the new one is complete (and only with ``force``)."""
    with RunFolder(out, force=force, recording=recording, plot=plot) as folder:
        return folder.finish(result)


@dataclass(frozen=True)
class StoredRun:
    """A run read back from its folder (its trace read lazily, a column or a chunk at a time)."""

    path: Path
    config: Config
    trace: Trace
    summary: Summary
    provenance: dict | None = None  # what produced it (twoarm_mj.io.provenance.run_provenance)


def read_run(path: str | Path) -> StoredRun:
    """Read a run folder written by :class:`RunFolder`."""
    path = Path(path)
    try:
        record = json.loads((path / "summary.json").read_text())
        prov = record.pop("provenance", None)
        return StoredRun(path, load_config(path / "config.yaml"), Trace.read_parquet(path / "trace.parquet"),
                         Summary(**record), prov)
    except ConfigError:
        raise
    except (OSError, ValueError, TypeError, KeyError) as exc:  # missing files, another version's columns
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError([f"run folder '{path}' cannot be read ({first}); run its config again"]) from None


def run_folder(runs: Path, config: Path, sets: list[str] | tuple[str, ...] = ()) -> Path:
    """The default run folder of a config: ``runs/<stem>/``, or with ``--set`` overrides
    ``runs/<stem>-<hash>/``, a short hash of the overrides, so the config's own run stays."""
    if not sets:
        return runs / config.stem
    return runs / f"{config.stem}-{hashlib.sha256(chr(10).join(sets).encode()).hexdigest()[:8]}"


def reusable(cfg: Config, out: str | Path, *, force: bool = False) -> StoredRun | None:
    """The finished run of ``cfg`` in ``out`` to reuse (with or without its recording: ``figures``
    and ``analyze`` need only the trace and the summary), or None when ``out`` may be (re)written;
    ConfigError when it holds another run, or an interrupted one, and not ``force``. Nothing is
    written: commands check every folder they will use before the first simulation."""
    out = Path(out)
    try:
        stored = read_run(out)
        if stored.config == cfg and stored.summary.verdict != "interrupted":
            return stored
        what = "an interrupted run of this config" if stored.config == cfg else "another run than this config's"
    except ConfigError:
        what = "another run than this config's"  # missing, partial or from another version
    try:
        check_target(out, force=force)
    except ConfigError as exc:
        if force or read_marker(out) is None:
            raise
        raise ConfigError([f"'{out}' holds {what}; pass --force to replace it"]) from exc
    return None


def run_or_reuse(cfg: Config, out: str | Path, *, recording: bool = True, force: bool = False,
                 stop_requested=None) -> tuple[StoredRun, bool]:
    """The run folder ``out`` of ``cfg``: reused if :func:`reusable`, else simulated (with a
    recording when ``recording``).

    Returns:
        (the run, whether it was reused).
    """
    out = Path(out)
    stored = reusable(cfg, out, force=force)
    if stored is not None:
        return stored, True
    sim = Simulation(cfg)
    with RunFolder(out, force=force, recording=recording, steps=sim.steps) as folder:
        folder.finish(sim.run(writer=folder.trace_writer(cfg), stop_requested=stop_requested))
    return read_run(out), False
