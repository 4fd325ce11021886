"""A run's recording in a Jupyter notebook: rerun's notebook viewer, fed the run's .rrd file.

    from twoarm_mj.io.notebook import show
    show("runs/fig3_critical")          # the viewer, inline, with the run's own layout

Needs the ``notebook`` extra (``pip install 'twoarm-mj[notebook]'``: rerun's notebook widget and
pandas). The file is sent as it is, blueprint included, so the notebook shows what
``twoarm-mj view`` shows; the widget holds it until the page's viewer is ready.
"""

from __future__ import annotations

from pathlib import Path

from twoarm_mj.errors import UserFacingError
from twoarm_mj.io.viewer import resolve_recording

__all__ = ["show"]


def show(target: str | Path, *, width: int | str = "auto", height: int | str = 640):
    """Display the recording of a run folder (or an .rrd file) inline; returns the viewer widget."""
    try:
        import rerun_notebook
        from IPython.display import display
    except ImportError:
        raise UserFacingError("the notebook viewer needs rerun's notebook support: "
                              "pip install 'twoarm-mj[notebook]'") from None
    rrd = resolve_recording(Path(target))
    viewer = rerun_notebook.Viewer(width=width, height=height)
    display(viewer)
    viewer.send_rrd(rrd.read_bytes())
    return viewer
