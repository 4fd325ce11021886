"""Adaptive stability maps: the boundary between verdicts over a two-axis grid, found by
simulating only where neighbouring points disagree.

The grid of the sweep file is the resolution. The refinement starts from a coarse grid, every
``start``-th point of each axis and the last; every cell of it whose four corners share a verdict
is taken to have that verdict throughout, and every other cell is split in four at its middle
points, which are simulated next, down to cells one point wide. A point's verdict is then either
simulated or inferred from the smallest agreeing cell around it. The assumption is that a region
of one verdict holds no island of another smaller than a coarse cell: on sweeps/gains.yaml's
32 x 32 grid it reproduces the full grid's verdict at every point next to a verdict change with
a fifth of the simulations (tests/test_refine.py).

:func:`plan` replays the refinement from scratch over the verdicts known so far, so a run (or a
``--resume``) only has to simulate what it returns until it returns the map.
"""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from twoarm_mj.sweep.points import Lazy

__all__ = ["plan", "run_refined"]


def _line(n: int, step: int) -> list[int]:
    return sorted(set(range(0, n, step)) | {n - 1})


def plan(shape: tuple[int, int], start: int, known: dict[int, str]) -> tuple[list[int], dict[int, str] | None]:
    """(points still to simulate, None), or ([], every point's verdict) once the map is done.

    Args:
        shape: (nx, ny), the grid's two axes; point ``i`` is ``(i // ny, i % ny)``.
        start: the coarse grid's step.  known: verdicts of the points simulated so far.
    """
    nx, ny = shape
    idx = lambda x, y: x * ny + y  # noqa: E731 - the first axis slowest, as the sweep's points
    xs, ys = _line(nx, start), _line(ny, start)
    need = {idx(x, y) for x in xs for y in ys}
    cells = [(xs[a], xs[a + 1] if a + 1 < len(xs) else xs[a], ys[b], ys[b + 1] if b + 1 < len(ys) else ys[b])
             for a in range(max(1, len(xs) - 1)) for b in range(max(1, len(ys) - 1))]
    fill: dict[int, str] = {}
    while True:
        missing = sorted(p for p in need if p not in known)
        if missing:
            return missing, None
        split, need = [], set()
        for x0, x1, y0, y1 in cells:
            corners = {known[idx(x, y)] for x in (x0, x1) for y in (y0, y1)}
            if len(corners) == 1:
                verdict = corners.pop()
                for x in range(x0, x1 + 1):
                    for y in range(y0, y1 + 1):
                        fill.setdefault(idx(x, y), verdict)
            elif x1 - x0 > 1 or y1 - y0 > 1:
                mx = [x0, (x0 + x1) // 2, x1] if x1 - x0 > 1 else [x0, x1]
                my = [y0, (y0 + y1) // 2, y1] if y1 - y0 > 1 else [y0, y1]
                for a in range(len(mx) - 1):
                    for b in range(len(my) - 1):
                        split.append((mx[a], mx[a + 1], my[b], my[b + 1]))
                        need |= {idx(x, y) for x in (mx[a], mx[a + 1]) for y in (my[b], my[b + 1])}
            # else: one point wide and its corners disagree: they are all simulated
        if not split:
            return [], {p: known.get(p, fill.get(p)) for p in range(nx * ny)}
        cells = split


def _known(chunks: Path) -> dict[int, str]:
    known: dict[int, str] = {}
    for path in sorted(chunks.glob("refine-*.parquet")):
        t = pq.read_table(path, columns=["point", "verdict"])
        known.update(zip(t.column("point").to_pylist(), t.column("verdict").to_pylist()))
    return known


def run_refined(sweep, engine, *, progress=None, planned=None, stop_requested=None) -> pa.Table | None:
    """Run a ``refine:`` sweep with ``engine``, round by round, each round's points in chunks
    written as they finish (chunks/refine-NNNNN.parquet); then write results.parquet (the
    simulated points), refined.parquet (every point of the grid: its verdict and whether it was
    simulated) and return the latter. None if ``stop_requested`` said to stop (``--resume``
    continues where the rounds were)."""
    chunks = sweep.out / "chunks"
    count = len(list(chunks.glob("refine-*.parquet")))
    while True:
        known = _known(chunks)
        todo, verdicts = plan(sweep.points.shape, sweep.spec.refine.start, known)
        if verdicts is not None:
            break
        if planned is not None:
            planned(len(known) + len(todo))
        groups = [todo[i:i + sweep.spec.chunk] for i in range(0, len(todo), sweep.spec.chunk)]
        payload = Lazy(len(groups), lambda: ([sweep.make(sweep.points[i]) for i in ids] for ids in groups))
        results = engine(payload, sweep.spec.trace_every, sweep.spec.certificates)
        try:
            for slot, (rows, trace) in results:
                sweep.write_rows(groups[slot], rows, trace, f"refine-{count:05d}")
                count += 1
                if progress is not None:
                    progress(len(rows))
                if stop_requested is not None and stop_requested():
                    return None
        finally:
            results.close()
    table = pa.concat_tables([pq.read_table(p) for p in sorted(chunks.glob("refine-*.parquet"))]).sort_by("point")
    sweep.gather([table])  # results.parquet in point order, as a grid sweep's
    return _write_map_table(sweep, verdicts, table)


def _write_map_table(sweep, verdicts: dict[int, str], simulated: pa.Table) -> pa.Table:
    settle = dict(zip(simulated.column("point").to_pylist(), simulated.column("settling_time_force").to_pylist()))
    n = len(sweep.points)
    arrays, fields = sweep.axis_columns(range(n))
    arrays += [pa.array([verdicts[i] for i in range(n)], pa.string()), pa.array([i in settle for i in range(n)]),
               pa.array([settle.get(i) for i in range(n)], pa.float64())]
    fields += [pa.field("verdict", pa.string()), pa.field("simulated", pa.bool_()),
               pa.field("settling_time_force", pa.float64(), metadata={"unit": "s"})]
    schema = pa.schema(fields, metadata=pq.read_schema(sweep.out / "results.parquet").metadata)
    table = pa.Table.from_arrays(arrays, schema=schema)
    tmp = sweep.out / ".refined.parquet.tmp"  # the provenance of results.parquet
    pq.write_table(table, tmp)
    tmp.replace(sweep.out / "refined.parquet")
    return table
