"""Static figures in the paper's layout (Section 4, Figs. 2-5), drawn with matplotlib.

Each figure has two panels, as in the paper: upper, the interaction forces F_x and F_y;
lower, the leader's motion in task space (the object centre's x and y) against the desired
motion. A diverged run is marked with a red vertical line and the time at which it diverged.
Figures are drawn on matplotlib's ``Figure`` directly (Agg canvas, no pyplot state), so they
work headless.
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from twoarm_mj.model.config import Config
from twoarm_mj.analysis.metrics import Summary
from twoarm_mj.loop.trace import Trace

__all__ = ["PAPER_FIGURES", "run_figure", "compare_figure", "save", "DIVERGED_COLOUR", "SIZE", "COMPARE_SIZE", "DPI"]

PAPER_FIGURES = {
    "fig2": ("fig2_overdamped", "Fig. 2: overdamped gains"),
    "fig3": ("fig3_critical", "Fig. 3: critically damped gains"),
    "fig4": ("fig4_underdamped", "Fig. 4: underdamped gains"),
    "fig5": ("fig5_small_gains", "Fig. 5: inappropriately small gains"),
}
DPI = 100
SIZE = (8.0, 6.0)  # inches: 800 x 600 px
COMPARE_SIZE = (16.0, 6.5)  # 1600 x 650 px
DIVERGED_COLOUR = "#e00000"


def _gains(cfg: Config) -> str:
    def fmt(v):
        return f"{v[0]:g}" if len(set(v)) == 1 else "[" + ", ".join(f"{x:g}" for x in v) + "]"

    return (f"leader K_p {fmt(cfg.leader.kp)}, K_d {fmt(cfg.leader.kd)}; follower ({cfg.follower.law}) "
            f"K_p {fmt(cfg.follower.kp)}, K_d {fmt(cfg.follower.kd)}")


def _draw(ax_f, ax_m, trace: Trace, summary: Summary) -> list:
    """Forces on ``ax_f``; x (left axis) and y (right axis) of the object centre on ``ax_m``.

    Returns the line handles, for a legend.
    """
    t = trace["time"]
    forces = [ax_f.plot(t, trace["force_x"], color="#1f77b4", label="F_x")[0],
              ax_f.plot(t, trace["force_y"], color="#2ca02c", label="F_y")[0]]
    ax_f.axhline(0.0, color="0.6", lw=0.8)
    ax_f.set_ylabel("interaction force [N]")
    ax_y = ax_m.twinx()  # y moves by millimetres while x moves by half a metre
    lines = [ax_m.plot(t, trace["leader_x"], color="#1f77b4", label="x")[0],
             ax_m.plot(t, trace["leader_x_des"], color="#1f77b4", ls="--", lw=1.2, label="x desired")[0],
             ax_y.plot(t, trace["leader_y"], color="#ff7f0e", label="y (right axis)")[0],
             ax_y.plot(t, trace["leader_y_des"], color="#ff7f0e", ls="--", lw=1.2, label="y desired")[0]]
    ax_m.set_ylabel("object centre x [m]", color="#1f77b4")
    ax_y.set_ylabel("object centre y [m]", color="#ff7f0e")
    ax_m.set_xlabel("time [s]")
    end = max(float(t[-1]), 1e-9)
    if summary.diverged_at is not None:
        end = summary.diverged_at * 1.15
        for ax in (ax_f, ax_m):
            ax.axvline(summary.diverged_at, color=DIVERGED_COLOUR, lw=2.0)
            ax.axvspan(summary.diverged_at, end, color=DIVERGED_COLOUR, alpha=0.08, lw=0)
        ax_f.annotate(f"diverged at {summary.diverged_at:.3g} s", xy=(summary.diverged_at, 0.5),
                      xycoords=("data", "axes fraction"), xytext=(-6, 0), textcoords="offset points",
                      ha="right", va="center", color=DIVERGED_COLOUR, fontweight="bold")
    for ax in (ax_f, ax_m):
        ax.grid(True, alpha=0.3)
        ax.set_xlim(0.0, end)
    return forces + lines


def _verdict_line(summary: Summary) -> str:
    if summary.verdict == "diverged":
        return f"diverged at {summary.diverged_at:.3g} s"
    settle = summary.settling_time_force
    return f"{summary.verdict}; force settles in {settle:.3g} s" if settle is not None else summary.verdict


def run_figure(trace: Trace, summary: Summary, cfg: Config, title: str) -> Figure:
    """One run in the paper's layout: forces above, task-space motion below."""
    fig = Figure(figsize=SIZE, dpi=DPI, layout="constrained")
    ax_f, ax_m = fig.subplots(2, 1, sharex=True)
    handles = _draw(ax_f, ax_m, trace, summary)
    ax_f.legend(handles=handles[:2], loc="upper right")
    ax_m.legend(handles=handles[2:], loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4, fontsize="small",
                frameon=False, title="leader motion in task space", title_fontsize="small")
    ax_f.set_title(f"Interaction forces ({_verdict_line(summary)})", fontsize="medium")
    fig.suptitle(f"{title}\n{_gains(cfg)}", fontsize="medium")
    return fig


def compare_figure(runs: list[tuple[str, Trace, Summary]]) -> Figure:
    """The four regimes side by side: a column per run, forces above and motion below."""
    fig = Figure(figsize=COMPARE_SIZE, dpi=DPI, layout="constrained")
    axes = fig.subplots(2, len(runs), sharex="col", squeeze=False)
    for i, (title, trace, summary) in enumerate(runs):
        handles = _draw(axes[0, i], axes[1, i], trace, summary)
        axes[0, i].set_title(f"{title}\n{_verdict_line(summary)}", fontsize="medium")
        if i:
            axes[0, i].set_ylabel("")
            axes[1, i].set_ylabel("")
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), frameon=False)
    fig.suptitle("Force/position control of two arms: the four gain regimes of the paper (upper: forces; "
                 "lower: leader motion in task space)", fontsize="large")
    return fig


def save(fig: Figure, path: str | Path) -> None:
    """Write a PNG atomically (temporary name, then rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    fig.savefig(tmp, dpi=DPI)
    tmp.replace(path)
