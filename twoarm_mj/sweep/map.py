"""``map.png``: a sweep's stability map over its first two axes.

Cells (a grid) or points (random samples) are coloured by the force settling time of the
converged points; bounded points are grey, diverged ones red crosses; points whose linearised
error system the SDP certificate proves locally stable are outlined in black, those the
paper's test certifies (in SI, or in its best units) in purple. With one axis the map is a
strip; with more than two, the points are projected onto the first two.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
from matplotlib.figure import Figure

from twoarm_mj.io.figure_layout import save
from twoarm_mj.sweep.spec import axis_column, axis_unit

__all__ = ["write_map", "map_figure", "axis_label"]


def _numeric(values) -> np.ndarray | None:
    try:
        return np.asarray(values, dtype=float)
    except (TypeError, ValueError):
        return None


def axis_label(key: str) -> str:
    """A sweep axis ``key`` with its unit: ``follower.kp [1/s^2]``, ``scene.object.mass [kg]``,
    ``task.object_goal.1 [m]`` (one component of a vector); the key alone where none is known."""
    unit = axis_unit(key)
    return f"{key} [{unit}]" if unit else key


def write_map(table: pa.Table, keys: list[str], path: str | Path) -> None:
    """Draw the map of ``table`` (results.parquet) over ``keys[:2]`` into ``path``."""
    save(map_figure(table, keys), path)


def map_figure(table: pa.Table, keys: list[str]) -> Figure:
    """The map of ``table`` over ``keys[:2]``: axes labelled with the keys' units, the title
    counting the points and their verdicts."""
    verdict = np.asarray(table.column("verdict").to_pylist())
    settle = np.asarray([np.nan if v is None else v for v in table.column("settling_time_force").to_pylist()])
    x = _numeric(table.column(axis_column(keys[0])).to_pylist())
    y = _numeric(table.column(axis_column(keys[1])).to_pylist()) if len(keys) > 1 else np.zeros(len(verdict))
    if x is None or y is None:  # categorical axes: plot by index
        x = np.arange(len(verdict), dtype=float) if x is None else x
        y = np.zeros(len(verdict)) if y is None else y
    fig = Figure(figsize=(8.0, 6.0), dpi=100, layout="constrained")
    ax = fig.subplots()
    simulated = np.asarray(table.column("simulated").to_pylist()) if "simulated" in table.column_names else None
    conv = verdict == "converged"
    if simulated is not None:  # a refined map: converged points that were inferred have no settling time
        inferred = conv & ~simulated
        ax.scatter(x[inferred], y[inferred], c="#b8e0b8", s=_size(len(x)), marker="s", label="converged (inferred)")
        conv = conv & simulated
    sc = ax.scatter(x[conv], y[conv], c=settle[conv], cmap="viridis", s=_size(len(x)), marker="s",
                    label="converged (colour: force settling time)")
    if conv.any():
        fig.colorbar(sc, ax=ax, label="force settling time [s]")
    bounded = verdict == "bounded"
    ax.scatter(x[bounded], y[bounded], c="0.6", s=_size(len(x)), marker="s", label="bounded, not settled")
    div = verdict == "diverged"
    ax.scatter(x[div], y[div], c="#e00000", s=_size(len(x)) * 0.8, marker="x", label="diverged")
    certified = ""
    cols = table.column_names
    for column, label, style in (("sdp_certified", "SDP: local stability certified", dict(marker="s", s=1.6)),
                                 ("paper_holds", "paper's test holds (SI)", dict(marker="D", s=2.2)),
                                 ("paper_best_holds", "paper's test holds (best units)", dict(marker="o", s=2.8))):
        flags = table.column(column).to_pylist() if column in cols else []
        if not flags or all(v is None for v in flags):
            continue
        mask = np.asarray([bool(v) for v in flags])
        if mask.any():
            ax.scatter(x[mask], y[mask], facecolors="none", edgecolors="black" if column == "sdp_certified" else
                       "#b000b0", s=_size(len(x)) * style["s"], marker=style["marker"], linewidths=1.1, label=label)
        certified += f"; {label}: {mask.sum()}"
    if simulated is not None:
        ax.scatter(x[simulated], y[simulated], c="black", s=2.0, marker=".", label="simulated")
        certified += f"; refined: {simulated.sum()} of {len(verdict)} points simulated"
    elif not certified:
        certified = "; certificates not computed"
    certified = "\n" + certified.lstrip("; ")
    ax.set_xlabel(axis_label(keys[0]))
    ax.set_ylabel(axis_label(keys[1]) if len(keys) > 1 else "")
    counts = ", ".join(f"{(verdict == v).sum()} {v}" for v in ("converged", "bounded", "diverged"))
    ax.set_title(f"Stability map, {len(verdict)} points: {counts}{certified}", fontsize="medium")
    legend = ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, fontsize="small", frameon=False)
    for handle in legend.legend_handles:  # one marker size in the legend: the map's may be large
        handle.set_sizes([40.0])
    ax.grid(True, alpha=0.3)
    return fig


def _size(n: int) -> float:
    return float(np.clip(30000.0 / max(n, 1), 8.0, 400.0))
