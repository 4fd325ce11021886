"""Sweeps: a base config, axes over any config keys, thousands of points run in batches.

A sweep file::

    base: ../configs/fig3_critical.yaml    # relative to the sweep file
    set: ["sim.duration=2.0"]              # overrides of the base, as --set
    grid:                                  # every combination, first axis slowest
      follower.kp: {linspace: [100, 2500, 32]}
      follower.kd: [10, 20, 40, 60]
    # or, instead of grid, seeded random samples:
    # random: {samples: 500, seed: 1, axes: {follower.kp: {uniform: [100, 2500]},
    #                                        scene.object.mass: {loguniform: [0.1, 5]}}}
    chunk: 256                              # points per batch
    trace_every: 0                          # n > 0 keeps every n-th step in traces/

Axis values are YAML values applied like ``--set`` (so ``leader.kp: [400, 900]`` sweeps the
scalar gain, and a value may itself be a list). Points that share a layout
(:func:`twoarm_mj.batched.layout_key`) run as one :class:`~twoarm_mj.batched.BatchedRun` per
chunk; a chunk's results are written to ``chunks/`` as soon as it finishes, so an interrupted
sweep keeps them and ``--resume`` runs only the rest. ``results.parquet`` has one row per
point: ``point``, the axis values, the summary metrics and verdict, and the stability test:
the gains-only constants (``Lambda_2`` and friends), ``lambda_2`` streamed from the batch and
``condition_holds``.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from twoarm_mj.config import Config, load_config, load_yaml
from twoarm_mj.errors import ConfigError
from twoarm_mj.ownership import check_replaceable, read_marker, write_marker

__all__ = ["SweepSpec", "load_sweep", "expand_points", "run_chunk", "Sweep"]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RandomSpec(_Strict):
    samples: int = Field(gt=0, description="number of random points")
    seed: int = Field(0, ge=0, description="seed of the samples")
    axes: dict[str, dict[str, list[float]]] = Field(description="key: {uniform|loguniform|choice: [...]}")

    @field_validator("axes")
    @classmethod
    def _dists(cls, axes):
        for key, dist in axes.items():
            if len(dist) != 1 or next(iter(dist)) not in ("uniform", "loguniform", "choice"):
                raise ValueError(f"{key}: give one of uniform: [lo, hi], loguniform: [lo, hi], choice: [...]")
            kind, args = next(iter(dist.items()))
            if kind != "choice" and (len(args) != 2 or not args[0] < args[1]):
                raise ValueError(f"{key}: {kind} needs [lo, hi] with lo < hi, got {args}")
            if kind == "loguniform" and args[0] <= 0:
                raise ValueError(f"{key}: loguniform needs lo > 0, got {args[0]}")
        return axes


class SweepSpec(_Strict):
    base: str = Field(description="base config, relative to the sweep file")
    set: tuple[str, ...] = Field((), description="overrides of the base")
    grid: dict[str, Any] | None = Field(None, description="key: list of values, or {linspace|logspace: [a, b, n]}")
    random: RandomSpec | None = None
    chunk: int = Field(256, gt=0, description="points per batch")
    trace_every: int = Field(0, ge=0, description="keep every n-th step of each point's force and errors (0: none)")

    @field_validator("grid")
    @classmethod
    def _grid(cls, grid):
        if grid is not None and not grid:
            raise ValueError("grid needs at least one axis")
        return grid


def _axis_values(key: str, spec: Any) -> list:
    if isinstance(spec, list):
        if not spec:
            raise ConfigError([f"grid.{key}: no values"])
        return spec
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("linspace", "logspace"):
        kind, args = next(iter(spec.items()))
        if not (isinstance(args, list) and len(args) == 3 and float(args[2]).is_integer() and args[2] >= 1):
            raise ConfigError([f"grid.{key}: {kind} needs [start, stop, count], got {args!r}"])
        fn = np.linspace if kind == "linspace" else np.geomspace
        return [float(f"{v:.12g}") for v in fn(args[0], args[1], int(args[2]))]  # no 0.39999999999999997
    raise ConfigError([f"grid.{key}: got {spec!r}; give a list of values or {{linspace: [a, b, n]}}"])


def expand_points(spec: SweepSpec) -> tuple[list[str], list[dict[str, Any]]]:
    """The axis keys and one {key: value} per point, in a fixed order."""
    if (spec.grid is None) == (spec.random is None):
        raise ConfigError(["sweep: give exactly one of grid or random"])
    if spec.grid is not None:
        keys = list(spec.grid)
        values = [_axis_values(k, spec.grid[k]) for k in keys]
        return keys, [dict(zip(keys, combo)) for combo in itertools.product(*values)]
    r = spec.random
    rng = np.random.default_rng(r.seed)
    keys = list(r.axes)
    columns = {}
    for key in keys:
        kind, args = next(iter(r.axes[key].items()))
        if kind == "uniform":
            columns[key] = rng.uniform(args[0], args[1], r.samples)
        elif kind == "loguniform":
            columns[key] = np.exp(rng.uniform(np.log(args[0]), np.log(args[1]), r.samples))
        else:
            columns[key] = np.asarray(args, dtype=object)[rng.integers(0, len(args), r.samples)]
    return keys, [{k: _plain(columns[k][i]) for k in keys} for i in range(r.samples)]


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def load_sweep(path: str | Path) -> SweepSpec:
    path = Path(path)
    if not path.is_file():
        raise ConfigError([f"sweep: file '{path}' does not exist"])
    try:
        data = load_yaml(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError([f"sweep: '{path}' is not valid YAML ({exc})"]) from None
    if not isinstance(data, dict):
        raise ConfigError([f"sweep: '{path}' must hold a mapping"])
    try:
        return SweepSpec.model_validate(data)
    except ValidationError as exc:
        raise ConfigError([f"sweep {line}" for line in _describe_sweep(exc)]) from None


def _describe_sweep(exc: ValidationError) -> list[str]:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "sweep"
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = f"unknown key; allowed: {', '.join(SweepSpec.model_fields)}"
        lines.append(f"{loc}: {msg}")
    return lines


def point_configs(spec: SweepSpec, sweep_dir: Path, points: list[dict]) -> list[Config]:
    """Validated configs of every point; bad values are reported with the point's index."""
    base = (sweep_dir / spec.base).resolve()
    configs, problems = [], []
    for i, params in enumerate(points):
        sets = [*spec.set, *(f"{k}={json.dumps(v)}" for k, v in params.items())]
        try:
            configs.append(load_config(base, sets))
        except ConfigError as exc:
            problems += [f"point {i} ({params}): {line}" for line in exc.problems]
            if len(problems) >= 10:
                break
    if problems:
        raise ConfigError(problems)
    return configs


# --------------------------------------------------------------------------------------------
# Running


def _stability_constants(cfg: Config) -> dict[str, float]:
    from twoarm_mj.lyapunov import gain_constants

    k = gain_constants([*cfg.leader.kd, *cfg.follower.kd], [*cfg.leader.kp, *cfg.follower.kp])
    return {"lambda_c": k.lambda_c, "lambda_mc": k.lambda_mc, "lambda_g": k.lambda_g, "lambda_3": k.lambda_3,
            "Lambda_2": k.Lambda_2}


def run_chunk(config_dicts: list[dict], nthread: int = 0, trace_every: int = 0) -> tuple[list[dict], dict | None]:
    """Run one chunk of points (configs as plain dicts) as batches.

    Module-level and free of state, so a Dask worker can run it as well as this process.

    Returns:
        (one result row per point, the decimated traces as columns or None); the traces'
        ``point`` is the index within the chunk.
    """
    from twoarm_mj.batched import BatchedRun, layout_key

    configs = [Config.model_validate(d) for d in config_dicts]
    groups: dict[tuple, list[int]] = {}
    for i, cfg in enumerate(configs):
        groups.setdefault(layout_key(cfg), []).append(i)
    rows: list[dict | None] = [None] * len(configs)
    traces: list[dict] = []
    for members in groups.values():
        batch = BatchedRun([configs[i] for i in members], nthread=nthread, trace_every=trace_every)
        summaries = batch.run()
        if batch.decimated:
            local = dict(batch.decimated)
            local["point"] = np.asarray(members)[local["point"]]
            traces.append(local)
        for i, summary, lam2 in zip(members, summaries, batch.lambda_2):
            row = summary.to_dict()
            for key in ("stability", "model_mismatch"):
                row.pop(key, None)
            row.update(_stability_constants(configs[i]))
            row["lambda_2"] = None if np.isnan(lam2) else float(lam2)
            row["condition_holds"] = None if np.isnan(lam2) else bool(lam2 < row["Lambda_2"])
            rows[i] = row
    trace = {k: np.concatenate([t[k] for t in traces]) for k in traces[0]} if traces else None
    return rows, trace  # type: ignore[return-value]


SWEEP_FILES = ("sweep.yaml", "chunks", "traces", "results.parquet", "map.png")  # what a sweep folder holds
_RESULT_TYPES = {"verdict": pa.string(), "reason": pa.string(), "law": pa.string(), "backend": pa.string(),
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


def local_engine(nthread: int = 0):
    """Chunks one after another in this process, each batch on MuJoCo's thread pool."""

    def engine(payload: list[list[dict]], trace_every: int = 0):
        for slot, chunk in enumerate(payload):
            yield slot, run_chunk(chunk, nthread, trace_every)

    return engine
