"""The rerun recording of a run (``recording.rrd``): scalars, the 3-D scene, a default layout.

Every series goes through ``send_columns`` in one block per entity (never per-step ``log``),
on two timelines: ``sim_time`` (integer nanoseconds, as ``timedelta64[ns]``: rerun truncates
float seconds) and ``step``. The file is written under a temporary name and renamed only after
the stream is flushed and disconnected, which writes the footer, so a killed run never leaves
a truncated ``recording.rrd``.

Entities (every step; a run longer than ``MAX_SAMPLES`` rows keeps every n-th, evenly, see
:func:`twoarm_mj.analysis.evaluate.sample_rows`): ``force/F`` (F_x, F_y, F_phi), ``force/F_measured``
(what the controllers read, where ``sensing`` makes it differ) and ``force/dF``; ``error/E`` and
``error/dE`` (joints 1-3); ``leader/x``, ``leader/y`` and ``leader/phi`` (the object centre's
pose, each beside its desired value); ``torque/leader`` and ``torque/follower``; ``stability/V``
and ``stability/z`` (||z|| and the ultimate bound of Theorem 2 where it applies) and
``stability/V_sdp`` (the SDP certificate's V beside its certified level). Events:
``force/verdict`` marks |F| at the end of the run (or where it diverged) and ``events`` holds
the verdict and reason as text. The 3-D scene is under ``scene/``
(:mod:`twoarm_mj.io.recording_scene`). The default blueprint opens like the paper's figures:
force regulation on top, the leader's x, y and phi below it, each on a plot of its own (a 15 mm
excursion of y is flat on the metre scale of x), the 3-D view beside; legends sit at the right
(lower right for x, which ends at the top; upper right elsewhere), away from the transient of
the first tenths of a second.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from twoarm_mj.analysis.evaluate import Evaluation
from twoarm_mj.model.config import Config
from twoarm_mj.analysis.metrics import Summary
from twoarm_mj.io.recording_scene import log_scene
from twoarm_mj.loop.result import RunResult

__all__ = ["write_recording", "SERIES", "blueprint", "series_values", "sim_time_ns"]

_XYP = [[31, 119, 180], [44, 160, 44], [140, 140, 140]]  # x, y, phi: the PNG figures' colours
_POSE = [[31, 119, 180], [255, 127, 14], [90, 90, 90]]  # x, y, phi of the object centre: as in the PNGs
_POSE_DES = [[140, 190, 230], [255, 200, 150], [185, 185, 185]]  # their desired values, lighter
_READ = [[143, 193, 232], [155, 217, 143], [200, 200, 200]]  # the controllers' reading of F: lighter _XYP
_JOINTS = [[214, 39, 40], [148, 103, 189], [23, 190, 207]]
SERIES = {
    # entity: (trace group, or trace columns one per series; series names; series colours)
    "force/F": ("force", ["F_x [N]", "F_y [N]", "F_phi [N m]"], _XYP),
    "force/dF": ("force_dot", ["dF_x [N/s]", "dF_y [N/s]", "dF_phi [N m/s]"], _XYP),
    "error/E": ("error", ["E_1 [rad]", "E_2 [rad]", "E_3 [rad]"], _JOINTS),
    "error/dE": ("error_dot", ["dE_1 [rad/s]", "dE_2 [rad/s]", "dE_3 [rad/s]"], _JOINTS),
    **{f"leader/{s}": ((f"leader_{s}", f"leader_{s}_des"), [f"{s} [{u}]", f"{s} desired [{u}]"], [c, c_des])
       for s, u, c, c_des in zip(("x", "y", "phi"), ("m", "m", "rad"), _POSE, _POSE_DES)},
    "torque/leader": ("tau_leader", ["tau_b1 [N m]", "tau_b2 [N m]", "tau_b3 [N m]"], _JOINTS),
    "torque/follower": ("tau_follower", ["tau_a1 [N m]", "tau_a2 [N m]", "tau_a3 [N m]"], _JOINTS),
    "force/F_measured": ("force_meas", ["F_x read [N]", "F_y read [N]", "F_phi read [N m]"], _READ),
    "torque/saturated_leader": ("sat_leader", ["leader joints clipped"], [[214, 39, 40]]),
    "torque/saturated_follower": ("sat_follower", ["follower joints clipped"], [[148, 103, 189]]),
}
_ONLY_IF_USED = {  # series that repeat others or stay zero unless sensing / actuation is configured
    "force/F_measured": lambda tr: not np.array_equal(tr["force_meas"], tr["force"]),
    "torque/saturated_leader": lambda tr: bool(tr["sat_leader"].any()),
    "torque/saturated_follower": lambda tr: bool(tr["sat_follower"].any()),
}
_VERDICT_COLOUR = {"converged": [40, 170, 60], "bounded": [230, 160, 20], "diverged": [220, 30, 30],
                   "interrupted": [180, 40, 180]}


@functools.lru_cache(maxsize=None)
def _series_style(entity: str) -> rr.SeriesLines:
    """The static legend of an entity's series (built once per process: it never changes)."""
    _, names, colours = SERIES[entity]
    if entity.startswith("leader/"):  # the actual pose wider than the desired drawn over it
        return rr.SeriesLines(names=names, colors=colours, widths=[3.0, 1.0])
    return rr.SeriesLines(names=names, colors=colours)


def series_values(tr, source) -> np.ndarray:
    """The (rows, series) values of a ``SERIES`` source: a trace group, or columns."""
    return tr[source] if isinstance(source, str) else np.column_stack([tr[c] for c in source])


def sim_time_ns(steps: int, timestep: float) -> np.ndarray:
    """Exact integer-nanosecond times of steps 0..steps-1 (timestep rounded to 1 ns)."""
    return np.arange(steps, dtype=np.int64) * int(round(timestep * 1e9))


_TOP_RIGHT = rrb.PlotLegend(corner=rrb.Corner2D.RightTop)  # runs settle: the upper right is free late on
_BOTTOM_RIGHT = rrb.PlotLegend(corner=rrb.Corner2D.RightBottom)  # x ends at the top, at its goal


def _plot(origin: str, name: str, contents=None, legend=_TOP_RIGHT) -> rrb.TimeSeriesView:
    return rrb.TimeSeriesView(origin=origin, contents=contents if contents is not None else "$origin/**", name=name,
                              plot_legend=legend)


def blueprint(cfg: Config) -> rrb.Blueprint:
    """Force regulation on top, the leader's x, y and phi below it (a plot each), the joint
    errors, torques and stability in tabs, the 3-D scene beside.

    The 3-D view looks straight at the arms' plane from in front, centred between the bases.
    """
    a, b = cfg.scene.leader_base, cfg.scene.follower_base
    centre = [(a.x + b.x) / 2, (a.y + b.y) / 2 + 0.5, 0.0]
    distance = 1.3 * max(abs(b.x - a.x), abs(b.y - a.y), 1.0)
    eye = rrb.EyeControls3D(position=[centre[0], centre[1], distance], look_target=centre, eye_up=[0, 1, 0])
    plots = rrb.Vertical(
        _plot("/force", "Force regulation F [N, N m]", ["/force/F", "/force/F_measured", "/force/verdict"]),
        rrb.Vertical(
            _plot("/leader/x", "Object centre x vs desired [m]", legend=_BOTTOM_RIGHT),
            _plot("/leader/y", "Object centre y vs desired [m]"),
            _plot("/leader/phi", "Object phi vs desired [rad]"),
            name="Leader (object centre) vs desired",
        ),
        rrb.Tabs(
            _plot("/error/E", "Joint error E [rad]"),
            _plot("/error/dE", "Joint error rate dE [rad/s]"),
            _plot("/torque", "Torques [N m]"),
            _plot("/force/dF", "dF/dt [N/s, N m/s]"),
            _plot("/stability", "Lyapunov V, ||z||, certified level"),
        ),
        row_shares=[2, 3, 1.5],
    )
    return rrb.Blueprint(
        rrb.Horizontal(plots, rrb.Spatial3DView(origin="/scene", name="Scene", eye_controls=eye),
                       column_shares=[3, 2]),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),  # its controls only: the plots get the height
        collapse_panels=True,
    )


def write_recording(result: RunResult, evaluation: Evaluation, path: str | Path) -> None:
    """Write ``result`` and its evaluation to ``path`` (.rrd) atomically."""
    summary = evaluation.summary
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    cfg, tr = result.config, result.trace
    # the same config gives the same recording id, so rerun groups reruns of one config
    rec_id = hashlib.sha256(json.dumps(cfg.model_dump(mode="json"), sort_keys=True).encode()).hexdigest()[:32]
    rec = rr.RecordingStream("twoarm_mj", recording_id=rec_id, send_properties=False)
    rec.set_log_time_enabled(False)  # only the simulation's timelines, sim_time and step
    try:
        rec.save(str(tmp), default_blueprint=blueprint(cfg))
        times = sim_time_ns(len(tr), cfg.sim.period)

        def indexes_for(rows) -> list[rr.TimeColumn]:
            return [rr.TimeColumn("sim_time", duration=times[rows].astype("timedelta64[ns]")),
                    rr.TimeColumn("step", sequence=np.asarray(rows, dtype=np.int64))]

        keep = evaluation.rows  # every row, or evenly decimated for a long run
        everything = indexes_for(keep)
        for entity, (source, _, _) in SERIES.items():
            if entity in _ONLY_IF_USED and not _ONLY_IF_USED[entity](tr):
                continue
            rec.log(entity, _series_style(entity), static=True)
            rec.send_columns(entity, indexes=everything,
                             columns=rr.Scalars.columns(scalars=np.ascontiguousarray(series_values(tr, source)[keep])))
        _log_verdict(rec, summary, tr, times)
        _log_stability(rec, evaluation, everything)
        log_scene(rec, result, indexes_for)
        rec.flush()
    finally:
        rec.disconnect()
    os.replace(tmp, path)


def _with(series: np.ndarray, level: float | None) -> np.ndarray:
    return series if level is None else np.column_stack([series, np.full(len(series), level)])


def _log_stability(rec: rr.RecordingStream, evaluation: Evaluation, indexes) -> None:
    """The paper's V(t) and ||z(t)|| (with Theorem 2's bound where the test holds), and the SDP
    certificate's V_P(t) beside its certified level (where it has one)."""
    stab = evaluation.stability
    paper, sdp = stab.get("paper") or {}, stab.get("sdp") or {}
    # Theorem 2's bound is on ||z|| in the units where the test holds: drawn beside ||z|| in SI only
    bound, level = paper.get("ultimate_bound") if paper.get("holds") else None, sdp.get("level")
    series = [("stability/V", evaluation.V, None, ["V (Eq. 21)"], [[120, 60, 170]]),
              ("stability/z", evaluation.z_norm, bound, ["||z||", "ultimate bound (Theorem 2)"], [[30, 30, 30],
                                                                                                   [220, 30, 30]])]
    if evaluation.V_sdp is not None:
        series.append(("stability/V_sdp", evaluation.V_sdp, level, ["V = z^T P z (SDP)", "certified level"],
                       [[30, 120, 180], [40, 170, 60]]))
    for entity, values, line, names, colours in series:
        n = 1 if line is None else 2
        rec.log(entity, rr.SeriesLines(names=names[:n], colors=colours[:n]), static=True)
        rec.send_columns(entity, indexes=indexes, columns=rr.Scalars.columns(scalars=_with(values, line)))


def _log_verdict(rec: rr.RecordingStream, summary: Summary, tr, times: np.ndarray) -> None:
    """The verdict as a marker on the force plot and a text event, at the end or the divergence."""
    last = len(tr) - 1
    rec.set_time("sim_time", duration=np.timedelta64(int(times[last]), "ns"))
    rec.set_time("step", sequence=last)
    colour = _VERDICT_COLOUR[summary.verdict]
    rec.log("force/verdict", rr.SeriesPoints(names=[summary.verdict], colors=[colour], markers=["cross"],
                                             marker_sizes=[12.0]), static=True)
    value = float(np.linalg.norm(tr["force"][last]))
    rec.log("force/verdict", rr.Scalars([value if np.isfinite(value) else 0.0]))
    level = rr.TextLogLevel.ERROR if summary.verdict == "diverged" else rr.TextLogLevel.INFO
    rec.log("events", rr.TextLog(f"{summary.verdict}: {summary.reason}", level=level))
    rec.reset_time()
