"""Laying out and saving the static figures fast: panels placed as matplotlib's constrained
layout would place them, measured once when a figure is built (no layout engine runs at save),
ticks only where they are seen, the garbage collector paused while a figure is built or saved,
and PNGs written atomically. tests/test_figures.py holds the placement to constrained layout's.
"""

from __future__ import annotations

import functools
import gc
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import PlaceHolderLayoutEngine
from matplotlib.ticker import MaxNLocator
from matplotlib.transforms import Bbox

__all__ = ["save"]


def _gc_paused(func):
    """``func`` with the cyclic garbage collector paused: a figure is some hundred thousand small
    objects made at once, and while they are made the collector would walk the whole heap (numpy,
    pyarrow, mujoco and matplotlib's own) again and again, a sixth of the time a figure takes.
    What the figure leaves behind is collected after, as usual."""

    @functools.wraps(func)
    def paused(*args, **kwargs):
        if not gc.isenabled():
            return func(*args, **kwargs)
        gc.disable()
        try:
            return func(*args, **kwargs)
        finally:
            gc.enable()

    return paused


class _InView(MaxNLocator):
    """MaxNLocator's ticks less those outside the view: an axis makes a tick (five artists, about a
    millisecond) for every location its locator returns, formats and updates it at every draw,
    and then draws only those in view; a fifth of the ticks of these figures lie outside."""

    def __call__(self):
        locs = np.asarray(super().__call__())
        lo, hi = sorted(self.axis.get_view_interval())
        tol = 1e-10 * (hi - lo)  # as the axis keeps a tick at the edge of the view
        return locs[(locs >= lo - tol) & (locs <= hi + tol)]


_PAD = 3 / 72  # inches around each panel and its decorations (constrained layout's default pads)


def _extent(ax, renderer) -> Bbox:
    """The panel ``ax`` with what is drawn outside it, in pixels: its tick labels and tick marks,
    axis labels (their length left out, as a layout engine does), title and legend."""
    box = ax.get_window_extent(renderer)
    boxes = [box]
    for axis in (ax.xaxis, ax.yaxis):
        if not axis.get_visible():
            continue
        first = axis.majorTicks[0]  # its visibility settings are every tick's
        if (first.label1.get_visible() or first.label2.get_visible() or axis.label.get_text()
                or axis.offsetText.get_visible()):  # not the x axis of an upper panel: only tick marks
            bb = axis.get_tightbbox(renderer, for_layout_only=True)
            if bb is not None:
                boxes.append(bb)
        out = axis.get_tick_padding() * ax.figure.dpi / 72  # how far the tick marks stick out
        for line, edge in ((first.tick1line, "low"), (first.tick2line, "high")):
            if line.get_visible() and out > 0:
                if axis is ax.xaxis:
                    y = box.y0 - out if edge == "low" else box.y1 + out
                    boxes.append(Bbox.from_extents(box.x0, min(y, box.y0), box.x1, max(y, box.y1)))
                else:
                    x = box.x0 - out if edge == "low" else box.x1 + out
                    boxes.append(Bbox.from_extents(min(x, box.x0), box.y0, max(x, box.x1), box.y1))
    if ax.get_title():
        bb = ax.title.get_window_extent(renderer)
        boxes.append(Bbox.from_extents((bb.x0 + bb.x1) / 2 - 0.5, bb.y0, (bb.x0 + bb.x1) / 2 + 0.5, bb.y1))
    if ax.get_legend() is not None:
        boxes.append(ax.get_legend().get_window_extent(renderer))
    return Bbox.union([b for b in boxes if np.isfinite(b.extents).all()])


def _lay_out(fig: Figure, grid: list[list[list]], ratios, suptitle, legend=None) -> None:
    """Place the panels of ``grid`` (rows of cells, each cell the axes drawn at one place: an
    axes and its twin) where matplotlib's constrained layout puts them: each row and column as far
    from its neighbours and the figure's edges as its decorations need plus ``_PAD``, the cells of
    a row (column) of one height (width), the heights in ``ratios``, ``suptitle`` at the top and
    the figure ``legend`` (if any) at the bottom.

    The decorations are measured once, on the figure's Agg renderer, whose text measurements the
    draw then reuses. The layout engine measures every artist of every panel (each line's
    points, each spine's ticks), twice: it took half the time a figure took to save.
    """
    renderer = fig.canvas.get_renderer()
    W, H = fig.bbox.width, fig.bbox.height
    pad = _PAD * fig.dpi
    nrows, ncols = len(grid), len(grid[0])
    left, right, top, bottom = np.zeros(ncols), np.zeros(ncols), np.zeros(nrows), np.zeros(nrows)
    for i, row in enumerate(grid):
        for j, cell in enumerate(row):
            for ax in cell:
                box, ext = ax.get_window_extent(renderer), _extent(ax, renderer)
                left[j] = max(left[j], box.x0 - ext.x0)
                right[j] = max(right[j], ext.x1 - box.x1)
                top[i] = max(top[i], ext.y1 - box.y1)
                bottom[i] = max(bottom[i], box.y0 - ext.y0)
    left, right, top, bottom = left + pad, right + pad, top + pad, bottom + pad
    suptitle.set_y(1.0 - pad / H)
    head = suptitle.get_window_extent(renderer).height + 2 * pad
    foot = legend.get_window_extent(renderer).height + 2 * pad if legend is not None else 0.0
    width = (W - left.sum() - right.sum()) / ncols
    heights = (H - head - foot - top.sum() - bottom.sum()) * np.asarray(ratios, float) / np.sum(ratios)
    x = np.cumsum(left + width + right) - right - width  # left edges
    y = H - head - np.cumsum(top + heights + bottom) + bottom  # lower edges
    for i, row in enumerate(grid):
        for j, cell in enumerate(row):
            for ax in cell:
                ax.set_position([x[j] / W, y[i] / H, width / W, heights[i] / H])
                ax.set_in_layout(True)  # set_position takes it out: a tight bbox would leave it out


@_gc_paused
def save(fig: Figure, path: str | Path) -> None:
    """Write a PNG atomically (temporary name, then rename).

    The figures of this module come laid out (:func:`_lay_out`) on an Agg canvas, whose renderer
    holds the text measurements the layout made: the draw reuses them. A figure with a layout
    engine has it run once and then frozen: ``savefig`` with a layout engine would otherwise walk
    every artist once more (a draw without rendering) before the real draw.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.png")
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    engine = fig.get_layout_engine()
    if engine is not None and not isinstance(engine, PlaceHolderLayoutEngine):
        engine.execute(fig)
        fig.set_layout_engine("none")
    canvas.print_png(tmp, pil_kwargs={"compress_level": 3})  # zlib's 6 takes longer for 7 % less
    tmp.replace(path)
