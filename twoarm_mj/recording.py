"""The rerun recording of a run (``recording.rrd``), written columnar and closed properly.

Every series goes through ``send_columns`` in one block per entity (never per-step ``log``),
on two timelines: ``sim_time`` (integer nanoseconds, as ``timedelta64[ns]``: rerun truncates
float seconds) and ``step``. The file is written under a temporary name and renamed only after
the stream is flushed and disconnected, which writes the footer, so a killed run never leaves
a truncated ``recording.rrd``.

Entities: ``force/F`` (x, y, phi) and ``force/dF``; ``error/E`` and ``error/dE`` (q1..q3);
``leader/pose`` and ``leader/pose_des`` (x, y, phi); ``torque/leader``, ``torque/follower``.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np
import rerun as rr

from twoarm_mj.runner import RunResult

__all__ = ["write_recording", "SERIES"]

SERIES = {
    # entity: (trace group, series names)
    "force/F": ("force", ["F_x [N]", "F_y [N]", "F_phi [N m]"]),
    "force/dF": ("force_dot", ["dF_x [N/s]", "dF_y [N/s]", "dF_phi [N m/s]"]),
    "error/E": ("error", ["E_1 [rad]", "E_2 [rad]", "E_3 [rad]"]),
    "error/dE": ("error_dot", ["dE_1 [rad/s]", "dE_2 [rad/s]", "dE_3 [rad/s]"]),
    "leader/pose": ("leader_pose", ["x [m]", "y [m]", "phi [rad]"]),
    "leader/pose_des": ("leader_pose_des", ["x_des [m]", "y_des [m]", "phi_des [rad]"]),
    "torque/leader": ("tau_leader", ["tau_b1 [N m]", "tau_b2 [N m]", "tau_b3 [N m]"]),
    "torque/follower": ("tau_follower", ["tau_a1 [N m]", "tau_a2 [N m]", "tau_a3 [N m]"]),
}


def sim_time_ns(steps: int, timestep: float) -> np.ndarray:
    """Exact integer-nanosecond times of steps 0..steps-1 (timestep rounded to 1 ns)."""
    return np.arange(steps, dtype=np.int64) * int(round(timestep * 1e9))


def write_recording(result: RunResult, path: str | Path) -> None:
    """Write ``result`` to ``path`` (.rrd) atomically."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    cfg, tr = result.config, result.trace
    rec_id = hashlib.sha256(cfg.to_yaml().encode()).hexdigest()[:32]
    rec = rr.RecordingStream("twoarm_mj", recording_id=rec_id, send_properties=False)
    try:
        rec.save(str(tmp))
        times = sim_time_ns(len(tr), cfg.sim.timestep).astype("timedelta64[ns]")
        steps = np.arange(len(tr), dtype=np.int64)
        indexes = [rr.TimeColumn("sim_time", duration=times), rr.TimeColumn("step", sequence=steps)]
        for entity, (group, names) in SERIES.items():
            rec.log(entity, rr.SeriesLines(names=names), static=True)
            rec.send_columns(entity, indexes=indexes,
                             columns=rr.Scalars.columns(scalars=np.ascontiguousarray(tr[group])))
        rec.flush()
    finally:
        rec.disconnect()
    os.replace(tmp, path)
