"""A run's trace: one row per control step, fixed columns, written as ``trace.parquet``.

Columns (units): ``step``; ``time`` [s]; ``force_x, force_y, force_phi`` the sensor reading F
(Eq. 13) [N, N, N m] and ``force_dot_*`` its rate; ``error_q1..3`` E = q_b - q_d [rad] and
``error_dot_q1..3``; ``leader_x, leader_y, leader_phi`` the object-centre pose and
``leader_*_des`` its desired pose [m, m, rad]; ``tau_leader_1..3``, ``tau_follower_1..3``
[N m]; joint states ``leader_q1..3``, ``leader_qd1..3``, ``follower_q1..3``,
``follower_qd1..3``; ``follower_det`` = det(J_a) / (l1 l2), the follower's distance from a
singularity [-]; ``dist_leader_1..3``, ``dist_follower_1..3``, the input disturbances D_b, D_a
[N m]; ``force_meas_*``, the reading the controllers got (with bias, noise and filter, when
``sensing`` adds them); ``sat_leader``, ``sat_follower``, how many joints the torque limits
clipped. Row k holds the state at ``time`` and the torques held from it for one control
period; the actuators apply ``tau_* + dist_*``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

__all__ = ["COLUMNS", "UNITS", "COUNTS", "Trace", "TraceWriter", "col", "CHUNK"]

CHUNK = 16384  # rows a trace is written and read in (a Parquet row group): about 6.5 MB


def _group(prefix: str, suffixes) -> list[str]:
    return [f"{prefix}{s}" for s in suffixes]


_XYP = ("x", "y", "phi")
_GROUPS = {
    "time": ["time"],
    "force": _group("force_", _XYP),
    "force_dot": _group("force_dot_", _XYP),
    "error": _group("error_q", "123"),
    "error_dot": _group("error_dot_q", "123"),
    "leader_pose": _group("leader_", _XYP),
    "leader_pose_des": [f"leader_{s}_des" for s in _XYP],
    "tau_leader": _group("tau_leader_", "123"),
    "tau_follower": _group("tau_follower_", "123"),
    "leader_q": _group("leader_q", "123"),
    "leader_qd": _group("leader_qd", "123"),
    "follower_q": _group("follower_q", "123"),
    "follower_qd": _group("follower_qd", "123"),
    "follower_det": ["follower_det"],
    "dist_leader": _group("dist_leader_", "123"),
    "dist_follower": _group("dist_follower_", "123"),
    "force_meas": _group("force_meas_", _XYP),
    "sat_leader": ["sat_leader"],
    "sat_follower": ["sat_follower"],
}
COLUMNS: list[str] = [name for names in _GROUPS.values() for name in names]

_GROUP_UNITS = {  # per group, per column of it; written as each Parquet field's "unit" metadata
    "time": ["s"], "force": ["N", "N", "N m"], "force_dot": ["N/s", "N/s", "N m/s"], "error": ["rad"] * 3,
    "error_dot": ["rad/s"] * 3, "leader_pose": ["m", "m", "rad"], "leader_pose_des": ["m", "m", "rad"],
    "tau_leader": ["N m"] * 3, "tau_follower": ["N m"] * 3, "leader_q": ["rad"] * 3, "leader_qd": ["rad/s"] * 3,
    "follower_q": ["rad"] * 3, "follower_qd": ["rad/s"] * 3, "follower_det": ["1"], "dist_leader": ["N m"] * 3,
    "dist_follower": ["N m"] * 3, "force_meas": ["N", "N", "N m"], "sat_leader": ["joints"],
    "sat_follower": ["joints"],
}
UNITS: dict[str, str] = {"step": "1", **{n: u for g, names in _GROUPS.items() for n, u in zip(names, _GROUP_UNITS[g])}}
"""The unit of every column (``1``: a pure number)."""
COUNTS = ("sat_leader", "sat_follower")
"""Columns that count (joints clipped): integers in the Parquet file, floats in a row array."""


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for group, names in _GROUPS.items():
        out[group] = slice(start, start + len(names))
        start += len(names)
    return out


col = _slices()
"""Column slices of each group in a trace row, e.g. ``row[col["force"]] = F``."""


class Trace:
    """The columns of a run: in memory, or in a ``trace.parquet`` read a column or a chunk at a time.

    Args:
        data: (steps, len(COLUMNS)) values in ``COLUMNS`` order, or None with ``path``.
        path: a trace.parquet file (as :class:`TraceWriter` writes it); nothing is read up front.
    """

    def __init__(self, data: np.ndarray | None = None, *, path: str | Path | None = None):
        if data is not None and (data.ndim != 2 or data.shape[1] != len(COLUMNS)):
            raise ValueError(f"trace data must be (steps, {len(COLUMNS)}), got {data.shape}")
        self._data, self.path = data, None if path is None else Path(path)
        if data is None:
            with pq.ParquetFile(self.path) as f:
                self._rows = f.metadata.num_rows
        else:
            self._rows = len(data)

    @classmethod
    def read_parquet(cls, path: str | Path) -> "Trace":
        pq.read_schema(path).field(COLUMNS[-1])  # another version's file fails here, not later
        return cls(path=path)

    def __len__(self) -> int:
        return self._rows

    @property
    def data(self) -> np.ndarray:
        """All of it as one (steps, len(COLUMNS)) array (for a long run, prefer :meth:`chunks`)."""
        if self._data is not None:
            return self._data
        with pq.ParquetFile(self.path) as f:
            table = f.read(columns=COLUMNS)
        return np.column_stack([_numpy(table.column(n)) for n in COLUMNS])

    def __getitem__(self, name: str) -> np.ndarray:
        """One column (steps,) by name, a group (steps, n) by group name (``"force"``), or ``"step"``."""
        if name == "step":
            return np.arange(len(self), dtype=np.int64)
        cols = col[name] if name in col else slice(COLUMNS.index(name), COLUMNS.index(name) + 1)
        if self._data is not None:
            out = self._data[:, cols]
        else:
            with pq.ParquetFile(self.path) as f:
                table = f.read(columns=COLUMNS[cols])
            out = np.column_stack([_numpy(table.column(n)) for n in COLUMNS[cols]])
        return out if cols.stop - cols.start > 1 else out[:, 0]

    def chunks(self, size: int = CHUNK) -> Iterator[tuple[int, np.ndarray]]:
        """(first row, rows (n, len(COLUMNS))) in order, at most ``size`` rows each."""
        if self._data is not None:
            for k0 in range(0, len(self), size):
                yield k0, self._data[k0:k0 + size]
            return
        k0 = 0
        with pq.ParquetFile(self.path) as f:
            for batch in f.iter_batches(batch_size=size, columns=COLUMNS):
                rows = np.column_stack([_numpy(batch.column(i)) for i in range(len(COLUMNS))])
                yield k0, rows
                k0 += len(rows)

    def write_parquet(self, path: str | Path, metadata: dict[str, str] | None = None) -> None:
        writer = TraceWriter(path, metadata=metadata)
        for _, rows in self.chunks():
            writer.write(rows)
        writer.close()

    def to_arrow(self) -> pa.Table:
        """The trace as a pyarrow Table: ``step`` and every column, with units (and, read from a
        file, its provenance) in the schema's metadata."""
        if self.path is not None:
            with pq.ParquetFile(self.path) as f:
                return f.read()
        return _table(self._data, 0)

    def to_pandas(self):
        """The trace as a pandas DataFrame (pandas is not a dependency: install it to use this)."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("Trace.to_pandas needs pandas: pip install pandas (or use to_arrow)") from None
        return self.to_arrow().to_pandas()


_FIELDS = [pa.field("step", pa.int64(), metadata={"unit": "1"})] + [
    pa.field(n, pa.int32() if n in COUNTS else pa.float64(), metadata={"unit": UNITS[n]}) for n in COLUMNS]


# Numbers cross between numpy and Arrow through their buffers: pa.array(ndarray), Array.to_numpy()
# and pq.read_table() each import pandas, when it is installed, to ask whether the values are
# pandas objects: a quarter of a second on every command that writes or reads a trace.

def _arrow(values: np.ndarray) -> pa.Array:
    """A numpy column of integers or floats as an Arrow array (sharing its memory where it is
    contiguous and in the machine's byte order, a native copy otherwise)."""
    if values.dtype.kind not in "iuf":
        raise TypeError(f"a trace column must be integers or floats, not {values.dtype}")
    values = np.ascontiguousarray(values, dtype=values.dtype.newbyteorder("="))
    return pa.Array.from_buffers(pa.from_numpy_dtype(values.dtype), len(values), [None, pa.py_buffer(values)])


def _numpy(column: pa.Array | pa.ChunkedArray) -> np.ndarray:
    """A fixed-width Arrow column without nulls (a trace's) as a new numpy array."""
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    dtype = np.dtype(column.type.to_pandas_dtype())
    numbers = pa.types.is_integer(column.type) or pa.types.is_floating(column.type)
    if not numbers or any(c.null_count for c in chunks):
        raise ValueError(f"a trace column must be numbers without nulls, not {column.type}")
    return np.concatenate([np.frombuffer(c.buffers()[1], dtype, len(c), c.offset * dtype.itemsize) for c in chunks]
                          or [np.zeros(0, dtype)])


def _table(rows: np.ndarray, k0: int, metadata: dict[str, str] | None = None) -> pa.Table:
    arrays = [_arrow(np.arange(k0, k0 + len(rows), dtype=np.int64))]
    arrays += [_arrow(rows[:, i].astype(np.int32 if n in COUNTS else np.float64)) for i, n in enumerate(COLUMNS)]
    return pa.Table.from_arrays(arrays, schema=pa.schema(_FIELDS, metadata=metadata))


class TraceWriter:
    """A run's rows as the loop makes them, window by window: kept in memory (``path`` None), or
    streamed to ``path`` in Parquet row groups of ``row_group`` rows, so that a run's memory does
    not grow with its length. ``metadata`` goes into the file's schema (its provenance)."""

    def __init__(self, path: str | Path | None = None, *, row_group: int = CHUNK,
                 metadata: dict[str, str] | None = None):
        self.path, self.row_group, self.metadata = None if path is None else Path(path), row_group, metadata
        self._pending: list[np.ndarray] = []
        self._buffered = self._written = 0
        self._writer: pq.ParquetWriter | None = None

    def write(self, rows: np.ndarray) -> None:
        """Append rows (n, len(COLUMNS)) (copied)."""
        self._pending.append(np.array(rows, dtype=float))
        self._buffered += len(rows)
        if self.path is not None and self._buffered >= self.row_group:
            self._flush()

    def _flush(self, everything: bool = False) -> None:
        rows = np.concatenate(self._pending) if self._pending else np.zeros((0, len(COLUMNS)))
        n = len(rows) if everything else len(rows) - len(rows) % self.row_group  # whole row groups only
        table = _table(rows[:n], self._written, self.metadata)
        if self._writer is None:
            self._writer = pq.ParquetWriter(self.path, table.schema)
        self._writer.write_table(table, row_group_size=self.row_group)
        self._written += n
        self._pending, self._buffered = ([rows[n:]] if n < len(rows) else []), len(rows) - n

    def close(self) -> Trace:
        """The trace written (in memory, or the Parquet file's, read lazily)."""
        if self.path is None:
            return Trace(np.concatenate(self._pending) if self._pending else np.zeros((0, len(COLUMNS))))
        if self._pending or self._writer is None:
            self._flush(everything=True)
        self._writer.close()
        return Trace(path=self.path)
