"""A sweep's folder: its points in chunks, each chunk's results written as soon as it finishes.

A chunk's rows go to ``chunks/`` (and its decimated traces to ``traces/``) the moment its engine
returns them, so an interrupted sweep keeps them and ``--resume`` runs only the rest;
``results.parquet`` gathers the chunks, one row per point: ``point``, the axis values, the
summary metrics and verdict, and the stability test (:mod:`twoarm_mj.sweep.engines`).
"""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path
from typing import Callable, Iterable

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from twoarm_mj.errors import ConfigError
from twoarm_mj.io.ownership import check_replaceable, read_marker, write_marker
from twoarm_mj.io.provenance import code_version, parquet_metadata, run_provenance
from twoarm_mj.io.safety import check_writable_target
from twoarm_mj.model.config import Config
from twoarm_mj.model.loading import load_yaml
from twoarm_mj.model.scene import MJCF_PATH
from twoarm_mj.sweep.engines import RESULT_UNITS
from twoarm_mj.sweep.points import Lazy, PointConfigs, Points, check_points
from twoarm_mj.sweep.spec import axis_column, axis_unit, load_sweep

__all__ = ["Sweep", "SWEEP_FILES"]

SWEEP_FILES = ("sweep.yaml", "fingerprint.json", "chunks", "traces", "results.parquet", "refined.parquet", "map.png")  # a sweep's folder
_RESULT_TYPES = {"verdict": pa.string(), "reason": pa.string(), "law": pa.string(), "leader_law": pa.string(),
                 "backend": pa.string(), "steps": pa.int64(), "saturated_steps": pa.int64(),
                 "paper_lambda2_kind": pa.string(), "paper_holds": pa.bool_(), "paper_best_holds": pa.bool_(),
                 "paper_agrees": pa.bool_(), "sdp_certified": pa.bool_(), "sdp_holds_initial": pa.bool_(),
                 "sdp_agrees": pa.bool_()}


def _flat(d, prefix: str = "") -> dict:
    if isinstance(d, dict):
        return {k: v for key, val in d.items() for k, v in _flat(val, f"{prefix}{key}.").items()}
    if isinstance(d, list) and d and all(isinstance(v, dict) for v in d):
        return {k: v for i, val in enumerate(d) for k, v in _flat(val, f"{prefix}{i}.").items()}
    return {prefix.rstrip("."): d}


def _changes(old: dict, new: dict) -> str:
    """The keys whose values differ, ``key old -> new``, at most five named."""
    a, b = _flat(old), _flat(new)
    changed = [f"{k} {a.get(k)!r} -> {b.get(k)!r}" for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)]
    return ", ".join(changed[:5]) + (f" and {len(changed) - 5} more" if len(changed) > 5 else "")


def _differences(old: dict | None, new: dict, finished: list[int], chunks: list[list[int]]) -> list[str]:
    """What differs between the fingerprint the finished chunks ran with and this sweep's."""
    if old is None:
        return ["it has no fingerprint.json (it was written by an older twoarm-mj)"]
    out = []
    if old["code"]["source"] != new["code"]["source"]:
        out.append(f"twoarm-mj's code changed (version {old['code']['twoarm_mj']}, source {old['code']['source']}"
                   f" -> version {new['code']['twoarm_mj']}, source {new['code']['source']})")
    if old["mjcf"] != new["mjcf"]:
        out.append("the scene's MJCF (mjcf/dual_arm.xml) changed")
    for key, what in (("mujoco", "MuJoCo's version"), ("backend", "the loop that runs the points")):
        if old.get(key, new[key]) != new[key]:  # (an older fingerprint has neither)
            out.append(f"{what} changed ({old[key]} -> {new[key]})")
    changed = _changes(old["base"], new["base"])
    if changed:
        out.append(f"the base config changed: {changed}")
    stale = [c for c in finished if c >= len(old["chunks"]) or old["chunks"][c] != new["chunks"][c]]
    if stale and not changed:
        out.append(f"the points of {len(stale)} finished chunk(s) are not this sweep's (first: points "
                   f"{chunks[stale[0]][0]}-{chunks[stale[0]][-1]})")
    return out


class Sweep:
    """A sweep file resolved into its points and its output folder."""

    def __init__(self, path: str | Path, out: str | Path):
        self.path = Path(path)
        self.spec = load_sweep(self.path)
        self.points = Points(self.spec)
        self.keys = self.points.keys
        self.make = PointConfigs(self.spec, self.path.parent)
        self.out = Path(out)
        self.chunks = [range(i, min(i + self.spec.chunk, len(self.points)))
                       for i in range(0, len(self.points), self.spec.chunk)]
        self._prints = check_points(self.points, self.make, self.chunks)  # every point, before anything is written

    def _chunk_file(self, c: int) -> Path:
        return self.out / "chunks" / f"chunk-{c:05d}.parquet"

    def simulated(self) -> int:
        """How many points have their results on disk."""
        if self.spec.refine is not None:
            return sum(pq.ParquetFile(p).metadata.num_rows for p in (self.out / "chunks").glob("refine-*.parquet"))
        return sum(len(self.chunks[c]) for c in range(len(self.chunks)) if self._chunk_file(c).is_file())

    def pending(self) -> list[int]:
        return [c for c in range(len(self.chunks)) if not self._chunk_file(c).is_file()]

    def prepare(self, *, resume: bool, force: bool = False) -> None:
        """Create the output folder (call it holding the folder's lock). A folder of this tool's
        that holds finished chunks is continued only with ``resume``, and only if its
        fingerprint (:meth:`fingerprint`) matches this sweep's for every finished chunk; with
        ``force`` its results are removed and the sweep starts afresh (only a sweep folder
        twoarm-mj wrote that holds nothing else)."""
        check_writable_target(self.out)
        ours = read_marker(self.out) if self.out.is_dir() and not self.out.is_symlink() else None
        if ours is None or ours.get("kind") != "sweep" or force:
            check_replaceable(self.out, "sweep", force=force)  # new or empty, or (forced) only ours, else refused
        if force and ours is not None:
            for name in ours["files"]:
                path = self.out / name
                if path.is_dir() and not path.is_symlink():
                    shutil.rmtree(path)
                elif path.exists() or path.is_symlink():
                    path.unlink()
        pending = set(self.pending())
        finished = [c for c in range(len(self.chunks)) if c not in pending]
        has_chunks = (self.out / "chunks").is_dir() and any((self.out / "chunks").glob("*.parquet"))
        if has_chunks and self.spec.refine is not None:
            finished = list(range(len(self.chunks)))  # a refinement's chunks mix points: all must match
        new = self.fingerprint()
        if has_chunks and not resume:
            raise ConfigError([f"--out: '{self.out}' already holds a sweep; pass --resume to continue it, "
                               "--force to start it afresh, or choose another folder"])
        if has_chunks:
            spec_file, print_file = self.out / "sweep.yaml", self.out / "fingerprint.json"
            stored = load_yaml(spec_file.read_text()) if spec_file.is_file() else None
            if stored is not None and stored != self._resolved():
                raise ConfigError([f"--resume: '{self.out}' holds a different sweep: "
                                   f"{_changes(stored, self._resolved())}"])
            old = json.loads(print_file.read_text()) if print_file.is_file() else None
            problems = _differences(old, new, finished, self.chunks)
            if problems:
                raise ConfigError([f"--resume: '{self.out}' holds chunks of another experiment: {p}" for p in problems]
                                  + ["start it afresh with another --out"])
        (self.out / "chunks").mkdir(parents=True, exist_ok=True)
        write_marker(self.out, "sweep", SWEEP_FILES)
        (self.out / "sweep.yaml").write_text(yaml.safe_dump(self._resolved(), sort_keys=False))
        if not has_chunks:
            (self.out / "fingerprint.json").write_text(json.dumps(new, indent=1) + "\n")

    def fingerprint(self) -> dict:
        """What decides the results: the code, the scene's MJCF, the base config, and a hash of
        every point's fully resolved config, chunk by chunk."""
        import mujoco

        from twoarm_mj.loop.simulation import backend_for

        return {"code": code_version(), "mjcf": hashlib.sha256(MJCF_PATH.read_bytes()).hexdigest()[:16],
                "mujoco": mujoco.__version__, "backend": backend_for(self.make.base),
                "base": self.make.base.model_dump(mode="json"), "chunks": list(self._prints)}

    def configs(self, c: int) -> list[Config]:
        """The configs of chunk ``c``'s points (made now: a sweep never holds more than a chunk's)."""
        return [self.make(self.points[i]) for i in self.chunks[c]]

    def _resolved(self) -> dict:
        return {"sweep": self.spec.model_dump(mode="json"), "points": len(self.points), "axes": self.keys}

    def write_chunk(self, c: int, rows: list[dict], trace: dict | None = None) -> None:
        """A finished chunk's rows (and decimated traces)."""
        self.write_rows(self.chunks[c], rows, trace, f"chunk-{c:05d}")

    def write_rows(self, ids, rows: list[dict], trace: dict | None, name: str) -> None:
        """The rows of the points ``ids`` as chunks/NAME.parquet (and their traces as
        traces/NAME.parquet): the trace first, so a chunk file always has its trace beside it."""
        if trace:
            (self.out / "traces").mkdir(exist_ok=True)
            columns = dict(trace)
            columns["point"] = np.asarray(ids)[columns["point"]]
            tmp = self.out / "traces" / f".{name}.tmp"
            pq.write_table(pa.table(columns), tmp)
            tmp.replace(self.out / "traces" / f"{name}.parquet")
        table = self._table(list(ids), rows)
        tmp = self.out / "chunks" / f".{name}.tmp"
        pq.write_table(table, tmp)
        tmp.replace(self.out / "chunks" / f"{name}.parquet")

    def axis_columns(self, ids) -> tuple[list[pa.Array], list[pa.Field]]:
        """``point`` and the axis values of the points ``ids``, as results.parquet holds them."""
        arrays, fields = [pa.array(ids, pa.int64())], [pa.field("point", pa.int64(), metadata={"unit": "1"})]
        points = [self.points[i] for i in ids]
        for key in self.keys:
            values = [p[key] for p in points]
            meta = {"key": key, "unit": axis_unit(key) or ""}
            if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
                arrays.append(pa.array([float(v) for v in values], pa.float64()))
                fields.append(pa.field(axis_column(key), pa.float64(), metadata=meta))
            else:  # lists, strings: as JSON text
                arrays.append(pa.array([json.dumps(v) for v in values], pa.string()))
                fields.append(pa.field(axis_column(key), pa.string(), metadata=meta))
        return arrays, fields

    def _table(self, ids: list[int], rows: list[dict]) -> pa.Table:
        """One chunk's rows with a fixed schema, so every chunk concatenates with the others."""
        arrays, fields = self.axis_columns(ids)
        for name in rows[0]:
            kind = _RESULT_TYPES.get(name, pa.float64())
            arrays.append(pa.array([r[name] for r in rows], kind))
            fields.append(pa.field(name, kind, metadata={"unit": RESULT_UNITS.get(name, "")}))
        return pa.Table.from_arrays(arrays, schema=pa.schema(fields))

    def run(self, engine: Callable[[list[list[dict]], int], Iterable[tuple[int, tuple]]], *,
            progress: Callable[[int], None] | None = None,
            planned: Callable[[int], None] | None = None,
            stop_requested: Callable[[], bool] | None = None) -> pa.Table | None:
        """Run the pending chunks with ``engine``, each written as it finishes, and gather
        results.parquet; None if ``stop_requested`` said to stop first (finished chunks stay).
        ``progress(n)`` is told of each chunk's n points. A ``refine:`` sweep runs only the points
        its refinement asks for (sweep/refine.py), round by round: ``planned(total)`` is told,
        before each round, how many points will have been simulated when it ends."""
        if self.spec.refine is not None:
            from twoarm_mj.sweep.refine import run_refined

            return run_refined(self, engine, progress=progress, planned=planned, stop_requested=stop_requested)
        pending = self.pending()
        payload = Lazy(len(pending), lambda: (self.configs(c) for c in pending))  # made as the engine takes them
        results = engine(payload, self.spec.trace_every, self.spec.certificates)
        try:
            for slot, (rows, trace) in results:
                self.write_chunk(pending[slot], rows, trace)
                if progress is not None:
                    progress(len(rows))
                if stop_requested is not None and stop_requested():
                    return None
        finally:
            results.close()  # stops a pool or cancels a cluster's tasks
        return self.gather()

    def gather(self, tables: Iterable[pa.Table] | None = None) -> pa.Table:
        """Write results.parquet from ``tables`` in point order (default: the grid's chunk files,
        read one at a time), and return it."""
        if tables is None:
            tables = (pq.read_table(self._chunk_file(c)) for c in range(len(self.chunks)))
        prov = run_provenance(self.make.base.model_dump_json(), None, sweep_sha256=hashlib.sha256(
            json.dumps(self._resolved(), sort_keys=True).encode()).hexdigest()[:16], points=len(self.points),
            integrator=self.make.base.sim.integrator.value, refine=self.spec.refine is not None)
        tmp = self.out / ".results.parquet.tmp"
        writer = None
        try:
            for table in tables:
                if writer is None:  # "config_sha256": the base config's
                    writer = pq.ParquetWriter(tmp, table.schema.with_metadata(parquet_metadata(prov)))
                writer.write_table(table)
        finally:
            if writer is not None:
                writer.close()
        tmp.replace(self.out / "results.parquet")
        return pq.read_table(self.out / "results.parquet")
