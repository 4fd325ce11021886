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

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

__all__ = ["COLUMNS", "Trace", "col"]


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


def _slices() -> dict[str, slice]:
    out, start = {}, 0
    for group, names in _GROUPS.items():
        out[group] = slice(start, start + len(names))
        start += len(names)
    return out


col = _slices()
"""Column slices of each group in a trace row, e.g. ``row[col["force"]] = F``."""


class Trace:
    """Columns of a run, backed by one (steps, len(COLUMNS)) float64 array.

    Args:
        data: (steps, len(COLUMNS)) values in ``COLUMNS`` order.
    """

    def __init__(self, data: np.ndarray):
        if data.ndim != 2 or data.shape[1] != len(COLUMNS):
            raise ValueError(f"trace data must be (steps, {len(COLUMNS)}), got {data.shape}")
        self.data = data

    def __len__(self) -> int:
        return self.data.shape[0]

    def __getitem__(self, name: str) -> np.ndarray:
        """One column (steps,) by name, or a group (steps, n) by group name (``"force"``)."""
        if name in col:
            return self.data[:, col[name]] if col[name].stop - col[name].start > 1 else self.data[:, col[name].start]
        return self.data[:, COLUMNS.index(name)]

    def to_table(self) -> pa.Table:
        arrays = [pa.array(np.arange(len(self), dtype=np.int64))]
        arrays += [pa.array(np.ascontiguousarray(self.data[:, i])) for i in range(len(COLUMNS))]
        return pa.table(arrays, names=["step", *COLUMNS])

    def write_parquet(self, path: str | Path) -> None:
        pq.write_table(self.to_table(), path)

    @classmethod
    def read_parquet(cls, path: str | Path) -> "Trace":
        table = pq.read_table(path, columns=COLUMNS)
        return cls(np.column_stack([table.column(n).to_numpy() for n in COLUMNS]))
