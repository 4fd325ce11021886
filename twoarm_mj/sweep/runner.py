"""A sweep's folder: its points in chunks, each chunk's results written as soon as it finishes.

A chunk's rows go to ``chunks/`` (and its decimated traces to ``traces/``) the moment its engine
returns them, so an interrupted sweep keeps them and ``--resume`` runs only the rest;
``results.parquet`` gathers the chunks, one row per point: ``point``, the axis values, the
summary metrics and verdict, and the stability test (:mod:`twoarm_mj.sweep.engines`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from twoarm_mj.errors import ConfigError
from twoarm_mj.io.ownership import check_replaceable, read_marker, write_marker
from twoarm_mj.model.loading import load_yaml
from twoarm_mj.sweep.spec import expand_points, load_sweep, point_configs

__all__ = ["Sweep", "SWEEP_FILES"]

SWEEP_FILES = ("sweep.yaml", "chunks", "traces", "results.parquet", "map.png")  # what a sweep folder holds
_RESULT_TYPES = {"verdict": pa.string(), "reason": pa.string(), "law": pa.string(), "leader_law": pa.string(),
                 "backend": pa.string(),
                 "steps": pa.int64(), "saturated_steps": pa.int64(), "condition_holds": pa.bool_()}


class Sweep:
    """A sweep file resolved into its points and its output folder."""

    def __init__(self, path: str | Path, out: str | Path):
        self.path = Path(path)
        self.spec = load_sweep(self.path)
        self.keys, self.points = expand_points(self.spec)
        self.configs = point_configs(self.spec, self.path.parent, self.points)
        self.out = Path(out)
        self.chunks = [list(range(i, min(i + self.spec.chunk, len(self.points))))
                       for i in range(0, len(self.points), self.spec.chunk)]

    def _chunk_file(self, c: int) -> Path:
        return self.out / "chunks" / f"chunk-{c:05d}.parquet"

    def pending(self) -> list[int]:
        return [c for c in range(len(self.chunks)) if not self._chunk_file(c).is_file()]

    def prepare(self, *, resume: bool) -> None:
        """Create the output folder; a sweep's folder is reused only with resume."""
        spec_file = self.out / "sweep.yaml"
        try:
            check_replaceable(self.out, "sweep", force=False)  # new, empty, or refused
        except ConfigError:
            ours = read_marker(self.out) if self.out.is_dir() and not self.out.is_symlink() else None
            if ours is None or ours.get("kind") != "sweep":
                raise
            if not resume:
                raise ConfigError([f"--out: '{self.out}' already holds a sweep; pass --resume to continue it "
                                   "or choose another folder"]) from None
        if resume and spec_file.is_file() and load_yaml(spec_file.read_text()) != self._resolved():
            raise ConfigError([f"--resume: '{self.out}' holds a different sweep (its sweep.yaml differs)"])
        (self.out / "chunks").mkdir(parents=True, exist_ok=True)
        write_marker(self.out, "sweep", SWEEP_FILES)
        spec_file.write_text(yaml.safe_dump(self._resolved(), sort_keys=False))

    def _resolved(self) -> dict:
        return {"sweep": self.spec.model_dump(mode="json"), "points": len(self.points), "axes": self.keys}

    def write_chunk(self, c: int, rows: list[dict], trace: dict | None = None) -> None:
        """A finished chunk's rows (and decimated traces): its trace first, so a chunk file
        always has its trace beside it."""
        if trace:
            (self.out / "traces").mkdir(exist_ok=True)
            columns = dict(trace)
            columns["point"] = np.asarray(self.chunks[c])[columns["point"]]
            tmp = self.out / "traces" / f".chunk-{c:05d}.tmp"
            pq.write_table(pa.table(columns), tmp)
            tmp.replace(self.out / "traces" / f"chunk-{c:05d}.parquet")
        table = self._table(self.chunks[c], rows)
        tmp = self._chunk_file(c).with_suffix(".tmp")
        pq.write_table(table, tmp)
        tmp.replace(self._chunk_file(c))

    def _table(self, ids: list[int], rows: list[dict]) -> pa.Table:
        """One chunk's rows with a fixed schema, so every chunk concatenates with the others."""
        arrays, fields = [pa.array(ids, pa.int64())], [pa.field("point", pa.int64())]
        for key in self.keys:
            values = [self.points[i][key] for i in ids]
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                arrays.append(pa.array([float(v) for v in values], pa.float64()))
                fields.append(pa.field(key, pa.float64()))
            else:  # lists, strings: as JSON text
                arrays.append(pa.array([json.dumps(v) for v in values], pa.string()))
                fields.append(pa.field(key, pa.string()))
        for name in rows[0]:
            kind = _RESULT_TYPES.get(name, pa.float64())
            arrays.append(pa.array([r[name] for r in rows], kind))
            fields.append(pa.field(name, kind))
        return pa.Table.from_arrays(arrays, schema=pa.schema(fields))

    def run(self, engine: Callable[[list[list[dict]]], Iterable[tuple[int, list[dict]]]],
            progress: Callable[[int], None] | None = None) -> pa.Table:
        """Run the pending chunks with ``engine`` and gather results.parquet."""
        pending = self.pending()
        payload = [[self.configs[i].model_dump(mode="json") for i in self.chunks[c]] for c in pending]
        for slot, (rows, trace) in engine(payload, self.spec.trace_every):
            self.write_chunk(pending[slot], rows, trace)
            if progress is not None:
                progress(len(rows))
        return self.gather()

    def gather(self) -> pa.Table:
        tables = [pq.read_table(self._chunk_file(c)) for c in range(len(self.chunks))]
        table = pa.concat_tables(tables).sort_by("point")
        tmp = self.out / ".results.parquet.tmp"
        pq.write_table(table, tmp)
        tmp.replace(self.out / "results.parquet")
        return table
