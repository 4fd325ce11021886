"""The trace's file (twoarm_mj/loop/trace.py): what is written is what is read, however it is read.

The numbers cross between numpy and Arrow through their buffers (not pa.array / to_numpy, which
import pandas), so row groups, batches that do not line up with them, the integer count columns,
byte order and a column that starts inside its buffer are each checked against the values.
"""

from __future__ import annotations

import numpy as np
import pyarrow.parquet as pq
import pytest

from twoarm_mj.loop.trace import COLUMNS, COUNTS, UNITS, Trace, TraceWriter, col


def _rows(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rows = rng.standard_normal((n, len(COLUMNS)))
    if n > 4:
        rows[3, COLUMNS.index("force_x")] = np.nan  # a diverged run's values are numbers too
        rows[4, COLUMNS.index("force_y")] = -np.inf
    for name in COUNTS:
        rows[:, COLUMNS.index(name)] = rng.integers(0, 4, n)
    return rows


@pytest.mark.parametrize("n, row_group, size", [(30, 7, 5), (30, 7, 7), (16, 16, 3), (1, 4, 1), (0, 4, 2)])
def test_a_written_trace_reads_back_the_same_by_column_group_chunk_and_whole(tmp_path, n, row_group, size):
    rows = _rows(n)
    writer = TraceWriter(tmp_path / "trace.parquet", row_group=row_group, metadata={"twoarm_mj": "{}"})
    for part in np.array_split(rows, 3):  # written in windows, as the loop writes it
        writer.write(part)
    trace = writer.close()
    assert len(trace) == n and pq.ParquetFile(trace.path).metadata.num_row_groups == max(1, -(-n // row_group))
    np.testing.assert_array_equal(trace.data, rows)
    chunks = list(trace.chunks(size))
    assert [k0 for k0, _ in chunks] == list(range(0, n, size))
    np.testing.assert_array_equal(np.concatenate([c for _, c in chunks]) if chunks else rows, rows)
    np.testing.assert_array_equal(trace["force"], rows[:, col["force"]])
    np.testing.assert_array_equal(trace["time"], rows[:, COLUMNS.index("time")])
    np.testing.assert_array_equal(trace["step"], np.arange(n))
    memory = Trace(rows)
    for name in ("sat_leader", "error_dot", "follower_det"):
        np.testing.assert_array_equal(trace[name], memory[name])


def test_the_file_has_integer_steps_and_counts_and_a_unit_on_every_column(tmp_path):
    writer = TraceWriter(tmp_path / "trace.parquet", row_group=4)
    writer.write(_rows(10))
    table = writer.close().to_arrow()
    assert table.column_names == ["step", *COLUMNS]
    assert str(table.schema.field("step").type) == "int64"
    assert {str(table.schema.field(n).type) for n in COUNTS} == {"int32"}
    assert {str(table.schema.field(n).type) for n in COLUMNS if n not in COUNTS} == {"double"}
    assert all(table.schema.field(n).metadata[b"unit"].decode() == UNITS[n] for n in COLUMNS)
    assert table.column("step").to_pylist() == list(range(10))
    memory = Trace(_rows(10)).to_arrow()  # the same table from memory as from the file, units too
    assert memory.schema.equals(table.schema.remove_metadata(), check_metadata=True)
    assert all(np.array_equal(memory.column(n).to_numpy(), table.column(n).to_numpy(), equal_nan=True)
               for n in table.column_names)


def test_a_column_that_starts_inside_its_buffer_reads_from_its_start():
    import pyarrow as pa

    from twoarm_mj.loop.trace import _numpy

    values = np.arange(10.0)
    column = pa.chunked_array([pa.array(values).slice(3, 4), pa.array(values[:2])])  # offsets 3 and 0
    np.testing.assert_array_equal(_numpy(column), [3.0, 4.0, 5.0, 6.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="without nulls"):
        _numpy(pa.array([1.0, None]))


def test_values_in_another_byte_order_or_type_are_stored_as_their_numbers():
    rows = _rows(6)
    for data in (rows.astype(">f8"), rows.astype(np.float32).astype(np.float64)):
        table = Trace(data).to_arrow()
        np.testing.assert_array_equal(table.column("time").to_numpy(), data[:, COLUMNS.index("time")])
    assert Trace(rows.astype(">f8")).to_arrow().column("sat_leader").to_pylist() == \
        rows[:, COLUMNS.index("sat_leader")].astype(int).tolist()
