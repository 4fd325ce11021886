"""The ``twoarm-mj`` command line (:mod:`twoarm_mj.cli.app` holds the app and its exit statuses)."""

from twoarm_mj.cli import runs, shipped, sweep, view  # noqa: F401 - registers the commands
from twoarm_mj.cli.app import app

__all__ = ["app"]
