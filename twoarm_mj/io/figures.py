"""Static figures in the paper's layout (Section 4, Figs. 2-5), drawn with matplotlib.

Each figure has the paper's two panels, upper the interaction forces F_x and F_y, middle the
leader's motion in task space (the object centre's x and y) against the desired motion, and a
third below them: the object centre's position error in millimetres (e_x, e_y and |e| beside
the 1 mm settling band), which the metre scale of the motion panel hides. When a force sensor
adds bias, noise or a filter (``sensing``), the force panel draws the reading the controllers
got (``force_meas_*``) beside the true force, and an inset zooms on the settled part of the run,
where the two differ by about the bias. A diverged run is marked with a red vertical line and the time at which it diverged.
Figures are drawn on matplotlib's ``Figure`` directly (Agg canvas, no pyplot state), so they
work headless.
"""

from __future__ import annotations

import textwrap

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from twoarm_mj.analysis.metrics import POSITION_BAND, Summary
from twoarm_mj.errors import short_repr
from twoarm_mj.io.figure_layout import _gc_paused, _InView, _lay_out, save
from twoarm_mj.loop.trace import Trace
from twoarm_mj.model.config import Config

__all__ = ["PAPER_FIGURES", "run_figure", "compare_figure", "save", "DIVERGED_COLOUR", "SIZE", "COMPARE_SIZE", "DPI",
           "FORCE_LABEL", "ERROR_LABEL"]

PAPER_FIGURES = {
    "fig2": ("fig2_overdamped", "Fig. 2: overdamped gains"),
    "fig3": ("fig3_critical", "Fig. 3: critically damped gains"),
    "fig4": ("fig4_underdamped", "Fig. 4: underdamped gains"),
    "fig5": ("fig5_small_gains", "Fig. 5: inappropriately small gains"),
}
DPI = 100
SIZE = (8.0, 8.0)  # inches: 800 x 800 px
COMPARE_SIZE = (16.0, 8.5)  # 1600 x 850 px
DIVERGED_COLOUR = "#e00000"
FORCE_LABEL = "interaction force [N]"
ERROR_LABEL = "position error [mm]"
_X, _Y, _FY = "#1f77b4", "#ff7f0e", "#2ca02c"  # x (and F_x), y, F_y
_READ = {"x": "#8fc1e8", "y": "#9bd98f"}  # the controllers' reading of F_x, F_y: lighter shades
_RATIOS = [1.15, 1.0, 0.85]  # forces, motion, error
TITLE_WIDTH = 90  # characters of a plot.png title line


def _gains(cfg: Config) -> list[str]:
    """Each arm's gains: K_p and K_d for a built-in law, the params of a law of your own."""
    def number(x) -> bool:
        return isinstance(x, (int, float)) and not isinstance(x, bool)

    def fmt(v):  # a gain vector as "900" or "[1000, 1000, 100]"; anything else as short_repr gives it
        if isinstance(v, (list, tuple)) and 0 < len(v) <= 6 and all(number(x) for x in v):
            return f"{v[0]:g}" if len(set(v)) == 1 else "[" + ", ".join(f"{x:g}" for x in v) + "]"
        return f"{v:g}" if number(v) else short_repr(v, 40)

    def arm(name: str) -> str:
        section = getattr(cfg, name)
        law = f" ({section.law})" if name == "follower" or ":" in section.law else ""
        if ":" not in section.law:
            return f"{name}{law} K_p {fmt(section.kp)}, K_d {fmt(section.kd)}"
        return f"{name}{law}" + "".join(f", {k} {fmt(v)}" for k, v in section.params.items())

    return [arm("leader"), arm("follower")]


def _sensor(cfg: Config) -> str:
    """The force sensor's bias, noise and filter, or "" for an ideal sensor."""
    s, parts = cfg.sensing, []

    def vec(v) -> str:
        return "(" + ", ".join(f"{x:g}" for x in v) + ")"

    if any(s.force_bias):
        parts.append(f"bias {vec(s.force_bias)}")
    if any(s.force_noise):
        parts.append(f"noise std {vec(s.force_noise)}")
    if s.filter_tau > 0:
        parts.append(f"filter {s.filter_tau * 1e3:g} ms")
    return "force sensor: " + ", ".join(parts) + " [N, N, N m]" if parts else ""


def _columns(trace: Trace) -> dict:
    """The columns a figure draws, each read once: time, F and the reading of it (None where it
    is F), the object centre's pose and desired pose."""
    force, meas = trace["force"][:, :2], trace["force_meas"][:, :2]
    return {"t": trace["time"], "force": force, "meas": None if np.array_equal(meas, force) else meas,
            "pose": trace["leader_pose"][:, :2], "des": trace["leader_pose_des"][:, :2]}


def _draw(ax_f, ax_m, ax_e, c: dict, summary: Summary) -> tuple[list, object]:
    """Forces on ``ax_f`` (and the controllers' reading, where it differs); x (left axis) and y
    (right axis) of the object centre on ``ax_m``; its position error in mm on ``ax_e``.

    Returns the line handles, for a legend (forces, motion, error, in that order), and the
    motion panel's right axis.
    """
    t, force, meas, pose, des = c["t"], c["force"], c["meas"], c["pose"], c["des"]
    forces = []
    if meas is not None:  # below the true force, thinner: the reading is noisy
        forces += [ax_f.plot(t, meas[:, 0], color=_READ["x"], lw=0.9, label="F_x read")[0],
                   ax_f.plot(t, meas[:, 1], color=_READ["y"], lw=0.9, label="F_y read")[0]]
    forces = [ax_f.plot(t, force[:, 0], color=_X, label="F_x")[0],
              ax_f.plot(t, force[:, 1], color=_FY, label="F_y")[0]] + forces
    ax_f.axhline(0.0, color="0.6", lw=0.8)
    ax_f.set_ylabel(FORCE_LABEL)
    ax_y = ax_m.twinx()  # y moves by millimetres while x moves by half a metre
    lines = [ax_m.plot(t, pose[:, 0], color=_X, label="x")[0],
             ax_m.plot(t, des[:, 0], color=_X, ls="--", lw=1.2, label="x desired")[0],
             ax_y.plot(t, pose[:, 1], color=_Y, label="y (right axis)")[0],
             ax_y.plot(t, des[:, 1], color=_Y, ls="--", lw=1.2, label="y desired")[0]]
    ax_m.set_ylabel("object centre x [m]", color=_X)
    ax_y.set_ylabel("object centre y [m]", color=_Y)
    ax_m.tick_params(axis="y", labelcolor=_X)
    ax_y.tick_params(axis="y", labelcolor=_Y)
    e = (pose - des) * 1e3
    errors = [ax_e.plot(t, e[:, 0], color=_X, lw=1.6, label="e_x")[0],
              ax_e.plot(t, e[:, 1], color=_Y, lw=1.6, label="e_y")[0],
              ax_e.plot(t, np.hypot(e[:, 0], e[:, 1]), color="0.1", lw=1.0, ls=(0, (4, 2)), label="|e|")[0],
              ax_e.axhline(POSITION_BAND * 1e3, color="0.4", ls=":", lw=1.2,
                           label=f"{POSITION_BAND * 1e3:g} mm band")]
    ax_e.axhline(0.0, color="0.6", lw=0.8)
    ax_e.set_ylabel(ERROR_LABEL)
    ax_e.set_xlabel("time [s]")
    end = max(float(t[-1]), 1e-9)
    if summary.diverged_at is not None:
        end = summary.diverged_at * 1.15
        for ax in (ax_f, ax_m, ax_e):
            ax.axvline(summary.diverged_at, color=DIVERGED_COLOUR, lw=2.0)
            ax.axvspan(summary.diverged_at, end, color=DIVERGED_COLOUR, alpha=0.08, lw=0)
        ax_f.annotate(f"diverged at {summary.diverged_at:.3g} s", xy=(summary.diverged_at, 0.5),
                      xycoords=("data", "axes fraction"), xytext=(-6, 0), textcoords="offset points",
                      ha="right", va="center", color=DIVERGED_COLOUR, fontweight="bold")
    for ax in (ax_f, ax_m, ax_y, ax_e):  # readable in a short panel, and fewer ticks to lay out
        ax.yaxis.set_major_locator(_InView(nbins=6, steps=[1, 2, 2.5, 5, 10]))
    ax_e.xaxis.set_major_locator(_InView(nbins="auto", steps=[1, 2, 2.5, 5, 10]))  # AutoLocator's; shared
    for ax in (ax_f, ax_m, ax_e):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0.0, end)
    return forces + lines + errors, ax_y


def _zoom(ax_f, lines: list, c: dict, summary: Summary) -> None:
    """Where the reading and the true force (``lines``) differ by about the bias: the last 60 %
    of the run, zoomed, in the force panel's upper right, if the forces leave that corner empty."""
    if summary.diverged_at is not None or c["meas"] is None:
        return
    t = c["t"]
    t0 = 0.4 * float(t[-1])
    late = t >= t0
    values = np.concatenate([c["force"][late], c["meas"][late]], axis=1)
    lo, hi = ax_f.get_ylim()
    if not np.isfinite(values).all() or values.max() > lo + 0.33 * (hi - lo):
        return  # the forces have not settled: an inset would cover them
    inset = ax_f.inset_axes([0.44, 0.36, 0.545, 0.54])
    inset.set_in_layout(False)  # inside its panel: the layout need not measure it
    for line in lines:
        inset.plot(t[late], line.get_ydata()[late], color=line.get_color(), lw=line.get_linewidth())
    inset.axhline(0.0, color="0.6", lw=0.8)
    vmin, vmax = min(values.min(), 0.0), max(values.max(), 0.0)
    pad = 0.12 * max(vmax - vmin, 1e-6)
    inset.set(xlim=(t0, float(t[-1])), ylim=(vmin - pad, vmax + pad))
    inset.set_title(f"zoom, t > {t0:.3g} s: the controllers regulate the reading", fontsize="x-small", pad=2)
    inset.tick_params(labelsize="x-small")
    inset.grid(True, alpha=0.3)


def _verdict_line(summary: Summary) -> str:
    if summary.verdict == "diverged":
        return f"diverged at {summary.diverged_at:.3g} s"
    settle = summary.settling_time_force
    return f"{summary.verdict}; force settles in {settle:.3g} s" if settle is not None else summary.verdict


def _legend_above(ax, handles, title: str) -> None:
    ax.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(handles), fontsize="small",
              frameon=False, title=title, title_fontsize="small", borderaxespad=0.2, handlelength=1.6)


@_gc_paused
def run_figure(trace: Trace, summary: Summary, cfg: Config, title: str) -> Figure:
    """One run in the paper's layout: forces above, task-space motion below, position error last.

    ``title`` (the run folder's name, or the paper figure's) heads the figure, above the gains.
    """
    fig = Figure(figsize=SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    ax_f, ax_m, ax_e = fig.subplots(3, 1, sharex=True, height_ratios=_RATIOS)
    c = _columns(trace)
    handles, ax_y = _draw(ax_f, ax_m, ax_e, c, summary)
    nf = len(handles) - 8
    _legend_above(ax_f, handles[:nf], f"interaction forces ({_verdict_line(summary)})")
    _legend_above(ax_m, handles[nf:nf + 4], "leader motion in task space")
    _legend_above(ax_e, handles[nf + 4:], "position error of the object centre, actual - desired")
    _zoom(ax_f, handles[:nf], c, summary)
    sensor = _sensor(cfg)
    arms = _gains(cfg)
    gains = "; ".join(arms)
    if len(gains) > TITLE_WIDTH:  # a line per arm, long params wrapped (800 px hold ~95 characters), 4 lines at most
        lines = [line for part in arms for line in textwrap.wrap(part, TITLE_WIDTH)]
        gains = "\n".join(lines[:4]) + (" ..." if len(lines) > 4 else "")
    head = fig.suptitle(f"{title}\n{gains}" + (f"\n{sensor}" if sensor else ""), fontsize="medium")
    _lay_out(fig, [[[ax_f]], [[ax_m, ax_y]], [[ax_e]]], _RATIOS, head)
    return fig


@_gc_paused
def compare_figure(runs: list[tuple[str, Trace, Summary]]) -> Figure:
    """The four regimes side by side: a column per run, forces, motion and position error.

    The axis labels are drawn once: left ones on the first column, the motion panel's right
    (y) axis on the last; tick labels are coloured like their axis.
    """
    fig = Figure(figsize=COMPARE_SIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, len(runs), sharex="col", squeeze=False, height_ratios=_RATIOS)
    legend: dict[str, object] = {}
    last = len(runs) - 1
    grid = [[[ax] for ax in row] for row in axes]
    for i, (title, trace, summary) in enumerate(runs):
        handles, twin = _draw(axes[0, i], axes[1, i], axes[2, i], _columns(trace), summary)
        grid[1][i].append(twin)
        for h in handles:
            legend.setdefault(h.get_label(), h)
        axes[0, i].set_title(f"{title}\n{_verdict_line(summary)}", fontsize="medium")
        if i:
            for ax in axes[:, i]:
                ax.set_ylabel("")
        if i != last:
            twin.set_ylabel("")
    foot = fig.legend(handles=list(legend.values()), loc="outside lower center", ncol=len(legend), frameon=False,
                      fontsize="small")
    head = fig.suptitle("Force/position control of two arms: the four gain regimes of the paper (upper: forces; "
                        "middle: leader motion in task space; lower: position error of the object centre)",
                        fontsize="large")
    _lay_out(fig, grid, _RATIOS, head, foot)
    return fig
